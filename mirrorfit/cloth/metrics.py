"""What a user checks in a drape: strain, penetration of the drawn body, distance from it, NaN.

Penetration and distance are measured against the skinned body mesh, the one `synth` renders
and `simulate --export-body` writes (mirrorfit.body.skin_vertices), by exact signed distance
(mirrorfit.cloth.mesh_distance): a vertex penetrates where it is inside the mesh (winding
number >= 1) and farther than `depth_limit_m` from its surface. Strain counts both ways,
|length / rest - 1|.
"""

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from mirrorfit.cloth.mesh import edge_strain, unique_edges
from mirrorfit.cloth.mesh_distance import surface_distance, vertex_faces, winding_numbers


@dataclass
class FrameStats:
    """Per frame (F,): the garment against the body mesh, and its edges."""

    penetrating_fraction: np.ndarray  # vertices more than depth_limit inside the body
    max_depth_m: np.ndarray  # the deepest vertex inside (0 if none)
    max_distance_m: np.ndarray  # the farthest vertex outside
    max_strain: np.ndarray  # largest |length / rest - 1| (inf where not finite)
    max_stretch: np.ndarray  # largest length / rest - 1
    max_compression: np.ndarray  # largest 1 - length / rest


@dataclass
class DrapeStats:
    frames: int
    finite: bool
    max_strain: float  # largest |edge length / rest - 1| over all frames
    max_stretch: float  # largest length / rest - 1
    max_compression: float  # largest 1 - length / rest
    frames_strain_ok: float  # fraction of frames whose largest |strain| is <= strain_limit
    worst_penetrating_fraction: float  # largest per-frame fraction of vertices deeper than depth
    median_penetrating_fraction: float
    frames_with_penetration: int  # frames with any vertex deeper than depth
    max_depth_m: float  # deepest vertex inside the body mesh
    max_distance_m: float  # farthest vertex from the body mesh's surface
    strain_limit: float
    depth_limit_m: float

    def as_dict(self) -> dict:
        return asdict(self)


def frame_penetration(
    points: np.ndarray,
    body_vertices: np.ndarray,
    body_faces: np.ndarray,
    depth_limit_m: float,
    incidence: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, float, float]:
    """One frame: (fraction deeper than the limit, deepest, farthest outside), in metres.

    Exact distances are only needed for some points: a point's nearest mesh vertex is never
    nearer than its nearest triangle, so a point whose nearest vertex is within the depth limit
    is not deeper, and one whose nearest vertex is nearer than a known distance is not farther.
    """
    inside = winding_numbers(points, body_vertices, body_faces) >= 1
    near_vertex, _ = cKDTree(body_vertices).query(points)

    def exact(which: np.ndarray) -> np.ndarray:
        return surface_distance(points[which], body_vertices, body_faces, 4, incidence)

    far = 0.0
    out = np.flatnonzero(~inside)
    if len(out):
        far = float(exact(out[[np.argmax(near_vertex[out])]])[0])
        rivals = out[near_vertex[out] > far]
        far = max(far, float(exact(rivals).max(initial=0.0)))
    deep = np.flatnonzero(inside)
    fraction, depth = 0.0, 0.0
    if len(deep):
        maybe = deep[near_vertex[deep] > depth_limit_m]
        d = exact(maybe)
        fraction = float((d > depth_limit_m).sum() / len(points))
        depth = float(d.max(initial=0.0))
        if not len(maybe):  # all within the limit: the deepest of those
            depth = float(exact(deep[[np.argmax(near_vertex[deep])]])[0])
    return fraction, depth, far


def frame_stats(
    positions: np.ndarray,
    faces: np.ndarray,
    rest: np.ndarray,
    body_vertices,
    body_faces: np.ndarray,
    depth_limit_m: float = 0.005,
) -> FrameStats:
    """Per-frame checks of garment positions (F, V, 3) against the body mesh.

    body_vertices: (F, B, 3) or a callable (f0, f1) -> (f1 - f0, B, 3), the skinned body of
    those frames in the garment's units (metres); the callable keeps long clips in memory.
    """
    positions = np.asarray(positions, np.float64)
    edges = unique_edges(faces)
    rest_len = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    n_frames = len(positions)
    body_at = body_vertices if callable(body_vertices) else (lambda f0, f1: body_vertices[f0:f1])
    body_faces = np.asarray(body_faces)
    out = {k: np.zeros(n_frames) for k in FrameStats.__dataclass_fields__}
    chunk = 16
    incidence = None
    for f0 in range(0, n_frames, chunk):
        pos = positions[f0 : f0 + chunk]
        body = np.asarray(body_at(f0, f0 + len(pos)), np.float64)
        if incidence is None:
            incidence = vertex_faces(body_faces, body.shape[1])
        strain = np.nan_to_num(edge_strain(pos, edges, rest_len), nan=np.inf)
        rows = slice(f0, f0 + len(pos))
        out["max_strain"][rows] = np.abs(strain).max(axis=1)
        out["max_stretch"][rows] = strain.max(axis=1)
        out["max_compression"][rows] = -strain.min(axis=1)
        for k in range(len(pos)):
            frac, depth, far = frame_penetration(
                np.nan_to_num(pos[k]), body[k], body_faces, depth_limit_m, incidence
            )
            out["penetrating_fraction"][f0 + k] = frac
            out["max_depth_m"][f0 + k] = depth
            out["max_distance_m"][f0 + k] = far
    return FrameStats(**out)


def drape_stats(
    positions: np.ndarray,
    faces: np.ndarray,
    rest: np.ndarray,
    body_vertices,
    body_faces: np.ndarray,
    strain_limit: float = 0.10,
    depth_limit_m: float = 0.005,
) -> DrapeStats:
    """Checks over a clip of garment positions (F, V, 3) (see frame_stats), in metres."""
    per = frame_stats(positions, faces, rest, body_vertices, body_faces, depth_limit_m)
    return summarise(per, bool(np.isfinite(positions).all()), strain_limit, depth_limit_m)


def summarise(
    per: FrameStats, finite: bool, strain_limit: float = 0.10, depth_limit_m: float = 0.005
) -> DrapeStats:
    frac = per.penetrating_fraction
    n = len(frac)
    return DrapeStats(
        frames=n,
        finite=finite,
        max_strain=float(per.max_strain.max(initial=0.0)),
        max_stretch=float(per.max_stretch.max(initial=0.0)),
        max_compression=float(per.max_compression.max(initial=0.0)),
        frames_strain_ok=float((per.max_strain <= strain_limit).mean()) if n else 1.0,
        worst_penetrating_fraction=float(frac.max(initial=0.0)),
        median_penetrating_fraction=float(np.median(frac)) if n else 0.0,
        frames_with_penetration=int(np.count_nonzero(frac > 0)),
        max_depth_m=float(per.max_depth_m.max(initial=0.0)),
        max_distance_m=float(per.max_distance_m.max(initial=0.0)),
        strain_limit=strain_limit,
        depth_limit_m=depth_limit_m,
    )


def skinned_body(body, world_pos: np.ndarray, world_rot: np.ndarray, unit_m: float):
    """A callable (f0, f1) -> the body mesh skinned to those frames, in metres, as the
    exported body (`simulate --export-body`) and synth's renders have it."""
    from mirrorfit.body import skin_vertices

    def at(f0: int, f1: int) -> np.ndarray:
        return skin_vertices(body, world_pos[f0:f1], world_rot[f0:f1]) * unit_m

    return at
