"""Block orientation histograms (HOG) over the silhouette's box.

The box's grey crop is resampled to a fixed square first, so the descriptor does not depend
on the person's size in pixels; Sobel gradients then vote by magnitude into 36 orientation
bins over [-pi, pi], each vote split linearly between the two nearest bin centres (bins wrap
around), and each of the 16 x 16 blocks is L2-normalised.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.errors import ConfigError


@dataclass
class HogConfig:
    grid: int = 16  # blocks per side of the box (fixed by features.npz)
    bins: int = 36  # orientation bins over [-pi, pi] (fixed by features.npz)
    size_px: int = 192  # the box is resampled to size_px x size_px before the gradients
    masked: bool = True  # background set to black first, so the room's clutter stays out
    eps: float = 1e-3  # added under the square root of each block's L2 norm

    def validate(self) -> None:
        if self.grid != 16 or self.bins != 36:
            raise ConfigError("hog.grid must be 16 and hog.bins 36 (the features.npz layout)")
        if self.size_px < self.grid or self.size_px % self.grid:
            raise ConfigError(f"hog.size_px must be a positive multiple of {self.grid}")
        if self.eps <= 0:
            raise ConfigError("hog.eps must be positive")


_INDEX_CACHE: dict[tuple[int, int], np.ndarray] = {}


def _block_index(size: int, grid: int, bins: int) -> np.ndarray:
    """(size * size,) int32: each pixel's block number times `bins`."""
    key = (size, grid, bins)
    if key not in _INDEX_CACHE:
        block = np.arange(size) * grid // size
        _INDEX_CACHE[key] = (
            ((block[:, None] * grid + block[None, :]) * bins).astype(np.int32).ravel()
        )
    return _INDEX_CACHE[key]


def _resample(grey: np.ndarray, size: int) -> np.ndarray:
    """float32 (size, size): integer-factor area averaging (OpenCV's fast path), then bilinear."""
    height, width = grey.shape
    ky, kx = max(1, height // size), max(1, width // size)
    if ky > 1 or kx > 1:
        grey = grey[: height - height % ky, : width - width % kx]
        grey = cv2.resize(grey, None, fx=1.0 / kx, fy=1.0 / ky, interpolation=cv2.INTER_AREA)
    if grey.shape != (size, size):
        grey = cv2.resize(grey, (size, size), interpolation=cv2.INTER_LINEAR)
    return grey.astype(np.float32)


def hog_histograms(grey: np.ndarray, config: HogConfig) -> np.ndarray:
    """(grid, grid, bins) float32 of a grey crop (any size; resampled to size_px square)."""
    size, grid, bins = config.size_px, config.grid, config.bins
    grey = _resample(grey, size)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    magnitude, angle = cv2.cartToPolar(gx, gy)  # angle in [0, 2 pi)
    # Bin k covers [-pi + k w, -pi + (k + 1) w) with w = 2 pi / bins, its centre at k + 0.5;
    # atan2's angle a is cartToPolar's modulo 2 pi, so a's bin position is angle / w + bins / 2
    # - 0.5, taken modulo bins (on the integer part, which is cheaper).
    position = angle.ravel() * np.float32(bins / (2 * np.pi)) + np.float32(bins / 2 - 0.5)
    low = np.floor(position)
    upper_share = position - low
    low = low.astype(np.int32) % bins
    high = (low + 1) % bins
    magnitude = magnitude.ravel()
    base = _block_index(size, grid, bins)
    n = grid * grid * bins
    hist = np.bincount(base + low, magnitude * (1 - upper_share), minlength=n)
    hist += np.bincount(base + high, magnitude * upper_share, minlength=n)
    hist = hist.reshape(grid, grid, bins)
    norm = np.sqrt((hist**2).sum(axis=2, keepdims=True) + config.eps**2)
    return (hist / norm).astype(np.float32)
