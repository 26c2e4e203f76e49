"""Limb swing: after the rigid correction, each arm (leg) whose hand (foot) is matched to a
skin blob swings about its shoulder (hip) so that the hand's skin centre lies on the blob's
viewing ray, the limb's own bend kept.

The regression knows the silhouette and the markers' words, not where a hand is; a hand's
skin blob says where it is in the image. The smallest rotation of the upper arm that takes
the hand onto the ray keeps the arm's length and elbow angle and changes only the upper
arm's rotation channels. Swings larger than `max_swing_deg` (a wrong blob more likely than a
regression that far off) are left out; blobs are assigned to parts as in the rigid step.
"""

import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.rigid import SkinAnchors, anchor_points, assign_blobs
from mirrorfit.skeleton.kinematics import forward_kinematics, joint_channels
from mirrorfit.skeleton.model import ROTATION_CHANNELS, Skeleton
from mirrorfit.skeleton.pose_vector import undistort_pixels
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.skeleton.rotations import matrix_to_euler, rotvec_to_matrix

# Each swung part: the joint it swings about (whose rotation channels change).
PIVOT_ROLES = {"hand_l": "upper_arm_l", "hand_r": "upper_arm_r", "foot_l": "thigh_l",
               "foot_r": "thigh_r"}  # fmt: skip


def _rotations_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of the smallest rotations taking directions a (N, 3) onto b."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis, axis=1)
    cos = np.einsum("ij,ij->i", a, b)
    angle = np.arctan2(sin, cos)
    unit = np.divide(axis, sin[:, None], out=np.zeros_like(axis), where=sin[:, None] > 1e-12)
    return unit * angle[:, None]


def _targets_on_rays(
    pivot: np.ndarray, point: np.ndarray, origin: np.ndarray, ray: np.ndarray
) -> np.ndarray:
    """(N, 3): per limb, the point of its ray (origin + t ray, t > 0) at the limb's length
    from the pivot, nearest the limb's current end; where the ray passes beyond reach, its
    nearest point pulled in to that length."""
    radius = np.linalg.norm(point - pivot, axis=1)
    ray = ray / np.linalg.norm(ray, axis=1, keepdims=True)
    along = np.einsum("ij,ij->i", pivot - origin, ray)
    closest = origin + along[:, None] * ray
    gap = np.linalg.norm(closest - pivot, axis=1)
    reach = pivot + (radius / np.maximum(gap, 1e-12))[:, None] * (closest - pivot)
    half = np.sqrt(np.maximum(radius**2 - gap**2, 0.0))
    near, far = (origin + (along + sign * half)[:, None] * ray for sign in (-1.0, 1.0))
    near_first = np.sum((near - point) ** 2, axis=1) <= np.sum((far - point) ** 2, axis=1)
    near_first &= along - half > 0  # the nearer crossing must lie in front of the camera
    on_ray = np.where(near_first[:, None], near, far)
    return np.where((gap >= radius)[:, None], reach, on_ray)


def swing_limbs(
    skeleton: Skeleton,
    values: np.ndarray,
    anchors: SkinAnchors,
    blobs: list[np.ndarray],
    boxes: np.ndarray,
    camera: Camera,
    gate: float,
    max_swing_deg: float,
    share: float = 1.0,
    parts: tuple[str, ...] = tuple(PIVOT_ROLES),
) -> tuple[np.ndarray, int]:
    """Channel values (F, C) with matched limbs swung onto their blobs, and the number of
    limbs swung. blobs: per frame (K, 2) pixel centroids; boxes (F, 4); gate: the share of
    the box height within which a blob may be a part's; share: the part of each swing's
    angle applied (1: onto the ray); parts: which of hand_l, hand_r, foot_l, foot_r swing."""
    roles = find_roles(skeleton)
    swung_parts = [
        (p, roles[PIVOT_ROLES[part]])
        for p, part in enumerate(anchors.parts)
        if part in PIVOT_ROLES and part in parts and PIVOT_ROLES[part] in roles
    ]
    out = np.array(values, dtype=np.float64, copy=True)
    if not swung_parts:
        return out, 0
    world_pos, world_rot = forward_kinematics(skeleton, out)
    points = anchor_points(anchors, world_pos, world_rot)  # (F, P, 3)
    pixels, depth = camera.project(points)
    # Blobs to parts per frame (as the rigid step), then every matched limb at once.
    matches = []  # (frame, part, blob pixel)
    for f in range(len(out)):
        centres = np.asarray(blobs[f], dtype=np.float64).reshape(-1, 2)
        if len(centres) == 0 or boxes[f, 3] <= 0:
            continue
        visible = np.flatnonzero(depth[f] > 0)
        parts_found, found = assign_blobs(pixels[f, visible], centres, gate * boxes[f, 3])
        matches += [(f, visible[i], centres[j]) for i, j in zip(parts_found, found, strict=True)]
    starts = skeleton.channel_start()
    k_inv = np.linalg.inv(camera.K)
    n_swung = 0
    for p, pivot_joint in swung_parts:
        chosen = [(f, xy) for f, part, xy in matches if part == p]
        if not chosen:
            continue
        frames = np.array([f for f, _ in chosen])
        ideal = undistort_pixels(camera, np.array([xy for _, xy in chosen]))
        rays = np.c_[ideal, np.ones(len(ideal))] @ k_inv.T @ camera.R  # world directions
        pivot, end = world_pos[frames, pivot_joint], points[frames, p]
        target = _targets_on_rays(pivot, end, camera.center[None], rays)
        swing = _rotations_between(end - pivot, target - pivot)
        angle = np.degrees(np.linalg.norm(swing, axis=1))
        ok = (angle <= max_swing_deg) & (angle > 1e-6)
        if not ok.any():
            continue
        frames = frames[ok]
        swing = rotvec_to_matrix(swing[ok] * share)
        parent = skeleton.parents[pivot_joint]
        parent_rot = world_rot[frames, parent] if parent >= 0 else np.eye(3)[None]
        local = np.swapaxes(parent_rot, 1, 2) @ swing @ world_rot[frames, pivot_joint]
        _, _, order = joint_channels(skeleton, out[:1], pivot_joint)
        names = skeleton.channels[pivot_joint]
        columns = [starts[pivot_joint] + i for i, c in enumerate(names)
                   if c in ROTATION_CHANNELS]  # fmt: skip
        out[np.ix_(frames, columns)] = _nearest_euler(local, order, out[np.ix_(frames, columns)])
        n_swung += len(frames)
    return out, n_swung


def _nearest_euler(rotation: np.ndarray, order: str, previous: np.ndarray) -> np.ndarray:
    """Euler angles (N, 3) degrees of rotations (N, 3, 3) in `order`, of the two equivalent
    triples (three distinct axes: (a, b, c) and (a + 180, 180 - b, c + 180)) the one nearer
    `previous` (N, 3), each angle moved by whole turns next to its previous value
    (Euler-angle errors and the BVH's continuity see the same pose as the same angles)."""
    angles = matrix_to_euler(rotation, order)
    options = [angles]
    if len(order) == 3 and len(set(order)) == 3:
        options.append(np.stack([angles[:, 0] + 180, 180 - angles[:, 1], angles[:, 2] + 180], 1))
    near = [previous + (o - previous + 180.0) % 360.0 - 180.0 for o in options]
    cost = np.stack([np.abs(n - previous).sum(axis=1) for n in near])
    return np.stack(near)[np.argmin(cost, axis=0), np.arange(len(previous))]
