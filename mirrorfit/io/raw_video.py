"""ffmpeg's raw frames of a video file, through imageio-ffmpeg, with the errors a user reads.

Only imageio-ffmpeg is imported here (not OpenCV or numpy), so a stage can start ffmpeg
before its heavy imports and let the two overlap (segment, reconstruct).
"""

from collections.abc import Iterator
from pathlib import Path

import imageio_ffmpeg

from mirrorfit.errors import InputError

BITS_PER_PIXEL = {"rgb24": 24, "yuv420p": 12}


def open_raw(path: str | Path, pix_fmt: str = "rgb24") -> tuple[Iterator[bytes], dict]:
    """ffmpeg started on the file: its raw frame reader and the header (size, fps)."""
    try:
        reader = imageio_ffmpeg.read_frames(
            str(path), pix_fmt=pix_fmt, bits_per_pixel=BITS_PER_PIXEL[pix_fmt]
        )
        meta = next(reader)
    except (OSError, RuntimeError, StopIteration) as exc:
        text = str(exc).strip().splitlines()
        raise InputError(path, f"not a readable video ({text[0] if text else exc})") from None
    return reader, meta


def raw_frames(reader: Iterator[bytes], path: str | Path) -> Iterator[bytes]:
    """The reader's frames; ffmpeg is stopped at the end, early or not."""
    try:
        yield from reader
    except (OSError, RuntimeError) as exc:
        raise InputError(path, f"video ended with an error ({exc})") from None
    finally:
        reader.close()
