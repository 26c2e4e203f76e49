"""Implicit body parts: tapered elliptical tubes along polylines and ellipsoids (cm, bind pose).

Fields are approximate signed distances (negative inside), good near the surface, which is
all marching cubes and the smooth unions need.
"""

from dataclasses import dataclass

import numpy as np

BIG = 1e3


def smooth_min(a: np.ndarray, b: np.ndarray, k) -> np.ndarray:
    """Polynomial smooth minimum; k (cm, scalar or per point) is the fillet size, 0 = hard."""
    k = np.maximum(k, 1e-6)
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _ellipse_distance(x, y, z, rx, ry, rz):
    """First-order distance to the ellipsoid with half-axes (rx, ry, rz) at local (x, y, z)."""
    k0 = np.sqrt((x / rx) ** 2 + (y / ry) ** 2 + (z / rz) ** 2)
    k1 = np.sqrt((x / rx**2) ** 2 + (y / ry**2) ** 2 + (z / rz**2) ** 2)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-9)


@dataclass
class Tube:
    """Elliptical sections at stations along a polyline, rounded at both ends.

    depth_dir: the direction the `depth` half-extent follows (made perpendicular per segment);
    clip_y: keep only y >= clip_y (a flat sole), or None.
    """

    part: str
    points: np.ndarray  # (n, 3)
    width: np.ndarray  # (n,)
    depth: np.ndarray  # (n,)
    depth_dir: np.ndarray  # (3,)
    clip_y: float | None = None
    stations: np.ndarray | None = None  # indices of the profile's key stations (capsule ends)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        self.width = np.asarray(self.width, dtype=np.float64)
        self.depth = np.asarray(self.depth, dtype=np.float64)
        seg = np.diff(self.points, axis=0)
        self.lengths = np.maximum(np.linalg.norm(seg, axis=1), 1e-9)
        self.dirs = seg / self.lengths[:, None]
        ref = np.asarray(self.depth_dir, dtype=np.float64)
        e_depth = ref - (self.dirs @ ref)[:, None] * self.dirs
        bad = np.linalg.norm(e_depth, axis=1) < 1e-6
        e_depth[bad] = np.cross(self.dirs[bad], [1.0, 0.0, 0.0])
        self.e_depth = e_depth / np.linalg.norm(e_depth, axis=1, keepdims=True)
        self.e_width = np.cross(self.dirs, self.e_depth)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = np.maximum(self.width, self.depth).max()
        return self.points.min(axis=0) - r, self.points.max(axis=0) + r

    def locate(self, p: np.ndarray):
        """Per point: nearest segment, its clamped parameter and the offset from the axis point.

        The tubes run roughly straight, so only the segment found along the end-to-end axis
        and its two neighbours are candidates.
        """
        main = self.points[-1] - self.points[0]
        main = main / max(np.linalg.norm(main), 1e-12)
        along = (self.points - self.points[0]) @ main
        guess = np.searchsorted(along, (p - self.points[0]) @ main) - 1
        n_seg = len(self.lengths)
        cand = np.clip(guess[:, None] + np.arange(-1, 2)[None, :], 0, n_seg - 1)  # (N, 3)
        rel = p[:, None, :] - self.points[cand]
        t = np.clip(np.einsum("nck,nck->nc", rel, self.dirs[cand]) / self.lengths[cand], 0.0, 1.0)
        off = rel - (t * self.lengths[cand])[..., None] * self.dirs[cand]
        best = np.argmin(np.einsum("nck,nck->nc", off, off), axis=1)
        rows = np.arange(len(p))
        return cand[rows, best], t[rows, best], off[rows, best]

    def evaluate(self, p: np.ndarray) -> np.ndarray:
        seg, t, q = self.locate(p)
        w = self.width[seg] + (self.width[seg + 1] - self.width[seg]) * t
        d = self.depth[seg] + (self.depth[seg + 1] - self.depth[seg]) * t
        x = np.einsum("nk,nk->n", q, self.e_width[seg])
        y = np.einsum("nk,nk->n", q, self.e_depth[seg])
        z = np.einsum("nk,nk->n", q, self.dirs[seg])
        field = _ellipse_distance(x, y, z, w, d, np.minimum(w, d))
        if self.clip_y is not None:
            field = np.maximum(field, self.clip_y - p[:, 1])
        return field


@dataclass
class Ellipsoid:
    part: str
    center: np.ndarray
    axes: np.ndarray  # (3, 3) rows: unit half-axis directions
    radii: np.ndarray  # (3,)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = self.radii.max()
        return self.center - r, self.center + r

    def evaluate(self, p: np.ndarray) -> np.ndarray:
        local = (p - self.center) @ self.axes.T
        return _ellipse_distance(local[:, 0], local[:, 1], local[:, 2], *self.radii)
