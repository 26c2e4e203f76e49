"""Suit coordinates in surface centimetres: one cylindrical chart per suited part.

Around each part's axis a table of mean surface radius over (height, angle) gives arc lengths
around (u, from the chart's front line) and along (v, from the part's first joint) the surface,
so u and v are true centimetres on the body, not just angle times a nominal radius.
"""

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from mirrorfit.body.layout import PARTS, SKIN_PARTS, UP, Layout, _unit

SUIT_PARTS = tuple(p for p in PARTS if p not in SKIN_PARTS)
N_ANGLES = 72


@dataclass
class Chart:
    origin: np.ndarray
    axis: np.ndarray
    front: np.ndarray  # angle 0; the seam is opposite
    side: np.ndarray
    heights: np.ndarray  # (H,) table rows (cm along the axis)
    u_table: np.ndarray  # (H, N_ANGLES + 1) arc length around from angle 0, angles -pi..pi
    v_table: np.ndarray  # (H, N_ANGLES + 1) arc length along from height 0

    def cylindrical(self, p: np.ndarray):
        rel = p - self.origin
        h = rel @ self.axis
        angle = np.arctan2(rel @ self.side, rel @ self.front)
        radius = np.linalg.norm(rel - h[..., None] * self.axis, axis=-1)
        return h, angle, radius

    def lookup(self, h: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) cm at heights and angles; angles beyond +-pi continue around (unwrapped)."""
        turns = np.floor((angle + np.pi) / (2 * np.pi))
        a = angle - turns * 2 * np.pi
        rows = np.arange(len(self.heights))
        fh = np.clip(np.interp(h, self.heights, rows), 0, len(self.heights) - 1)
        fa = np.clip((a + np.pi) / (2 * np.pi) * N_ANGLES, 0, N_ANGLES)
        h0 = np.minimum(np.floor(fh).astype(int), len(self.heights) - 2)
        a0 = np.minimum(np.floor(fa).astype(int), N_ANGLES - 1)
        th, ta = fh - h0, fa - a0

        def bilinear(table):
            return (
                table[h0, a0] * (1 - th) * (1 - ta)
                + table[h0 + 1, a0] * th * (1 - ta)
                + table[h0, a0 + 1] * (1 - th) * ta
                + table[h0 + 1, a0 + 1] * th * ta
            )

        circumference = self.u_table[:, -1] - self.u_table[:, 0]
        around = np.interp(h, self.heights, circumference)
        return bilinear(self.u_table) + turns * around, bilinear(self.v_table)


def _fill_periodic_rows(table: np.ndarray, filled: np.ndarray) -> np.ndarray:
    """Fill empty bins: along the angle (periodic) in each row, then empty rows from neighbours."""
    out = table.copy()
    n = table.shape[1]
    x = np.arange(n)
    rows = np.flatnonzero(filled.any(axis=1))
    for i in rows:
        have = np.flatnonzero(filled[i])
        xs = np.concatenate([have - n, have, have + n])
        out[i] = np.interp(x, xs, np.tile(table[i, have], 3))
    if len(rows) == 0:
        return np.ones_like(table)
    for j in range(n):
        out[:, j] = np.interp(np.arange(len(table)), rows, out[rows, j])
    return out


def fit_chart(origin, axis, front, points: np.ndarray, step: float) -> Chart:
    axis = _unit(axis)
    front = _unit(front - (front @ axis) * axis)
    side = np.cross(axis, front)
    chart = Chart(origin, axis, front, side, np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)))
    h, angle, radius = chart.cylindrical(points)
    lo, hi = np.floor(h.min() / step) - 1, np.ceil(h.max() / step) + 1
    heights = np.arange(lo, hi + 1) * step
    rows = np.clip(np.round((h - heights[0]) / step).astype(int), 0, len(heights) - 1)
    cols = np.clip(((angle + np.pi) / (2 * np.pi) * N_ANGLES).astype(int), 0, N_ANGLES - 1)
    sums = np.zeros((len(heights), N_ANGLES))
    counts = np.zeros_like(sums)
    np.add.at(sums, (rows, cols), radius)
    np.add.at(counts, (rows, cols), 1.0)
    mean = np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0)
    r = _fill_periodic_rows(mean, counts > 0)
    r = gaussian_filter1d(r, 1.0, axis=1, mode="wrap")
    r = gaussian_filter1d(r, 1.0, axis=0, mode="nearest")
    # Radii at the angle nodes -pi..pi (bin edges), periodic.
    nodes = 0.5 * (r + np.roll(r, 1, axis=1))
    nodes = np.concatenate([nodes, nodes[:, :1]], axis=1)
    d_angle = 2 * np.pi / N_ANGLES
    dr = np.diff(nodes, axis=1)
    mid = 0.5 * (nodes[:, 1:] + nodes[:, :-1])
    ds = np.sqrt((mid * d_angle) ** 2 + dr**2)
    u = np.concatenate([np.zeros((len(heights), 1)), np.cumsum(ds, axis=1)], axis=1)
    u -= u[:, [N_ANGLES // 2]]
    dv = np.sqrt(step**2 + np.diff(nodes, axis=0) ** 2)
    v = np.concatenate([np.zeros((1, N_ANGLES + 1)), np.cumsum(dv, axis=0)], axis=0)
    zero = np.interp(0.0, heights, np.arange(len(heights)))
    i0 = int(np.clip(np.floor(zero), 0, len(heights) - 2))
    v -= v[i0] + (v[i0 + 1] - v[i0]) * (zero - i0)
    chart.heights, chart.u_table, chart.v_table = heights, u, v
    return chart


def chart_frames(layout: Layout) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(origin, axis, front) per suited part; the seam runs along the back / inner side."""
    frames = {}
    for part in SUIT_PARTS:
        prim = layout.prims[part]
        a, b = prim.points[0], prim.points[-1]
        axis = _unit(b - a)
        if part == "torso":
            front = np.array([0.0, 0.0, 1.0])
        elif part == "neck":
            front = np.array([0.0, 0.0, 1.0])
        elif part.startswith("shoulder"):
            front = UP
        elif part.startswith(("upper_arm", "forearm")):
            front = UP  # seam underneath
        else:
            sign = 1.0 if part.endswith("_l") else -1.0
            front = np.array([sign, 0.0, 0.0])  # seam on the inner side
        frames[part] = (a, axis, front)
    return frames


def suit_uv(
    layout: Layout, verts: np.ndarray, faces: np.ndarray, vertex_part: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per face: chart index (-1 = skin) and (T, 3, 2) corner coordinates in cm."""
    part_of_face = _majority(vertex_part[faces])
    chart_of_part = np.array([SUIT_PARTS.index(p) if p in SUIT_PARTS else -1 for p in PARTS])
    face_chart = chart_of_part[part_of_face].astype(np.int32)
    corner_uv = np.zeros((len(faces), 3, 2), dtype=np.float32)
    step = layout.config.voxel_cm * layout.scale
    for c, part in enumerate(SUIT_PARTS):
        in_chart = np.flatnonzero(face_chart == c)
        if len(in_chart) == 0:
            continue
        own = verts[vertex_part == PARTS.index(part)]
        chart = fit_chart(*chart_frames(layout)[part], own if len(own) > 10 else verts, step)
        h, angle, _ = chart.cylindrical(verts[faces[in_chart]])  # (n, 3)
        angle = angle - 2 * np.pi * np.round((angle - angle[:, :1]) / (2 * np.pi))
        u, v = chart.lookup(h, angle)
        corner_uv[in_chart, :, 0] = u
        corner_uv[in_chart, :, 1] = v
    return face_chart, corner_uv


def _majority(labels: np.ndarray) -> np.ndarray:
    a, b, c = labels[:, 0], labels[:, 1], labels[:, 2]
    return np.where((a == b) | (a == c), a, np.where(b == c, b, a))
