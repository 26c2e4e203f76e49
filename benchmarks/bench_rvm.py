"""Time and memory of RVMRegressor.fit on a synthetic problem of the issue's size.

    /usr/bin/time -v python benchmarks/bench_rvm.py --frames 20000 --basis 1500

Descriptors: 304-D non-negative, normalised vectors that vary smoothly with a 12-D latent
"pose"; targets: 123 smooth functions of the latent plus noise (the pose vector's size).
Prints the phases' times, the relevant vectors kept and the held-out error.
"""

import argparse
import time

import numpy as np

from mirrorfit.rvm.regressor import RVMRegressor


def synthetic(n: int, rng: np.random.Generator, dims=304, latent=12, outputs=123):
    z = rng.uniform(-1, 1, (n, latent))
    proj = np.random.default_rng(123).normal(0, 1.5, (latent, dims))
    x = np.exp(z @ proj / np.sqrt(latent))
    x += rng.exponential(0.05, x.shape)
    x /= x.sum(axis=1, keepdims=True)
    mix = np.random.default_rng(7).normal(0, 0.5, (latent, outputs))
    y = np.sin(z @ mix)
    y += rng.normal(0, 0.05, y.shape)
    return x, y


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--basis", type=int, default=1500)
    parser.add_argument("--kernel", default="gaussian")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    x, y = synthetic(args.frames, rng)
    xt, yt = synthetic(2000, np.random.default_rng(1))
    t0 = time.perf_counter()
    model = RVMRegressor(n_basis=args.basis, kernel=args.kernel).fit(x, y)
    total = time.perf_counter() - t0
    rmse = np.sqrt(np.mean((model.predict(xt) - yt) ** 2))
    phases = ", ".join(f"{k} {v:.1f} s" for k, v in model.fit_seconds_.items())
    print(
        f"fit {args.frames} x {args.basis}: {total:.1f} s ({phases}); "
        f"{model.n_relevant_} relevant, {model.n_iter_} updates, converged {model.converged_}; "
        f"held-out RMSE {rmse:.4f} (noise 0.05, target std {yt.std():.3f})"
    )


if __name__ == "__main__":
    main()
