"""`--root center`: take the horizontal drift out of a motion so the subject stays in view."""

import numpy as np
from scipy.ndimage import correlate1d

from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import POSITION_CHANNELS, Motion

HORIZONTAL = (0, 2)  # X and Z: Y is up


def translating_joint(motion: Motion, hips: int) -> int | None:
    """The joint whose position channels move the hips: the hips or its nearest ancestor."""
    skeleton = motion.skeleton
    joint = hips
    while joint >= 0:
        if any(c in POSITION_CHANNELS for c in skeleton.channels[joint]):
            return joint
        joint = int(skeleton.parents[joint])
    return None


def local_linear_smooth(values: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian-weighted local linear regression along axis 0 of (F, k) values.

    Unlike a plain Gaussian blur it follows a steady drift right to the ends of the clip,
    so subtracting it leaves no spurious offset at the first and last frames.
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if n < 3:
        return values.mean(axis=0, keepdims=True).repeat(n, axis=0)
    radius = int(min(np.ceil(4 * sigma_frames), n - 1))
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    weights = np.exp(-0.5 * (offsets / max(sigma_frames, 1e-6)) ** 2)
    present = np.ones(n)

    def window_sum(x: np.ndarray, power: int) -> np.ndarray:
        # sum over neighbours j of w(j - t) (j - t)^power x_j, frames outside the clip absent
        return correlate1d(x, weights * offsets**power, axis=0, mode="constant", cval=0.0)

    s0, s1, s2 = (window_sum(present, p) for p in (0, 1, 2))
    t0 = window_sum(values, 0)
    t1 = window_sum(values, 1)
    det = s0 * s2 - s1 * s1
    return (s2[:, None] * t0 - s1[:, None] * t1) / det[:, None]


def shift_root(motion: Motion, hips: int, shift_world: np.ndarray) -> Motion:
    """The motion with the body translated by `shift_world` (F, 3) in each frame.

    The shift is made in the position channels of the joint that translates the hips,
    expressed in that joint's parent frame, so the written BVH holds the moved motion.
    """
    joint = translating_joint(motion, hips)
    if joint is None or motion.n_frames == 0:
        return Motion(motion.skeleton, motion.values.copy(), motion.frame_time)
    skeleton = motion.skeleton
    shift_world = np.asarray(shift_world, dtype=np.float64).reshape(motion.n_frames, 3)
    parent = int(skeleton.parents[joint])
    if parent >= 0:
        _, world_rot = forward_kinematics(skeleton, motion.values)
        # Local translation lives in the parent's frame: local = R_parent^T world.
        shift_local = np.einsum("fba,fb->fa", world_rot[:, parent], shift_world)
    else:
        shift_local = shift_world
    values = motion.values.copy()
    start = skeleton.channel_start()[joint]
    for i, name in enumerate(skeleton.channels[joint]):
        if name in POSITION_CHANNELS:
            values[:, start + i] += shift_local[:, POSITION_CHANNELS.index(name)]
    return Motion(skeleton, values, motion.frame_time)


def remove_horizontal_drift(motion: Motion, hips: int, sigma_s: float) -> Motion:
    """The motion with the hips' smoothed horizontal path subtracted (sway and steps stay)."""
    if translating_joint(motion, hips) is None or motion.n_frames == 0:
        return Motion(motion.skeleton, motion.values.copy(), motion.frame_time)
    world_pos, _ = forward_kinematics(motion.skeleton, motion.values)
    path = world_pos[:, hips]
    smooth = local_linear_smooth(path, sigma_s * motion.fps)
    shift_world = np.zeros_like(path)
    shift_world[:, HORIZONTAL] = -smooth[:, HORIZONTAL]
    return shift_root(motion, hips, shift_world)
