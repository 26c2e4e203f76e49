"""Decoded video frames kept in the codec's YUV 4:2:0, converted to RGB only where needed.

At 1440x1080 ffmpeg's own yuv420p -> rgb24 conversion costs about 40 % of its decoding time
and doubles the bytes piped per frame, while the features only look at the person's box. So
`describe` and `reconstruct` ask ffmpeg for yuv420p and convert the box (and the skin
search's margin) with OpenCV (`frame.cropped_frame_features`). OpenCV rounds where ffmpeg's
converter truncates: its values are higher by 0-2 levels (measured on a synth clip: mean
1.0, 1.5 and 0.6 in R, G and B); one level is taken off, which leaves a mean difference of
0.4 levels from ffmpeg's rgb24 frames (max 2).
"""

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np

from mirrorfit.errors import InputError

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
    which 4:2:0 cannot hold, or without `yuv`). `close()` stops ffmpeg early."""

    def __init__(self, path: str | Path, yuv: bool = True):
        self.path = Path(path)
        try:
            meta = None
            if yuv:
                self._reader = imageio_ffmpeg.read_frames(
                    str(self.path), pix_fmt="yuv420p", bits_per_pixel=12
                )
                meta = next(self._reader)
                if meta["size"][0] % 2 or meta["size"][1] % 2:
                    self._reader.close()
                    yuv = False
            if not yuv:
                self._reader = imageio_ffmpeg.read_frames(str(self.path))
                meta = next(self._reader)
        except (OSError, RuntimeError, StopIteration) as exc:
            text = str(exc).strip().splitlines()
            problem = text[0] if text else exc
            raise InputError(self.path, f"not a readable video ({problem})") from None
        self.yuv = yuv
        self.fps = float(meta.get("fps") or 0.0) or None
        self.size = tuple(int(v) for v in meta["size"])
        self._frames = self._decoded()

    def _decoded(self) -> Iterator[np.ndarray | YuvFrame]:
        width, height = self.size
        try:
            for raw in self._reader:
                if self.yuv:
                    yield YuvFrame.from_bytes(raw, width, height)
                else:
                    yield np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)
        except (OSError, RuntimeError) as exc:
            raise InputError(self.path, f"video ended with an error ({exc})") from None
        finally:
            self._reader.close()

    def __iter__(self) -> Iterator[np.ndarray | YuvFrame]:
        return self._frames

    def close(self) -> None:
        self._frames.close()
        self._reader.close()  # also when no frame was read (the generator above never ran)
