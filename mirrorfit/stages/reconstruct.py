"""`reconstruct`: video + pose model -> one BVH pose per video frame (paper 3.2).

features (given, or computed per frame from the video and the masks) -> regression, a matrix
product per chunk of frames -> pose vectors decoded through the camera -> the rigid
correction onto the skin blobs -> frames without a person or markers filled from the
nearest valid frame -> BVH with the training skeleton. Frames are streamed: decoding runs in
ffmpeg's process, mask reading and per-frame features in a thread pool, so memory holds only
a chunk of features and a few values per frame.
"""

import resource
import tempfile
import time
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mirrorfit.body.bind import guess_unit_cm
from mirrorfit.describe.yuv import VideoFrames, YuvFrame
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.camera import Camera, read_camera
from mirrorfit.io.features import FeatureSet, FrameFeatures, read_features
from mirrorfit.io.masks import mask_indices, mask_name, read_mask
from mirrorfit.io.video import count_frames, read_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.reconstruct.config import ReconstructConfig
from mirrorfit.reconstruct.fill import frame_ranges, nearest_valid
from mirrorfit.reconstruct.limbs import (
    limb_joints,
    reach_limbs,
    smooth_joint_rotations,
    swing_limbs,
)
from mirrorfit.reconstruct.rigid import anchor_points, rigid_shifts, shift_body, skin_anchors
from mirrorfit.reconstruct.smooth import smooth_vectors
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion
from mirrorfit.threads import library_threads


@dataclass
class ReconstructResult:
    out: Path
    n_frames: int
    fps: float
    filled: np.ndarray  # frames without a person or markers, filled from the nearest valid one
    no_person: np.ndarray  # frames without a person (a subset of `filled`)
    corrected: int  # frames the rigid correction moved
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def frames_per_second(self) -> float:
        total = self.seconds.get("total", 0.0)
        return self.n_frames / total if total > 0 else 0.0

    @property
    def cpu_ms_per_frame(self) -> float:
        """CPU time per frame, all threads and ffmpeg included (wall time varies with load)."""
        return 1000.0 * self.seconds.get("cpu", 0.0) / max(self.n_frames, 1)

    def warning(self) -> str | None:
        if not len(self.filled):
            return None
        return (
            f"{len(self.filled)} of {self.n_frames} frames have no person or no markers "
            f"(frames {frame_ranges(self.filled)}); they take the pose of the nearest valid frame"
        )


@dataclass
class _Track:
    """What the regression leaves per frame (small: the features themselves are dropped)."""

    vectors: list[np.ndarray] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)
    has_person: list[np.ndarray] = field(default_factory=list)
    n_markers: list[np.ndarray] = field(default_factory=list)
    skin_xy: list[np.ndarray] = field(default_factory=list)
    skin_area: list[np.ndarray] = field(default_factory=list)

    def add(self, model, features: FeatureSet) -> None:
        self.extend((features, np.asarray(model.predict_vectors(features), dtype=np.float64)))

    def extend(self, regressed: tuple[FeatureSet, np.ndarray]) -> None:
        """Add a chunk: its features and their pose vectors."""
        features, vectors = regressed
        self.vectors.append(vectors)
        self.boxes.append(np.asarray(features.box, dtype=np.float64))
        self.has_person.append(np.asarray(features.has_person, dtype=bool))
        self.n_markers.append(np.diff(features.marker_offsets))
        for i in range(features.n_frames):
            skin = features.skin(i)
            xy, area = skin if skin is not None else (np.zeros((0, 2)), np.zeros(0))
            self.skin_xy.append(xy)
            self.skin_area.append(area)

    @property
    def n_frames(self) -> int:
        return len(self.skin_xy)


class _VideoStream:
    """One pass over a video: its frame rate (None for a frame folder) and its frames, from a
    single ffmpeg start (each start costs a few tenths of a second): RGB arrays, or with
    `yuv` `YuvFrame`s, converted to RGB only where they are looked at. With `read_ahead`,
    ffmpeg starts and decodes in a thread of its own while the caller goes on."""

    def __init__(self, path: Path, yuv: bool = False, read_ahead: int = 0):
        self.path = path
        self._video = None
        if path.is_dir():
            self._frames = read_frames(path)
            return
        self._video = VideoFrames(path, yuv=yuv, read_ahead=read_ahead)
        self._frames = iter(self._video)

    @property
    def fps(self) -> float | None:
        return self._video.fps if self._video is not None else None

    def __iter__(self) -> Iterator[np.ndarray | YuvFrame]:
        return self._frames

    def close(self) -> None:
        if self._video is not None:
            self._video.close()


def _regress(
    model, chunk: list[FrameFeatures], frame_size: tuple[int, int], fps: float | None
) -> tuple[FeatureSet, np.ndarray]:
    features = FeatureSet.from_frames(chunk, frame_size, fps or 0.0)
    return features, np.asarray(model.predict_vectors(features), dtype=np.float64)


def _load_model(path: str | Path):
    from mirrorfit.io.rvm_model import load_pose_model

    return load_pose_model(path)


def _describe_config(model):
    """The describe settings the model's training features were made with (defaults else)."""
    from mirrorfit.config import from_dict
    from mirrorfit.describe import DescribeConfig

    stored = getattr(model, "describe_config", None)
    if isinstance(stored, DescribeConfig):
        return stored
    if isinstance(stored, dict) and stored:
        try:
            return from_dict(DescribeConfig, stored, "model describe config")
        except ConfigError:
            pass
    return DescribeConfig()


def _stream_features(
    video: _VideoStream, masks: Path, model, config: ReconstructConfig
) -> Iterator[tuple[FrameFeatures, tuple[int, int]]]:
    """Per-frame features (and the frame size) from the video and the mask folder, in order.

    The main thread reads ffmpeg's decoded frames; workers read each frame's mask and compute
    its features (OpenCV releases the GIL), `read_ahead` frames in flight at most. Only the
    mask's bounding box and the skin search's margin around it are converted to RGB and
    looked at (features depend on nothing outside it).
    """
    from mirrorfit.describe.frame import cropped_frame_features

    have = set(mask_indices(masks))
    describe = _describe_config(model)
    skin = getattr(model, "skin", None)

    def work(index: int, frame: np.ndarray | YuvFrame) -> tuple[FrameFeatures, tuple[int, int]]:
        height, width = frame.shape[:2]
        if index not in have:
            return FrameFeatures.empty(with_skin=skin is not None), (width, height)
        mask = _read_mask(masks / mask_name(index))
        if mask.shape != (height, width):
            raise InputError(
                masks / mask_name(index),
                f"mask is {mask.shape[1]}x{mask.shape[0]}, the video {width}x{height}",
            )
        return cropped_frame_features(frame, mask, describe, skin), (width, height)

    pending: deque = deque()
    with ThreadPoolExecutor(config.workers, thread_name_prefix="reconstruct") as pool:
        for index, rgb in enumerate(video):
            pending.append(pool.submit(work, index, rgb))
            while len(pending) > config.read_ahead:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def _skin_from_video(
    video: _VideoStream, features: FeatureSet, model, config: ReconstructConfig
) -> FeatureSet:
    """Features given without skin blobs: detect them in the video, inside each frame's box."""
    from mirrorfit.describe import detect_skin_blobs

    describe = _describe_config(model)
    skin = model.skin

    def work(index: int, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if index >= features.n_frames or not features.has_person[index]:
            return np.zeros((0, 2), np.float32), np.zeros(0, np.float32)
        x0, y0, bw, bh = (int(round(v)) for v in features.box[index])
        region = np.zeros(rgb.shape[:2], np.uint8)
        region[max(0, y0) : y0 + bh, max(0, x0) : x0 + bw] = 255
        return detect_skin_blobs(rgb, region, skin, describe.skin, box=(x0, y0, bw, bh))

    xy, area = [], []
    pending: deque = deque()
    n_video = 0
    with ThreadPoolExecutor(config.workers, thread_name_prefix="reconstruct") as pool:
        for index, rgb in enumerate(video):
            n_video += 1
            pending.append(pool.submit(work, index, rgb))
            while len(pending) > config.read_ahead:
                blobs = pending.popleft().result()
                xy.append(blobs[0])
                area.append(blobs[1])
        while pending:
            blobs = pending.popleft().result()
            xy.append(blobs[0])
            area.append(blobs[1])
    if n_video != features.n_frames:
        raise InputError(video.path, f"has {n_video} frames but the features {features.n_frames}")
    features.skin_xy = np.concatenate(xy).astype(np.float32).reshape(-1, 2)
    features.skin_area = np.concatenate(area).astype(np.float32)
    features.skin_offsets = np.concatenate([[0], np.cumsum([len(a) for a in area])]).astype(
        np.int64
    )
    return features


def _cpu_seconds() -> float:
    """CPU seconds of this process (every thread) and of its finished children (ffmpeg)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _read_mask(path: Path) -> np.ndarray:
    """The mask PNG's grey values, not thresholded (the caller thresholds the person's box:
    above 127 = person, as read_mask). An 8-bit grey PNG is read as it is stored, which
    skips OpenCV's colour conversion (a fifth of the read at 1440x1080)."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is not None and image.ndim == 2 and image.dtype == np.uint8:
        return image
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        return read_mask(path)  # its error names the problem
    return image


def _check_camera(camera: Camera, frame_size: tuple[int, int], where: Path) -> None:
    if tuple(camera.image_size) != tuple(frame_size):
        raise InputError(
            where,
            f"the camera is for {camera.image_size[0]}x{camera.image_size[1]} images but the "
            f"video is {frame_size[0]}x{frame_size[1]}",
        )


def _segment_masks(video: Path, seg: Path, folder: Path, progress: Progress) -> Path:
    """Masks from a segmentation model, through the `segment` stage."""
    try:
        from mirrorfit.stages import segment
    except ImportError:
        raise ConfigError(
            "--seg needs the segment stage, which is not available in this build; "
            "give --masks or --features instead"
        ) from None
    segment.run(video, seg, folder, progress=progress)
    return folder


def run(
    video: str | Path,
    rvm: str | Path,
    camera: str | Path,
    out: str | Path,
    masks: str | Path | None = None,
    features: str | Path | None = None,
    seg: str | Path | None = None,
    config: ReconstructConfig | None = None,
    progress: Progress = no_progress,
) -> ReconstructResult:
    with library_threads(opencv=1, blas=1):  # its own threads keep the cores busy
        return _run(video, rvm, camera, out, masks, features, seg, config, progress)


def _run(video, rvm, camera, out, masks, features, seg, config, progress) -> ReconstructResult:
    config = config or ReconstructConfig()
    given = [
        name for name, v in (("--seg", seg), ("--masks", masks), ("--features", features)) if v
    ]
    if len(given) != 1:
        raise ConfigError("give exactly one of --seg, --masks and --features")
    video, out = Path(video), Path(out)
    start = time.perf_counter()
    cpu_start = _cpu_seconds()
    seconds: dict[str, float] = {}
    # From masks, ffmpeg starts and decodes (its own process, read by a thread) while the
    # model loads.
    early = (
        _VideoStream(video, yuv=True, read_ahead=config.decode_ahead)
        if masks is not None and video.is_file()
        else None
    )
    try:
        model = _load_model(rvm)
        seconds["load model"] = time.perf_counter() - start
        cam = read_camera(camera)
    except BaseException:
        if early is not None:
            early.close()
        raise
    if not (video.is_file() or video.is_dir()):
        raise InputError(video, "no such video file or frame folder")
    fps = None

    track = _Track()
    if features is not None:
        feature_set = read_features(features)
        _check_camera(cam, feature_set.frame_size, Path(camera))
        if getattr(model, "skin", None) is not None and feature_set.skin_offsets is None:
            stream = _VideoStream(video)
            fps = stream.fps
            feature_set = _skin_from_video(stream, feature_set, model, config)
        else:
            fps = feature_set.fps  # describe read it from this video
            n_video = count_frames(video)
            if n_video != feature_set.n_frames:
                raise InputError(
                    video, f"has {n_video} frames but the features {feature_set.n_frames}"
                )
        fps = fps or feature_set.fps
        for a in range(0, feature_set.n_frames, config.chunk_frames):
            track.add(model, feature_set.subset(slice(a, a + config.chunk_frames)))
            progress(track.n_frames, feature_set.n_frames, "reconstruct")
        frame_size = feature_set.frame_size
    else:
        with tempfile.TemporaryDirectory(prefix="mirrorfit-seg-") as tmp:
            folder = (
                Path(masks)
                if masks is not None
                else _segment_masks(video, Path(seg), Path(tmp), progress)
            )
            chunk: list[FrameFeatures] = []
            frame_size = None
            stream = early or _VideoStream(video, yuv=True)
            fps = stream.fps
            # Each chunk's descriptors and regression run in a thread of their own, so the
            # main thread goes on reading ffmpeg's pipe (and the workers computing features)
            # meanwhile; chunks are added to the track in order.
            regressed: deque = deque()
            with ThreadPoolExecutor(1, thread_name_prefix="regress") as regress:
                try:
                    for frame, frame_size in _stream_features(stream, folder, model, config):
                        chunk.append(frame)
                        if len(chunk) == config.chunk_frames:
                            regressed.append(
                                regress.submit(_regress, model, chunk, frame_size, fps)
                            )
                            chunk = []
                        while regressed and regressed[0].done():
                            track.extend(regressed.popleft().result())
                            progress(track.n_frames, None, "reconstruct")
                finally:
                    stream.close()  # stops ffmpeg (and its reading thread) on an error too
                if chunk:
                    regressed.append(regress.submit(_regress, model, chunk, frame_size, fps))
                while regressed:
                    track.extend(regressed.popleft().result())
    seconds["features+regression"] = time.perf_counter() - start
    if track.n_frames == 0:
        raise InputError(video, "the video has no frames")
    _check_camera(cam, frame_size, Path(camera))
    if not fps:
        raise InputError(video, "the video's frame rate is unknown (an image folder?)")

    motion, filled, no_person, corrected = _poses(track, model, cam, 1.0 / fps, config, video)
    seconds["poses"] = time.perf_counter() - start - seconds["features+regression"]
    write_bvh(out, motion)
    seconds["total"] = time.perf_counter() - start
    seconds["cpu"] = _cpu_seconds() - cpu_start
    return ReconstructResult(out, motion.n_frames, fps, filled, no_person, corrected, seconds)


def _poses(track: _Track, model, camera: Camera, frame_time: float, config, video: Path):
    vectors = np.concatenate(track.vectors)
    boxes = np.concatenate(track.boxes)
    has_person = np.concatenate(track.has_person)
    n_markers = np.concatenate(track.n_markers)
    valid = has_person & (n_markers > 0) & np.all(np.isfinite(vectors), axis=1)
    valid &= np.all(boxes[:, 2:] > 0, axis=1)
    if not has_person.any():
        raise InputError(video, "no person in any frame (are the masks or features right?)")
    if not valid.any():
        raise InputError(video, "no frame has both a person and markers")
    good = np.flatnonzero(valid)
    encoder = model.encoder
    # The temporal prior over the valid frames (their times keep the gaps' lengths).
    columns = slice(None) if config.temporal.root else slice(3, None)
    regressed = smooth_vectors(vectors[good], good * frame_time, config.temporal.smooth_s, columns)
    motion = encoder.decode(regressed, camera, boxes[good], frame_time)
    corrected = 0
    if config.rigid.enabled:
        skeleton = motion.skeleton
        world_pos, world_rot = forward_kinematics(skeleton, motion.values)
        anchors = skin_anchors(skeleton, guess_unit_cm(skeleton), config.rigid)
        points = anchor_points(anchors, world_pos, world_rot)
        shifts, matched = rigid_shifts(
            points,
            [track.skin_xy[i] for i in good],
            [track.skin_area[i] for i in good],
            boxes[good],
            camera,
            config.rigid,
        )
        motion = Motion(
            skeleton, shift_body(skeleton, motion.values, world_rot, shifts), frame_time
        )
        corrected = int(np.count_nonzero(matched))
        if config.limbs.enabled:
            limbs = config.limbs
            blobs = [track.skin_xy[i] for i in good]
            parts = ("hand_l", "hand_r") + ("foot_l", "foot_r") * limbs.legs
            correct_limbs = reach_limbs if limbs.method == "reach" else swing_limbs
            swung, _ = correct_limbs(
                skeleton, motion.values, anchors, blobs, boxes[good], camera, limbs.gate,
                limbs.max_swing_deg, limbs.share, parts, shared_blobs=limbs.shared_blobs,
                world=(world_pos + shifts[:, None], world_rot),  # the shift moves every joint
            )  # fmt: skip
            if limbs.elbow_share > 0:
                swung, _ = swing_limbs(
                    skeleton, swung, anchors, blobs, boxes[good], camera, limbs.gate,
                    limbs.max_swing_deg, limbs.elbow_share, parts, about_middle=True,
                    shared_blobs=limbs.shared_blobs,
                )  # fmt: skip
            if limbs.smooth_s > 0:
                swung = smooth_joint_rotations(
                    skeleton, swung, limb_joints(skeleton, parts), good * frame_time,
                    limbs.smooth_s,
                )  # fmt: skip
            motion = Motion(skeleton, swung, frame_time)
    # Every frame takes its nearest valid frame's pose (valid frames their own).
    rank = np.searchsorted(good, nearest_valid(valid))
    values = motion.values[rank]
    filled = np.flatnonzero(~valid)
    no_person = np.flatnonzero(~has_person)
    return Motion(motion.skeleton, values, frame_time), filled, no_person, corrected
