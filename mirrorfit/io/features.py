"""features.npz: the raw per-frame features `describe` writes (docs/pose_pipeline.md).

Ragged per-frame data (markers, contour points, skin blobs) is stored flat with an offsets
array of F + 1 entries, so frame i's rows are `offsets[i]:offsets[i + 1]`.
"""

import json
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.errors import InputError
from mirrorfit.io.artifact import read_artifact
from mirrorfit.io.atomic import atomic_file
from mirrorfit.io.cloth import write_npz_deterministic

FEATURES_FORMAT = "mirrorfit.features"
FEATURES_FORMAT_VERSION = 1
HOG_GRID = 16
HOG_BINS = 36
_SKIN_KEYS = ("skin_xy", "skin_area", "skin_offsets")


@dataclass
class FrameFeatures:
    """One frame's features, as `mirrorfit.describe.frame_features` returns them."""

    has_person: bool
    box: np.ndarray  # (4,) float32 x0, y0, width, height
    marker_xy: np.ndarray  # (m, 2) float32
    marker_class: np.ndarray  # (m,) int8
    marker_area: np.ndarray  # (m,) float32
    hog: np.ndarray  # (16, 16, 36) float32
    contour_xy: np.ndarray  # (c, 2) float32
    skin_xy: np.ndarray | None = None  # (k, 2) float32, when a skin model was given
    skin_area: np.ndarray | None = None  # (k,) float32

    @classmethod
    def empty(cls, with_skin: bool = False) -> "FrameFeatures":
        """The features of a frame without a person."""
        return cls(
            has_person=False,
            box=np.zeros(4, np.float32),
            marker_xy=np.zeros((0, 2), np.float32),
            marker_class=np.zeros(0, np.int8),
            marker_area=np.zeros(0, np.float32),
            hog=np.zeros((HOG_GRID, HOG_GRID, HOG_BINS), np.float32),
            contour_xy=np.zeros((0, 2), np.float32),
            skin_xy=np.zeros((0, 2), np.float32) if with_skin else None,
            skin_area=np.zeros(0, np.float32) if with_skin else None,
        )


@dataclass
class FeatureSet:
    """The in-memory form of features.npz: F frames, ragged arrays with offsets."""

    frame_size: tuple[int, int]  # width, height
    fps: float
    has_person: np.ndarray  # (F,) bool
    box: np.ndarray  # (F, 4) float32
    marker_xy: np.ndarray  # (M, 2) float32
    marker_class: np.ndarray  # (M,) int8: 0 cyan, 1 purple, 2 red
    marker_area: np.ndarray  # (M,) float32
    marker_offsets: np.ndarray  # (F + 1,) int64
    hog: np.ndarray  # (F, 16, 16, 36) float32
    contour_xy: np.ndarray  # (C, 2) float32
    contour_offsets: np.ndarray  # (F + 1,) int64
    skin_xy: np.ndarray | None = None  # (K, 2) float32, optional
    skin_area: np.ndarray | None = None  # (K,) float32
    skin_offsets: np.ndarray | None = None  # (F + 1,) int64
    config: dict = field(default_factory=dict)  # the describe config used

    @property
    def n_frames(self) -> int:
        return int(self.has_person.shape[0])

    def __len__(self) -> int:
        return self.n_frames

    def markers(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame i's marker centroids (m, 2), classes (m,) and areas (m,)."""
        a, b = self.marker_offsets[i], self.marker_offsets[i + 1]
        return self.marker_xy[a:b], self.marker_class[a:b], self.marker_area[a:b]

    def contour(self, i: int) -> np.ndarray:
        """Frame i's contour samples (c, 2)."""
        return self.contour_xy[self.contour_offsets[i] : self.contour_offsets[i + 1]]

    def skin(self, i: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Frame i's skin blob centroids (k, 2) and areas (k,), or None without skin data."""
        if self.skin_offsets is None:
            return None
        a, b = self.skin_offsets[i], self.skin_offsets[i + 1]
        return self.skin_xy[a:b], self.skin_area[a:b]

    def subset(self, frames: np.ndarray | slice) -> "FeatureSet":
        """The features of the chosen frames (indices, a boolean mask or a slice), in order."""
        idx = np.arange(self.n_frames)[frames]
        return FeatureSet.from_frames(
            [self.frame(int(i)) for i in idx], self.frame_size, self.fps, self.config
        )

    def frame(self, i: int) -> FrameFeatures:
        xy, cls, area = self.markers(i)
        skin = self.skin(i)
        return FrameFeatures(
            has_person=bool(self.has_person[i]),
            box=self.box[i],
            marker_xy=xy,
            marker_class=cls,
            marker_area=area,
            hog=self.hog[i],
            contour_xy=self.contour(i),
            skin_xy=None if skin is None else skin[0],
            skin_area=None if skin is None else skin[1],
        )

    @classmethod
    def from_frames(
        cls,
        frames: Iterable[FrameFeatures],
        frame_size: tuple[int, int],
        fps: float,
        config: dict | None = None,
    ) -> "FeatureSet":
        """Stack per-frame features; skin arrays are kept when every frame has them."""
        frames = list(frames)
        with_skin = bool(frames) and all(f.skin_xy is not None for f in frames)

        def flat(parts, width, dtype):
            shape = (0, width) if width else (0,)
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

        def offsets(parts):
            return np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)

        mxy = [f.marker_xy for f in frames]
        cxy = [f.contour_xy for f in frames]
        hog = (
            np.stack([f.hog for f in frames]).astype(np.float32)
            if frames
            else np.zeros((0, HOG_GRID, HOG_GRID, HOG_BINS), np.float32)
        )
        result = cls(
            frame_size=(int(frame_size[0]), int(frame_size[1])),
            fps=float(fps),
            has_person=np.array([f.has_person for f in frames], bool),
            box=np.array([f.box for f in frames], np.float32).reshape(-1, 4),
            marker_xy=flat(mxy, 2, np.float32),
            marker_class=flat([f.marker_class for f in frames], 0, np.int8),
            marker_area=flat([f.marker_area for f in frames], 0, np.float32),
            marker_offsets=offsets(mxy),
            hog=hog,
            contour_xy=flat(cxy, 2, np.float32),
            contour_offsets=offsets(cxy),
            config=dict(config or {}),
        )
        if with_skin:
            sxy = [f.skin_xy for f in frames]
            result.skin_xy = flat(sxy, 2, np.float32)
            result.skin_area = flat([f.skin_area for f in frames], 0, np.float32)
            result.skin_offsets = offsets(sxy)
        return result

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {
            "format": np.array(FEATURES_FORMAT),
            "format_version": np.array(FEATURES_FORMAT_VERSION, np.int64),
            "mirrorfit_version": np.array(__version__),
            "config": np.array(json.dumps(self.config, sort_keys=True)),
            "n_frames": np.array(self.n_frames, np.int64),
            "frame_size": np.array(self.frame_size, np.int64),
            "fps": np.array(self.fps, np.float64),
            "has_person": np.asarray(self.has_person, bool),
            "box": np.asarray(self.box, np.float32),
            "marker_xy": np.asarray(self.marker_xy, np.float32),
            "marker_class": np.asarray(self.marker_class, np.int8),
            "marker_area": np.asarray(self.marker_area, np.float32),
            "marker_offsets": np.asarray(self.marker_offsets, np.int64),
            "hog": np.asarray(self.hog, np.float32),
            "contour_xy": np.asarray(self.contour_xy, np.float32),
            "contour_offsets": np.asarray(self.contour_offsets, np.int64),
        }
        if self.skin_offsets is not None:
            arrays["skin_xy"] = np.asarray(self.skin_xy, np.float32)
            arrays["skin_area"] = np.asarray(self.skin_area, np.float32)
            arrays["skin_offsets"] = np.asarray(self.skin_offsets, np.int64)
        return arrays


def write_features(path: str | Path, features: FeatureSet) -> Path:
    """Write features.npz atomically (fixed zip timestamps: same features, same bytes)."""
    arrays = features.to_arrays()
    _check(arrays, path)
    with atomic_file(path) as tmp:
        write_npz_deterministic(tmp, arrays)
    return Path(path)


class FeatureWriter:
    """Collects frames one at a time and writes features.npz; the HOG rows (9216 floats a
    frame, the bulk) wait in an anonymous scratch file beside the output instead of memory,
    so a long clip's memory stays flat apart from the small ragged arrays.
    """

    def __init__(self, path: str | Path, with_skin: bool = False):
        self.path = Path(path)
        self.with_skin = with_skin
        parent = self.path.parent if self.path.parent.is_dir() else None
        self._hog = tempfile.TemporaryFile(prefix=".features-hog-", dir=parent)
        self._frames: list[FrameFeatures] = []

    def add(self, frame: FrameFeatures) -> None:
        hog = np.ascontiguousarray(frame.hog, np.float32)
        if hog.shape != (HOG_GRID, HOG_GRID, HOG_BINS):
            raise ValueError(f"hog must be ({HOG_GRID}, {HOG_GRID}, {HOG_BINS}), got {hog.shape}")
        self._hog.write(hog.tobytes())
        if self.with_skin and frame.skin_xy is None:
            raise ValueError("this writer stores skin blobs, and a frame has none")
        small = FrameFeatures(**{**frame.__dict__, "hog": _NO_HOG})
        self._frames.append(small)

    def __len__(self) -> int:
        return len(self._frames)

    def write(self, frame_size: tuple[int, int], fps: float, config: dict) -> FeatureSet:
        """Write the file atomically; returns the features (their hog mapped from scratch)."""
        features = FeatureSet.from_frames(self._frames, frame_size, fps, config)
        self._hog.flush()
        if self._frames:
            features.hog = np.memmap(
                self._hog, np.float32, "r", shape=(len(self._frames), HOG_GRID, HOG_GRID, HOG_BINS)
            )
        write_features(self.path, features)
        return features

    def close(self) -> None:
        self._hog.close()

    def __enter__(self) -> "FeatureWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_NO_HOG = np.zeros((HOG_GRID, HOG_GRID, HOG_BINS), np.float32)


def read_features(path: str | Path) -> FeatureSet:
    """Load and check a features.npz; a wrong, newer or inconsistent file is an InputError."""
    arrays = read_artifact(path, FEATURES_FORMAT, FEATURES_FORMAT_VERSION, "a features file")
    _check(arrays, path)
    try:
        config = json.loads(str(arrays["config"])) if "config" in arrays else {}
    except json.JSONDecodeError:
        raise InputError(path, "the config entry is not JSON") from None
    width, height = (int(v) for v in arrays["frame_size"])
    has_skin = "skin_offsets" in arrays
    return FeatureSet(
        frame_size=(width, height),
        fps=float(arrays["fps"]),
        has_person=arrays["has_person"].astype(bool),
        box=arrays["box"].astype(np.float32),
        marker_xy=arrays["marker_xy"].astype(np.float32),
        marker_class=arrays["marker_class"].astype(np.int8),
        marker_area=arrays["marker_area"].astype(np.float32),
        marker_offsets=arrays["marker_offsets"].astype(np.int64),
        hog=arrays["hog"].astype(np.float32),
        contour_xy=arrays["contour_xy"].astype(np.float32),
        contour_offsets=arrays["contour_offsets"].astype(np.int64),
        skin_xy=arrays["skin_xy"].astype(np.float32) if has_skin else None,
        skin_area=arrays["skin_area"].astype(np.float32) if has_skin else None,
        skin_offsets=arrays["skin_offsets"].astype(np.int64) if has_skin else None,
        config=config,
    )


def _check(arrays: dict[str, np.ndarray], path) -> None:
    """Shapes and offsets agree with each other (raises InputError naming the problem)."""
    required = (
        "n_frames",
        "frame_size",
        "fps",
        "has_person",
        "box",
        "marker_xy",
        "marker_class",
        "marker_area",
        "marker_offsets",
        "hog",
        "contour_xy",
        "contour_offsets",
    )
    missing = [k for k in required if k not in arrays]
    skin_present = [k for k in _SKIN_KEYS if k in arrays]
    if skin_present and len(skin_present) != len(_SKIN_KEYS):
        missing += [k for k in _SKIN_KEYS if k not in arrays]
    if missing:
        raise InputError(path, f"features file lacks {', '.join(missing)}")
    n = int(arrays["n_frames"])

    def expect(name, shape):
        got = arrays[name].shape
        if got != tuple(shape):
            raise InputError(path, f"{name} has shape {got}, expected {tuple(shape)}")

    expect("frame_size", (2,))
    expect("has_person", (n,))
    expect("box", (n, 4))
    expect("hog", (n, HOG_GRID, HOG_GRID, HOG_BINS))
    groups = [("marker_offsets", ("marker_xy", "marker_class", "marker_area"))]
    groups.append(("contour_offsets", ("contour_xy",)))
    if skin_present:
        groups.append(("skin_offsets", ("skin_xy", "skin_area")))
    for offsets_name, members in groups:
        expect(offsets_name, (n + 1,))
        offsets = arrays[offsets_name]
        total = arrays[members[0]].shape[0]
        if offsets[0] != 0 or offsets[-1] != total or np.any(np.diff(offsets) < 0):
            raise InputError(
                path, f"{offsets_name} does not index {members[0]} ({total} rows) in order"
            )
        for name in members:
            expect(name, (total, 2) if name.endswith("_xy") else (total,))
