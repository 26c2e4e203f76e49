"""Relevance Vector Machine regression (Tipping 2001), fast marginal-likelihood updates
(Tipping & Faul 2003), for many outputs at once (paper 3.2, after Agarwal & Triggs 2004).

Model: Y = Phi W + noise, Phi = [kernel(x, basis_1..S), 1]. One precision alpha_m per basis
function, SHARED by every output, so all outputs use the same relevance vectors. The outputs
are centred and divided by a scale (by default their spread; `fit`'s y_scale chooses) and
then share one noise precision beta: an output's noise is taken proportional to its scale
(a per-output beta would make the sparsity factor s_m differ per output and lose the
closed-form alpha update below).

With s_m and q_mv the sparsity and quality factors (shared s, per-output q), the marginal
likelihood's dependence on alpha_m is 1/2 [V log(a/(a+s)) + sum_v q_v^2 / (a+s)], maximised by
a = V s^2 / (sum_v q_v^2 - V s) when that is positive, else a = infinity (basis pruned).
Each iteration adds, re-estimates or deletes the single basis function that raises the
likelihood most, with the rank-one updates of Tipping & Faul's appendix, expressed through
Phi^T Phi and Phi^T Y only, so after those are formed every step costs O(S * active) and the
training-set size no longer matters.
"""

import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from mirrorfit.rvm.kmeans import KMeans, nearest, squared_distances
from mirrorfit.skeleton.pose_vector import NotFittedError

KERNELS = ("gaussian", "linear")
PART_SCALES = ("none", "median")
PART_KERNELS = ("product", "parts")
DESIGN_CHUNK = 4096  # rows of the design matrix formed at a time


class RVMRegressor:
    """Sparse Bayesian kernel regression with hyperparameters shared by all outputs.

    n_basis: S, the candidate basis functions: the training rows nearest to S k-means
    centres (all rows when there are no more than S); kernel: "gaussian"
    exp(-d^2 / (2 w^2)) or "linear" (the paper's literal form: the distance d itself);
    width: w; None takes width_scale times the median distance between basis vectors;
    bias: add a constant basis function; max_iter: basis updates at most; tol: stop when no
    update raises the log marginal likelihood by more than tol per output and frame;
    refresh_every: re-estimate the noise and recompute the posterior from scratch every so
    many updates; kmeans_iter: Lloyd iterations of the basis selection; part_scale: "none",
    or "median": with `fit`'s parts (the descriptor's column counts per part, e.g. FC, HOG,
    box), each part's columns are divided by that part's median distance between training
    rows before the kernel, so the Gaussian is a product of one Gaussian per part, each as
    wide as its own part's spread (otherwise the part with the widest distances sets the
    kernel alone: the 4 box values spread ~8x less than the unit-length histograms);
    part_kernel: "product", one Gaussian of the whole (scaled) descriptor per basis frame,
    which is the product of one Gaussian per part: a basis frame counts only where every part
    is alike; or "parts": besides that, one Gaussian of each part alone per basis frame (each
    as wide as width_scale times its part's median basis distance), all candidates of one
    sparse Bayesian selection, so the regression can add what each part says apart and
    compose poses not seen whole (gaussian kernel, more than one part); random_state: seed.

    After `fit`: relevance_ (indices of the kept basis functions), n_relevant_,
    basis_ (S, D), basis_index_ (training rows they came from), relevance_vectors_
    (n_relevant_, D), relevance_blocks_ (n_relevant_,: 0 the whole descriptor's kernel, p
    part p's alone; relevance_ counts candidates as block x S + basis row), block_widths_,
    weights_ (n_relevant_ + bias, V), intercept_used_ (bias kept),
    width_, noise_std_ (V,), alpha_, n_iter_, converged_, fit_seconds_ (dict of phases),
    column_scale_ (D,): what each column is multiplied by before the kernel (ones for
    part_scale "none"); basis_ and relevance_vectors_ are in those scaled units.
    """

    def __init__(
        self,
        *,
        n_basis: int = 1000,
        kernel: str = "gaussian",
        width: float | None = None,
        width_scale: float = 1.0,
        bias: bool = True,
        max_iter: int = 5000,
        tol: float = 1e-7,
        refresh_every: int = 25,
        kmeans_iter: int = 15,
        part_scale: str = "none",
        part_kernel: str = "product",
        random_state: int = 0,
    ):
        self.n_basis = n_basis
        self.kernel = kernel
        self.width = width
        self.width_scale = width_scale
        self.bias = bias
        self.max_iter = max_iter
        self.tol = tol
        self.refresh_every = refresh_every
        self.kmeans_iter = kmeans_iter
        self.part_scale = part_scale
        self.part_kernel = part_kernel
        self.random_state = random_state

    # --- design matrix -------------------------------------------------------

    def _kernel(self, x: np.ndarray, vectors: np.ndarray, width: float) -> np.ndarray:
        d2 = squared_distances(x, vectors)
        if self.kernel == "gaussian":
            return np.exp(d2 * (-0.5 / (width * width)))
        return np.sqrt(d2)

    def _block_columns(self) -> list[slice]:
        """The descriptor columns of each block of basis functions: the whole descriptor,
        then (part_kernel "parts") each part's own columns."""
        blocks = [slice(None)]
        if self.part_kernel == "parts" and len(self.part_sizes_) > 1:
            edges = np.concatenate([[0], np.cumsum(self.part_sizes_)])
            blocks += [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        return blocks

    def _design(
        self, x: np.ndarray, vectors: np.ndarray, blocks: np.ndarray, bias: bool
    ) -> np.ndarray:
        """(n, len(vectors) + bias): basis function j is vectors[j]'s kernel over the
        columns of its block blocks[j] (0: the whole descriptor), with that block's width."""
        phi = np.empty((len(x), len(vectors) + int(bias)))
        columns = self._block_columns()
        for start in range(0, len(x), DESIGN_CHUNK):
            rows = slice(start, start + DESIGN_CHUNK)
            for b in np.unique(blocks):
                which = np.flatnonzero(blocks == b)
                cols = columns[b]
                phi[rows, which] = self._kernel(
                    x[rows, cols], vectors[which][:, cols], self.block_widths_[b]
                )
        if bias:
            phi[:, -1] = 1.0
        return phi

    # --- fitting ---------------------------------------------------------------

    def fit(
        self,
        X: np.ndarray,
        Y: np.ndarray,
        y_scale: np.ndarray | None = None,
        parts: list[int] | None = None,
    ) -> "RVMRegressor":
        """Learn from descriptors X (n, d) and targets Y (n, v) or (n,).

        y_scale: (v,) units the outputs are measured in before they share one noise level
        (each output's noise is taken proportional to it); None: each output's spread.
        Entries <= 0 also take the output's spread. parts: column counts of the descriptor's
        parts (summing to d), for part_scale "median"; None: one part.
        """
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, not {self.kernel!r}")
        if self.part_scale not in PART_SCALES:
            raise ValueError(f"part_scale must be none or median, not {self.part_scale!r}")
        if self.part_kernel not in PART_KERNELS:
            raise ValueError(f"part_kernel must be product or sum, not {self.part_kernel!r}")
        if self.n_basis < 1:
            raise ValueError("n_basis must be at least 1")
        X = np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)
        if Y.ndim == 1:
            Y = Y[:, None]
        if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) < 2:
            raise ValueError(f"need X (n, d) and Y (n, v) with n >= 2; got {X.shape}, {Y.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
            raise ValueError("X and Y must be finite")
        seconds = {}
        t0 = time.perf_counter()
        self.column_scale_ = self._column_scale(X, parts)
        self.part_sizes_ = np.array([X.shape[1]] if parts is None else list(parts), np.int64)
        X = X * self.column_scale_
        self.basis_index_ = self._choose_basis(X)
        self.basis_ = X[self.basis_index_]
        seconds["basis"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        self.width_ = self._choose_width()
        self.block_widths_ = np.array(
            [self.width_] + [self._choose_width(c) for c in self._block_columns()[1:]]
        )
        n_blocks = len(self.block_widths_)
        n_basis = len(self.basis_)
        candidates = np.tile(self.basis_, (n_blocks, 1))
        candidate_blocks = np.repeat(np.arange(n_blocks), n_basis)
        self.y_mean_ = Y.mean(axis=0)
        spread = Y.std(axis=0)
        spread = np.where(spread > 1e-12 * max(1.0, np.abs(Y).max()), spread, 1.0)
        if y_scale is not None:
            y_scale = np.broadcast_to(np.asarray(y_scale, dtype=np.float64), spread.shape)
            spread = np.where(y_scale > 0, y_scale, spread)
        self.y_scale_ = spread
        Ys = (Y - self.y_mean_) / self.y_scale_
        phi = self._design(X, candidates, candidate_blocks, self.bias)
        del candidates
        gram = phi.T @ phi
        proj = phi.T @ Ys
        del phi
        seconds["design"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        fast = _FastRVM(gram, proj, float(np.sum(Ys * Ys)), len(X), self.tol, self.refresh_every)
        fast.run(self.max_iter)
        seconds["sparse_bayes"] = time.perf_counter() - t0

        active = np.asarray(fast.active, dtype=np.int64)
        order = np.argsort(active, kind="stable")
        active = active[order]
        self.relevance_ = active[active < n_blocks * n_basis]
        self.n_relevant_ = int(len(self.relevance_))
        self.intercept_used_ = bool(self.bias and np.any(active == n_blocks * n_basis))
        self.relevance_vectors_ = self.basis_[self.relevance_ % n_basis]
        self.relevance_blocks_ = self.relevance_ // n_basis
        self.weights_ = fast.mu[order] * self.y_scale_
        self.sigma_ = fast.sigma[np.ix_(order, order)]
        self.alpha_ = fast.alpha[order]
        self.beta_ = fast.beta
        self.noise_std_ = self.y_scale_ / np.sqrt(fast.beta)
        self.n_iter_ = fast.n_iter
        self.converged_ = fast.converged
        self.fit_seconds_ = seconds
        return self

    def _choose_basis(self, X: np.ndarray) -> np.ndarray:
        if len(X) <= self.n_basis:
            return np.arange(len(X))
        km = KMeans(
            n_clusters=self.n_basis,
            max_iter=self.kmeans_iter,
            max_samples=None,
            random_state=self.random_state,
        ).fit(X)
        rows = nearest(km.cluster_centers_, X)[0][:, 0]
        return np.unique(rows)  # two centres may share their nearest row

    def _column_scale(self, X: np.ndarray, parts: list[int] | None) -> np.ndarray:
        scale = np.ones(X.shape[1])
        if self.part_scale == "none":
            return scale
        parts = [X.shape[1]] if parts is None else list(parts)
        if sum(parts) != X.shape[1] or min(parts) < 1:
            raise ValueError(f"parts {parts} do not add up to the {X.shape[1]} columns")
        rng = np.random.default_rng(self.random_state)
        sample = X[rng.choice(len(X), min(len(X), 2000), replace=False)]
        start = 0
        for size in parts:
            scale[start : start + size] = 1.0 / _median_distance(sample[:, start : start + size])
            start += size
        return scale

    def _choose_width(self, columns: slice = slice(None)) -> float:
        """The kernel width of a block of columns: width_scale x their median basis distance
        (the whole descriptor's: `width` when given)."""
        if self.width is not None and columns == slice(None):
            if self.width <= 0:
                raise ValueError("width must be positive")
            return float(self.width)
        rng = np.random.default_rng(self.random_state)
        sample = self.basis_
        if len(sample) > 2000:
            sample = sample[rng.choice(len(sample), 2000, replace=False)]
        return self.width_scale * _median_distance(sample[:, columns])

    # --- prediction ------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise NotFittedError("this RVMRegressor is not fitted yet: call fit(X, Y) first")

    def design(self, X: np.ndarray) -> np.ndarray:
        """The relevant basis functions (and bias) at X: (n, n_relevant_ + bias)."""
        self._check_fitted()
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.relevance_vectors_.shape[1]:
            raise ValueError(
                f"X must be (n, {self.relevance_vectors_.shape[1]}), not {np.shape(X)}"
            )
        X = X * self.column_scale_
        return self._design(
            X, self.relevance_vectors_, self.relevance_blocks_, self.intercept_used_
        )

    def predict(self, X: np.ndarray, return_std: bool = False):
        """Posterior mean (n, V); with return_std also the predictive std (n, V)."""
        phi = self.design(X)
        mean = phi @ self.weights_ + self.y_mean_
        if not return_std:
            return mean
        var_unit = 1.0 / self.beta_ + np.einsum("ij,jk,ik->i", phi, self.sigma_, phi)
        return mean, np.sqrt(var_unit)[:, None] * self.y_scale_[None, :]

    # --- persistence -----------------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """What prediction needs, as plain arrays (the fitted state for an npz)."""
        self._check_fitted()
        return {
            "relevance": self.relevance_,
            "basis": self.basis_,
            "basis_index": self.basis_index_,
            "weights": self.weights_,
            "sigma": self.sigma_,
            "alpha": self.alpha_,
            "y_mean": self.y_mean_,
            "y_scale": self.y_scale_,
            "width": np.array(self.width_),
            "column_scale": self.column_scale_,
            "part_sizes": self.part_sizes_,
            "block_widths": self.block_widths_,
            "beta": np.array(self.beta_),
            "intercept_used": np.array(self.intercept_used_),
            "n_iter": np.array(self.n_iter_),
            "converged": np.array(self.converged_),
        }

    def get_params(self) -> dict:
        return {
            k: getattr(self, k)
            for k in (
                "n_basis", "kernel", "width", "width_scale", "bias", "max_iter", "tol",
                "refresh_every", "kmeans_iter", "part_scale", "part_kernel", "random_state",
            )
        }  # fmt: skip

    @classmethod
    def from_arrays(cls, params: dict, arrays: dict[str, np.ndarray]) -> "RVMRegressor":
        model = cls(**params)
        model.relevance_ = np.asarray(arrays["relevance"], dtype=np.int64)
        model.basis_ = np.asarray(arrays["basis"], dtype=np.float64)
        model.basis_index_ = np.asarray(arrays["basis_index"], dtype=np.int64)
        n_basis = len(model.basis_)
        model.relevance_vectors_ = model.basis_[model.relevance_ % n_basis]
        model.relevance_blocks_ = model.relevance_ // n_basis
        model.n_relevant_ = int(len(model.relevance_))
        model.weights_ = np.asarray(arrays["weights"], dtype=np.float64)
        model.sigma_ = np.asarray(arrays["sigma"], dtype=np.float64)
        model.alpha_ = np.asarray(arrays["alpha"], dtype=np.float64)
        model.y_mean_ = np.asarray(arrays["y_mean"], dtype=np.float64)
        model.y_scale_ = np.asarray(arrays["y_scale"], dtype=np.float64)
        model.width_ = float(arrays["width"])
        n_columns = model.basis_.shape[1]  # models before part scaling: all ones
        model.column_scale_ = np.asarray(arrays.get("column_scale", np.ones(n_columns)), float)
        # Models before part kernels: one part (their kernel is the product's in any case).
        model.part_sizes_ = np.asarray(arrays.get("part_sizes", [n_columns]), np.int64)
        model.block_widths_ = np.asarray(arrays.get("block_widths", [model.width_]), float)
        model.beta_ = float(arrays["beta"])
        model.noise_std_ = model.y_scale_ / np.sqrt(model.beta_)
        model.intercept_used_ = bool(arrays["intercept_used"])
        model.n_iter_ = int(arrays["n_iter"])
        model.converged_ = bool(arrays["converged"])
        return model


def _median_distance(rows: np.ndarray) -> float:
    """The median of the nonzero distances between `rows` (1 when there are none)."""
    d = np.sqrt(squared_distances(rows, rows)[np.triu_indices(len(rows), 1)])
    d = d[d > 0]
    return float(np.median(d)) if len(d) else 1.0


class _FastRVM:
    """Tipping & Faul's sequential sparse Bayesian learning on Phi^T Phi (gram, P x P),
    Phi^T Y (proj, P x V) and sum(Y^2) (yy) of standardised outputs."""

    ALIGNED = 1e-9  # a candidate whose residual energy S_i / (beta G_ii) is below this is
    # (numerically) in the span of the active ones and is never added

    def __init__(self, gram, proj, yy, n, tol, refresh_every):
        self.gram, self.proj, self.yy, self.n = gram, proj, yy, n
        self.n_out = proj.shape[1]
        self.diag = np.diag(gram).copy()
        self.tol = tol * n * self.n_out  # in nats of the whole likelihood
        self.refresh_every = max(1, refresh_every)
        self.beta = 100.0  # outputs have unit spread: start at 10 % noise std
        self.n_iter = 0
        self.converged = False
        # Start from the basis function best aligned with the outputs.
        score = np.sum(proj * proj, axis=1) / np.maximum(self.diag, 1e-300)
        first = int(np.argmax(score))
        s = self.beta * self.diag[first]
        q2 = np.sum((self.beta * proj[first]) ** 2)
        theta = q2 - self.n_out * s
        self.active = [first]
        self.alpha = np.array([self.n_out * s * s / theta if theta > 0 else 1e3 * s])
        self._recompute()

    def _recompute(self) -> None:
        """Sigma, mu, S, Q from scratch at the current active set, alpha and beta."""
        act = np.asarray(self.active)
        g_mm = self.gram[np.ix_(act, act)]
        h = np.diag(self.alpha) + self.beta * g_mm
        chol = cho_factor(h, lower=True)
        self.sigma = cho_solve(chol, np.eye(len(act)))
        self.mu = self.beta * (self.sigma @ self.proj[act])
        g_pm = self.gram[:, act]
        self.S = self.beta * self.diag - self.beta**2 * np.einsum(
            "pm,pm->p", g_pm @ self.sigma, g_pm
        )
        self.Q = self.beta * self.proj - self.beta * (g_pm @ self.mu)

    def _update_noise(self) -> float:
        act = np.asarray(self.active)
        g_mm = self.gram[np.ix_(act, act)]
        fit_term = np.sum(self.mu * (g_mm @ self.mu))
        residual = self.yy - 2 * np.sum(self.mu * self.proj[act]) + fit_term
        gamma = 1.0 - self.alpha * np.diag(self.sigma)
        dof = max(self.n - float(np.sum(gamma)), 1e-3)
        old = self.beta
        self.beta = float(self.n_out * dof / max(residual, 1e-12 * self.yy))
        self.beta = min(self.beta, 1e12)
        self._recompute()
        return abs(np.log(self.beta / old))

    def _gains(self):
        """Per basis function: the best action's likelihood gain and its new alpha."""
        V = self.n_out
        act = np.asarray(self.active)
        s = self.S.copy()
        q = self.Q.copy()
        denom = self.alpha - self.S[act]
        s[act] = self.alpha * self.S[act] / denom
        q[act] = (self.alpha / denom)[:, None] * self.Q[act]
        q2 = np.sum(q * q, axis=1)
        theta = q2 - V * s
        with np.errstate(divide="ignore", invalid="ignore"):
            new_alpha = np.where(theta > 0, V * s * s / theta, np.inf)

            def ell(a):  # likelihood terms of alpha a (0 at a = inf)
                return 0.5 * (V * np.log(a / (a + s)) + q2 / (a + s))

            gain = np.full(len(s), -np.inf)
            outside = np.ones(len(s), dtype=bool)
            outside[act] = False
            addable = outside & (theta > 0) & (self.S > self.ALIGNED * self.beta * self.diag)
            gain[addable] = ell(new_alpha)[addable]
            old = np.full(len(s), np.inf)
            old[act] = self.alpha
            reest = ~outside & (theta > 0)
            gain[reest] = (ell(new_alpha) - ell(old))[reest]
            delete = ~outside & (theta <= 0)
            if len(act) > 1:
                gain[delete] = -ell(old)[delete]
        return gain, new_alpha, addable, reest, delete

    def run(self, max_iter: int) -> None:
        since_refresh = 0
        for self.n_iter in range(1, max_iter + 1):  # noqa: B020
            gain, new_alpha, addable, reest, delete = self._gains()
            best = int(np.argmax(gain))
            act = np.asarray(self.active)
            small_change = True
            if np.any(reest):
                ra = act[reest[act]]
                pos = np.flatnonzero(reest[act])
                small_change = bool(np.all(np.abs(np.log(new_alpha[ra] / self.alpha[pos])) < 1e-3))
            done = (
                not np.any(addable)
                and not np.any(delete[act] if len(act) > 1 else False)
                and small_change
            ) or not gain[best] > self.tol
            if done:
                if self._update_noise() < 1e-4:
                    self.converged = True
                    return
                since_refresh = 0
                continue
            if best in self.active:
                k = self.active.index(best)
                if delete[best]:
                    self._delete(k)
                else:
                    self._reestimate(k, new_alpha[best])
            else:
                self._add(best, new_alpha[best])
            since_refresh += 1
            if since_refresh >= self.refresh_every:
                self._update_noise()
                since_refresh = 0

    # Rank-one updates (Tipping & Faul 2003, appendix A), on S-space quantities.
    def _reestimate(self, k: int, alpha_new: float) -> None:
        sig_k = self.sigma[:, k].copy()
        kappa = 1.0 / (sig_k[k] + 1.0 / (alpha_new - self.alpha[k]))
        mu_k = self.mu[k].copy()
        self.sigma -= kappa * np.outer(sig_k, sig_k)
        self.mu -= kappa * np.outer(sig_k, mu_k)
        z = self.beta * (self.gram[:, self.active] @ sig_k)
        self.S += kappa * z * z
        self.Q += kappa * np.outer(z, mu_k)
        self.alpha[k] = alpha_new

    def _add(self, i: int, alpha_new: float) -> None:
        b = self.beta
        g_pm = self.gram[:, self.active]
        w = self.sigma @ self.gram[self.active, i]
        sig_ii = 1.0 / (alpha_new + self.S[i])
        mu_i = sig_ii * self.Q[i]
        m = len(self.active)
        sigma = np.empty((m + 1, m + 1))
        sigma[:m, :m] = self.sigma + (b * b * sig_ii) * np.outer(w, w)
        sigma[:m, m] = sigma[m, :m] = -b * sig_ii * w
        sigma[m, m] = sig_ii
        u = b * self.gram[:, i] - b * b * (g_pm @ w)
        self.mu = np.vstack([self.mu - b * np.outer(w, mu_i), mu_i])
        self.sigma = sigma
        self.S -= sig_ii * u * u
        self.Q -= np.outer(u, mu_i)
        self.active.append(i)
        self.alpha = np.append(self.alpha, alpha_new)

    def _delete(self, k: int) -> None:
        sig_k = self.sigma[:, k].copy()
        sig_kk = sig_k[k]
        mu_k = self.mu[k].copy()
        z = self.beta * (self.gram[:, self.active] @ sig_k)
        self.S += z * z / sig_kk
        self.Q += np.outer(z, mu_k) / sig_kk
        self.sigma -= np.outer(sig_k, sig_k) / sig_kk
        self.mu -= np.outer(sig_k, mu_k) / sig_kk
        keep = np.arange(len(self.active)) != k
        self.sigma = self.sigma[np.ix_(keep, keep)]
        self.mu = self.mu[keep]
        self.alpha = self.alpha[keep]
        del self.active[k]
