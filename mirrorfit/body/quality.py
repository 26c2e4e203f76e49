"""Measures of how well the skinning holds up over a motion (for tests and reports)."""

import numpy as np

from mirrorfit.body.layout import PARTS
from mirrorfit.body.model import BodyModel, skin_vertices

# Joint role -> the two parts that meet there.
SECTION_JOINTS = {
    "forearm_l": ("upper_arm_l", "forearm_l"),
    "forearm_r": ("upper_arm_r", "forearm_r"),
    "shin_l": ("thigh_l", "shin_l"),
    "shin_r": ("thigh_r", "shin_r"),
    "hand_l": ("forearm_l", "hand_l"),
    "hand_r": ("forearm_r", "hand_r"),
}
_PARENT = {"forearm": "upper_arm", "shin": "thigh", "hand": "forearm"}
_CHILD = {"forearm": "hand", "shin": "foot"}


def edges(faces: np.ndarray) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def section_rings(body: BodyModel, band_cm: float = 1.0) -> dict[str, np.ndarray]:
    """Vertex indices of the ring around each elbow, knee and wrist in the bind pose."""
    rings = {}
    pos = body.bind_world_pos
    for role, parts in SECTION_JOINTS.items():
        j = body.roles[role]
        base, side = role[:-2], role[-2:]
        parent = body.roles[_PARENT[base] + side]
        nxt = body.roles.get(_CHILD[base] + side) if base in _CHILD else None
        d_in = pos[j] - pos[parent]
        normal = d_in / np.linalg.norm(d_in)
        if nxt is not None:
            d_out = pos[nxt] - pos[j]
            normal = normal + d_out / np.linalg.norm(d_out)
            normal /= np.linalg.norm(normal)
        ids = [PARTS.index(p) for p in parts]
        near = np.abs((body.vertices - pos[j]) @ normal) * body.unit_cm < band_cm
        rings[role] = np.flatnonzero(near & np.isin(body.vertex_part, ids))
    return rings


def _section_area(points: np.ndarray) -> np.ndarray:
    """Area proxy sqrt(det) of the two largest principal variances, per frame (F, n, 3)."""
    centred = points - points.mean(axis=1, keepdims=True)
    cov = np.einsum("fni,fnj->fij", centred, centred) / points.shape[1]
    eig = np.linalg.eigvalsh(cov)  # ascending
    return np.sqrt(eig[:, 1] * eig[:, 2])


def skinning_quality(body: BodyModel, world_pos: np.ndarray, world_rot: np.ndarray) -> dict:
    """Edge stretch (posed / bind length) and elbow, knee, wrist section areas relative to bind."""
    skinned = skin_vertices(body, world_pos, world_rot)
    e = edges(body.faces)
    bind_len = np.linalg.norm(body.vertices[e[:, 0]] - body.vertices[e[:, 1]], axis=1)
    stretch = np.linalg.norm(skinned[:, e[:, 0]] - skinned[:, e[:, 1]], axis=2) / np.maximum(
        bind_len, 1e-9
    )
    out = {
        "max_edge_stretch": float(stretch.max()),
        "p999_edge_stretch": float(np.quantile(stretch.max(axis=0), 0.999)),
        "min_edge_ratio": float(stretch.min()),
        "finite": bool(np.isfinite(skinned).all()),
    }
    for role, ring in section_rings(body).items():
        bind_area = _section_area(body.vertices[None, ring].astype(np.float64))[0]
        ratio = _section_area(skinned[:, ring].astype(np.float64)) / bind_area
        out[f"section_{role}"] = float(ratio.min())
        # Blending two bones caps what a section can keep: cos(s / 2) for a swing (bend) s and
        # cos(t / 2)^2 for a twist t; this is how the skin compares with that plain-LBS bound
        # (above 1 where the twist and bend-helper influences beat it).
        base, side = role[:-2], role[-2:]
        parent = body.roles[_PARENT[base] + side]
        swing, twist = swing_twist(body, world_rot, parent, body.roles[role])
        bound = np.cos(0.5 * swing) * np.cos(0.5 * twist) ** 2
        out[f"section_vs_lbs_{role}"] = float((ratio / np.maximum(bound, 0.05)).min())
    return out


def swing_twist(body: BodyModel, world_rot: np.ndarray, parent: int, child: int):
    """(F,) swing and twist angles (radians) of the child relative to its parent since the bind
    pose; the twist is about the parent bone, along which the child lies in the bind pose."""
    from scipy.spatial.transform import Rotation

    bind = body.bind_world_rot[parent].T @ body.bind_world_rot[child]
    now = np.einsum("fba,fbc->fac", world_rot[:, parent], world_rot[:, child])
    quat = Rotation.from_matrix(now @ bind.T).as_quat()  # x, y, z, w
    bone = body.bind_world_pos[child] - body.bind_world_pos[parent]
    axis = body.bind_world_rot[parent].T @ (bone / np.linalg.norm(bone))
    along = quat[:, :3] @ axis
    half_swing = np.sqrt(np.clip(quat[:, 3] ** 2 + along**2, 0.0, 1.0))
    cos_half_twist = np.abs(quat[:, 3]) / np.maximum(half_swing, 1e-12)
    return 2 * np.arccos(half_swing), 2 * np.arccos(np.clip(cos_half_twist, 0.0, 1.0))
