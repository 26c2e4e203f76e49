"""`train-rvm`: descriptors of training clips -> RVM -> rvm.npz (paper 3.1.2-3.2).

Each clip is a triple (features.npz, its true pose BVH, its camera); frames without a
person are left out. The pose vectors are encoded through each clip's own camera, so clips
filmed from different directions train one model. With a video and a skin-mask folder per
clip, a skin classifier (Jones & Rehg) is trained too and stored beside the regressor.
"""

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit.config import to_dict
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.camera import Camera, read_camera
from mirrorfit.io.features import FeatureSet, read_features
from mirrorfit.io.masks import mask_name, read_mask
from mirrorfit.io.rvm_model import save_pose_model
from mirrorfit.io.video import read_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.rvm.config import TrainRVMConfig
from mirrorfit.rvm.model import PoseModel, make_descriptor, make_regressor, output_scale
from mirrorfit.skeleton.model import Motion
from mirrorfit.skeleton.pose_vector import PoseEncoder


@dataclass
class Clip:
    features: Path
    pose: Path
    camera: Path
    video: Path | None = None  # with skin_masks: train the skin classifier
    skin_masks: Path | None = None


@dataclass
class TrainRVMResult:
    out: Path
    n_frames: int  # frames of all clips
    n_trained: int  # frames with a person, used for training
    n_features: int  # descriptor length
    n_basis: int  # candidate basis functions (S, after merging duplicates)
    n_relevant: int  # basis functions the RVM kept
    converged: bool
    skin: bool  # a skin classifier was trained
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class _Loaded:
    features: FeatureSet
    motion: Motion
    camera: Camera


def _load(clip: Clip) -> _Loaded:
    features = read_features(clip.features)
    motion = read_bvh(clip.pose)
    camera = read_camera(clip.camera)
    if motion.n_frames != features.n_frames:
        raise InputError(
            clip.pose,
            f"has {motion.n_frames} frames but {clip.features} has {features.n_frames}: "
            "the pose must give one frame per video frame",
        )
    if tuple(camera.image_size) != tuple(features.frame_size):
        raise InputError(
            clip.camera,
            "is for {}x{} images but {} comes from {}x{} video".format(
                *camera.image_size, clip.features, *features.frame_size
            ),
        )
    return _Loaded(features, motion, camera)


def concat_features(sets: list[FeatureSet]) -> FeatureSet:
    """One FeatureSet of several clips' frames, in order (same frame size)."""
    sizes = {tuple(s.frame_size) for s in sets}
    if len(sizes) > 1:
        raise ConfigError(f"the training clips differ in frame size: {sorted(sizes)}")

    def cat(name):
        return np.concatenate([getattr(s, name) for s in sets])

    def offsets(name, rows):
        shift = np.cumsum([0] + [len(getattr(s, rows)) for s in sets[:-1]])
        parts = [getattr(s, name)[:-1] + k for s, k in zip(sets, shift, strict=True)]
        return np.concatenate(parts + [[sum(len(getattr(s, rows)) for s in sets)]]).astype(np.int64)

    return FeatureSet(
        frame_size=sets[0].frame_size,
        fps=sets[0].fps,
        has_person=cat("has_person"),
        box=cat("box"),
        marker_xy=cat("marker_xy"),
        marker_class=cat("marker_class"),
        marker_area=cat("marker_area"),
        marker_offsets=offsets("marker_offsets", "marker_xy"),
        hog=cat("hog"),
        contour_xy=cat("contour_xy"),
        contour_offsets=offsets("contour_offsets", "contour_xy"),
        config=sets[0].config,
    )


def _usable(features: FeatureSet) -> np.ndarray:
    return features.has_person & np.all(features.box[:, 2:] > 0, axis=1)


def run(
    clips: list[Clip], out: str | Path, config: TrainRVMConfig, progress: Progress = no_progress
) -> TrainRVMResult:
    if not clips:
        raise ConfigError("train-rvm needs at least one --features/--pose/--camera triple")
    seconds: dict[str, float] = {}
    start = t0 = time.perf_counter()
    loaded = []
    for i, clip in enumerate(clips):
        loaded.append(_load(clip))
        progress(i + 1, len(clips), "reading")
    skeleton = loaded[0].motion.skeleton
    for clip, item in zip(clips, loaded, strict=True):
        sk = item.motion.skeleton
        if sk.names != skeleton.names or sk.channels != skeleton.channels:
            raise InputError(clip.pose, f"has another skeleton than {clips[0].pose}")
    usable = [_usable(item.features) for item in loaded]
    if not any(u.any() for u in usable):
        raise InputError(clips[0].features, "no training frame shows a person")
    seconds["read"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    training_values = np.concatenate(
        [item.motion.values[u] for item, u in zip(loaded, usable, strict=True)]
    )
    encoder = PoseEncoder(root=config.pose_root or None, camera_relative=config.camera_relative)
    encoder.fit(Motion(skeleton, training_values, loaded[0].motion.frame_time))
    targets = np.concatenate(
        [
            encoder.encode(
                Motion(skeleton, item.motion.values[u], item.motion.frame_time),
                item.camera,
                item.features.box[u],
            )
            for item, u in zip(loaded, usable, strict=True)
        ]
    )
    seconds["encode"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    features = concat_features([item.features for item in loaded])
    usable_all = np.concatenate(usable)
    features.has_person = features.has_person & usable_all
    describe_config = loaded[0].features.config
    del loaded
    descriptor = make_descriptor(config)
    try:
        descriptor.fit(features)
    except ValueError as exc:
        raise InputError(clips[0].features, str(exc)) from None
    descriptors = descriptor.transform(features, progress)[usable_all]
    del features
    seconds["descriptor"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    progress(0, None, "training the RVM")
    scale = output_scale(config, targets.shape[1])
    regressor = make_regressor(config).fit(descriptors, targets, scale, descriptor.part_sizes)
    seconds["regressor"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    skin = _train_skin(clips, usable, config, progress)
    if skin is not None:
        seconds["skin"] = time.perf_counter() - t0

    model = PoseModel(descriptor, regressor, encoder, skin, describe_config)
    save_pose_model(out, model, to_dict(config))
    seconds["total"] = time.perf_counter() - start
    return TrainRVMResult(
        out=Path(out),
        n_frames=int(sum(len(u) for u in usable)),
        n_trained=int(len(targets)),
        n_features=descriptor.n_features_,
        # Candidates: S basis frames, times 1 + the parts with part_kernel "parts".
        n_basis=int(len(regressor.basis_) * len(regressor.block_widths_)),
        n_relevant=regressor.n_relevant_,
        converged=regressor.converged_,
        skin=skin is not None,
        seconds=seconds,
    )


def _train_skin(clips: list[Clip], usable: list[np.ndarray], config: TrainRVMConfig, progress):
    """A SkinClassifier from pixels sampled in the clips that have a video and skin masks."""
    with_skin = [(c, u) for c, u in zip(clips, usable, strict=True) if c.video is not None]
    if not with_skin:
        return None
    try:
        from mirrorfit.describe.skin import SkinClassifier, sample_skin_pixels
    except ImportError:
        raise ConfigError(
            "--video/--skin-masks need the skin classifier (mirrorfit.describe.skin), "
            "which this installation lacks"
        ) from None

    rng = np.random.default_rng(config.seed)
    rgb_parts, label_parts = [], []
    for n, (clip, ok) in enumerate(with_skin):
        features = read_features(clip.features)  # the boxes bound where pixels are drawn
        n_video = 0
        for index, frame in enumerate(read_frames(clip.video)):
            n_video += 1
            if index >= len(ok) or not ok[index] or index % config.skin.frame_step:
                continue
            mask_path = Path(clip.skin_masks) / mask_name(index)
            if not mask_path.exists():
                raise InputError(mask_path, "no such skin mask (one per sampled frame)")
            skin_mask = read_mask(mask_path)
            if skin_mask.shape != frame.shape[:2]:
                raise InputError(mask_path, "skin mask and video frame differ in size")
            person = np.zeros(frame.shape[:2], np.uint8)
            x0, y0, w, h = (int(round(v)) for v in features.box[index])
            person[max(0, y0) : y0 + h, max(0, x0) : x0 + w] = 255
            rgb, is_skin = sample_skin_pixels(
                frame, skin_mask, person, rng, config.skin.pixels_per_frame
            )
            rgb_parts.append(rgb)
            label_parts.append(is_skin)
        if n_video != len(ok):
            raise InputError(clip.video, f"has {n_video} frames but the features {len(ok)}")
        progress(n + 1, len(with_skin), "sampling skin")
    rgb = np.concatenate(rgb_parts) if rgb_parts else np.zeros((0, 3), np.uint8)
    labels = np.concatenate(label_parts) if label_parts else np.zeros(0, bool)
    if not labels.any() or labels.all():
        raise InputError(with_skin[0][0].skin_masks, "the skin masks give no skin (or only skin)")
    return SkinClassifier(bins=config.skin.bins).fit(rgb, labels)
