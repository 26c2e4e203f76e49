"""The body's own surface as a collider: a signed-distance grid of the bind mesh, skinned.

Baked once per body, in its bind pose (metres): at every grid node the exact signed distance to
the bind mesh (mirrorfit.cloth.mesh_distance, in a band around the surface; farther out the
nearest vertex's distance with the sign of its region) and the nearest bind vertex, whose skin
weights the solver reads. The solver maps a cloth vertex back into the bind pose through the
blend of the skinning transforms its body point carries (inverse linear blend skinning: the
weights of the bind vertex nearest it, found per frame), so the surface it collides with is the
skinned mesh that synth renders and `simulate --export-body` writes, to within the grid's
interpolation (about a millimetre at 1 cm spacing).
"""

import hashlib
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from mirrorfit.cloth.mesh_distance import surface_distance, vertex_faces, winding_numbers


@dataclass
class BodyField:
    origin: np.ndarray  # (3,) metres: the grid's first node, bind pose
    spacing: float  # metres between nodes
    sdf: np.ndarray  # (nx, ny, nz) float32 signed distance to the bind mesh, negative inside
    nearest: np.ndarray  # (nx, ny, nz) int32 nearest bind vertex (roughly, beyond the band)
    skin_joints: np.ndarray  # (B, 4) int32 skinning influences of the bind vertices
    skin_weights: np.ndarray  # (B, 4) float32
    body: object  # the BodyModel: its influences' transforms come from its skeleton and rig
    unit_m: float  # metres per world unit of the body

    @property
    def n_influences(self) -> int:
        return int(self.body.n_influences)

    def influence_matrices(self, world_pos_m: np.ndarray, world_rot: np.ndarray) -> np.ndarray:
        """(N, I, 3, 4) float32 world-from-bind transforms (metres) of every skinning influence,
        for joint poses (N, J, 3) in metres and (N, J, 3, 3)."""
        from mirrorfit.body import skinning_matrices

        mats = skinning_matrices(self.body, np.asarray(world_pos_m) / self.unit_m, world_rot)
        out = mats[..., :3, :].copy()
        out[..., 3] *= self.unit_m
        return out

    def sample(self, points: np.ndarray) -> np.ndarray:
        """Trilinear signed distance at bind-pose points (N, 3), metres (as the solver reads it)."""
        f = (np.asarray(points, np.float64) - self.origin) / self.spacing
        shape = np.array(self.sdf.shape)
        i0 = np.clip(np.floor(f).astype(np.int64), 0, shape - 2)
        t = np.clip(f - i0, 0.0, 1.0)
        out = np.zeros(len(f))
        for corner in np.ndindex(2, 2, 2):
            c = np.asarray(corner)
            w = np.prod(np.where(c, t, 1.0 - t), axis=1)
            idx = i0 + c
            out += w * self.sdf[idx[:, 0], idx[:, 1], idx[:, 2]]
        return out


_BAKED: dict[str, BodyField] = {}  # by bind mesh and grid: a process drapes one body often
_BAKED_KEEP = 4


def bake_body_field(
    body, unit_m: float, spacing: float = 0.01, band: float = 0.03, pad: float = 0.05
) -> BodyField:
    """The body's bind mesh as a signed-distance grid of `spacing` metres (exact within `band`,
    clamped to +-band beyond). The grid of a bind mesh baked before in this process is reused."""
    verts = np.asarray(body.vertices, np.float64) * unit_m
    faces = np.asarray(body.faces)
    digest = hashlib.sha1()
    for part in (verts, faces.astype(np.int64), np.array([spacing, band, pad])):
        digest.update(np.ascontiguousarray(part).tobytes())
    key = digest.hexdigest()
    if key not in _BAKED:
        if len(_BAKED) >= _BAKED_KEEP:
            _BAKED.pop(next(iter(_BAKED)))
        _BAKED[key] = _bake(body, verts, faces, unit_m, spacing, band, pad)
    # The grid is the bind mesh's; the skinning is this body's own.
    return replace(
        _BAKED[key],
        skin_joints=np.asarray(body.skin_joints, np.int32),
        skin_weights=np.asarray(body.skin_weights, np.float32),
        body=body,
        unit_m=float(unit_m),
    )


def _bake(body, verts, faces, unit_m, spacing, band, pad) -> BodyField:
    lo = verts.min(axis=0) - pad
    shape = np.ceil((verts.max(axis=0) + pad - lo) / spacing).astype(int) + 1
    axes = [lo[k] + spacing * np.arange(shape[k]) for k in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    # Beyond the band only the sign matters: the distance is clamped there, and the nearest
    # vertex comes from a grid three times coarser (it only starts the solver's search).
    tree = cKDTree(verts)
    near_dist, nearest = tree.query(nodes, distance_upper_bound=band)
    in_band = near_dist < band
    ijk = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), -1).reshape(-1, 3)
    coarse_shape = (shape - 1) // 3 + 1
    coarse_ijk = np.minimum(np.round(ijk / 3).astype(int), coarse_shape - 1)
    coarse_nodes = lo + 3 * spacing * np.stack(
        np.meshgrid(*(np.arange(n) for n in coarse_shape), indexing="ij"), -1
    ).reshape(-1, 3)
    _, coarse_near = tree.query(coarse_nodes)
    coarse_flat = np.ravel_multi_index(coarse_ijk.T, coarse_shape)
    nearest = np.where(in_band, nearest, coarse_near[coarse_flat])
    dist = np.full(len(nodes), band)
    inside = np.zeros(len(nodes), bool)
    idx = np.flatnonzero(in_band)
    inc = vertex_faces(faces, len(verts))
    dist[idx] = surface_distance(nodes[idx], verts, faces, 4, inc)
    inside[idx] = winding_numbers(nodes[idx], verts, faces) >= 1
    # Beyond the band no surface passes between neighbouring nodes: each connected region
    # there is all inside or all outside; one winding number per region tells which.
    labels, n_regions = ndimage.label(~in_band.reshape(shape))
    labels = labels.ravel()
    if n_regions:
        first = ndimage.minimum(
            np.arange(len(nodes)), labels, index=np.arange(1, n_regions + 1)
        ).astype(np.int64)
        region_inside = winding_numbers(nodes[first], verts, faces) >= 1
        far = labels > 0
        inside[far] = region_inside[labels[far] - 1]
    sdf = np.where(inside, -dist, dist).reshape(shape).astype(np.float32)
    return BodyField(
        origin=lo,
        spacing=float(spacing),
        sdf=sdf,
        nearest=nearest.reshape(shape).astype(np.int32),
        skin_joints=np.asarray(body.skin_joints, np.int32),
        skin_weights=np.asarray(body.skin_weights, np.float32),
        body=body,
        unit_m=float(unit_m),
    )
