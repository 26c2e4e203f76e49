"""Quantised per-pixel features of the five lookup tables (paper eqs. 2-6).

Every feature becomes a small integer bin through a 256-entry lookup table (OpenCV's LUT), so
that training is a bincount and segmentation a table lookup. Bins are spaced by the square
root of the value: small differences and gradients, the common ones, get fine bins.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.segment.config import TablesConfig

# The 3x3 neighbourhood as four directions (the other four are their reverses).
DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


def _sqrt_bins(n_bins: int, top: float) -> np.ndarray:
    values = np.minimum(np.arange(256, dtype=np.float64), top)
    return np.minimum((n_bins * np.sqrt(values / (top + 1e-9))).astype(np.int64), n_bins - 1)


@dataclass(frozen=True)
class Quantiser:
    """The lookup tables from values (0..255) to bins, and the size of every feature."""

    config: TablesConfig

    def __post_init__(self) -> None:
        c = self.config
        lin = np.arange(256)
        object.__setattr__(self, "hue_lut", (lin * c.hue_bins // 256).astype(np.uint8))
        object.__setattr__(self, "sat_lut", (lin * c.saturation_bins // 256).astype(np.uint8))
        object.__setattr__(self, "value_lut", (lin * c.value_bins // 256).astype(np.uint8))
        # Sobel 3x3 gradients reach 4 * 255; they are scaled by 1/4 into 0..255 first.
        object.__setattr__(self, "grad_lut", _sqrt_bins(c.gradient_bins, 160).astype(np.uint8))
        object.__setattr__(self, "change_lut", _sqrt_bins(c.change_bins, 96).astype(np.uint8))
        hue_wrap = np.minimum(lin, 256 - lin)  # hue is circular: |dh| of 250 is 6
        hue_diff = np.minimum(
            (c.difference_bins * np.sqrt(hue_wrap / 128.0)).astype(np.int64), c.difference_bins - 1
        )
        object.__setattr__(self, "hue_diff_lut", hue_diff.astype(np.uint8))
        object.__setattr__(
            self, "sat_diff_lut", _sqrt_bins(c.difference_bins, 160).astype(np.uint8)
        )
        luma = _sqrt_bins(c.luma_difference_bins, 96).astype(np.uint8)
        object.__setattr__(self, "luma_diff_lut", luma)
        # The difference bins in their place in N's index.
        nd, nl = c.difference_bins, c.luma_difference_bins
        place = {"hue_diff_place": (hue_diff, nd * nl), "sat_diff_place": (self.sat_diff_lut, nl)}
        place["luma_diff_place"] = (luma, 1)
        for name, (lut, stride) in place.items():
            table = (lut.astype(np.int64) * stride).astype(np.int32)
            object.__setattr__(self, name, table)
        # The same bins, multiplied into their place in the combined index of C, G and M.

        def place(lut, stride):
            return getattr(self, lut).astype(np.int32) * stride

        sv = c.saturation_bins * c.value_bins
        object.__setattr__(self, "colour_hue", place("hue_lut", sv))
        object.__setattr__(self, "colour_sat", place("sat_lut", c.value_bins))
        object.__setattr__(self, "colour_value", place("value_lut", 1))
        object.__setattr__(self, "gradient_x", place("grad_lut", c.gradient_bins))
        object.__setattr__(self, "motion_magnitude", place("grad_lut", c.change_bins))

    @property
    def n_colour(self) -> int:
        return self.config.hue_bins * self.config.saturation_bins * self.config.value_bins

    @property
    def n_gradient(self) -> int:
        return self.config.gradient_bins**2

    @property
    def n_motion(self) -> int:
        return self.config.gradient_bins * self.config.change_bins

    @property
    def n_difference(self) -> int:
        return self.config.difference_bins**2 * self.config.luma_difference_bins

    def pack(self, hue: np.ndarray, sat: np.ndarray, gray: np.ndarray, pad: int = 0) -> np.ndarray:
        """The three channels N compares, as one uint32 per pixel (flat; the image padded
        by `pad` zero pixels all round): a pair's difference then needs one gather per end."""
        merged = cv2.merge([hue, sat, gray, np.zeros_like(hue)])
        if pad:
            merged = cv2.copyMakeBorder(merged, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        return np.ascontiguousarray(merged).view(np.uint32).ravel()

    def difference_packed(self, packed: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """N's bin (int32) of the pixel pairs (p, q), flat indices into `pack`'s image."""
        n = len(p)
        a = packed[p].view(np.uint8).reshape(n, 4)
        b = packed[q].view(np.uint8).reshape(n, 4)
        d = cv2.absdiff(a, b)
        index = self.hue_diff_place[d[:, 0]] + self.sat_diff_place[d[:, 1]]
        if self.config.luma_difference_bins > 1:
            index += self.luma_diff_place[d[:, 2]]
        return index

    def difference(self, hue_p, sat_p, gray_p, hue_q, sat_q, gray_q) -> np.ndarray:
        """N's bin of pixel pairs: (hue, saturation[, luma] difference), any shape."""
        c = self.config
        dh = self.hue_diff_lut[np.abs(hue_p.astype(np.int16) - hue_q).astype(np.uint8)]
        ds = self.sat_diff_lut[np.abs(sat_p.astype(np.int16) - sat_q)]
        index = dh.astype(np.int32) * c.difference_bins + ds
        if c.luma_difference_bins > 1:
            dl = self.luma_diff_lut[np.abs(gray_p.astype(np.int16) - gray_q)]
            index = index * c.luma_difference_bins + dl
        return index


class FrameFeatures:
    """Features of one RGB image (a whole frame at some scale, or a crop of one).

    The per-pixel channels (hue, saturation, value, gray, gradients) are computed for the
    whole image by OpenCV; the tables' bins are combined only for the pixels asked for
    (`pix`: flat indices, None: every pixel), as a band solve needs few of them.
    """

    def __init__(self, rgb: np.ndarray, quantiser: Quantiser, gray: np.ndarray | None = None):
        """gray: the image's gray version, where it is already made (cv2's RGB2GRAY)."""
        self.q = quantiser
        self.hue, self.sat, self.value = cv2.split(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL))
        self.gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if gray is None else gray
        self.gx = cv2.convertScaleAbs(cv2.Sobel(self.gray, cv2.CV_16S, 1, 0, ksize=3), alpha=0.25)
        self.gy = cv2.convertScaleAbs(cv2.Sobel(self.gray, cv2.CV_16S, 0, 1, ksize=3), alpha=0.25)

    @staticmethod
    def _at(channel: np.ndarray, pix: np.ndarray | None) -> np.ndarray:
        return channel if pix is None else channel.ravel()[pix]

    def colour_at(self, pix: np.ndarray | None = None) -> np.ndarray:
        """C's bin: (hue, saturation[, value])."""
        q = self.q
        index = q.colour_hue[self._at(self.hue, pix)] + q.colour_sat[self._at(self.sat, pix)]
        if q.config.value_bins > 1:
            index += q.colour_value[self._at(self.value, pix)]
        return index

    def gradient_at(self, pix: np.ndarray | None = None) -> np.ndarray:
        """G's bin: (|horizontal|, |vertical|) gradient."""
        q = self.q
        return q.gradient_x[self._at(self.gx, pix)] + q.grad_lut[self._at(self.gy, pix)]

    def motion_at(self, previous_gray: np.ndarray, pix: np.ndarray | None = None) -> np.ndarray:
        """M's bin: (gradient magnitude, temporal change against the previous image)."""
        q = self.q
        magnitude = q.motion_magnitude[self._at(cv2.max(self.gx, self.gy), pix)]
        change = self._at(cv2.absdiff(self.gray, previous_gray), pix)
        return magnitude + q.change_lut[change]

    @property
    def colour(self) -> np.ndarray:
        return self.colour_at()

    @property
    def gradient(self) -> np.ndarray:
        return self.gradient_at()

    def motion(self, previous_gray: np.ndarray) -> np.ndarray:
        return self.motion_at(previous_gray)

    def neighbour_pairs(self, dy: int, dx: int) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
        """Slices selecting every pixel p and its neighbour q = p + (dy, dx) inside the image."""
        h, w = self.hue.shape
        ys_p = slice(0, h - dy)
        ys_q = slice(dy, h)
        xs_p = slice(max(0, -dx), w - max(0, dx))
        xs_q = slice(max(0, dx), w - max(0, -dx))
        return (ys_p, xs_p), (ys_q, xs_q)

    def difference_dense(self, dy: int, dx: int) -> tuple[np.ndarray, tuple, tuple]:
        p, q = self.neighbour_pairs(dy, dx)
        diff = self.q.difference(
            self.hue[p], self.sat[p], self.gray[p], self.hue[q], self.sat[q], self.gray[q]
        )
        return diff, p, q


class Pyramid:
    """One frame at every scale a segmenter solves or train-seg learns (powers of two): the
    whole RGB and gray images, made once (in `segment`, by the decoder's thread, beside the
    solver). Each level halves the one before by area averaging (OpenCV's fast path: the
    1/8 image costs a quarter of a direct one); a box aligned to a level's blocks is that
    level's box of the frame's box, pixel for pixel."""

    def __init__(self, frame: np.ndarray, scales):
        self.rgb = {1: frame}
        image, scale = frame, 1
        while scale < max(scales):
            image, scale = scaled(image, 2), 2 * scale
            if scale in scales:
                self.rgb[scale] = image
        self.gray = {s: cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for s, image in self.rgb.items()}

    @property
    def frame(self) -> np.ndarray:
        return self.rgb[1]


def scaled(image: np.ndarray, scale: int) -> np.ndarray:
    """The image at 1/scale (area averaging), or itself at scale 1."""
    if scale == 1:
        return image
    h, w = image.shape[:2]
    return cv2.resize(image, (w // scale, h // scale), interpolation=cv2.INTER_AREA)


def scaled_labels(labels: np.ndarray, scale: int) -> np.ndarray:
    """0/1 labels at 1/scale: a coarse pixel is foreground when most of it is."""
    if scale == 1:
        return labels
    small = scaled(labels.astype(np.uint8) * np.uint8(255), scale)
    return (small > 127).astype(np.uint8)
