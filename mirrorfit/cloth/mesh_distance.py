"""Exact signed distance of points to a closed triangle mesh (numpy, vectorised).

Inside or outside: the winding number, counted as signed crossings of a ray cast about +z
(for a closed, oriented mesh the two are the same number, also where the mesh passes through
itself, as skinned limbs pressed together do). A point is inside where it is >= 1: inside any
part of the body. Triangles are binned by their xy extent on a grid, so a point only meets the
few triangles above and below it.

Depth: the distance to the nearest triangle, among those around the mesh vertices nearest the
point (a cKDTree pre-filter; exact on a mesh of even, small triangles like the body's).
"""

import numpy as np
from scipy.spatial import cKDTree

_SHEAR = np.array([[1.0, 0.0, -0.0123457], [0.0, 1.0, -0.0271828], [0.0, 0.0, 1.0]])
_CELL_EDGES = 0.7  # xy cell size of the ray-casting grid, in mean edge lengths


def _csr_expand(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For rows with `count` entries from `start`: (row of each entry, index of each entry)."""
    total = int(count.sum())
    row = np.repeat(np.arange(len(count)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    return row, np.repeat(start, count) + np.arange(total) - first


def winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N,) integer winding number of each point (N, 3) for a closed mesh (faces CCW outside)."""
    # A slightly slanted ray (a shear, which keeps winding numbers): axis-aligned points and
    # meshes would otherwise send it exactly through edges and vertices.
    points = np.asarray(points, np.float64) @ _SHEAR.T
    vertices = np.asarray(vertices, np.float64) @ _SHEAR.T
    tri = vertices[faces]  # (T, 3, 3)
    xy_lo, xy_hi = tri[..., :2].min(axis=1), tri[..., :2].max(axis=1)
    edge = np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1).mean()
    cell = max(_CELL_EDGES * float(edge), 1e-9)
    origin = xy_lo.min(axis=0)
    lo = np.floor((xy_lo - origin) / cell).astype(np.int64)
    hi = np.floor((xy_hi - origin) / cell).astype(np.int64)
    n_x, n_y = int(hi[:, 0].max()) + 1, int(hi[:, 1].max()) + 1
    # Every (triangle, cell) pair its xy box covers, sorted by cell.
    span = hi - lo + 1
    per_tri = span[:, 0] * span[:, 1]
    t_of, k = _csr_expand(np.zeros(len(faces), np.int64), per_tri)
    cx = lo[t_of, 0] + k % span[t_of, 0]
    cy = lo[t_of, 1] + k // span[t_of, 0]
    cell_id = cx * n_y + cy
    # Within a cell by the triangle's top: a ray only meets those reaching above its start.
    z_lo = min(float(vertices[:, 2].min()), float(points[:, 2].min(initial=0.0))) - 1.0
    z_span = max(float(vertices[:, 2].max()) - z_lo, 1e-9) * 1.01
    top = (tri[:, :, 2].max(axis=1)[t_of] - z_lo) / z_span  # in (0, 1)
    key = cell_id + top
    order = np.argsort(key)
    cell_tris = t_of[order]
    key = key[order]
    cell_start = np.searchsorted(key, np.arange(n_x * n_y + 1))
    # The points' cells (outside the grid: no triangle above or below).
    pc = np.floor((points[:, :2] - origin) / cell).astype(np.int64)
    on_grid = (pc[:, 0] >= 0) & (pc[:, 0] < n_x) & (pc[:, 1] >= 0) & (pc[:, 1] < n_y)
    pid = np.where(on_grid, pc[:, 0] * n_y + pc[:, 1], 0)
    start = np.searchsorted(key, pid + np.clip((points[:, 2] - z_lo) / z_span, 0.0, 1.0))
    count = np.where(on_grid, np.maximum(cell_start[pid + 1] - start, 0), 0)
    row, idx = _csr_expand(start, count)
    # Per triangle, the three edge functions and the plane's height as linear functions of
    # (x, y): one gather of 12 numbers per (point, triangle) pair.
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    coef = np.empty((len(faces), 4, 3))
    for k, (u, w) in enumerate(((b, c), (c, a), (a, b))):  # the edge opposite a, b, c
        coef[:, k, 0] = -(w[:, 1] - u[:, 1])
        coef[:, k, 1] = w[:, 0] - u[:, 0]
        coef[:, k, 2] = (w[:, 1] - u[:, 1]) * u[:, 0] - (w[:, 0] - u[:, 0]) * u[:, 1]
    normal = np.cross(b - a, c - a)
    nz = np.where(normal[:, 2] == 0, 1e-300, normal[:, 2])
    coef[:, 3, 0] = -normal[:, 0] / nz
    coef[:, 3, 1] = -normal[:, 1] / nz
    coef[:, 3, 2] = (normal * a).sum(axis=1) / nz
    pair = coef[cell_tris[idx]]  # (P, 4, 3)
    p = points[row]
    e = pair[:, :, 0] * p[:, 0, None] + pair[:, :, 1] * p[:, 1, None] + pair[:, :, 2]
    covered = (e[:, :3] > 0).all(axis=1) | (e[:, :3] < 0).all(axis=1)
    # Leaving the solid upwards crosses an outward face seen from below: +1; entering, -1.
    crossing = covered & (e[:, 3] > p[:, 2])
    up = np.sign(normal[cell_tris[idx[crossing]], 2])
    return np.bincount(row[crossing], weights=up, minlength=len(points)).astype(np.int64)


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Distance (...) from points p to triangles (a, b, c), all (..., 3): the closest point's
    region (vertex, edge or face) decides, as in Ericson's Real-Time Collision Detection."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-30, 1e-30, denom)
    v = vb / denom
    w = vc / denom
    closest = a + v[..., None] * ab + w[..., None] * ac  # inside the face
    # Edges (where the face's barycentrics leave the triangle), then vertices, last wins.
    t_ab = d1 / np.where(np.abs(d1 - d3) < 1e-30, 1e-30, d1 - d3)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    closest = np.where(on_ab[..., None], a + t_ab[..., None] * ab, closest)
    t_ac = d2 / np.where(np.abs(d2 - d6) < 1e-30, 1e-30, d2 - d6)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    closest = np.where(on_ac[..., None], a + t_ac[..., None] * ac, closest)
    num, den = d4 - d3, (d4 - d3) + (d5 - d6)
    t_bc = num / np.where(np.abs(den) < 1e-30, 1e-30, den)
    on_bc = (va <= 0) & (num >= 0) & ((d5 - d6) >= 0)
    closest = np.where(on_bc[..., None], b + t_bc[..., None] * (c - b), closest)
    closest = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, closest)
    return np.linalg.norm(p - closest, axis=-1)


def vertex_faces(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of the faces around each vertex: (start (n + 1,), face indices)."""
    flat = np.asarray(faces).ravel()
    order = np.argsort(flat, kind="stable")
    start = np.searchsorted(flat[order], np.arange(n_vertices + 1))
    return start, order // 3


def surface_distance(
    points: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    neighbours: int = 4,
    incidence: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(N,) unsigned distance of points to the mesh surface.

    The nearest triangle is looked for around the `neighbours` nearest mesh vertices;
    `incidence` (from vertex_faces) may be passed to save recomputing it per frame.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    vertices = np.asarray(vertices, np.float64)
    if not len(points):
        return np.zeros(0)
    start, face_of = incidence if incidence is not None else vertex_faces(faces, len(vertices))
    _, near = cKDTree(vertices).query(points, k=neighbours)
    near = near.reshape(len(points), -1)
    best = np.full(len(points), np.inf)
    for column in near.T:  # one nearest vertex at a time keeps the arrays small
        count = start[column + 1] - start[column]
        row, idx = _csr_expand(start[column], count)
        f = faces[face_of[idx]]
        d = point_triangle_distance(
            points[row], vertices[f[:, 0]], vertices[f[:, 1]], vertices[f[:, 2]]
        )
        np.minimum.at(best, row, d)
    return best


def signed_distance(
    points: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    neighbours: int = 4,
    incidence: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(N,) signed distance to a closed mesh: negative inside (winding number >= 1)."""
    inside = winding_numbers(points, vertices, faces) >= 1
    dist = surface_distance(points, vertices, faces, neighbours, incidence)
    return np.where(inside, -dist, dist)
