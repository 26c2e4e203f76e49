"""Per-point log-polar histograms: the feature context of markers (paper 3.1.2) and the shape
context of contour points (Belongie et al. 2002, as Agarwal & Triggs 2004 use it).

Both work on ragged sets (one frame's points are rows `offsets[i]:offsets[i+1]`), find the
neighbour pairs of each frame with a k-d tree and bin all pairs of all frames with one
bincount, so the cost is in numpy, not in Python loops over points.
"""

import numpy as np
from scipy.spatial import cKDTree

N_RADIAL = 5
N_ANGULAR = 12
N_COLOURS = 3
FC_BINS = N_RADIAL * N_ANGULAR * N_COLOURS  # 180
SC_BINS = N_RADIAL * N_ANGULAR  # 60


def _pairs(xy: np.ndarray, offsets: np.ndarray, frames: np.ndarray, radius: np.ndarray):
    """Ordered pairs (i, j), i != j, of points of the same frame within that frame's radius
    (or all pairs where the radius is inf), as global row indices."""
    firsts, seconds = [], []
    for f, r in zip(frames, radius, strict=True):
        a, b = int(offsets[f]), int(offsets[f + 1])
        n = b - a
        if n < 2:
            continue
        if np.isinf(r):
            i, j = np.triu_indices(n, 1)
        else:
            pairs = cKDTree(xy[a:b]).query_pairs(r, output_type="ndarray")
            i, j = pairs[:, 0], pairs[:, 1]
        firsts += [a + i, a + j]
        seconds += [a + j, a + i]
    if not firsts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(firsts).astype(np.int64), np.concatenate(seconds).astype(np.int64)


def _log_polar_bins(delta: np.ndarray, scale: np.ndarray, inner: float) -> tuple:
    """Radial bin (log-spaced over [inner, 1] of `scale`, nearer points in bin 0; beyond 1:
    -1) and angular bin (12 sectors of the image-plane angle to the horizontal axis)."""
    # Bin k >= 1 starts at inner * (1 / inner) ** (k / N_RADIAL) of `scale`: compared in
    # squared distances (no square root, no logarithm per pair).
    r2 = (delta[:, 0] ** 2 + delta[:, 1] ** 2) / np.square(scale)
    edges2 = (inner * (1.0 / inner) ** (np.arange(1, N_RADIAL) / N_RADIAL)) ** 2
    radial = np.searchsorted(edges2, r2, side="right").astype(np.int64)
    radial[r2 > 1.0] = -1
    angle = np.arctan2(delta[:, 1], delta[:, 0])  # (-pi, pi]
    angular = np.floor((angle + np.pi) * (N_ANGULAR / (2 * np.pi))).astype(np.int64)
    angular %= N_ANGULAR  # pi and -pi are one direction
    return radial, angular


def _normalised_rows(counts: np.ndarray) -> np.ndarray:
    """Rows summing to 1 (float32: these are many and only voted with), zero rows kept."""
    counts = counts.astype(np.float32)
    total = counts.sum(axis=1, keepdims=True)
    np.divide(counts, total, out=counts, where=total > 0)
    return counts


def _frame_rows(
    offsets: np.ndarray, frames: np.ndarray, n_items: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ragged rows of `frames` (in order), each row's frame (position in `frames`), and
    each item's position among those rows (-1 for items of other frames)."""
    counts_per = offsets[frames + 1] - offsets[frames]
    rows = np.concatenate([np.arange(offsets[f], offsets[f + 1]) for f in frames] + [[]])
    rows = rows.astype(np.int64)
    owner = np.repeat(np.arange(len(frames)), counts_per)
    local = np.full(n_items, -1, dtype=np.int64)
    local[rows] = np.arange(len(rows))
    return rows, owner, local


def feature_context(
    xy: np.ndarray,
    classes: np.ndarray,
    offsets: np.ndarray,
    frames: np.ndarray,
    radius: np.ndarray,
    inner: float,
) -> tuple[np.ndarray, np.ndarray]:
    """FC histograms (n, 180) of every marker of `frames`, each summing to 1 (0 without
    neighbours), and the frame (position in `frames`) each row belongs to.

    radius: per frame, R in pixels; bins: 5 log-radius over [inner R, R] x 12 angle x
    3 colour of the neighbour, flattened as (radial, angular, colour).
    """
    frames = np.asarray(frames, dtype=np.int64)
    rows, owner, local = _frame_rows(offsets, frames, len(xy))
    i, j = _pairs(xy, offsets, frames, radius)
    if len(i) == 0:
        return np.zeros((len(rows), FC_BINS), np.float32), owner
    delta = (xy[j] - xy[i]).astype(np.float64)
    scale = np.asarray(radius, dtype=np.float64)[owner[local[i]]]
    radial, angular = _log_polar_bins(delta, scale, inner)
    keep = radial >= 0
    colour = np.clip(classes[j].astype(np.int64), 0, N_COLOURS - 1)
    bins = (radial * N_ANGULAR + angular) * N_COLOURS + colour
    flat = local[i][keep] * FC_BINS + bins[keep]
    counts = np.bincount(flat, minlength=len(rows) * FC_BINS).reshape(len(rows), FC_BINS)
    return _normalised_rows(counts), owner


def shape_context(
    xy: np.ndarray, offsets: np.ndarray, frames: np.ndarray, inner: float, outer: float
) -> tuple[np.ndarray, np.ndarray]:
    """Shape contexts (n, 60) of every contour point of `frames`, each summing to 1, and
    each row's frame (position in `frames`).

    Distances are divided by the frame's mean pairwise point distance (scale invariance, as
    Belongie et al.); 5 log-radius bins over [inner, outer] of it x 12 angle bins.
    """
    frames = np.asarray(frames, dtype=np.int64)
    rows, owner, local = _frame_rows(offsets, frames, len(xy))
    i, j = _pairs(xy, offsets, frames, np.full(len(frames), np.inf))
    if len(i) == 0:
        return np.zeros((len(rows), SC_BINS), np.float32), owner
    delta = (xy[j] - xy[i]).astype(np.float64)
    dist = np.hypot(delta[:, 0], delta[:, 1])
    frame_of_pair = owner[local[i]]
    n_pairs = np.bincount(frame_of_pair, minlength=len(frames))
    mean_dist = np.bincount(frame_of_pair, dist, minlength=len(frames))
    mean_dist = np.divide(mean_dist, n_pairs, out=np.ones(len(frames)), where=n_pairs > 0)
    scale = outer * mean_dist[frame_of_pair]
    radial, angular = _log_polar_bins(delta, scale, inner / outer)
    keep = radial >= 0
    flat = local[i][keep] * SC_BINS + (radial * N_ANGULAR + angular)[keep]
    counts = np.bincount(flat, minlength=len(rows) * SC_BINS).reshape(len(rows), SC_BINS)
    return _normalised_rows(counts), owner
