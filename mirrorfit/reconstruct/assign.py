"""Least-cost one-to-one pairs for the small cost matrices of the skin-blob assignment.

A frame has at most five parts (head, hands, feet) and a few blobs, so trying every
injective assignment is exact and quick; scipy.optimize's Hungarian solver serves larger
matrices, imported only then (importing it costs a command's start-up about 0.3 s).
"""

from functools import lru_cache
from itertools import permutations

import numpy as np

MAX_ASSIGNMENTS = 20_000  # beyond this many candidates the Hungarian solver is cheaper


@lru_cache(maxsize=64)
def _assignments(n_small: int, n_large: int) -> np.ndarray:
    """(K, n_small) every injective map of n_small items into n_large, as column indices."""
    return np.array(list(permutations(range(n_large), n_small)), dtype=np.int64).reshape(
        -1, n_small
    )


def _count(n_small: int, n_large: int) -> int:
    count = 1
    for k in range(n_large - n_small + 1, n_large + 1):
        count *= k
    return count


def min_cost_pairs(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a full one-to-one matching of least total cost, rows ascending, as
    scipy's `linear_sum_assignment` gives them."""
    cost = np.asarray(cost, dtype=np.float64)
    n_rows, n_cols = cost.shape
    if n_rows == 0 or n_cols == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    wide = n_rows <= n_cols
    small, large = (n_rows, n_cols) if wide else (n_cols, n_rows)
    if _count(small, large) > MAX_ASSIGNMENTS:
        from scipy.optimize import linear_sum_assignment

        rows, cols = linear_sum_assignment(cost)
        return rows.astype(np.int64), cols.astype(np.int64)
    table = cost if wide else cost.T
    candidates = _assignments(small, large)
    totals = table[np.arange(small), candidates].sum(axis=1)
    best = candidates[int(np.argmin(totals))]
    if wide:
        return np.arange(small, dtype=np.int64), best
    order = np.argsort(best)
    return best[order], np.arange(small, dtype=np.int64)[order]
