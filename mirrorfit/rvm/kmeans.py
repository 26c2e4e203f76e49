"""k-means in numpy: k-means++ seeding, Lloyd iterations over chunked squared distances.

Used for the descriptor codebooks (paper 3.1.2, 3.1.3) and for choosing the RVM's basis
(paper 3.2). Large inputs are seeded and iterated on a random sample of `max_samples` rows
(the centres of a few hundred thousand rows are as good as those of millions for a codebook),
and then every row is assigned.
"""

import numpy as np
from scipy import sparse

from mirrorfit.skeleton.pose_vector import NotFittedError

CHUNK_ELEMENTS = 4_000_000  # rows x centres per block of the distance matrix (32 MB float64)


def row_norms2(x: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, x)


def squared_distances(
    a: np.ndarray, b: np.ndarray, b_norms2: np.ndarray | None = None
) -> np.ndarray:
    """(len(a), len(b)) squared Euclidean distances, clipped at 0 (rounding)."""
    if b_norms2 is None:
        b_norms2 = row_norms2(b)
    d = a @ b.T
    d *= -2.0
    d += row_norms2(a)[:, None]
    d += b_norms2[None, :]
    return np.maximum(d, 0.0, out=d)


def _chunk_rows(n_centres: int) -> int:
    return max(1, CHUNK_ELEMENTS // max(1, n_centres))


def nearest(x: np.ndarray, centres: np.ndarray, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest centres of each row: indices (n, k) and squared distances (n, k),
    nearest first; computed in chunks so memory stays bounded (in float32 when x is)."""
    dtype = np.float32 if np.asarray(x).dtype == np.float32 else np.float64
    x = np.asarray(x, dtype=dtype)
    centres = np.asarray(centres, dtype=dtype)
    k = min(k, len(centres))
    index = np.empty((len(x), k), dtype=np.int64)
    dist = np.empty((len(x), k), dtype=dtype)
    step = _chunk_rows(len(centres))
    centre_norms2 = row_norms2(centres)
    for start in range(0, len(x), step):
        d = squared_distances(x[start : start + step], centres, centre_norms2)
        if k <= SMALL_K and k < d.shape[1]:
            index[start : start + step], dist[start : start + step] = _smallest_by_argmin(d, k)
            continue
        if k < d.shape[1]:
            part = np.argpartition(d, k - 1, axis=1)[:, :k]
        else:
            part = np.broadcast_to(np.arange(d.shape[1]), d.shape).copy()
        pd = np.take_along_axis(d, part, axis=1)
        order = np.argsort(pd, axis=1, kind="stable")
        index[start : start + step] = np.take_along_axis(part, order, axis=1)
        dist[start : start + step] = np.take_along_axis(pd, order, axis=1)
    return index, dist


SMALL_K = 8  # up to this many nearest: k argmin passes (3-4x faster than argpartition)


def _smallest_by_argmin(d: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest of each row of `d` (overwritten), nearest first, by repeated argmin."""
    rows = np.arange(len(d))
    index = np.empty((len(d), k), dtype=np.int64)
    dist = np.empty((len(d), k), dtype=d.dtype)
    for j in range(k):
        best = d.argmin(axis=1)
        index[:, j] = best
        dist[:, j] = d[rows, best]
        d[rows, best] = np.inf
    return index, dist


class KMeans:
    """k-means (scikit-learn style).

    n_clusters: centres; max_iter: Lloyd iterations at most; tol: stop when no centre moves
    more than tol times the data's RMS spread; max_samples: rows (drawn at random) the centres
    are learnt from when there are more; random_state: seed of the seeding and the sample.

    After `fit`: cluster_centers_ (n_clusters, D), labels_ (n,), inertia_ (sum of squared
    distances of the rows to their centres), n_iter_.
    """

    def __init__(
        self,
        *,
        n_clusters: int = 8,
        max_iter: int = 50,
        tol: float = 1e-4,
        max_samples: int | None = 200_000,
        random_state: int = 0,
    ):
        self.n_clusters = n_clusters
        self.max_iter = max_iter
        self.tol = tol
        self.max_samples = max_samples
        self.random_state = random_state

    def fit(self, x: np.ndarray) -> "KMeans":
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or len(x) == 0:
            raise ValueError(f"k-means needs a non-empty (rows, dims) array, not {x.shape}")
        rng = np.random.default_rng(self.random_state)
        sample = x
        if self.max_samples is not None and len(x) > self.max_samples:
            sample = x[np.sort(rng.choice(len(x), self.max_samples, replace=False))]
        k = min(self.n_clusters, len(sample))
        centres = _kmeans_plus_plus(sample, k, rng)
        spread = np.sqrt(np.mean(np.sum((sample - sample.mean(axis=0)) ** 2, axis=1)))
        n_iter = 0
        for n_iter in range(1, self.max_iter + 1):  # noqa: B007 (n_iter_ below)
            labels, _ = nearest(sample, centres)
            labels = labels[:, 0]
            onehot = sparse.csr_matrix(
                (np.ones(len(labels)), (labels, np.arange(len(labels)))), shape=(k, len(labels))
            )
            sums = onehot @ sample
            counts = np.bincount(labels, minlength=k)
            moved = centres.copy()
            filled = counts > 0
            moved[filled] = sums[filled] / counts[filled, None]
            # An empty cluster takes the row farthest from its centre (keeps k distinct centres).
            if not np.all(filled):
                far = np.argsort(-np.sum((sample - centres[labels]) ** 2, axis=1))
                moved[~filled] = sample[far[: np.count_nonzero(~filled)]]
            shift = np.sqrt(np.max(np.sum((moved - centres) ** 2, axis=1)))
            centres = moved
            if shift <= self.tol * max(spread, 1e-300):
                break
        labels, dist = nearest(x, centres)
        self.cluster_centers_ = centres
        self.labels_ = labels[:, 0]
        self.inertia_ = float(dist.sum())
        self.n_iter_ = n_iter
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        if not hasattr(self, "cluster_centers_"):
            raise NotFittedError("this KMeans is not fitted yet: call fit(x) first")
        return nearest(x, self.cluster_centers_)[0][:, 0]


def _kmeans_plus_plus(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Arthur & Vassilvitskii's seeding: each new centre drawn with probability proportional
    to its squared distance from the centres so far (a few candidates, the best kept)."""
    n_trials = 2 + int(np.log(k))
    centres = np.empty((k, x.shape[1]))
    centres[0] = x[rng.integers(len(x))]
    norms2 = row_norms2(x)
    closest = squared_distances(centres[:1], x, norms2)[0]
    for c in range(1, k):
        total = closest.sum()
        if total <= 0:  # fewer distinct rows than centres were asked for
            centres[c] = x[rng.integers(len(x))]
            continue
        candidates = np.searchsorted(np.cumsum(closest), rng.uniform(0, total, n_trials))
        candidates = np.minimum(candidates, len(x) - 1)
        trial = np.minimum(closest[None, :], squared_distances(x[candidates], x, norms2))
        best = int(np.argmin(trial.sum(axis=1)))
        centres[c] = x[candidates[best]]
        closest = trial[best]
    return centres
