"""Limb swing: after the rigid correction, each arm (leg) whose hand (foot) is matched to a
skin blob swings about its shoulder (hip) so that the hand's skin centre lies on the blob's
viewing ray, the limb's own bend kept.

The regression knows the silhouette and the markers' words, not where a hand is; a hand's
skin blob says where it is in the image. The smallest rotation of the upper arm that takes
the hand onto the ray keeps the arm's length and elbow angle and changes only the upper
arm's rotation channels. Swings larger than `max_swing_deg` (a wrong blob more likely than a
regression that far off) are left out; blobs are assigned to parts as in the rigid step.

Then (reconstruct's defaults) the forearm (shin) swings about the elbow (knee) the same way,
which changes the bend, and the corrected joints' rotations are smoothed over time, since the
corrections act frame by frame and only where a blob matched. `reach_limbs` is a two-bone IK
alternative (hand kept at its regressed depth, elbow bent to reach the ray); on validation
it did worse than the swing: the blob fixes the hand across the image, not its depth.
"""

import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.rigid import SkinAnchors, anchor_points, assign_blobs
from mirrorfit.skeleton.kinematics import forward_kinematics, joint_channels
from mirrorfit.skeleton.model import ROTATION_CHANNELS, Skeleton
from mirrorfit.skeleton.pose_vector import undistort_pixels
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.skeleton.rotations import euler_to_matrix, matrix_to_euler, rotvec_to_matrix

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
    about_middle: bool = False,
    shared_blobs: bool = False,
    world: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, int]:
    """Channel values (F, C) with matched limbs swung onto their blobs, and the number of
    limbs swung. blobs: per frame (K, 2) pixel centroids; boxes (F, 4); gate: the share of
    the box height within which a blob may be a part's; share: the part of each swing's
    angle applied (1: onto the ray); parts: which of hand_l, hand_r, foot_l, foot_r swing;
    about_middle: the forearm (shin) swings about the elbow (knee) instead of the whole
    limb about the shoulder (hip); shared_blobs: a part left without a blob by the one-to-one
    matching may share its nearest one within the gate; world: the joints' world positions
    and rotations for `values` when the caller has them (saves a forward kinematics)."""
    out = np.array(values, dtype=np.float64, copy=True)
    world_pos, world_rot, points, limbs = _matched_limbs(
        skeleton, out, anchors, blobs, boxes, camera, gate, parts, about_middle, shared_blobs,
        world,
    )  # fmt: skip
    n_swung = 0
    for p, upper_joint, middle_joint, frames, rays in limbs:
        pivot_joint = middle_joint if about_middle else upper_joint
        pivot, end = world_pos[frames, pivot_joint], points[frames, p]
        target = _targets_on_rays(pivot, end, camera.center[None], rays)
        swing = _rotations_between(end - pivot, target - pivot)
        angle = np.degrees(np.linalg.norm(swing, axis=1))
        ok = (angle <= max_swing_deg) & (angle > 1e-6)
        if not ok.any():
            continue
        frames = frames[ok]
        _turn_joint(
            out, skeleton, world_rot, pivot_joint, frames, rotvec_to_matrix(swing[ok] * share)
        )
        n_swung += len(frames)
    return out, n_swung


# Each limb's middle joint (the elbow or knee: whose rotation bends the limb).
MIDDLE_ROLES = {"hand_l": "forearm_l", "hand_r": "forearm_r", "foot_l": "shin_l",
                "foot_r": "shin_r"}  # fmt: skip


def _limb_parts(anchors: SkinAnchors, roles: dict, parts, with_middle: bool) -> list:
    """(anchor index, pivot joint, middle joint or None) of each limb to correct."""
    found = []
    for p, part in enumerate(anchors.parts):
        if part not in PIVOT_ROLES or part not in parts or PIVOT_ROLES[part] not in roles:
            continue
        middle = roles.get(MIDDLE_ROLES[part])
        if with_middle and middle is None:
            continue
        found.append((p, roles[PIVOT_ROLES[part]], middle))
    return found


def _matched_limbs(
    skeleton: Skeleton,
    values: np.ndarray,
    anchors: SkinAnchors,
    blobs: list[np.ndarray],
    boxes: np.ndarray,
    camera: Camera,
    gate: float,
    parts: tuple[str, ...],
    with_middle: bool,
    shared_blobs: bool,
    world: tuple[np.ndarray, np.ndarray] | None,
):
    """The joints' world positions and rotations, the anchor points (F, P, 3), and per limb
    with a matched blob (anchor index, upper joint, middle joint, frames, world rays)."""
    limbs = _limb_parts(anchors, find_roles(skeleton), parts, with_middle)
    if not limbs:
        return None, None, None, []
    world_pos, world_rot = forward_kinematics(skeleton, values) if world is None else world
    points = anchor_points(anchors, world_pos, world_rot)
    matches = _match_blobs(points, blobs, boxes, camera, gate, shared_blobs)
    k_inv = np.linalg.inv(camera.K)
    matched = []
    for p, upper_joint, middle_joint in limbs:
        chosen = [(f, xy) for f, part, xy in matches if part == p]
        if chosen:
            frames = np.array([f for f, _ in chosen])
            rays = _world_rays(camera, np.array([xy for _, xy in chosen]), k_inv)
            matched.append((p, upper_joint, middle_joint, frames, rays))
    return world_pos, world_rot, points, matched


def _match_blobs(points, blobs, boxes, camera: Camera, gate: float, shared: bool = False) -> list:
    """(frame, part, blob pixel) of every part matched to a blob (as the rigid step, one to
    one); with `shared`, a part left over then takes its nearest blob within the gate even
    if another part has it (two hands together, a hand at the face: one blob)."""
    pixels, depth = camera.project(points)
    matches = []
    for f in range(len(points)):
        centres = np.asarray(blobs[f], dtype=np.float64).reshape(-1, 2)
        if len(centres) == 0 or boxes[f, 3] <= 0:
            continue
        visible = np.flatnonzero(depth[f] > 0)
        gate_px = gate * boxes[f, 3]
        parts_found, found = assign_blobs(pixels[f, visible], centres, gate_px)
        matches += [(f, visible[i], centres[j]) for i, j in zip(parts_found, found, strict=True)]
        if shared:
            for i in np.setdiff1d(np.arange(len(visible)), parts_found):
                dist = np.linalg.norm(centres - pixels[f, visible[i]], axis=1)
                if dist.min() <= gate_px:
                    matches.append((f, visible[i], centres[np.argmin(dist)]))
    return matches


def _world_rays(camera: Camera, pixels: np.ndarray, k_inv: np.ndarray) -> np.ndarray:
    """(N, 3) world directions of the viewing rays through pixels (N, 2)."""
    ideal = undistort_pixels(camera, pixels)
    return np.c_[ideal, np.ones(len(ideal))] @ k_inv.T @ camera.R


def _turn_joint(out, skeleton: Skeleton, world_rot, joint: int, frames, turn: np.ndarray) -> None:
    """Premultiply the joint's world rotation in `frames` by `turn` (N, 3, 3): its rotation
    channels take the new local rotation, its parent's world rotation as it was."""
    parent = skeleton.parents[joint]
    parent_rot = world_rot[frames, parent] if parent >= 0 else np.eye(3)[None]
    local = np.swapaxes(parent_rot, 1, 2) @ turn @ world_rot[frames, joint]
    _set_rotation(out, skeleton, joint, frames, local)


def _set_rotation(out, skeleton: Skeleton, joint: int, frames, local: np.ndarray) -> None:
    """Write local rotations (N, 3, 3) into the joint's rotation channels of `frames`."""
    _, _, order = joint_channels(skeleton, out[:1], joint)
    start = skeleton.channel_start()[joint]
    columns = [start + i for i, c in enumerate(skeleton.channels[joint]) if c in ROTATION_CHANNELS]
    out[np.ix_(frames, columns)] = _nearest_euler(local, order, out[np.ix_(frames, columns)])


def reach_limbs(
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
    shared_blobs: bool = False,
    world: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, int]:
    """Two-bone IK onto the blobs: channel values (F, C) with each matched limb's hand
    (foot) moved `share` of the way to the nearest point of its blob's viewing ray (so it
    keeps about its regressed depth), by bending the elbow (knee) in the limb's own bend
    plane to the new shoulder-hand distance and swinging the limb about the shoulder (hip);
    and the number of limbs moved. Only the upper and lower limb's rotation channels change.
    Moves whose swing or bend exceeds `max_swing_deg`, and straight limbs that would have to
    bend (no bend plane), are left out."""
    out = np.array(values, dtype=np.float64, copy=True)
    world_pos, world_rot, points, limbs = _matched_limbs(
        skeleton, out, anchors, blobs, boxes, camera, gate, parts, True, shared_blobs, world
    )
    n_moved = 0
    for p, pivot_joint, middle_joint, frames, rays in limbs:
        rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        pivot = world_pos[frames, pivot_joint]
        middle = world_pos[frames, middle_joint]
        end = points[frames, p]
        along = np.einsum("ij,ij->i", end - camera.center[None], rays)
        target = camera.center[None] + along[:, None] * rays  # the ray's point nearest the end
        target = end + share * (target - end)
        upper = np.linalg.norm(middle - pivot, axis=1)
        lower = np.linalg.norm(end - middle, axis=1)
        margin = 1e-3 * (upper + lower)
        reach = np.clip(
            np.linalg.norm(target - pivot, axis=1),
            np.abs(upper - lower) + margin,
            upper + lower - margin,
        )
        # Bend: the angle at the middle joint for that reach (law of cosines), in the plane
        # of the limb as regressed.
        u = (pivot - middle) / upper[:, None]
        w = end - middle
        v = w - np.einsum("ij,ij->i", w, u)[:, None] * u
        v_norm = np.linalg.norm(v, axis=1)
        bend_now = np.arctan2(v_norm, np.einsum("ij,ij->i", w, u))
        bend_new = np.arccos(
            np.clip((upper**2 + lower**2 - reach**2) / (2 * upper * lower), -1.0, 1.0)
        )
        v_unit = np.divide(v, v_norm[:, None], out=np.zeros_like(v), where=v_norm[:, None] > 0)
        new_end = middle + lower[:, None] * (
            np.cos(bend_new)[:, None] * u + np.sin(bend_new)[:, None] * v_unit
        )
        bend = _rotations_between(w, new_end - middle)
        swing = _rotations_between(new_end - pivot, target - pivot)
        bend_deg = np.degrees(np.abs(bend_new - bend_now))
        has_plane = v_norm > 1e-6 * lower
        ok = (along > 0) & has_plane & (bend_deg <= max_swing_deg)
        ok &= np.degrees(np.linalg.norm(swing, axis=1)) <= max_swing_deg
        if not ok.any():
            continue
        frames = frames[ok]
        _turn_joint(out, skeleton, world_rot, pivot_joint, frames, rotvec_to_matrix(swing[ok]))
        # The middle joint's parent swings with the limb, so its local rotation takes the
        # bend alone.
        _turn_joint(out, skeleton, world_rot, middle_joint, frames, rotvec_to_matrix(bend[ok]))
        n_moved += len(frames)
    return out, n_moved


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


def smooth_joint_rotations(
    skeleton: Skeleton,
    values: np.ndarray,
    joints: list[int],
    frame_times: np.ndarray,
    sigma_s: float,
) -> np.ndarray:
    """Channel values (F, C) with the local rotations of `joints` smoothed over time: a
    Gaussian of `sigma_s` seconds over the rotation matrices, projected back onto rotations
    (the limb corrections act frame by frame, on the frames whose blobs matched; this keeps
    them from flickering). Euler angles stay next to their previous values."""
    out = np.array(values, dtype=np.float64, copy=True)
    if sigma_s <= 0 or len(out) < 2:
        return out
    t = np.asarray(frame_times, dtype=np.float64)
    step = float(np.median(np.diff(t)))
    # At most the clip's length: a longer window's shifts would hold no frame pairs.
    half = min(max(1, int(np.ceil(3.0 * sigma_s / max(step, 1e-9)))), len(t) - 1)
    frames = np.arange(len(out))
    for joint in joints:
        _, angles, order = joint_channels(skeleton, out, joint)
        if not order:
            continue
        rot = euler_to_matrix(order, angles)
        total = np.zeros_like(rot)
        for k in range(-half, half + 1):
            lo, hi = max(0, -k), min(len(t), len(t) - k)
            w = np.exp(-0.5 * ((t[lo + k : hi + k] - t[lo:hi]) / sigma_s) ** 2)
            total[lo:hi] += w[:, None, None] * rot[lo + k : hi + k]
        u, _, vt = np.linalg.svd(total)
        fix = np.ones((len(out), 3))
        fix[:, 2] = np.sign(np.linalg.det(u @ vt))
        _set_rotation(out, skeleton, joint, frames, u @ (fix[:, :, None] * vt))
    return out


def limb_joints(skeleton: Skeleton, parts: tuple[str, ...]) -> list[int]:
    """The upper and middle joints (shoulder, elbow; hip, knee) of the named limbs."""
    roles = find_roles(skeleton)
    names = [PIVOT_ROLES[p] for p in parts if p in PIVOT_ROLES]
    names += [MIDDLE_ROLES[p] for p in parts if p in MIDDLE_ROLES]
    return [roles[n] for n in names if n in roles]
