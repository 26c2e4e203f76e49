"""Cuts: frames where a motion jumps between two frames faster than a person moves.

Clips joined end to end (or a take with a gap) jump at the join: the hips land somewhere
else, turn at once, or the pose pops. Each test compares one frame step with a bound that
people stay under, so it needs no neighbouring frames and works on clips of any length.
The bounds, from bandai-namco-1 (174 clips, 30 fps), whose fastest within-clip steps are:
hips 5.2 m/s (dash), hips turn 650 deg/s (dance spin), pose 6.4 m/s (a dash's last step):

- hips speed > 6 m/s: faster than those dashes; a jog-to-sprint stays below it, and a jump of
  more than 20 cm at 30 fps (5 cm at 120 fps) is caught;
- hips turn > 1000 deg/s: nearly three turns a second, beyond the dancers' spins;
- pose speed > 7 m/s: the root-mean-square speed of all joints relative to the hips (in the
  hips' frame), above the fastest steps, kicks and punches.

Joins between two nearly equal frames pass every test; they are no jump to the eye either.

A step can also be required to be abrupt: `min_ratio` times the median of the steps within
RATIO_WINDOW frames either side. A join stands out from the motion around it, and a continuous
motion does not, however fast; nor does a pose regressor's frame-to-frame jitter, whose every
step is as large as the last (3 degrees of noise on every joint angle moves the hips of a
Bandai clip at up to 25 m/s, from a root metres away). `simulate` uses this, with lower bounds
(2 m/s, 300 deg/s, 3 m/s) and min_ratio 8, tuned on bandai-namco-1's train split joined end to
end: they find 131 of its 137 joins (the rest move less than 3 cm) at any min_ratio from 5 to
10 and no frame inside a clip; with 3 degrees of jitter (two seeds a clip) a min_ratio of 5
cut 3 of 276 clips once, 6 cut 1, 7 and more none. synth keeps min_ratio = 0 (off).
"""

from dataclasses import dataclass

import numpy as np

from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion


@dataclass
class CutConfig:
    """The bounds a frame step must exceed (any one) to be a cut."""

    max_speed_m_s: float = 6.0  # hips' world position
    max_turn_deg_s: float = 1000.0  # hips' world rotation
    max_pose_speed_m_s: float = 7.0  # RMS over joints of the speed relative to the hips
    min_ratio: float = 0.0  # and at least this many times its neighbours' median (0: off)

    def validate(self) -> None:
        if min(self.max_speed_m_s, self.max_turn_deg_s, self.max_pose_speed_m_s) <= 0:
            raise ConfigError("cuts: every bound must be positive")
        if self.min_ratio < 0:
            raise ConfigError(f"cuts.min_ratio must not be negative, got {self.min_ratio}")


RATIO_WINDOW = 5  # frames either side whose steps an abrupt one is compared with


def neighbour_ratio(step: np.ndarray, window: int = RATIO_WINDOW) -> np.ndarray:
    """Each step over the median of the steps within `window` of it (itself left out)."""
    n = len(step)
    if n < 2:
        return np.full(n, np.inf)
    padded = np.concatenate([np.full(window, np.nan), step, np.full(window, np.nan)])
    around = np.lib.stride_tricks.sliding_window_view(padded, 2 * window + 1).copy()
    around[:, window] = np.nan
    median = np.nanmedian(around, axis=1)
    return step / np.maximum(median, 1e-9)


def step_speeds(
    motion: Motion, hips: int, unit_cm: float, chunk: int = 4096
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step i -> i + 1 (F - 1 values each): hips speed (m/s), hips turn rate (deg/s) and
    pose speed (m/s, RMS over joints relative to the hips)."""
    n = motion.n_frames
    speed, turn, pose = (np.zeros(max(n - 1, 0)) for _ in range(3))
    per_m = 100.0 / unit_cm
    fps = motion.fps
    for start in range(0, max(n - 1, 0), chunk):
        stop = min(start + chunk + 1, n)  # one frame of overlap: the step across the chunks
        pos, rot = forward_kinematics(motion.skeleton, motion.values[start:stop])
        hips_pos, hips_rot = pos[:, hips], rot[:, hips]
        steps = slice(start, stop - 1)
        speed[steps] = np.linalg.norm(np.diff(hips_pos, axis=0), axis=1) / per_m * fps
        between = np.einsum("fba,fbc->fac", hips_rot[:-1], hips_rot[1:])
        cos = np.clip((np.trace(between, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        turn[steps] = np.degrees(np.arccos(cos)) * fps
        # Joint positions in the hips' frame: a turn or a step of the whole body moves none.
        relative = np.einsum("fba,fjb->fja", hips_rot, pos - hips_pos[:, None])
        moved = np.linalg.norm(np.diff(relative, axis=0), axis=2)
        pose[steps] = np.sqrt(np.mean(moved**2, axis=1)) / per_m * fps
    return speed, turn, pose


def find_cuts(
    motion: Motion, hips_joint: int, unit_cm: float | None = None, config: CutConfig | None = None
) -> np.ndarray:
    """Sorted frame indices i (1 <= i < F) where the step from frame i - 1 to i is a cut.

    unit_cm: centimetres per skeleton unit (default: guessed from the skeleton's size).
    """
    config = config or CutConfig()
    if motion.n_frames < 2:
        return np.zeros(0, dtype=np.int64)
    if unit_cm is None:
        from mirrorfit.body import guess_unit_cm

        unit_cm = guess_unit_cm(motion.skeleton)
    speed, turn, pose = step_speeds(motion, hips_joint, unit_cm)
    tests = (
        (speed, config.max_speed_m_s),
        (turn, config.max_turn_deg_s),
        (pose, config.max_pose_speed_m_s),
    )
    jumps = np.zeros(len(speed), bool)
    for step, bound in tests:
        fast = step > bound
        if config.min_ratio > 0:
            fast &= neighbour_ratio(step) >= config.min_ratio
        jumps |= fast
    return np.flatnonzero(jumps).astype(np.int64) + 1


def split_at(motion: Motion, cuts: np.ndarray) -> list[tuple[int, int]]:
    """The (start, stop) frame ranges between the cuts (stop excluded), covering the motion."""
    edges = [0, *[int(c) for c in cuts if 0 < c < motion.n_frames], motion.n_frames]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
