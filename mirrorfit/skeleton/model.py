"""Skeleton hierarchy and motion data: plain arrays, no file formats."""

from dataclasses import dataclass, field

import numpy as np

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
ALL_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


@dataclass
class Skeleton:
    """A joint hierarchy. Joints are in file order, so every parent precedes its children.

    names: joint names; parents: parent index per joint (-1 for the root);
    offsets: (J, 3) rest offset from the parent; channels: BVH channel names per joint;
    end_sites: joint index -> End Site offset, for leaf joints that have one.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.channels = [tuple(c) for c in self.channels]
        self.end_sites = {int(k): np.asarray(v, float) for k, v in self.end_sites.items()}

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def channel_start(self) -> np.ndarray:
        """Index of each joint's first channel in a motion row."""
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}") from None

    def children(self, joint: int) -> list[int]:
        return [int(j) for j in np.flatnonzero(self.parents == joint)]

    def rotation_order(self, joint: int) -> str:
        """The joint's rotation axes in channel order, e.g. 'ZXY' (empty if it has none)."""
        return "".join(c[0].upper() for c in self.channels[joint] if c in ROTATION_CHANNELS)


@dataclass
class Motion:
    """A skeleton animated by per-frame channel values (F, n_channels), in BVH order and units.

    Rotations are in degrees, as in BVH.
    """

    skeleton: Skeleton
    values: np.ndarray
    frame_time: float

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, float).reshape(-1, self.skeleton.n_channels)

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def slice(self, start: int, stop: int) -> "Motion":
        return Motion(self.skeleton, self.values[start:stop].copy(), self.frame_time)
