"""`train-seg`: learn the segmentation lookup tables from a video and a folder of masks."""

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mirrorfit import __version__
from mirrorfit.config import to_dict
from mirrorfit.errors import InputError
from mirrorfit.io.masks import mask_indices, mask_name
from mirrorfit.io.video import count_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.segment.config import TablesConfig
from mirrorfit.segment.model import save_model
from mirrorfit.segment.tables import SegmentationTables
from mirrorfit.stages.segment import frame_range, rgb_frames

MIN_SUCCESSIVE = 3  # T needs a frame and its two predecessors


@dataclass
class TrainSegReport:
    out: Path
    masked_frames: int
    first: int
    last: int
    seconds: float


def read_training_mask(path: Path, size: tuple[int, int]) -> np.ndarray:
    """A user's mask: a single-channel 8-bit PNG of the frame size with some person pixels."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(path, "not a readable PNG mask")
    if image.ndim != 2 or image.dtype != np.uint8:
        channels = 1 if image.ndim == 2 else image.shape[2]
        raise InputError(
            path,
            f"a mask must be a single-channel 8-bit PNG, this one has {channels} channel(s) "
            f"of {image.dtype}",
        )
    if (image.shape[1], image.shape[0]) != size:
        raise InputError(
            path, f"mask is {image.shape[1]}x{image.shape[0]}, the video's frames are "
            f"{size[0]}x{size[1]}"
        )  # fmt: skip
    if not (image > 127).any():
        raise InputError(path, "the mask is empty (no person pixel)")
    return image


def longest_run(indices: list[int]) -> tuple[int, int]:
    """(start, length) of the longest run of successive integers in sorted `indices`."""
    best = (indices[0], 1) if indices else (0, 0)
    start = prev = None
    for i in indices:
        if prev is None or i != prev + 1:
            start = i
        if i - start + 1 > best[1]:
            best = (start, i - start + 1)
        prev = i
    return best


def run(
    video: str | Path,
    masks: str | Path,
    out: str | Path,
    config: TablesConfig | None = None,
    frames: str | None = None,
    progress: Progress = no_progress,
) -> TrainSegReport:
    config = config or TablesConfig()
    config.validate()
    video, masks = Path(video), Path(masks)
    t0 = time.perf_counter()
    n_video = count_frames(video)
    start, stop = frame_range(frames, n_video, video)
    indices = [i for i in mask_indices(masks) if start <= i < stop]
    run_start, run_length = longest_run(indices)
    if run_length < MIN_SUCCESSIVE:
        where = f" in frames {start}:{stop}" if frames else ""
        raise InputError(
            masks,
            f"needs at least {MIN_SUCCESSIVE} successive masked frames{where}, "
            f"the longest run is {run_length}",
        )
    wanted = set(indices)
    last = indices[-1]
    size: list[tuple[int, int]] = []

    def frame_stream():
        for index, frame in enumerate(rgb_frames(video)):
            if index > last:
                return
            if index == 0:
                size.append((frame.shape[1], frame.shape[0]))
            if index >= start:
                yield frame
            if index + 1 - start > 0:
                progress(index + 1 - start, last + 1 - start, "train-seg")

    def mask_stream():
        for index in range(start, last + 1):
            yield read_training_mask(masks / mask_name(index), size[0]) if index in wanted else None

    fitted = SegmentationTables.from_config(config).fit(frame_stream(), mask_stream())
    record = {
        "mirrorfit_version": __version__,
        "video": str(video),
        "masks": str(masks),
        "masked_frames": sorted(wanted),
        "train_seg": to_dict(config),
    }
    save_model(out, fitted, record)
    return TrainSegReport(Path(out), len(wanted), indices[0], last, time.perf_counter() - t0)
