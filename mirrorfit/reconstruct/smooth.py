"""A temporal prior: the regressed pose vectors smoothed over neighbouring frames.

Each frame's descriptor is regressed alone, so the per-frame answers jitter around the
motion; a person's joints move smoothly at 25 frames/s. A Gaussian of `sigma_s` seconds
over the valid frames (normalised convolution: frames without an observation neither
contribute nor pull their neighbours) averages that jitter out. The (sin, cos) pairs are
renormalised afterwards by the decoder, as for unsmoothed vectors.
"""

import numpy as np


def smooth_vectors(
    vectors: np.ndarray, frame_times: np.ndarray, sigma_s: float, columns: slice = slice(None)
) -> np.ndarray:
    """(F, V) `vectors` at `frame_times` (seconds, increasing), their `columns` smoothed by a
    Gaussian of `sigma_s` seconds (truncated at 3 sigma); sigma_s <= 0 returns a copy."""
    vectors = np.asarray(vectors, dtype=np.float64)
    out = vectors.copy()
    if sigma_s <= 0 or len(vectors) < 2:
        return out
    t = np.asarray(frame_times, dtype=np.float64)
    step = float(np.median(np.diff(t)))
    # At most the clip's length: a longer window's shifts would hold no frame pairs.
    half = min(max(1, int(np.ceil(3.0 * sigma_s / max(step, 1e-9)))), len(t) - 1)
    rows = vectors[:, columns]
    total = np.zeros_like(rows)
    weight = np.zeros(len(t))
    for k in range(-half, half + 1):  # O(F x window): a few dozen vector adds
        lo, hi = max(0, -k), min(len(t), len(t) - k)
        w = np.exp(-0.5 * ((t[lo + k : hi + k] - t[lo:hi]) / sigma_s) ** 2)
        total[lo:hi] += w[:, None] * rows[lo + k : hi + k]
        weight[lo:hi] += w
    out[:, columns] = total / weight[:, None]
    return out
