"""`describe`: a video and its person masks -> features.npz (markers, box, HOG, contour)."""

import time
from dataclasses import dataclass, field
from pathlib import Path

from mirrorfit.config import load_config, to_dict
from mirrorfit.describe.config import DescribeConfig
from mirrorfit.describe.frame import cropped_frame_features
from mirrorfit.describe.skin import SkinClassifier
from mirrorfit.describe.stream import read_masks_ahead
from mirrorfit.describe.yuv import VideoFrames
from mirrorfit.errors import InputError
from mirrorfit.io.features import FeatureWriter
from mirrorfit.io.masks import mask_indices
from mirrorfit.io.video import read_frames, video_fps
from mirrorfit.progress import Progress, no_progress

DEFAULT_FPS = 25.0  # for a folder of images, which has no frame rate of its own


@dataclass
class DescribeReport:
    out: Path
    n_frames: int
    first_frame: int
    no_person: list[int] = field(default_factory=list)  # video frame numbers
    n_markers: int = 0
    seconds: float = 0.0

    @property
    def frames_per_second(self) -> float:
        return self.n_frames / self.seconds if self.seconds > 0 else 0.0


def load_describe_config(
    path: str | Path | None = None, overrides: dict | None = None
) -> DescribeConfig:
    """Defaults, then the file's [describe] table (or top-level keys), then the overrides."""
    config = load_config(DescribeConfig, path, overrides, "describe")
    config.validate()
    return config


def _check_masks(masks: Path, start: int, stop: int | None) -> list[int]:
    indices = mask_indices(masks)
    if not indices:
        raise InputError(masks, "no masks (NNNNNN.png) in this folder")
    present = set(indices)
    wanted = range(start, stop) if stop is not None else range(0, indices[-1] + 1)
    missing = [i for i in wanted if i not in present]
    if missing:
        raise InputError(masks, f"no mask for frame {missing[0]} ({len(missing)} missing)")
    return indices


def run(
    video: str | Path,
    masks: str | Path,
    out: str | Path,
    config: DescribeConfig | None = None,
    frames: tuple[int, int | None] = (0, None),
    skin: SkinClassifier | None = None,
    progress: Progress = no_progress,
) -> DescribeReport:
    """Describe video frames [start, stop) (stop None: every frame) and write features.npz.

    Without a frame range the masks must number exactly the video's frames. With a skin
    classifier the skin blobs are stored too.
    """
    config = config or DescribeConfig()
    config.validate()
    video, masks, out = Path(video), Path(masks), Path(out)
    start, stop = frames
    indices = _check_masks(masks, start, stop)
    n_masks = len(indices)
    fps = video_fps(video) or DEFAULT_FPS
    total = (stop - start) if stop is not None else n_masks - start
    if total <= 0:
        raise InputError(masks, f"{n_masks} masks, none from frame {start} on")
    clock = time.perf_counter()
    # Frames as ffmpeg decodes them (yuv420p), converted to RGB in the person's box alone:
    # the same pixels as `reconstruct --masks` looks at.
    source = VideoFrames(video) if video.is_file() else read_frames(video)
    mask_stream = read_masks_ahead(masks, range(start, start + total), config.mask_threads)
    writer = FeatureWriter(out, with_skin=skin is not None)
    no_person = []
    frame_size = None
    n_video = 0
    try:
        for index, frame in enumerate(source):
            n_video = index + 1
            if index < start:
                continue
            if index >= start + total:
                if stop is not None:
                    break
                raise InputError(masks, f"{n_masks} masks, but the video has more frames ({video})")
            mask = next(mask_stream)
            if mask.shape != frame.shape[:2]:
                raise InputError(
                    masks,
                    f"mask of frame {index} is {mask.shape[1]}x{mask.shape[0]}, "
                    f"the video is {frame.shape[1]}x{frame.shape[0]}",
                )
            frame_size = (frame.shape[1], frame.shape[0])
            features = cropped_frame_features(frame, mask, config, skin)
            if not features.has_person:
                no_person.append(index)
            writer.add(features)
            progress(len(writer), total, "describe")
        n_done = len(writer)
        if n_done < total:
            if stop is not None:
                raise InputError(
                    video, f"the video has {n_video} frames, fewer than --frames {start}:{stop}"
                )
            raise InputError(
                masks, f"{n_masks} masks, but the video has {n_video} frames ({video})"
            )
        if len(no_person) == n_done:
            raise InputError(masks, f"no person in any of the {n_done} frames' masks")
        config_dict = to_dict(config)
        config_dict["frames"] = [start, start + total]
        written = writer.write(frame_size, fps, config_dict)
    finally:
        mask_stream.close()
        source.close()
        writer.close()
    return DescribeReport(
        out=out,
        n_frames=n_done,
        first_frame=start,
        no_person=no_person,
        n_markers=len(written.marker_class),
        seconds=time.perf_counter() - clock,
    )
