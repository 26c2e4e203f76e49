"""Video files: H.264 (yuv420p, browser-playable) out, video files or image folders in.

Frames are streamed one at a time; ffmpeg (shipped by imageio-ffmpeg) runs as its own process,
so encoding overlaps with whatever produces the frames.

Frames are RGB (H, W, 3) uint8 by default. With pix_fmt "yuv420p" they are planar I420
(H * 3 / 2, W) uint8 (Y, then U and V at half resolution; BT.601 limited range, as ffmpeg's
and OpenCV's conversions): a stage that only changes part of each frame (composite) then
skips two full-frame colour conversions and moves half the bytes through the pipes.
"""

import os
import re
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np

from mirrorfit.errors import InputError, OutputError
from mirrorfit.io.raw_video import open_raw, raw_frames

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".m4v")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
PIX_FMTS = ("rgb24", "yuv420p")


def frame_shape(size: tuple[int, int], pix_fmt: str = "rgb24") -> tuple[int, ...]:
    """The array shape of one frame of `size` (width, height) in `pix_fmt`."""
    width, height = size
    return (height, width, 3) if pix_fmt == "rgb24" else (height * 3 // 2, width)


class VideoWriter:
    """Write RGB frames (H, W, 3) uint8 to an H.264 file, atomically.

    The file is encoded under a temporary name beside `path` and renamed when the `with`
    block ends without an error; on an error the partial file is removed.
    """

    def __init__(
        self,
        path: str | Path,
        fps: float,
        size: tuple[int, int],
        crf: int = 20,
        preset: str = "veryfast",
        threads: int = 0,
        pix_fmt_in: str = "rgb24",
    ):
        if pix_fmt_in not in PIX_FMTS:
            raise ValueError(f"pix_fmt_in must be one of {PIX_FMTS}, got {pix_fmt_in!r}")
        self.pix_fmt_in = pix_fmt_in
        self.path = Path(path)
        self.fps = float(fps)
        self.size = (int(size[0]), int(size[1]))
        if self.size[0] % 2 or self.size[1] % 2:
            raise ValueError(f"H.264 yuv420p needs an even frame size, got {self.size}")
        self.crf = int(crf)
        self.preset = preset
        self.threads = int(threads)
        self.frames_written = 0
        self._gen = None
        self._tmp: Path | None = None

    def __enter__(self) -> "VideoWriter":
        parent = self.path.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(
                prefix=f".{self.path.stem}.", suffix=f".partial{self.path.suffix}", dir=parent
            )
        except OSError as exc:
            raise OutputError(f"cannot write in {parent}: {exc.strerror or exc}") from exc
        os.close(fd)
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # ffmpeg keeps mkstemp's private mode otherwise
        self._tmp = Path(tmp)
        output_params = ["-preset", self.preset, "-crf", str(self.crf), "-movflags", "+faststart"]
        if self.threads:
            output_params += ["-threads", str(self.threads)]
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp),
            self.size,
            pix_fmt_in=self.pix_fmt_in,
            pix_fmt_out="yuv420p",
            fps=self.fps,
            quality=None,
            codec="libx264",
            macro_block_size=1,
            ffmpeg_log_level="error",
            output_params=output_params,
        )
        self._gen.send(None)
        return self

    def write(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        shape = frame_shape(self.size, self.pix_fmt_in)
        if frame.shape != shape or frame.dtype != np.uint8:
            raise ValueError(f"frame must be {shape} uint8, got {frame.shape} {frame.dtype}")
        try:
            self._gen.send(np.ascontiguousarray(frame))
        except OSError as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise OutputError(f"ffmpeg stopped while writing {self.path}: {reason}") from exc
        self.frames_written += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        gen, self._gen = self._gen, None
        tmp, self._tmp = self._tmp, None
        try:
            if gen is not None:
                gen.close()  # waits for ffmpeg to finish the file
            if exc_type is None:
                if self.frames_written == 0:
                    raise OutputError(f"no frames to write to {self.path}")
                if not tmp.exists() or tmp.stat().st_size == 0:
                    raise OutputError(f"ffmpeg failed to write {self.path}")
                os.replace(tmp, self.path)
        finally:
            if tmp is not None and tmp.exists():
                tmp.unlink()


def _image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def read_frames(source: str | Path, pix_fmt: str = "rgb24") -> Iterator[np.ndarray]:
    """Yield the frames of a video file or a folder of PNG/JPEG images.

    RGB (H, W, 3) uint8, or I420 (H * 3 / 2, W) uint8 with pix_fmt "yuv420p" (even sizes).
    """
    if pix_fmt not in PIX_FMTS:
        raise ValueError(f"pix_fmt must be one of {PIX_FMTS}, got {pix_fmt!r}")
    source = Path(source)
    if source.is_dir():
        files = _image_files(source)
        if not files:
            raise InputError(source, "no PNG or JPEG frames in this folder")
        for path in files:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise InputError(path, "not a readable image")
            if pix_fmt == "rgb24":
                yield cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
            elif image.shape[0] % 2 or image.shape[1] % 2:
                raise InputError(path, "yuv420p frames need an even width and height")
            else:
                yield cv2.cvtColor(image, cv2.COLOR_BGR2YUV_I420)
        return
    if not source.is_file():
        raise InputError(source, "no such video file or frame folder")
    reader, meta = open_raw(source, pix_fmt)
    shape = frame_shape(meta["size"], pix_fmt)
    if pix_fmt == "yuv420p" and (meta["size"][0] % 2 or meta["size"][1] % 2):
        reader.close()
        raise InputError(source, "yuv420p frames need an even width and height")
    for raw in raw_frames(reader, source):
        yield np.frombuffer(raw, dtype=np.uint8).reshape(shape)


def video_fps(source: str | Path) -> float | None:
    """Frames per second of a video file (None for image folders)."""
    source = Path(source)
    if source.is_dir():
        return None
    reader, meta = open_raw(source)
    reader.close()
    return float(meta.get("fps") or 0.0) or None


_FRAME_COUNT = re.compile(rb"frame=\s*(\d+)")


def count_frames(source: str | Path) -> int:
    """The number of frames of a video file, by counting its video packets (ffmpeg's stream
    copy: nothing is decoded, so it takes milliseconds where imageio-ffmpeg's count, which
    decodes every frame, costs a whole decoding pass), or of a folder of images."""
    source = Path(source)
    if source.is_dir():
        n_images = len(_image_files(source))
        if not n_images:
            raise InputError(source, "no PNG or JPEG frames in this folder")
        return n_images
    if not source.is_file():
        raise InputError(source, "no such video file or frame folder")
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-i", str(source), "-map", "0:v:0"]
    cmd += ["-c", "copy", "-f", "null", "-"]
    result = subprocess.run(cmd, capture_output=True)
    counts = _FRAME_COUNT.findall(result.stderr)
    if result.returncode != 0 or not counts:
        lines = result.stderr.decode(errors="replace").strip().splitlines()
        reason = lines[-1] if lines else "ffmpeg failed"
        raise InputError(source, f"not a readable video ({reason})")
    n_frames = int(counts[-1])
    if n_frames < 1:
        raise InputError(source, "the video has no frames")
    return n_frames


@dataclass
class VideoInfo:
    n_frames: int
    size: tuple[int, int]  # width, height
    fps: float | None  # None for a folder of images


def probe_video(source: str | Path) -> VideoInfo:
    """Frame count, size and rate of a video file or an image folder, without decoding it."""
    source = Path(source)
    if source.is_dir():
        files = _image_files(source)
        if not files:
            raise InputError(source, "no PNG or JPEG frames in this folder")
        first = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise InputError(files[0], "not a readable image")
        return VideoInfo(len(files), (first.shape[1], first.shape[0]), None)
    if not source.is_file():
        raise InputError(source, "no such video file or frame folder")
    reader, meta = open_raw(source)
    reader.close()
    n_frames = count_frames(source)
    return VideoInfo(int(n_frames), tuple(int(v) for v in meta["size"]), meta.get("fps") or None)
