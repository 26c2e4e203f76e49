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
from scipy.spatial.transform import Rotation

from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.rigid import SkinAnchors, anchor_points, assign_blobs
from mirrorfit.skeleton.kinematics import forward_kinematics, joint_channels
from mirrorfit.skeleton.model import ROTATION_CHANNELS, Skeleton
from mirrorfit.skeleton.pose_vector import undistort_pixels
from mirrorfit.skeleton.roles import find_roles

# Each swung part: the joint it swings about (whose rotation channels change).
PIVOT_ROLES = {"hand_l": "upper_arm_l", "hand_r": "upper_arm_r", "foot_l": "thigh_l",
               "foot_r": "thigh_r"}  # fmt: skip


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction a onto direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis)
    cos = float(np.dot(a, b))
    if sin < 1e-12:
        return np.eye(3)
    return Rotation.from_rotvec(axis / sin * np.arctan2(sin, cos)).as_matrix()


def _target_on_ray(
    pivot: np.ndarray, point: np.ndarray, origin: np.ndarray, ray: np.ndarray
) -> np.ndarray:
    """The point of the ray (origin + t ray, t > 0) at the limb's length from the pivot,
    nearest the limb's current end; where the ray passes beyond reach, its nearest point
    pulled in to that length."""
    radius = np.linalg.norm(point - pivot)
    ray = ray / np.linalg.norm(ray)
    along = float(np.dot(pivot - origin, ray))
    closest = origin + along * ray
    gap2 = float(np.sum((closest - pivot) ** 2))
    if gap2 >= radius * radius:
        return pivot + radius * (closest - pivot) / max(np.sqrt(gap2), 1e-12)
    half = np.sqrt(radius * radius - gap2)
    candidates = [origin + t * ray for t in (along - half, along + half) if t > 0]
    if not candidates:
        return point
    return min(candidates, key=lambda c: float(np.sum((c - point) ** 2)))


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
    k_inv = np.linalg.inv(camera.K)
    origin = camera.center
    starts = skeleton.channel_start()
    n_swung = 0
    for f in range(len(out)):
        centres = np.asarray(blobs[f], dtype=np.float64).reshape(-1, 2)
        if len(centres) == 0 or boxes[f, 3] <= 0:
            continue
        visible = np.flatnonzero(depth[f] > 0)
        parts, found = assign_blobs(pixels[f, visible], centres, gate * boxes[f, 3])
        matched = dict(zip(visible[parts].tolist(), found.tolist(), strict=True))
        for p, pivot_joint in swung_parts:
            if p not in matched:
                continue
            ideal = undistort_pixels(camera, centres[matched[p]])
            ray = camera.R.T @ (k_inv @ np.array([ideal[0], ideal[1], 1.0]))
            pivot = world_pos[f, pivot_joint]
            target = _target_on_ray(pivot, points[f, p], origin, ray)
            swing = _rotation_between(points[f, p] - pivot, target - pivot)
            angle = np.degrees(np.arccos(np.clip((np.trace(swing) - 1) / 2, -1, 1)))
            if angle > max_swing_deg or angle < 1e-6:
                continue
            if share < 1.0:
                swing = Rotation.from_matrix(swing).as_rotvec() * share
                swing = Rotation.from_rotvec(swing).as_matrix()
            parent = skeleton.parents[pivot_joint]
            parent_rot = world_rot[f, parent] if parent >= 0 else np.eye(3)
            local = parent_rot.T @ swing @ world_rot[f, pivot_joint]
            _, _, order = joint_channels(skeleton, out[f : f + 1], pivot_joint)
            names = skeleton.channels[pivot_joint]
            columns = [starts[pivot_joint] + i for i, c in enumerate(names)
                       if c in ROTATION_CHANNELS]  # fmt: skip
            out[f, columns] = _nearest_euler(local, order, out[f, columns])
            n_swung += 1
    return out, n_swung


def _nearest_euler(rotation: np.ndarray, order: str, previous: np.ndarray) -> np.ndarray:
    """Euler angles (degrees) of `rotation` in `order`, of its two equivalent triples (three
    distinct axes: (a, b, c) and (a + 180, 180 - b, c + 180)) the one nearer `previous`,
    each angle moved by whole turns next to its previous value (Euler-angle errors and
    the BVH's continuity see the same pose as the same angles)."""
    angles = Rotation.from_matrix(rotation).as_euler(order, degrees=True)
    options = [angles]
    if len(order) == 3 and len(set(order)) == 3:
        options.append(np.array([angles[0] + 180.0, 180.0 - angles[1], angles[2] + 180.0]))
    best = None
    for option in options:
        near = previous + (option - previous + 180.0) % 360.0 - 180.0
        cost = float(np.sum(np.abs(near - previous)))
        if best is None or cost < best[0]:
            best = (cost, near)
    return best[1]
