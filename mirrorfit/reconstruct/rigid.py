"""The rigid correction of paper 3.2: move the body parallel to the image plane so that its
head, hands and feet reproject onto the skin blobs detected in the frame.

Each part's skin centre is a fixed point in its joint's frame; blobs are assigned to parts
one to one (nearest, gated); the shift is a robust least-squares fit in camera coordinates,
exact for a translation at the parts' own depths.
"""

from dataclasses import dataclass

import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.assign import min_cost_pairs
from mirrorfit.reconstruct.config import RigidConfig
from mirrorfit.skeleton.model import POSITION_CHANNELS, Skeleton
from mirrorfit.skeleton.pose_vector import undistort_pixels
from mirrorfit.skeleton.roles import find_roles

SKIN_PART_ROLES = ("head", "hand_l", "hand_r", "foot_l", "foot_r")
_FAR = 1e12  # the cost of a pair beyond the gate


@dataclass
class SkinAnchors:
    """Where each skin part's centre sits: pos[joint] + rot[joint] @ local + world."""

    parts: list[str]
    joints: np.ndarray  # (P,) joint index per part
    local: np.ndarray  # (P, 3) offset in the joint's frame, skeleton units
    world: np.ndarray  # (P, 3) then an offset in the world frame, skeleton units


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.zeros(3)


def skin_anchors(skeleton: Skeleton, unit_cm: float, config: RigidConfig) -> SkinAnchors:
    """The skin centres of the head, hands and feet the skeleton has (by role)."""
    roles = find_roles(skeleton)
    parts, joints, local, world = [], [], [], []
    for part in SKIN_PART_ROLES:
        if part not in roles:
            continue
        j = roles[part]
        end = skeleton.end_sites.get(j)
        has_end = end is not None and np.linalg.norm(end) * unit_cm > 2.0
        if part == "head":
            offset = 0.5 * end if has_end else _unit(skeleton.offsets[j]) * config.head_cm / unit_cm
        elif part.startswith("hand"):
            offset = 0.5 * end if has_end else _unit(skeleton.offsets[j]) * config.hand_cm / unit_cm
        else:
            toes = roles.get("toes" + part[4:])
            if toes is not None and skeleton.parents[toes] == j:
                offset = 0.5 * skeleton.offsets[toes]
            else:
                offset = 0.5 * end if has_end else np.zeros(3)
        parts.append(part)
        joints.append(j)
        local.append(offset)
        # The sole is below the foot's bones (BVH worlds are Y up).
        drop = config.foot_drop_cm / unit_cm if part.startswith("foot") else 0.0
        world.append([0.0, -drop, 0.0])
    return SkinAnchors(
        parts,
        np.array(joints, dtype=np.int64),
        np.array(local).reshape(-1, 3),
        np.array(world).reshape(-1, 3),
    )


def anchor_points(anchors: SkinAnchors, world_pos: np.ndarray, world_rot: np.ndarray) -> np.ndarray:
    """(F, P, 3) world positions of the skin centres."""
    pos = world_pos[:, anchors.joints]
    rot = world_rot[:, anchors.joints]
    return pos + np.einsum("fpij,pj->fpi", rot, anchors.local) + anchors.world


def assign_blobs(
    projected: np.ndarray, blobs: np.ndarray, gate_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one pairs (part indices, blob indices) of least total distance, within the gate."""
    if len(blobs) == 0 or len(projected) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    dist = np.linalg.norm(projected[:, None, :] - blobs[None, :, :], axis=-1)
    cost = np.where(dist <= gate_px, dist, _FAR)
    parts, found = min_cost_pairs(cost)
    keep = cost[parts, found] < _FAR
    return parts[keep].astype(np.int64), found[keep].astype(np.int64)


def fit_shift(
    camera_points: np.ndarray, targets_norm: np.ndarray, huber_norm: np.ndarray, iterations: int
) -> np.ndarray:
    """Camera-frame shift (tx, ty, 0) minimising the robust reprojection error of points
    (N, 3, camera frame) onto normalised image targets (N, 2).

    A point at depth z moved by (tx, ty) moves by (tx, ty) / z in the normalised image,
    so each axis is a weighted linear least-squares problem; Cauchy weights (scale
    `huber_norm`) make it robust: a blob far off its part barely pulls.
    """
    z = camera_points[:, 2]
    residual = targets_norm - camera_points[:, :2] / z[:, None]  # (N, 2)
    inv_z = 1.0 / z
    weights = np.ones(len(z))
    shift = np.zeros(2)
    for _ in range(iterations):
        wz = weights * inv_z * inv_z
        shift = (weights * inv_z) @ residual / max(wz.sum(), 1e-300)
        moved = residual - shift[None] * inv_z[:, None]
        error = np.hypot(moved[:, 0], moved[:, 1])
        weights = 1.0 / (1.0 + (error / huber_norm) ** 2)
    return np.array([shift[0], shift[1], 0.0])


def rigid_shifts(
    points_world: np.ndarray,
    blobs: list[np.ndarray],
    blob_areas: list[np.ndarray],
    boxes: np.ndarray,
    camera: Camera,
    config: RigidConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """World shifts (F, 3) that move each frame's parts onto its blobs, and the number of
    parts matched per frame (F,). Frames with fewer than `min_matches` are not moved."""
    n_frames = points_world.shape[0]
    shifts = np.zeros((n_frames, 3))
    matched = np.zeros(n_frames, dtype=np.int64)
    if points_world.shape[1] == 0:
        return shifts, matched
    cam_points = camera.to_camera(points_world)  # (F, P, 3)
    pixels, depth = camera.project(points_world)
    k_inv = np.linalg.inv(camera.K)
    scale_norm = 1.0 / camera.K[1, 1]  # pixels -> normalised image units (vertical)
    for f in range(n_frames):
        centres = np.asarray(blobs[f], dtype=np.float64).reshape(-1, 2)
        box_h = boxes[f, 3]
        if len(centres) == 0 or box_h <= 0:
            continue
        if config.min_area > 0:
            big = np.asarray(blob_areas[f]) >= config.min_area * boxes[f, 2] * box_h
            centres = centres[big]
        visible = depth[f] > 0
        part_ids = np.flatnonzero(visible)
        parts, found = assign_blobs(pixels[f, part_ids], centres, config.gate * box_h)
        if len(parts) < config.min_matches:
            continue
        parts = part_ids[parts]
        ideal = undistort_pixels(camera, centres[found])
        targets = np.c_[ideal, np.ones(len(ideal))] @ k_inv.T
        shift_cam = fit_shift(
            cam_points[f, parts],
            targets[:, :2],
            np.full(len(parts), config.huber * box_h * scale_norm),
            config.iterations,
        )
        shifts[f] = camera.R.T @ shift_cam
        matched[f] = len(parts)
    return shifts, matched


def placing_joint(skeleton: Skeleton) -> int:
    """The topmost joint with all three position channels: moving it moves the whole body."""
    depth = np.zeros(skeleton.n_joints, dtype=np.int64)
    for j, parent in enumerate(skeleton.parents):
        depth[j] = 0 if parent < 0 else depth[parent] + 1
    movers = [
        j for j in range(skeleton.n_joints) if set(POSITION_CHANNELS) <= set(skeleton.channels[j])
    ]
    if not movers:
        raise ValueError("the skeleton has no joint with X, Y and Z position channels")
    return min(movers, key=lambda j: (depth[j], j))


def shift_body(
    skeleton: Skeleton, values: np.ndarray, world_rot: np.ndarray, shifts: np.ndarray
) -> np.ndarray:
    """Channel values with the whole body moved by world shifts (F, 3)."""
    mover = placing_joint(skeleton)
    start = skeleton.channel_start()[mover]
    columns = [start + skeleton.channels[mover].index(c) for c in POSITION_CHANNELS]
    parent = skeleton.parents[mover]
    local = shifts if parent < 0 else np.einsum("fba,fb->fa", world_rot[:, parent], shifts)
    out = np.array(values, dtype=np.float64, copy=True)
    out[:, columns] += local
    return out
