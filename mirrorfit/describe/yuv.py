"""Decoded video frames kept in the codec's YUV 4:2:0, converted to RGB only where needed.

At 1440x1080 ffmpeg's own yuv420p -> rgb24 conversion costs about 40 % of its decoding time
and doubles the bytes piped per frame, while the features only look at the person's box. So
`describe` and `reconstruct` ask ffmpeg for yuv420p and convert the box (and the skin
search's margin) with OpenCV (`frame.cropped_frame_features`). OpenCV rounds where ffmpeg's
converter truncates: its values are higher by 0-2 levels (measured on a synth clip: mean
1.0, 1.5 and 0.6 in R, G and B); one level is taken off, which leaves a mean difference of
0.4 levels from ffmpeg's rgb24 frames (max 2).
"""

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mirrorfit.io.raw_video import open_raw, raw_frames
from mirrorfit.read_ahead import ReadAhead

ROUNDING_OFFSET = 1  # levels subtracted after OpenCV's conversion (see the module doc)


@dataclass
class YuvFrame:
    """One I420 frame: `data` is the (height * 3 / 2, width) uint8 buffer ffmpeg writes."""

    data: np.ndarray
    width: int
    height: int

    @classmethod
    def from_bytes(cls, raw: bytes, width: int, height: int) -> "YuvFrame":
        data = np.frombuffer(raw, dtype=np.uint8).reshape(height * 3 // 2, width)
        return cls(data, width, height)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, 3)

    def planes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Y (h, w), U and V (h/2, w/2) views."""
        w, h = self.width, self.height
        flat = self.data.reshape(-1)
        y = flat[: w * h].reshape(h, w)
        quarter = (w // 2) * (h // 2)
        u = flat[w * h : w * h + quarter].reshape(h // 2, w // 2)
        v = flat[w * h + quarter : w * h + 2 * quarter].reshape(h // 2, w // 2)
        return y, u, v

    def rgb(self, x0: int = 0, y0: int = 0, x1: int | None = None, y1: int | None = None):
        """(RGB (y1' - y0', x1' - x0', 3) uint8, (x0', y0')): the region widened to even
        bounds (chroma covers 2 x 2 pixels), clipped to the frame."""
        x1 = self.width if x1 is None else x1
        y1 = self.height if y1 is None else y1
        x0, y0 = max(0, x0) & ~1, max(0, y0) & ~1
        x1, y1 = min(self.width, x1 + (x1 & 1)), min(self.height, y1 + (y1 & 1))
        if x1 <= x0 or y1 <= y0:
            return np.zeros((0, 0, 3), np.uint8), (x0, y0)
        y, u, v = self.planes()
        w, h = x1 - x0, y1 - y0
        # The region's own I420 buffer: its Y rows, then its U and its V quarter planes.
        i420 = np.empty((h * 3 // 2, w), np.uint8)
        flat = i420.reshape(-1)
        quarter = (w // 2) * (h // 2)
        i420[:h] = y[y0:y1, x0:x1]
        chroma = (slice(y0 // 2, y1 // 2), slice(x0 // 2, x1 // 2))
        flat[w * h : w * h + quarter].reshape(h // 2, w // 2)[:] = u[chroma]
        flat[w * h + quarter :].reshape(h // 2, w // 2)[:] = v[chroma]
        rgb = cv2.cvtColor(i420, cv2.COLOR_YUV2RGB_I420)
        if ROUNDING_OFFSET:
            rgb = cv2.subtract(rgb, (ROUNDING_OFFSET,) * 3 + (0,))
        return rgb, (x0, y0)


class VideoFrames:
    """One pass over a video file with a single ffmpeg start: `fps` (None when unknown),
    `size`, and iteration over its frames, `YuvFrame`s (RGB arrays for odd frame sizes,
    which 4:2:0 cannot hold, or without `yuv`). `close()` stops ffmpeg early.

    With `read_ahead` > 0 a thread starts ffmpeg, waits for its header and reads up to that
    many frames ahead, so that the caller's start-up (loading a model, importing modules)
    overlaps ffmpeg's own and its first frames' decoding: otherwise ffmpeg blocks on a full
    pipe until the first frame is asked for. Errors then surface at the first use.
    """

    def __init__(self, path: str | Path, yuv: bool = True, read_ahead: int = 0):
        self.path = Path(path)
        self._want_yuv = yuv
        self._reader = None
        self._header = threading.Event()  # set once ffmpeg's header is read (or failed)
        self._error: BaseException | None = None
        self._ahead: ReadAhead | None = None
        if read_ahead > 0:
            self._ahead = ReadAhead(self._opened_frames(), read_ahead).__enter__()
            self._frames = iter(self._ahead)
        else:
            self._open()
            self._frames = self._decoded()

    def _opened_frames(self) -> Iterator[np.ndarray | YuvFrame]:
        """ffmpeg's start and its frames, all in the reading thread."""
        try:
            self._open()
        except BaseException as exc:
            self._error = exc
            raise
        finally:
            self._header.set()
        yield from self._decoded()

    def _open(self) -> None:
        yuv = self._want_yuv
        if yuv:
            self._reader, meta = open_raw(self.path, "yuv420p")
            if meta["size"][0] % 2 or meta["size"][1] % 2:
                self._reader.close()
                yuv = False
        if not yuv:
            self._reader, meta = open_raw(self.path)
        self.yuv = yuv
        self._fps = float(meta.get("fps") or 0.0) or None
        self._size = tuple(int(v) for v in meta["size"])
        self._header.set()

    def _wait_header(self) -> None:
        self._header.wait()
        if self._error is not None and not hasattr(self, "_size"):
            raise self._error

    @property
    def fps(self) -> float | None:
        self._wait_header()
        return self._fps

    @property
    def size(self) -> tuple[int, int]:
        self._wait_header()
        return self._size

    def _decoded(self) -> Iterator[np.ndarray | YuvFrame]:
        width, height = self.size
        for raw in raw_frames(self._reader, self.path):
            if self.yuv:
                yield YuvFrame.from_bytes(raw, width, height)
            else:
                yield np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)

    def __iter__(self) -> Iterator[np.ndarray | YuvFrame]:
        return self._frames

    def close(self) -> None:
        self._frames.close()
        if self._ahead is not None:
            self._ahead.__exit__(None, None, None)  # ends the thread, which closes ffmpeg
        elif self._reader is not None:
            self._reader.close()  # also when no frame was read (the generator never ran)
