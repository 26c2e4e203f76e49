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

A step can also be required to be abrupt (`min_ratio` > 0, `step_abruptness`): it strays from
the mean of the steps before and after it `min_ratio` times as far as the steps around it
stray from theirs. A join stands out from the motion around it; a continuous motion does not,
however fast, and nor does a pose regressor's frame-to-frame jitter, whose every step strays
as far as the last (3 degrees of noise on every joint angle moves the hips of a Bandai clip at
up to 25 m/s, from a root metres away). `simulate` uses this with lower bounds (2 m/s,
300 deg/s, 3 m/s) and min_ratio 20, tuned on bandai-namco-1's train split joined end to end:
any min_ratio from 8 to 40 finds 131 of its 137 joins (the other six move less than 3 cm) and
no step inside a clip; with 3 degrees of jitter (two seeds a clip, 276 clips) 8 and 10 cut two
clips once, 15 and more none. synth keeps min_ratio = 0 (off).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion


@dataclass
class CutConfig:
    """The bounds a frame step must exceed (any one) to be a cut."""

    max_speed_m_s: float = 6.0  # hips' world position
    max_turn_deg_s: float = 1000.0  # hips' world rotation
    max_pose_speed_m_s: float = 7.0  # RMS over joints of the speed relative to the hips
    min_ratio: float = 0.0  # and at least this abrupt (step_abruptness; 0: off)

    def validate(self) -> None:
        if min(self.max_speed_m_s, self.max_turn_deg_s, self.max_pose_speed_m_s) <= 0:
            raise ConfigError("cuts: every bound must be positive")
        if self.min_ratio < 0:
            raise ConfigError(f"cuts.min_ratio must not be negative, got {self.min_ratio}")


RATIO_WINDOW = 5  # steps either side an abrupt one is compared with


def _irregularity(steps: np.ndarray) -> np.ndarray:
    """Per step (S, ..., 3): how far it strays from the mean of the steps before and after
    it (the one there is at the ends); the RMS over any middle axes."""
    if len(steps) < 2:
        return np.zeros(len(steps))
    before = np.concatenate([steps[1:2], steps[:-1]])
    after = np.concatenate([steps[1:], steps[-2:-1]])
    off = np.linalg.norm(steps - 0.5 * (before + after), axis=-1)
    return np.sqrt(np.mean(off.reshape(len(steps), -1) ** 2, axis=1))


def abruptness(irregular: np.ndarray, window: int = RATIO_WINDOW) -> np.ndarray:
    """Each step's irregularity over the median of its neighbours' within `window` (itself and
    the two next to it, which its own jump disturbs, left out); 0 where a neighbour's is
    larger."""
    n = len(irregular)
    padded = np.concatenate([np.full(window, np.nan), irregular, np.full(window, np.nan)])
    around = np.lib.stride_tricks.sliding_window_view(padded, 2 * window + 1).copy()
    around[:, window - 1 : window + 2] = np.nan
    with np.errstate(all="ignore"):
        median = np.nanmedian(around, axis=1) if n else np.zeros(0)
    ratio = irregular / np.maximum(np.nan_to_num(median, nan=0.0), 1e-9)
    # A jump disturbs the steps next to it by half as much: only the peak counts.
    side = np.concatenate([[-np.inf], irregular, [-np.inf]])
    peak = (irregular >= side[:-2]) & (irregular >= side[2:])
    return np.where(peak, ratio, 0.0)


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


def step_abruptness(
    motion: Motion, hips: int, unit_cm: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step i -> i + 1: the abruptness (see `abruptness`) of the hips' displacement, of the
    hips' turn and of the pose (joints relative to the hips). A steady motion, however fast,
    changes its step little from one frame to the next; a jump stands out from its neighbours,
    jitter does not (its every step strays as far)."""
    n = motion.n_frames
    if n < 2:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    pos, rot = forward_kinematics(motion.skeleton, motion.values)
    pos = pos * (unit_cm / 100.0)
    hips_pos, hips_rot = pos[:, hips], rot[:, hips]
    move = np.diff(hips_pos, axis=0)
    between = np.einsum("fab,fcb->fac", hips_rot[1:], hips_rot[:-1])  # world turn per step
    turn = Rotation.from_matrix(between).as_rotvec()
    relative = np.einsum("fba,fjb->fja", hips_rot, pos - hips_pos[:, None])
    pose = np.diff(relative, axis=0)
    return tuple(abruptness(_irregularity(x)) for x in (move, turn, pose))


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
    abrupt = step_abruptness(motion, hips_joint, unit_cm) if config.min_ratio > 0 else None
    for k, (step, bound) in enumerate(tests):
        fast = step > bound
        if abrupt is not None:
            fast &= abrupt[k] >= config.min_ratio
        jumps |= fast
    return np.flatnonzero(jumps).astype(np.int64) + 1


def split_at(motion: Motion, cuts: np.ndarray) -> list[tuple[int, int]]:
    """The (start, stop) frame ranges between the cuts (stop excluded), covering the motion."""
    edges = [0, *[int(c) for c in cuts if 0 < c < motion.n_frames], motion.n_frames]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
