"""Choose a well-spread subset of the usable views.

Neighbouring frames of a clip show nearly the same view, and a calibration over hundreds of
them is slow and weighted towards wherever the board lingered. Each view is summarised by
where the board is in the image, how large it looks and how it is tilted (the perspective
ratios of its opposite edges), and views are taken by farthest-point sampling in that space:
each next view is the one least like any already taken.
"""

import numpy as np

TILT_WEIGHT = 3.0  # a 20 % ratio of opposite edges counts like a shift of ~half the image


def view_features(corners: np.ndarray, pattern: tuple[int, int], image_size) -> np.ndarray:
    """(5,) position (2), size and tilt (2) of one view, in comparable units."""
    cols, rows = pattern
    w, h = image_size
    grid = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    centre = grid.reshape(-1, 2).mean(axis=0) / np.array([w, h])
    diagonal = np.linalg.norm(grid[-1, -1] - grid[0, 0]) + np.linalg.norm(grid[-1, 0] - grid[0, -1])
    size = 0.5 * diagonal / np.hypot(w, h)
    top = np.linalg.norm(grid[0, -1] - grid[0, 0])
    bottom = np.linalg.norm(grid[-1, -1] - grid[-1, 0])
    left = np.linalg.norm(grid[-1, 0] - grid[0, 0])
    right = np.linalg.norm(grid[-1, -1] - grid[0, -1])
    tilt = TILT_WEIGHT * np.log(np.array([top / bottom, left / right]))
    return np.array([*centre, size, *tilt])


def spread_views(features: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` rows of (N, D) `features`, farthest-point sampled (deterministic)."""
    features = np.asarray(features, dtype=np.float64)
    n = len(features)
    if count >= n:
        return np.arange(n)
    first = int(np.argmin(np.linalg.norm(features - features.mean(axis=0), axis=1)))
    chosen = [first]
    nearest = np.linalg.norm(features - features[first], axis=1)
    for _ in range(count - 1):
        pick = int(np.argmax(nearest))
        chosen.append(pick)
        nearest = np.minimum(nearest, np.linalg.norm(features - features[pick], axis=1))
    return np.sort(np.array(chosen))
