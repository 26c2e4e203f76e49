"""Resample a motion to another frame rate: slerp for rotations, lerp for positions."""

import math

import numpy as np

from mirrorfit.skeleton.kinematics import local_rotations, set_rotations
from mirrorfit.skeleton.model import ROTATION_CHANNELS, Motion, Skeleton

# BVH frame times are written to a few digits (0.0333333 for 1/30 s), so the duration
# may fall short by that relative error: an output frame that little past the end is kept.
_END_TOLERANCE = 1e-5


def resample(motion: Motion, fps: float) -> Motion:
    """The motion at `fps`: frame k is at time k / fps from the first frame.

    Every k with k / fps <= duration ((F - 1) * frame_time, allowing for the frame time's
    rounding in the file) is kept. Each joint's local rotation is slerped between the
    neighbouring source frames and written back in the joint's own Euler order, on the
    branch nearest the source's angles (so resampling at the source rate returns the
    source); position channels are interpolated linearly.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, not {fps}")
    skeleton = motion.skeleton
    n_source = motion.n_frames
    if n_source == 0:
        return Motion(skeleton, np.zeros((0, skeleton.n_channels)), 1.0 / fps)

    duration = (n_source - 1) * motion.frame_time
    n_out = int(math.floor(duration * (1 + _END_TOLERANCE) * fps + 1e-9)) + 1
    where = np.minimum(np.arange(n_out) / fps, duration) / motion.frame_time
    before = np.clip(np.floor(where + 1e-9).astype(np.int64), 0, n_source - 1)
    after = np.minimum(before + 1, n_source - 1)
    weight = np.clip(where - before, 0.0, 1.0)

    values = motion.values
    lerped = values[before] * (1 - weight[:, None]) + values[after] * weight[:, None]

    # Slerp every joint at once: start * (start^-1 end) ** weight. scipy.spatial is imported
    # here, not with the package: it costs every command's start-up about 0.4 s.
    from scipy.spatial.transform import Rotation

    rot = local_rotations(skeleton, values)  # (F, J, 3, 3)
    start = Rotation.from_matrix(rot[before].reshape(-1, 3, 3))
    end = Rotation.from_matrix(rot[after].reshape(-1, 3, 3))
    step = (start.inv() * end).as_rotvec() * np.repeat(weight, skeleton.n_joints)[:, None]
    slerped = (start * Rotation.from_rotvec(step)).as_matrix().reshape(n_out, -1, 3, 3)

    out = set_rotations(skeleton, lerped, slerped)
    nearest = np.clip(np.rint(where).astype(np.int64), 0, n_source - 1)
    out = align_euler(skeleton, out, values[nearest])
    return Motion(skeleton, out, 1.0 / fps)


def _wrap_to(angles: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """`angles` shifted by whole turns to lie within 180 degrees of `reference`."""
    return angles + 360.0 * np.round((reference - angles) / 360.0)


def align_euler(skeleton: Skeleton, values: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Channel values whose Euler angles describe the same rotations as `values` but are
    expressed, frame by frame, in the form nearest to `reference` (same shape).

    For three distinct axes, (a, b, c) and (a + 180, 180 - b, c + 180) are the same
    rotation; each can also move by whole turns.
    """
    out = np.array(values, dtype=np.float64, copy=True)
    starts = skeleton.channel_start()
    for j in range(skeleton.n_joints):
        cols = [starts[j] + i for i, c in enumerate(skeleton.channels[j]) if c in ROTATION_CHANNELS]
        if not cols:
            continue
        ref = reference[:, cols]
        first = _wrap_to(out[:, cols], ref)
        if len(cols) == 3:
            a, b, c = out[:, cols].T
            other = _wrap_to(np.stack([a + 180.0, 180.0 - b, c + 180.0], axis=1), ref)
            closer = ((other - ref) ** 2).sum(axis=1) < ((first - ref) ** 2).sum(axis=1)
            first[closer] = other[closer]
        out[:, cols] = first
    return out
