"""The pose schedule the cloth follows: a lead-in from the bind pose, settling, then the motion.

Key poses are local joint rotations and translations; between two keys every substep gets its
own pose (slerped rotations, lerped translations, then forward kinematics), so the colliders
move smoothly inside a frame.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mirrorfit.skeleton.kinematics import forward_kinematics, local_rotations, local_translations
from mirrorfit.skeleton.model import Skeleton


@dataclass
class KeyPoses:
    """K key poses; segment k (key k -> key k + 1) is one simulated frame."""

    quat: np.ndarray  # (K, J, 4) local rotations, xyzw, sign-aligned with the previous key
    trans: np.ndarray  # (K, J, 3) local translations
    shown: np.ndarray  # (K - 1,) bool: the segment ends on a motion frame that is output
    settling: np.ndarray  # (K - 1,) bool: lead-in and settling segments

    @property
    def n_segments(self) -> int:
        return len(self.shown)


def _quats(rot: np.ndarray) -> np.ndarray:
    shape = rot.shape[:-2]
    return Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(*shape, 4)


def _align(quat: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive keys take the short way round."""
    out = quat.copy()
    for k in range(1, len(out)):
        flip = np.einsum("jc,jc->j", out[k], out[k - 1]) < 0
        out[k, flip] *= -1
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, w) -> np.ndarray:
    """Spherical interpolation of unit quaternions (sign-aligned), broadcasting over w."""
    w = np.asarray(w, float)[..., None]
    dot = np.clip(np.sum(q0 * q1, axis=-1, keepdims=True), -1.0, 1.0)
    theta = np.arccos(np.abs(dot))
    small = theta < 1e-6
    sin = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / sin)
    b = np.where(small, w, np.sin(w * theta) / sin)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


INITIAL_SPEED_FRAMES = 5  # frames over which the initial ground speed is measured


def schedule(
    skeleton: Skeleton,
    values: np.ndarray,
    start_rot: np.ndarray,
    hips: int,
    lead_in: int,
    settle: int,
) -> KeyPoses:
    """Keys: the start pose (local rotations (J, 3, 3) the garment was cut in), `lead_in` blend
    keys to frame 0, `settle` copies of it, then the motion.

    The hips (and the joints above them) keep frame 0's transform through the lead-in, so the
    blend only bends the limbs; the garment starts as its rest shape moved rigidly with them.
    """
    if lead_in < 1 or settle < 0:
        raise ValueError("the lead-in needs at least one frame and settling can't be negative")
    values = np.atleast_2d(values)
    motion_rot = local_rotations(skeleton, values)
    motion_trans = local_translations(skeleton, values)
    carried = np.zeros(skeleton.n_joints, bool)
    j = hips
    while j >= 0:
        carried[j] = True
        j = int(skeleton.parents[j])
    start_rot = np.where(carried[:, None, None], motion_rot[0], start_rot)
    start_trans = motion_trans[0]  # the body was bound to frame 0: the same bone offsets
    q_start = _quats(start_rot)
    q_first = _quats(motion_rot[0])
    q_first = np.where(np.sum(q_first * q_start, -1, keepdims=True) < 0, -q_first, q_first)
    ramp = np.arange(1, lead_in + 1) / max(lead_in, 1)
    ramp = ramp * ramp * (3 - 2 * ramp)  # smoothstep: start and end at rest
    lead_q = slerp(q_start[None], q_first[None], ramp[:, None])
    lead_t = start_trans[None] + ramp[:, None, None] * (motion_trans[0] - start_trans)[None]
    quat = np.concatenate(
        [q_start[None], lead_q, np.repeat(q_first[None], settle, 0), _quats(motion_rot[1:])]
    )
    trans = np.concatenate(
        [start_trans[None], lead_t, np.repeat(motion_trans[:1], settle, 0), motion_trans[1:]]
    )
    n_pre = lead_in + settle
    # Before frame 0 the body glides at the motion's initial ground speed, so a clip that starts
    # mid-run does not jerk the settled garment from rest to full speed in one frame.
    root = int(np.flatnonzero(np.asarray(skeleton.parents) < 0)[0])
    ahead = min(INITIAL_SPEED_FRAMES, len(values) - 1)
    if ahead > 0:
        hips_path = forward_kinematics(skeleton, values[: ahead + 1])[0][:, hips]
        step = (hips_path[ahead] - hips_path[0]) / ahead
        step[1] = 0.0  # ground speed only (world Y up): the vertical bob is no steady motion
        trans[: n_pre + 1, root] += np.arange(-n_pre, 1)[:, None] * step
    n_seg = len(quat) - 1
    shown = np.zeros(n_seg, bool)
    shown[n_pre - 1 :] = True  # the segment ending on frame 0, and every later one
    settling = np.arange(n_seg) < n_pre
    return KeyPoses(_align(quat), trans, shown, settling)


def world_poses(skeleton: Skeleton, quat: np.ndarray, trans: np.ndarray):
    """Forward kinematics of local (N, J, 4) rotations and (N, J, 3) translations."""
    n, n_joints = quat.shape[:2]
    local = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(n, n_joints, 3, 3)
    world_rot = np.empty_like(local)
    world_pos = np.empty((n, n_joints, 3))
    for j, parent in enumerate(skeleton.parents):
        if parent < 0:
            world_rot[:, j] = local[:, j]
            world_pos[:, j] = trans[:, j]
        else:
            world_rot[:, j] = world_rot[:, parent] @ local[:, j]
            world_pos[:, j] = world_pos[:, parent] + np.einsum(
                "nab,nb->na", world_rot[:, parent], trans[:, j]
            )
    return world_pos, world_rot


def substep_poses(skeleton: Skeleton, keys: KeyPoses, segment: int, substeps: int):
    """World poses (S + 1, J, 3), (S + 1, J, 3, 3) across one segment, both ends included."""
    w = np.linspace(0.0, 1.0, substeps + 1)
    q = slerp(keys.quat[segment][None], keys.quat[segment + 1][None], w[:, None])
    t = (
        keys.trans[segment][None]
        + w[:, None, None] * (keys.trans[segment + 1] - keys.trans[segment])[None]
    )
    return world_poses(skeleton, q, t)


def key_world_poses(skeleton: Skeleton, keys: KeyPoses, which: np.ndarray):
    """World poses of the keys `which` (indices)."""
    return world_poses(skeleton, keys.quat[which], keys.trans[which])


def _gaussian_smooth(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter along axis 0. Past the ends the path goes on as point reflections of
    itself, so a steady drift (a walk) passes unchanged up to the last frame."""
    if len(values) < 2:
        return np.array(values, dtype=np.float64)
    radius = max(1, int(np.ceil(3.0 * sigma)))
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    taps /= taps.sum()
    reach = min(radius, len(values) - 1)
    head = 2 * values[:1] - values[reach:0:-1]
    tail = 2 * values[-1:] - values[-2 : -reach - 2 : -1]
    pad = radius - reach  # a path shorter than the filter: hold its ends beyond the reflection
    padded = np.concatenate(
        [np.repeat(head[:1], pad, 0), head, values, tail, np.repeat(tail[-1:], pad, 0)]
    )
    out = np.zeros_like(values, dtype=np.float64)
    for i, w in enumerate(taps):
        out += w * padded[i : i + len(values)]
    return out


@dataclass
class JitterSplit:
    """Keys whose hips follow a smoothed path, and per key the rigid transform back to the
    hips' own path: world = rot @ driven + pos (world units)."""

    keys: KeyPoses
    rot: np.ndarray  # (K, 3, 3)
    pos: np.ndarray  # (K, 3)


def split_jitter(skeleton: Skeleton, keys: KeyPoses, hips: int, sigma_keys: float) -> JitterSplit:
    """Part the hips' motion into a smooth path (the cloth's inertia follows it) and a fast rest
    that carries the whole body, and the garment with it, rigidly.

    A per-frame pose regressor shakes the hips by centimetres and degrees from frame to frame,
    accelerations no body has; followed dynamically, that shaking flings the cloth off the body
    and tangles it. The solver is driven by the body moved along the smooth path, and each of
    its frames is then moved rigidly onto the hips' real place, so the garment meets the body
    in every frame exactly as in the solver. On steady motion the rest is millimetres.
    """
    n_keys = len(keys.quat)
    eye = np.tile(np.eye(3), (n_keys, 1, 1))
    if sigma_keys <= 0:
        return JitterSplit(keys, eye, np.zeros((n_keys, 3)))
    pos, rot = key_world_poses(skeleton, keys, np.arange(n_keys))
    hips_pos, hips_rot = pos[:, hips], rot[:, hips]
    smooth_pos = _gaussian_smooth(hips_pos, sigma_keys)
    quat = _align(_quats(hips_rot)[:, None])[:, 0]
    smooth_quat = _gaussian_smooth(quat, sigma_keys)
    smooth_quat /= np.linalg.norm(smooth_quat, axis=1, keepdims=True)
    smooth_rot = Rotation.from_quat(smooth_quat).as_matrix()
    jitter_rot = hips_rot @ np.transpose(smooth_rot, (0, 2, 1))  # raw = jitter @ smooth
    jitter_pos = hips_pos - np.einsum("kab,kb->ka", jitter_rot, smooth_pos)
    # Every root joint moved by the inverse: the whole body lands on the smooth path.
    inv_rot = np.transpose(jitter_rot, (0, 2, 1))
    driven_quat, driven_trans = keys.quat.copy(), keys.trans.copy()
    for root in np.flatnonzero(np.asarray(skeleton.parents) < 0):
        root_rot = Rotation.from_quat(keys.quat[:, root]).as_matrix()
        driven_quat[:, root] = _quats(inv_rot @ root_rot)
        driven_trans[:, root] = np.einsum("kab,kb->ka", inv_rot, keys.trans[:, root] - jitter_pos)
    driven = KeyPoses(_align(driven_quat), driven_trans, keys.shown, keys.settling)
    return JitterSplit(driven, jitter_rot, jitter_pos)
