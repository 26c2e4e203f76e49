"""Frames without a usable observation take the pose of the nearest frame that has one."""

import numpy as np


def nearest_valid(valid: np.ndarray) -> np.ndarray:
    """For each frame, the index of the nearest valid frame (the earlier one on a tie)."""
    valid = np.asarray(valid, dtype=bool)
    good = np.flatnonzero(valid)
    if good.size == 0:
        raise ValueError("no valid frame to fill from")
    frames = np.arange(valid.size)
    after = np.clip(np.searchsorted(good, frames), 0, good.size - 1)
    before = np.clip(after - 1, 0, good.size - 1)
    pick_before = np.abs(frames - good[before]) <= np.abs(good[after] - frames)
    return np.where(pick_before, good[before], good[after])


def frame_ranges(frames: np.ndarray) -> str:
    """'3, 7-9, 12' for frame indices [3, 7, 8, 9, 12] (at most a few ranges, then a count)."""
    frames = np.asarray(frames, dtype=np.int64)
    if frames.size == 0:
        return ""
    breaks = np.flatnonzero(np.diff(frames) != 1)
    starts = np.r_[frames[0], frames[breaks + 1]]
    stops = np.r_[frames[breaks], frames[-1]]
    parts = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, stops, strict=True)]
    if len(parts) > 12:
        return ", ".join(parts[:12]) + f" and {len(parts) - 12} more ranges"
    return ", ".join(parts)
