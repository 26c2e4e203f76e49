"""`segment`: the person mask of every frame, by the learned tables and a graph cut per frame.

Three things run side by side: a thread decodes frames (ffmpeg itself is a process), the
main thread solves, and a small pool writes the PNGs. Queues are bounded, so memory does not
grow with the clip's length.

OpenCV, numpy and the segmenter are imported inside the functions that use them: `run`
starts the decoder's ffmpeg first, so that its start-up (0.2-0.3 s) overlaps theirs.
"""

import itertools
import queue
import re
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from mirrorfit.errors import InputError
from mirrorfit.io.raw_video import open_raw, raw_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.segment.config import SegmentConfig

_END = object()


@dataclass
class SegmentReport:
    out: Path
    frames: int
    seconds: float
    frames_per_second: float
    parts: dict = field(default_factory=dict)  # CPU seconds per frame of the solver's parts
    background_frames: int = 0  # frames whose coarse solve used the room's background image


_FRAMES = re.compile(r"^\s*(\d*)\s*:\s*(\d*)\s*$")


def frame_range(frames: str | None, n_frames: int, video: Path) -> tuple[int, int]:
    """The frames A:B (B excluded; either may be left out) of a clip of n_frames.

    The same syntax as synth's --frames (parsed here: synth's config module pulls in the
    body model, slow to import); a range outside the clip is an error.
    """
    m = _FRAMES.match(frames or ":")
    if not m:
        raise InputError(video, f"--frames must look like A:B (e.g. 0:300, 100:), got {frames!r}")
    start = int(m.group(1)) if m.group(1) else 0
    stop = int(m.group(2)) if m.group(2) else n_frames
    if stop <= start:
        raise InputError(video, f"--frames {frames}: the end must be after the start")
    if start >= n_frames or stop > n_frames:
        raise InputError(
            video, f"--frames {frames} is outside the video, which has {n_frames} frames"
        )
    return start, stop


def rgb_frames(video: Path):
    """RGB frames of a video file or frame folder. Files are decoded to I420 and converted by
    OpenCV (ffmpeg's own RGB conversion is slower and moves twice the bytes through its pipe;
    the two differ by at most 3 levels); train-seg reads its frames the same way.

    The file's ffmpeg starts at the first next(), before OpenCV and numpy are imported."""
    if not video.is_file():  # a frame folder, or nothing: read_frames says which
        from mirrorfit.io.video import read_frames

        yield from read_frames(video)
        return
    # io.video.read_frames' file branch, on io.raw_video directly (io.video imports OpenCV).
    reader, meta = open_raw(video, "yuv420p")
    import cv2
    import numpy as np

    width, height = meta["size"]
    if width % 2 or height % 2:  # odd frame sizes have no I420
        reader.close()
        from mirrorfit.io.video import read_frames

        yield from read_frames(video)
        return
    for raw in raw_frames(reader, video):
        i420 = np.frombuffer(raw, dtype=np.uint8).reshape(height * 3 // 2, width)
        yield cv2.cvtColor(i420, cv2.COLOR_YUV2RGB_I420)


class _Decoder(threading.Thread):
    """Decodes frames start..stop-1 (stop None: to the end, until told) into a bounded queue,
    each as its Pyramid at the segmenter's scales, made here beside the solver."""

    def __init__(self, video: Path, start: int, stop: int | None, depth: int, scales):
        super().__init__(daemon=True)
        self.video, self.start_index, self.stop_index = video, start, stop
        self.scales = scales
        self.frames: queue.Queue = queue.Queue(maxsize=depth)
        self.cancelled = threading.Event()

    def run(self) -> None:
        try:
            frames = rgb_frames(self.video)
            first = next(frames, None)  # ffmpeg starts, beside the caller's imports
            from mirrorfit.segment.features import Pyramid

            if first is None:
                self._put(_END)
                return
            for index, frame in enumerate(itertools.chain([first], frames)):
                stop = self.stop_index
                if self.cancelled.is_set() or (stop is not None and index >= stop):
                    break
                if index >= self.start_index:
                    self._put((index, Pyramid(frame, self.scales)))
            self._put(_END)
        except BaseException as exc:  # handed to the solver's thread
            self._put(exc)

    def _put(self, item) -> None:
        while not self.cancelled.is_set():
            try:
                self.frames.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def __iter__(self):
        while True:
            item = self.frames.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item


def _write_finished(folder: Path, index: int, finish) -> None:
    import cv2

    from mirrorfit.io.masks import write_mask

    # 0/1 -> 0/255 by OpenCV (write_mask's numpy where costs 1.5 ms a frame at 1440x1080)
    write_mask(folder, index, cv2.multiply(finish(), 255))


def _count_frames(video: Path) -> tuple[int, tuple[int, int] | None]:
    """The frame count of a video file (its packets, counted without decoding; the decoder
    tells the size) or of a frame folder (with its size)."""
    from mirrorfit.io.video import count_frames, probe_video

    if video.is_dir():
        info = probe_video(video)
        return info.n_frames, info.size
    return count_frames(video), None


def _range(frames: str | None, count, video: Path) -> tuple[int, int]:
    """--frames as (start, stop) once the frame count (a future) is in."""
    n_video, _ = count.result()
    return frame_range(frames, n_video, video)


def _first_frame(frames: str | None) -> int:
    """The A of --frames A:B, before the video's length is known (0 where it cannot tell;
    frame_range checks the whole option once the probe has counted the frames)."""
    m = _FRAMES.match(frames or ":")
    return int(m.group(1)) if m and m.group(1) else 0


def run(
    video: str | Path,
    model_path: str | Path,
    out: str | Path,
    config: SegmentConfig | None = None,
    frames: str | None = None,
    progress: Progress = no_progress,
) -> SegmentReport:
    config = config or SegmentConfig()
    config.validate()
    video, model_path = Path(video), Path(model_path)
    # The decoder starts first, and the frame count beside it: their two ffmpegs open the
    # video while this thread reads the model and builds the segmenter (the start-up is
    # 0.2-0.3 s shorter).
    first_index = _first_frame(frames)
    decoder = _Decoder(video, first_index, None, config.queue_frames, config.scales)
    decoder.start()
    # Imported while the decoder's ffmpeg starts.
    from mirrorfit.io.atomic import atomic_dir
    from mirrorfit.segment.model import load_model
    from mirrorfit.segment.segmenter import Segmenter
    from mirrorfit.threads import library_threads

    counter = ThreadPoolExecutor(1)
    count = counter.submit(_count_frames, video)
    counter.shutdown(wait=False)
    done = 0
    segmenter = None
    try:
        model = load_model(model_path)
        missing = [s for s in config.scales if s not in model.tables]
        if missing:
            raise InputError(
                model_path,
                f"the model has no tables at scale 1/{missing[0]} "
                f"(it has {', '.join(f'1/{s}' for s in sorted(model.tables))})",
            )
        segmenter = Segmenter(model.tables, model.config, config, model.backgrounds)
        frames_in = iter(decoder)
        first = next(frames_in, None)
        # The count checks --frames after the first frame's cut (it is not on the start-up's
        # path), or now where the video has no frame A.
        start, stop = (first_index, None) if first is not None else _range(frames, count, video)
        if first is None:
            raise InputError(video, "the video has no frames")
        size = (first[1].frame.shape[1], first[1].frame.shape[0])
        if size != tuple(model.frame_size):
            raise InputError(
                video,
                f"frames are {size[0]}x{size[1]}, the model {model_path} was trained on "
                f"{model.frame_size[0]}x{model.frame_size[1]}",
            )
        t0 = time.perf_counter()  # frames/s from here: the start-up is the command's
        thread0, process0 = time.thread_time(), time.process_time()
        with (
            library_threads(opencv=config.opencv_threads or None),
            atomic_dir(out) as tmp,
            ThreadPoolExecutor(config.writer_threads) as writers,
        ):
            pending = []
            wait = write_wait = 0.0
            while stop is None or done < stop - start:
                t = time.perf_counter()
                item = first if done == 0 else next(frames_in, None)
                wait += time.perf_counter() - t
                if item is None and stop is None:
                    start, stop = _range(frames, count, video)
                if item is None:
                    raise InputError(
                        video,
                        f"--frames {frames or ':'}: the video ended after {start + done} frames",
                    )
                index, pyramid = item
                finish = segmenter.cut(pyramid)  # the writer finishes the mask
                pending.append(writers.submit(_write_finished, tmp, index, finish))
                if len(pending) > 2 * config.writer_threads:
                    t = time.perf_counter()
                    pending.pop(0).result()
                    write_wait += time.perf_counter() - t
                done += 1
                if stop is None:
                    start, stop = _range(frames, count, video)
                    decoder.stop_index = stop
                progress(done, stop - start, "segment")
            for job in pending:
                job.result()
    finally:
        decoder.cancelled.set()
        decoder.join()
    seconds = time.perf_counter() - t0
    thread_cpu, process_cpu = time.thread_time() - thread0, time.process_time() - process0
    parts = {k: v / max(done, 1) for k, v in segmenter.seconds.items()}
    for scale, named in segmenter.parts.items():
        for k, v in named.items():
            parts[f"{k}@1/{scale}"] = v / max(done, 1)
    # CPU per frame of the solver's thread (all it does) and of this process's threads
    # (solver, decoder's reading and conversion, PNG writers; ffmpeg is a process of its own).
    parts["solver_thread_cpu"] = thread_cpu / max(done, 1)
    parts["process_cpu"] = process_cpu / max(done, 1)
    parts["decode_wait"] = wait / max(done, 1)
    parts["write_wait"] = write_wait / max(done, 1)
    fps = done / seconds if seconds > 0 else 0.0
    return SegmentReport(Path(out), done, seconds, fps, parts, segmenter.background_used)
