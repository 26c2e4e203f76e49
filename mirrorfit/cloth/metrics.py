"""What a user checks in a drape: stretch, penetration, distance from the body, finiteness."""

from dataclasses import asdict, dataclass

import numpy as np

from mirrorfit.cloth.capsules import Capsules, capsule_distance
from mirrorfit.cloth.mesh import unique_edges


@dataclass
class DrapeStats:
    frames: int
    finite: bool
    max_strain: float  # largest edge stretch over all frames (length / rest - 1)
    frames_strain_ok: float  # fraction of frames whose largest stretch is <= strain_limit
    worst_penetrating_fraction: float  # largest per-frame fraction of vertices deeper than depth
    frames_with_penetration: int  # frames with any vertex deeper than depth
    max_depth_m: float  # deepest vertex inside the capsules
    max_distance_m: float  # farthest vertex from the capsules' surface
    strain_limit: float
    depth_limit_m: float

    def as_dict(self) -> dict:
        return asdict(self)


def drape_stats(
    positions: np.ndarray,
    faces: np.ndarray,
    rest: np.ndarray,
    capsules: Capsules,
    world_pos: np.ndarray,
    world_rot: np.ndarray,
    strain_limit: float = 0.10,
    depth_limit_m: float = 0.005,
    chunk: int = 16,
) -> DrapeStats:
    """Per-frame checks of garment positions (F, V, 3) against capsules posed per frame.

    Everything in metres; world_pos/world_rot (F, J, ...) are the poses of the frames.
    """
    positions = np.asarray(positions, np.float64)
    edges = unique_edges(faces)
    rest_len = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    finite = bool(np.isfinite(positions).all())
    frame_strain, frame_frac, frame_depth, frame_far = [], [], [], []
    for f0 in range(0, len(positions), chunk):
        pos = positions[f0 : f0 + chunk]
        length = np.linalg.norm(pos[:, edges[:, 0]] - pos[:, edges[:, 1]], axis=-1)
        frame_strain.append(np.nan_to_num(length / rest_len - 1.0, nan=np.inf).max(axis=1))
        a, b = capsules.world(world_pos[f0 : f0 + chunk], world_rot[f0 : f0 + chunk])
        radius_a, radius_b = capsules.radii(a, b)  # soft contact, as the solvers pose them
        for k in range(len(pos)):
            d = capsule_distance(np.nan_to_num(pos[k]), a[k], b[k], radius_a[k], radius_b[k])
            signed = d.min(axis=1)
            frame_frac.append(float((signed < -depth_limit_m).mean()))
            frame_depth.append(float(max(-signed.min(), 0.0)))
            frame_far.append(float(signed.max()))
    strain = np.concatenate(frame_strain) if frame_strain else np.zeros(0)
    return DrapeStats(
        frames=len(positions),
        finite=finite,
        max_strain=float(strain.max(initial=0.0)),
        frames_strain_ok=float((strain <= strain_limit).mean()) if len(strain) else 1.0,
        worst_penetrating_fraction=max(frame_frac, default=0.0),
        frames_with_penetration=int(np.count_nonzero(np.array(frame_frac) > 0)),
        max_depth_m=max(frame_depth, default=0.0),
        max_distance_m=max(frame_far, default=0.0),
        strain_limit=strain_limit,
        depth_limit_m=depth_limit_m,
    )
