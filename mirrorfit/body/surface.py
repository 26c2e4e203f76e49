"""Extract the body surface: part fields on a voxel grid, marching cubes, clean-up, smoothing."""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from mirrorfit.body.layout import Layout
from mirrorfit.body.shapes import BIG


def sample_grid(layout: Layout, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The whole-body field on a grid (nx, ny, nz) and its origin; each part only near itself."""
    margin = (
        3 * voxel
        + 2
        * max(
            layout.config.blend_neck_cm, layout.config.blend_shoulder_cm, layout.config.blend_hip_cm
        )
        * layout.scale
    )
    bounds = [p.bounds() for p in layout.prims.values()]
    lo = np.min([b[0] for b in bounds], axis=0) - margin
    hi = np.max([b[1] for b in bounds], axis=0) + margin
    shape = np.ceil((hi - lo) / voxel).astype(int) + 1
    axes = [lo[i] + voxel * np.arange(shape[i]) for i in range(3)]
    fields = {}
    for part, prim in layout.prims.items():
        plo, phi = prim.bounds()
        i0 = np.clip(np.floor((plo - margin - lo) / voxel).astype(int), 0, shape - 1)
        i1 = np.clip(np.ceil((phi + margin - lo) / voxel).astype(int) + 1, 1, shape)
        sub = np.meshgrid(*(axes[i][i0[i] : i1[i]] for i in range(3)), indexing="ij")
        pts = np.stack([c.ravel() for c in sub], axis=1)
        full = np.full(shape, BIG, dtype=np.float32)
        full[i0[0] : i1[0], i0[1] : i1[1], i0[2] : i1[2]] = prim.evaluate(pts).reshape(sub[0].shape)
        fields[part] = full
    x = axes[0][:, None, None]
    y = axes[1][None, :, None]
    total = layout.combine(fields, x, y)["total"].astype(np.float32)
    # Keep the outer shell closed and avoid exact zeros (degenerate triangles).
    total[[0, -1], :, :] = BIG
    total[:, [0, -1], :] = BIG
    total[:, :, [0, -1]] = BIG
    total[total == 0] = 1e-6
    return total, lo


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
