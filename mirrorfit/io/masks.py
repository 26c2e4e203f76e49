"""Mask folders: one 8-bit PNG per frame, `000000.png` = frame 0, 255 = person, 0 = background.

A folder may hold masks for only some frames.
"""

import re
from pathlib import Path

import cv2
import numpy as np

from mirrorfit.errors import InputError, OutputError

# Binary masks compress well with run-length coding alone; skipping PNG's row filters makes
# writing about four times faster than OpenCV's defaults.
PNG_PARAMS = [
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER,
    cv2.IMWRITE_PNG_FILTER_NONE,
]
_NAME = re.compile(r"^(\d+)\.png$", re.IGNORECASE)


def mask_name(index: int) -> str:
    return f"{int(index):06d}.png"


def write_mask(folder: str | Path, index: int, mask: np.ndarray) -> Path:
    """Write `mask` (H, W), nonzero = person, as `folder/<index>.png` with values 0/255."""
    path = Path(folder) / mask_name(index)
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"a mask is (H, W), got shape {mask.shape}")
    if mask.dtype != np.uint8 or mask.max(initial=0) not in (0, 255):
        mask = np.where(mask > 0, np.uint8(255), np.uint8(0))
    try:
        ok = cv2.imwrite(str(path), mask, PNG_PARAMS)
    except cv2.error as exc:
        raise OutputError(f"cannot write mask {path}: {exc}") from exc
    if not ok:
        raise OutputError(f"cannot write mask {path}")
    return path


def read_mask(path: str | Path) -> np.ndarray:
    """(H, W) uint8 with values 0/255 (anything above 127 counts as person)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such mask file")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise InputError(path, "not a readable PNG mask")
    return np.where(image > 127, np.uint8(255), np.uint8(0))


def mask_indices(folder: str | Path) -> list[int]:
    """Frame indices of the masks in `folder`, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such mask folder")
    found = [int(m.group(1)) for p in folder.iterdir() if (m := _NAME.match(p.name))]
    return sorted(found)


def read_masks(folder: str | Path) -> dict[int, np.ndarray]:
    """{frame index: (H, W) uint8 0/255} for every `NNNNNN.png` in `folder`."""
    folder = Path(folder)
    indices = mask_indices(folder)
    if not indices:
        raise InputError(folder, "no masks (NNNNNN.png) in this folder")
    masks = {}
    for index in indices:
        masks[index] = read_mask(folder / mask_name(index))
    return masks
