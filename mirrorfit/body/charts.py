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
# Suit charts: one per suited part, the trunk in two.
SUIT_CHARTS = ("torso_front", "torso_back") + SUIT_PARTS[1:]
CHART_PART = {c: ("torso" if c.startswith("torso") else c) for c in SUIT_CHARTS}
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
    """(origin, axis, front) per chart; the cylinder map's seam is opposite `front`."""
    frames = {}
    for chart in SUIT_CHARTS:
        part = CHART_PART[chart]
        prim = layout.prims[part]
        a, b = prim.points[0], prim.points[-1]
        axis = _unit(b - a)
        if chart == "torso_back":
            front = np.array([0.0, 0.0, -1.0])
        elif part in ("torso", "neck"):
            front = np.array([0.0, 0.0, 1.0])
        elif part.startswith(("shoulder", "upper_arm", "forearm")):
            front = UP  # seam underneath
        else:
            sign = 1.0 if part.endswith("_l") else -1.0
            front = np.array([sign, 0.0, 0.0])  # seam on the inner side
        frames[chart] = (a, axis, front)
    return frames


def suit_uv(
    layout: Layout, verts: np.ndarray, faces: np.ndarray, vertex_part: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per face: chart index (-1 = skin) and (T, 3, 2) corner coordinates in cm.

    Each chart starts from a cylinder map around its part's axis (arc lengths around and
    along, from a table of mean radii) and is then relaxed as rigidly as possible, so corner
    distances are true surface centimetres. The trunk is cut into front and back at the sides.
    """
    part_of_face = _majority(vertex_part[faces])
    chart_of_part = np.array([SUIT_CHARTS.index(p) if p in SUIT_CHARTS else -1 for p in PARTS])
    face_chart = chart_of_part[part_of_face].astype(np.int32)
    frames = chart_frames(layout)
    torso = part_of_face == PARTS.index("torso")
    origin, axis, front = frames["torso_front"]
    rel = verts[faces[torso]].mean(axis=1) - origin
    face_chart[torso] = np.where(
        rel @ front >= 0, SUIT_CHARTS.index("torso_front"), SUIT_CHARTS.index("torso_back")
    )
    corner_uv = np.zeros((len(faces), 3, 2), dtype=np.float32)
    step = layout.config.voxel_cm * layout.scale
    for c, name in enumerate(SUIT_CHARTS):
        in_chart = np.flatnonzero(face_chart == c)
        if len(in_chart) < 2:
            continue
        own = verts[np.unique(faces[in_chart])]
        chart = fit_chart(*frames[name], own, step)
        h, raw, _ = chart.cylindrical(verts[faces[in_chart]])  # (n, 3)
        # Unwrap each face around its first corner, then bring its centre into (-pi, pi].
        angle = raw - 2 * np.pi * np.round((raw - raw[:, :1]) / (2 * np.pi))
        angle -= 2 * np.pi * np.round(angle.mean(axis=1, keepdims=True) / (2 * np.pi))
        turns = np.round((angle - raw) / (2 * np.pi)).astype(np.int64)
        u, v = chart.lookup(h, angle)
        uv = np.stack([u, v], axis=-1)
        source, chart_faces = _cut_mesh(faces[in_chart], turns)
        start = np.zeros((len(source), 2))
        start[chart_faces.ravel()] = uv.reshape(-1, 2)
        flat = arap_flatten(verts[source], chart_faces, start, layout.config.uv_iterations)
        # Keep the flattened chart where the cylinder map put it (same centre and heading).
        flat = _align(flat, start)
        corner_uv[in_chart] = flat[chart_faces]
    return face_chart, corner_uv


def _align(moved: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """`moved` rotated and shifted (no scaling) onto `reference` in the least-squares sense."""
    mc, rc = moved.mean(axis=0), reference.mean(axis=0)
    u, _, vt = np.linalg.svd((reference - rc).T @ (moved - mc))
    rot = u @ vt
    if np.linalg.det(rot) < 0:
        u[:, -1] *= -1
        rot = u @ vt
    return (moved - mc) @ rot.T + rc


def _majority(labels: np.ndarray) -> np.ndarray:
    a, b, c = labels[:, 0], labels[:, 1], labels[:, 2]
    return np.where((a == b) | (a == c), a, np.where(b == c, b, a))


def _cut_mesh(faces: np.ndarray, turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chart vertices (index of the body vertex each copies) and chart faces: a vertex on the
    seam appears once per side."""
    keys = faces.astype(np.int64) * 8 + (turns.astype(np.int64) + 4)
    unique, inverse = np.unique(keys.ravel(), return_inverse=True)
    return unique // 8, inverse.reshape(faces.shape)


def arap_flatten(
    points: np.ndarray, faces: np.ndarray, uv: np.ndarray, iterations: int = 8
) -> np.ndarray:
    """As-rigid-as-possible flattening (Liu et al. 2008) starting from `uv` (V, 2).

    Each pass fits a rotation per triangle to its current map (local step) and solves one
    cotangent Laplace system for the coordinates (global step), so every triangle ends up
    close to its true shape and size in the plane.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    n = len(points)
    p = points[faces]  # (T, 3, 3)
    e01, e02 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    l01 = np.maximum(np.linalg.norm(e01, axis=1), 1e-12)
    x_axis = e01 / l01[:, None]
    normal = np.cross(e01, e02)
    y_axis = np.cross(normal, x_axis)
    y_axis /= np.maximum(np.linalg.norm(y_axis, axis=1, keepdims=True), 1e-12)
    local = np.zeros((len(faces), 3, 2))
    local[:, 1, 0] = l01
    local[:, 2, 0] = np.einsum("ij,ij->i", e02, x_axis)
    local[:, 2, 1] = np.einsum("ij,ij->i", e02, y_axis)
    # Cotangent of the angle opposite each edge (k -> k+1), from the flat triangles.
    cot = np.empty((len(faces), 3))
    for k in range(3):
        a, b, o = local[:, k], local[:, (k + 1) % 3], local[:, (k + 2) % 3]
        u, v = a - o, b - o
        cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        cot[:, k] = np.clip(np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-12), 1e-3, 1e3)
    rows = np.concatenate(
        [faces[:, k] for k in range(3)] + [faces[:, (k + 1) % 3] for k in range(3)]
    )
    cols = np.concatenate(
        [faces[:, (k + 1) % 3] for k in range(3)] + [faces[:, k] for k in range(3)]
    )
    w = np.concatenate([cot[:, k] for k in range(3)] * 2)
    off = sp.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    lap = sp.diags(np.asarray(off.sum(axis=1)).ravel()) - off
    reg = 1e-6 * float(np.mean(w))
    solver = splu((lap + reg * sp.eye(n)).tocsc())
    edge_local = np.stack([local[:, (k + 1) % 3] - local[:, k] for k in range(3)], axis=1)
    out = uv.astype(np.float64).copy()
    for _ in range(iterations):
        q = out[faces]
        edge_uv = np.stack([q[:, (k + 1) % 3] - q[:, k] for k in range(3)], axis=1)  # (T, 3, 2)
        cov = np.einsum("tk,tki,tkj->tij", cot, edge_uv, edge_local)
        u_, _, vt = np.linalg.svd(cov)
        flip = np.linalg.det(u_ @ vt) < 0
        u_[flip, :, 1] *= -1
        rot = u_ @ vt  # (T, 2, 2)
        rhs = np.zeros((n, 2))
        target = np.einsum("tij,tkj->tki", rot, edge_local) * cot[..., None]  # (T, 3, 2)
        for k in range(3):
            np.add.at(rhs, faces[:, (k + 1) % 3], target[:, k])
            np.add.at(rhs, faces[:, k], -target[:, k])
        out = solver.solve(rhs + reg * out)
    return out
