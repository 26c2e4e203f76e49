"""Procedural motions on the built-in skeleton: babble, walk, wave.

Angles are in the built-in skeleton's local frames (T-pose at zero, facing +Z, left = +X,
channels Z X Y). Left-side limits are given; the right side mirrors them (Y and Z negate).
"""

import numpy as np

from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.model import Motion, Skeleton

KINDS = ("babble", "walk", "wave")
FRAME_TIME = 1.0 / 30.0
HIPS_HEIGHT = 95.0

# joint (left or central) -> {axis: (lo, hi)} in degrees: joint limits for babble.
LIMITS = {
    "Hips": {"X": (-15, 15), "Y": (-70, 70), "Z": (-10, 10)},
    "Spine": {"X": (-8, 15), "Y": (-12, 12), "Z": (-8, 8)},
    "Spine1": {"X": (-8, 15), "Y": (-12, 12), "Z": (-8, 8)},
    "Chest": {"X": (-8, 12), "Y": (-12, 12), "Z": (-8, 8)},
    "Neck": {"X": (-15, 25), "Y": (-30, 30), "Z": (-12, 12)},
    "Head": {"X": (-15, 25), "Y": (-35, 35), "Z": (-12, 12)},
    "LeftShoulder": {"X": (-10, 10), "Y": (-15, 10), "Z": (-10, 25)},
    "LeftArm": {"X": (-60, 60), "Y": (-95, 35), "Z": (-80, 75)},
    "LeftForeArm": {"X": (-70, 70), "Y": (-135, 0), "Z": (-5, 5)},
    "LeftHand": {"X": (-20, 20), "Y": (-25, 25), "Z": (-60, 60)},
    "LeftUpLeg": {"X": (-95, 30), "Y": (-30, 30), "Z": (-12, 45)},
    "LeftLeg": {"X": (0, 130), "Y": (-5, 5), "Z": (-3, 3)},
    "LeftFoot": {"X": (-30, 30), "Y": (-10, 10), "Z": (-15, 15)},
}


def _mirror_name(name: str) -> str | None:
    return "Right" + name[4:] if name.startswith("Left") else None


class _Pose:
    """Per-joint Euler angles (F, J, 3) as X, Y, Z degrees; made into channel values at the end."""

    def __init__(self, skeleton: Skeleton, n_frames: int):
        self.skeleton = skeleton
        self.n_frames = n_frames
        self.angles = np.zeros((n_frames, skeleton.n_joints, 3))
        self.root_pos = np.tile([0.0, HIPS_HEIGHT, 0.0], (n_frames, 1))

    def set(self, name: str, axis: str, values, mirror: bool = True) -> None:
        j = self.skeleton.index(name)
        self.angles[:, j, "XYZ".index(axis)] = values
        twin = _mirror_name(name)
        if mirror and twin is not None:
            sign = 1.0 if axis == "X" else -1.0
            self.angles[:, self.skeleton.index(twin), "XYZ".index(axis)] = sign * np.asarray(values)

    def to_motion(self) -> Motion:
        sk = self.skeleton
        values = np.zeros((self.n_frames, sk.n_channels))
        starts = sk.channel_start()
        for j, names in enumerate(sk.channels):
            for c, channel in enumerate(names):
                axis = channel[0].upper()
                col = starts[j] + c
                if channel.endswith("rotation"):
                    values[:, col] = self.angles[:, j, "XYZ".index(axis)]
                else:
                    values[:, col] = self.root_pos[:, "XYZ".index(axis)]
        return Motion(sk, values, FRAME_TIME)


def _smooth_signal(rng: np.random.Generator, t: np.ndarray, n_waves: int = 4) -> np.ndarray:
    """A smooth random signal in [-1, 1] that visits both ends: a sum of slow random sinusoids."""
    freqs = rng.uniform(0.08, 0.6, n_waves)
    phases = rng.uniform(0, 2 * np.pi, n_waves)
    amps = rng.uniform(0.5, 1.0, n_waves)
    s = (amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t + phases[:, None])).sum(0)
    peak = np.abs(s).max() if len(s) else 1.0
    return s / max(peak, 1e-9)


def babble(n_frames: int, seed: int) -> Motion:
    """Smooth random trajectories of every joint within its limits, covering the pose space."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * FRAME_TIME
    pose = _Pose(builtin_skeleton(), n_frames)
    for name, axes in LIMITS.items():
        sides = [name] if _mirror_name(name) is None else [name, _mirror_name(name)]
        for side in sides:
            for axis, (lo, hi) in axes.items():
                if side != name:  # mirrored limits for the right side
                    lo, hi = (lo, hi) if axis == "X" else (-hi, -lo)
                s = _smooth_signal(rng, t)
                pose.set(side, axis, 0.5 * (lo + hi) + 0.5 * (hi - lo) * s, mirror=False)
    pose.root_pos[:, 0] = 15 * _smooth_signal(rng, t, 2)
    pose.root_pos[:, 2] = 15 * _smooth_signal(rng, t, 2)
    # Bent knees lower the hips, as they would if the feet stayed near the floor.
    knee = np.radians(pose.angles[:, [15, 18], 0]).mean(1)
    pose.root_pos[:, 1] = HIPS_HEIGHT - 20 * (1 - np.cos(knee))
    return pose.to_motion()


def walk(n_frames: int, seed: int) -> Motion:
    """A walking gait along +Z at about 1.2 m/s."""
    rng = np.random.default_rng(seed)
    period = rng.uniform(1.0, 1.2)
    t = np.arange(n_frames) * FRAME_TIME
    phase = 2 * np.pi * t / period
    pose = _Pose(builtin_skeleton(), n_frames)
    sk = pose.skeleton
    for side, shift in (("Left", 0.0), ("Right", np.pi)):
        p = phase + shift
        hip = -22 * np.sin(p) + 3  # flexion forward is negative X
        knee = (
            5
            + 55 * np.clip(np.sin(p - 1.2), 0, None) ** 1.5
            + 8 * np.clip(np.sin(p + 2.2), 0, None)
        )
        ankle = 12 * np.sin(p - 0.6)
        arm_swing = 22 * np.sin(p + np.pi)  # arms swing against the legs
        sign = 1.0 if side == "Left" else -1.0
        pose.set(f"{side}UpLeg", "X", hip, mirror=False)
        pose.set(f"{side}UpLeg", "Z", sign * 3.0 * np.ones(n_frames), mirror=False)
        pose.set(f"{side}Leg", "X", knee, mirror=False)
        pose.set(f"{side}Foot", "X", ankle, mirror=False)
        pose.set(f"{side}Arm", "Z", sign * -76.0 * np.ones(n_frames), mirror=False)
        pose.set(f"{side}Arm", "Y", sign * arm_swing, mirror=False)
        pose.set(
            f"{side}ForeArm",
            "Y",
            sign * (-12 - 8 * np.clip(np.sin(p + np.pi), 0, None)),
            mirror=False,
        )
    pose.set("Hips", "Y", 5 * np.sin(phase))
    pose.set("Hips", "Z", 2.5 * np.sin(phase))
    pose.set("Chest", "Y", -6 * np.sin(phase))
    pose.set("Spine", "X", 4 * np.ones(n_frames))
    pose.set("Head", "X", -3 + 1.5 * np.sin(2 * phase))
    speed = rng.uniform(110, 130)
    pose.root_pos[:, 2] = speed * t
    pose.root_pos[:, 1] = HIPS_HEIGHT - 2.5 + 2.0 * np.cos(2 * phase)
    pose.root_pos[:, 0] = 2.0 * np.sin(phase)
    del sk
    return pose.to_motion()


def wave(n_frames: int, seed: int) -> Motion:
    """Standing, waving the right hand above the shoulder."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * FRAME_TIME
    rate = rng.uniform(1.6, 2.4)
    ramp = np.clip(t / 0.8, 0, 1)  # raise the arm over the first 0.8 s
    ramp = ramp * ramp * (3 - 2 * ramp)
    pose = _Pose(builtin_skeleton(), n_frames)
    pose.set("LeftArm", "Z", -78.0 * np.ones(n_frames), mirror=False)
    pose.set("LeftForeArm", "Y", -10.0 * np.ones(n_frames), mirror=False)
    pose.set(
        "RightArm", "Z", 78 - ramp * 88, mirror=False
    )  # from down at the side to a little above horizontal
    pose.set("RightArm", "Y", ramp * 25, mirror=False)  # a little forward
    pose.set("RightForeArm", "Z", ramp * -(85 + 25 * np.sin(2 * np.pi * rate * t)), mirror=False)
    pose.set("RightHand", "Z", ramp * -10 * np.sin(2 * np.pi * rate * t + 0.5), mirror=False)
    sway = np.sin(2 * np.pi * 0.3 * t)
    pose.set("Hips", "Z", 2 * sway)
    pose.set("Spine1", "Z", -2 * sway)
    pose.set("Head", "Y", 8 * np.sin(2 * np.pi * 0.2 * t))
    pose.set("LeftUpLeg", "Z", 4.0 * np.ones(n_frames))
    pose.root_pos[:, 0] = 2 * sway
    return pose.to_motion()


_GENERATORS = {"babble": babble, "walk": walk, "wave": wave}


def generate(kind: str, n_frames: int, seed: int = 0) -> Motion:
    """A built-in motion of `n_frames` frames at 30 fps on the built-in skeleton."""
    if kind not in _GENERATORS:
        raise ValueError(f"unknown motion kind {kind!r} (known: {', '.join(KINDS)})")
    if n_frames < 1:
        raise ValueError("a motion needs at least one frame")
    return _GENERATORS[kind](n_frames, seed)
