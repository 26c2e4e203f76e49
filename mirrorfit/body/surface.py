"""Extract the body surface: part fields on a voxel grid, marching cubes, clean-up, smoothing."""

import numpy as np
import scipy.sparse as sp
from scipy.ndimage import binary_dilation
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from mirrorfit.body.layout import Layout
from mirrorfit.body.shapes import BIG


def part_fields(layout: Layout, points: np.ndarray) -> dict[str, np.ndarray]:
    """Each part's field at points (N, 3); BIG away from the part's bounding box."""
    margin = (
        2.0
        * max(
            layout.config.blend_neck_cm, layout.config.blend_shoulder_cm, layout.config.blend_hip_cm
        )
        * layout.scale
    )
    out = {}
    for part, prim in layout.prims.items():
        lo, hi = prim.bounds()
        near = np.flatnonzero(np.all((points > lo - margin) & (points < hi + margin), axis=1))
        field = np.full(len(points), BIG)
        field[near] = prim.evaluate(points[near])
        out[part] = field
    return out


def body_field(layout: Layout, points: np.ndarray) -> np.ndarray:
    return layout.combine(part_fields(layout, points), points[:, 0], points[:, 1])["total"]


def sample_grid(layout: Layout, voxel: float, coarse: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The body field on a grid (nx, ny, nz) and its origin.

    A grid `coarse` times coarser finds the band around the surface; only the band is sampled
    finely, the rest keeps the coarse sign.
    """
    bounds = [p.bounds() for p in layout.prims.values()]
    lo = np.min([b[0] for b in bounds], axis=0) - 3 * voxel
    hi = np.max([b[1] for b in bounds], axis=0) + 3 * voxel
    shape = np.ceil((hi - lo) / voxel).astype(int) + 1
    shape = (np.ceil((shape - 1) / coarse) * coarse + 1).astype(int)
    c_shape = (shape - 1) // coarse + 1
    c_idx = np.stack(np.meshgrid(*(np.arange(n) for n in c_shape), indexing="ij"), -1)
    c_field = body_field(layout, lo + voxel * coarse * c_idx.reshape(-1, 3)).reshape(c_shape)
    step = voxel * coarse
    c_band = binary_dilation(np.abs(c_field) < 1.5 * step, iterations=1)
    # Fine voxels whose nearest coarse node is in the band.
    near = [
        np.minimum(np.round(np.arange(n) / coarse).astype(int), m - 1)
        for n, m in zip(shape, c_shape, strict=True)
    ]
    band = c_band[np.ix_(*near)]
    sign = np.where(c_field[np.ix_(*near)] < 0, -step, step).astype(np.float32)
    idx = np.argwhere(band)
    sign[band] = body_field(layout, lo + voxel * idx).astype(np.float32)
    field = sign
    # Keep the outer shell closed and avoid exact zeros (degenerate triangles).
    field[[0, -1], :, :] = np.abs(field[[0, -1], :, :]) + voxel
    field[:, [0, -1], :] = np.abs(field[:, [0, -1], :]) + voxel
    field[:, :, [0, -1]] = np.abs(field[:, :, [0, -1]]) + voxel
    field[field == 0] = 1e-6
    return field, lo


def extract(field: np.ndarray, origin: np.ndarray, voxel: float):
    """Marching cubes at the zero level: outward-facing triangles, largest component only."""
    verts, faces, _, _ = marching_cubes(
        field, 0.0, spacing=(voxel,) * 3, gradient_direction="ascent"
    )
    verts = verts + origin
    faces = faces.astype(np.int64)
    n = len(verts)
    adj = sp.coo_matrix(
        (np.ones(faces.size), (faces.ravel(), np.roll(faces, 1, axis=1).ravel())), shape=(n, n)
    )
    _, label = connected_components(adj, directed=False)
    keep_label = np.bincount(label[faces[:, 0]]).argmax()
    keep_faces = faces[label[faces[:, 0]] == keep_label]
    used = np.unique(keep_faces)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    verts, faces = verts[used], remap[keep_faces]
    if signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1]
    return verts, faces


def signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = (verts[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def neighbour_mean_matrix(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """Row-normalised vertex adjacency (umbrella operator)."""
    i = np.concatenate([faces.T.ravel()] * 2)
    j = np.concatenate([faces[:, [1, 2, 0]].T.ravel(), faces[:, [2, 0, 1]].T.ravel()])
    adj = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.maximum(deg, 1)) @ adj


def taubin(verts: np.ndarray, faces: np.ndarray, iterations: int, lam=0.5, mu=-0.53) -> np.ndarray:
    """Taubin smoothing: removes the voxel staircase without shrinking the body."""
    mean = neighbour_mean_matrix(faces, len(verts))
    v = verts.copy()
    for _ in range(iterations):
        v = v + lam * (mean @ v - v)
        v = v + mu * (mean @ v - v)
    return v


def vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of (V, 3) or per frame of (F, V, 3) positions."""
    n_verts = verts.shape[-2]
    a, b, c = (verts[..., faces[:, i], :] for i in range(3))
    face_n = np.cross(b - a, c - a)  # (..., T, 3)
    rows = faces.T.ravel()
    cols = np.tile(np.arange(len(faces)), 3)
    incidence = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_verts, len(faces)))
    lead = face_n.shape[:-2]
    flat = np.moveaxis(face_n, -2, 0).reshape(len(faces), -1)
    normals = np.moveaxis((incidence @ flat).reshape((n_verts, *lead, 3)), 0, -2)
    return normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
