"""Skin colour after Jones and Rehg (2002): a histogram Bayes classifier over RGB.

Two histograms of quantised RGB, one of skin pixels and one of other pixels, give the
likelihood ratio P(rgb | skin) / P(rgb | not skin) of every colour bin; a pixel is skin when
its log ratio plus the log prior odds reaches `threshold`. Classification is one lookup in
a (bins^3,) table per pixel.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.errors import ConfigError

_ARRAY_KEYS = ("bins", "smoothing", "prior", "threshold", "skin_counts", "nonskin_counts")


class SkinClassifier:
    """Histogram Bayes skin classifier over RGB (scikit-learn conventions).

    bins: histogram bins per channel (a divisor of 256). prior: P(skin) used in the log odds;
    None weighs skin and non-skin equally (the plain likelihood ratio, Jones and Rehg's
    Theta test). smoothing: the share of each histogram's mass spread evenly over all bins
    (pseudo-counts in proportion to its pixel count), so a colour seen in neither training
    set scores a log ratio of 0, below the default threshold: not skin. threshold: log odds
    at or above which a pixel is skin.
    """

    def __init__(
        self,
        *,
        bins: int = 32,
        prior: float | None = None,
        threshold: float = 0.5,
        smoothing: float = 0.01,
    ):
        self.bins = bins
        self.prior = prior
        self.threshold = threshold
        self.smoothing = smoothing

    def _validate(self) -> None:
        if not (isinstance(self.bins, int | np.integer) and 2 <= self.bins <= 256):
            raise ValueError(f"bins must be an integer within 2..256, got {self.bins!r}")
        if 256 % self.bins:
            raise ValueError(f"bins must divide 256, got {self.bins}")
        if self.prior is not None and not 0 < self.prior < 1:
            raise ValueError(f"prior must be within (0, 1) or None, got {self.prior}")
        if self.smoothing <= 0:
            raise ValueError(f"smoothing must be positive, got {self.smoothing}")

    def fit(self, rgb: np.ndarray, is_skin: np.ndarray) -> "SkinClassifier":
        """Count the colours of `rgb` (N, 3) uint8, split by `is_skin` (N,) bool."""
        self._validate()
        rgb = _as_pixels(rgb)
        is_skin = np.asarray(is_skin, bool).ravel()
        if len(is_skin) != len(rgb):
            raise ValueError(f"{len(rgb)} pixels but {len(is_skin)} labels")
        if not is_skin.any() or is_skin.all():
            raise ValueError("fit needs both skin and non-skin pixels")
        index = _bin_index(rgb, self.bins)
        n_cells = self.bins**3
        self.skin_counts_ = np.bincount(index[is_skin], minlength=n_cells).astype(np.float64)
        self.nonskin_counts_ = np.bincount(index[~is_skin], minlength=n_cells).astype(np.float64)
        self._build()
        return self

    def _build(self) -> None:
        a = float(self.smoothing)
        n_cells = self.bins**3

        def density(counts):
            total = counts.sum()
            return (counts + a * total / n_cells) / (total * (1 + a))

        log_ratio = np.log(density(self.skin_counts_)) - np.log(density(self.nonskin_counts_))
        if self.prior is not None:
            log_ratio += np.log(self.prior) - np.log1p(-self.prior)
        self.log_ratio_ = log_ratio.astype(np.float32)
        self.n_skin_ = int(self.skin_counts_.sum())
        self.n_nonskin_ = int(self.nonskin_counts_.sum())

    def _check_fitted(self) -> None:
        if not hasattr(self, "log_ratio_"):
            raise RuntimeError("this SkinClassifier is not fitted yet; call fit first")

    def predict_log_ratio(self, rgb: np.ndarray) -> np.ndarray:
        """Log odds of skin for each pixel: (N, 3) -> (N,), or (H, W, 3) -> (H, W)."""
        self._check_fitted()
        rgb = np.asarray(rgb, np.uint8)
        return self.log_ratio_[_bin_index(rgb, self.bins)]

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """True where a pixel is skin: (N, 3) -> (N,), or (H, W, 3) -> (H, W)."""
        self._check_fitted()
        return self.skin_table()[_bin_index(np.asarray(rgb, np.uint8), self.bins)] > 0

    def skin_table(self) -> np.ndarray:
        """(bins^3,) uint8 lookup table: 255 where a colour bin is skin, else 0."""
        self._check_fitted()
        key = float(self.threshold)
        if getattr(self, "_table_threshold", None) != key:
            self._table = np.where(self.log_ratio_ >= key, np.uint8(255), np.uint8(0))
            self._table_threshold = key
        return self._table

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (no pickles) that `from_arrays` restores the fitted classifier from."""
        self._check_fitted()
        return {
            "bins": np.array(self.bins, np.int64),
            "smoothing": np.array(self.smoothing, np.float64),
            "prior": np.array(np.nan if self.prior is None else self.prior, np.float64),
            "threshold": np.array(self.threshold, np.float64),
            "skin_counts": self.skin_counts_.astype(np.float64),
            "nonskin_counts": self.nonskin_counts_.astype(np.float64),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "SkinClassifier":
        """The classifier `to_arrays` described (keys may carry a `skin_` prefix)."""
        get = {}
        for key in _ARRAY_KEYS:
            if key in arrays:
                get[key] = np.asarray(arrays[key])
            elif f"skin_{key}" in arrays:
                get[key] = np.asarray(arrays[f"skin_{key}"])
            else:
                raise ValueError(f"skin classifier arrays lack {key!r}")
        prior = float(get["prior"])
        model = cls(
            bins=int(get["bins"]),
            prior=None if np.isnan(prior) else prior,
            threshold=float(get["threshold"]),
            smoothing=float(get["smoothing"]),
        )
        model._validate()
        n_cells = model.bins**3
        if get["skin_counts"].shape != (n_cells,) or get["nonskin_counts"].shape != (n_cells,):
            raise ValueError(f"skin classifier counts must have {n_cells} entries")
        model.skin_counts_ = get["skin_counts"].astype(np.float64)
        model.nonskin_counts_ = get["nonskin_counts"].astype(np.float64)
        model._build()
        return model


def _as_pixels(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.shape[-1] != 3:
        raise ValueError(f"pixels must be (..., 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
    return rgb.reshape(-1, 3)


def _bin_index(rgb: np.ndarray, bins: int) -> np.ndarray:
    """Flat histogram cell of each pixel of (..., 3) uint8: (r_q * bins + g_q) * bins + b_q."""
    shift = 8 - int(bins).bit_length() + 1
    q = (rgb >> np.uint8(shift)).astype(np.int32)
    return (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]


def sample_skin_pixels(
    frame_rgb: np.ndarray,
    skin_mask: np.ndarray,
    person_mask: np.ndarray,
    rng: np.random.Generator,
    n: int,
    margin: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Up to `n` training pixels of one frame: (rgb (k, 3) uint8, is_skin (k,) bool).

    Half are skin (nonzero in `skin_mask`), half not skin, drawn from the person's box
    widened by `margin` of its size: where `detect_skin_blobs` looks, suit, skin's
    surroundings and the room just beside the person alike.
    """
    frame_rgb = np.asarray(frame_rgb, np.uint8)
    height, width = frame_rgb.shape[:2]
    box = cv2.boundingRect((np.asarray(person_mask) > 0).view(np.uint8))
    x0, y0, bw, bh = box
    if bw == 0 or bh == 0:
        return np.zeros((0, 3), np.uint8), np.zeros(0, bool)
    dx, dy = round(margin * bw), round(margin * bh)
    x0, y0 = max(0, x0 - dx), max(0, y0 - dy)
    x1, y1 = min(width, box[0] + bw + dx), min(height, box[1] + bh + dy)
    pixels = frame_rgb[y0:y1, x0:x1].reshape(-1, 3)
    skin = (np.asarray(skin_mask)[y0:y1, x0:x1] > 0).ravel()
    skin_idx, other_idx = np.flatnonzero(skin), np.flatnonzero(~skin)
    n_skin = min(n // 2, len(skin_idx))
    n_other = min(n - n_skin, len(other_idx))
    chosen = np.concatenate(
        [
            rng.choice(skin_idx, n_skin, replace=False),
            rng.choice(other_idx, n_other, replace=False),
        ]
    )
    return pixels[chosen].copy(), skin[chosen]


@dataclass
class SkinConfig:
    """Where and how skin blobs are looked for (describe's [skin] table)."""

    work_height_px: int = 320  # every k-th pixel of the box is looked at, k: at most this tall
    dilate_fraction: float = 0.03  # the person mask grows by this share of the box height
    open_px: int = 1  # opening radius at the working scale (drops speckle)
    min_area_fraction: float = 0.002  # of the person's area: smaller blobs are dropped
    # Blobs mostly outside the (undilated) mask are the room's skin-like colours caught in
    # the dilated ring; a head the mask missed in part still lies mostly inside.
    min_inside_fraction: float = 0.5
    max_blobs: int = 8  # the largest ones are kept (head, hands, feet and spares)

    def validate(self) -> None:
        if self.work_height_px < 16:
            raise ConfigError("skin.work_height_px must be at least 16")
        if not 0 <= self.dilate_fraction <= 0.5 or self.open_px < 0:
            raise ConfigError("skin.dilate_fraction must be within 0..0.5, open_px >= 0")
        if not 0 <= self.min_area_fraction < 1 or self.max_blobs < 1:
            raise ConfigError("skin.min_area_fraction must be within [0, 1), max_blobs >= 1")
        if not 0 <= self.min_inside_fraction <= 1:
            raise ConfigError("skin.min_inside_fraction must be within [0, 1]")


def detect_skin_blobs(
    frame_rgb: np.ndarray,
    person_mask: np.ndarray,
    classifier: SkinClassifier,
    config: SkinConfig | None = None,
    box: tuple[int, int, int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Skin blobs inside the person's (dilated) mask: centroids (K, 2) float32 in frame
    pixels and areas (K,) float32 in frame pixels, largest first.

    `box` (x0, y0, width, height of the person, e.g. from describe) saves finding it again.
    """
    config = config or SkinConfig()
    empty = np.zeros((0, 2), np.float32), np.zeros(0, np.float32)
    mask = np.asarray(person_mask)
    if mask.dtype != np.uint8:
        mask = (mask > 0).view(np.uint8)
    if box is None:
        box = cv2.boundingRect(mask)
    x0, y0, bw, bh = (int(v) for v in box)
    if bw <= 0 or bh <= 0:
        return empty
    height, width = mask.shape
    pad = int(np.ceil(config.dilate_fraction * bh)) + 1
    cx0, cy0 = max(0, x0 - pad), max(0, y0 - pad)
    cx1, cy1 = min(width, x0 + bw + pad), min(height, y0 + bh + pad)
    rgb = frame_rgb[cy0:cy1, cx0:cx1]
    person = mask[cy0:cy1, cx0:cx1]
    # Every factor-th pixel, to at most work_height_px rows: skin regions are large, and
    # striding costs nothing where averaging would cost more than the classification.
    factor = max(1, -(-(cy1 - cy0) // config.work_height_px))
    if factor > 1:
        rgb = rgb[factor // 2 :: factor, factor // 2 :: factor]
        person = np.ascontiguousarray(person[factor // 2 :: factor, factor // 2 :: factor])
    scale = 1.0 / factor
    person_area = cv2.countNonZero(person)
    if person_area == 0:
        return empty
    grow = round(config.dilate_fraction * bh * scale)
    near = person
    if grow > 0:
        near = cv2.dilate(person, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8))
    skin = classifier.skin_table()[_bin_index(rgb, classifier.bins)]
    skin = cv2.bitwise_and(skin, near)
    if config.open_px:
        k = 2 * config.open_px + 1
        skin = cv2.morphologyEx(skin, cv2.MORPH_OPEN, np.ones((k, k), np.uint8))
    min_area = max(1.0, config.min_area_fraction * person_area)
    area, xy = _blobs(skin, person, min_area, config.min_inside_fraction, second_chance=True)
    order = np.argsort(-area, kind="stable")[: config.max_blobs]
    # Centroids back to frame pixels: working pixel j is frame pixel j * factor + factor // 2.
    xy = xy[order] * factor + factor // 2 + np.array([cx0, cy0])
    return xy.astype(np.float32), (area[order] / scale**2).astype(np.float32)


def _blobs(
    skin: np.ndarray, person: np.ndarray, min_area: float, min_inside: float, second_chance: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(areas (k,), centroids (k, 2)) of the skin components big enough and mostly inside
    `person`. A component mostly outside it (a skin part joined to the room's skin-like
    colours in the dilated ring) gets a second chance as its part inside `person` alone."""
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(skin, connectivity=8)
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    inside = np.bincount(labels[person > 0], minlength=n)[1:]
    big = area >= min_area
    mostly_inside = inside >= min_inside * area
    keep = big & mostly_inside
    areas, xys = [area[keep]], [centroids[1:][keep]]
    retry = np.flatnonzero(big & ~mostly_inside & (inside >= min_area)) + 1
    if second_chance and len(retry):
        part = np.isin(labels, retry) & (person > 0)
        more_area, more_xy = _blobs(
            part.view(np.uint8), person, min_area, min_inside, second_chance=False
        )
        areas.append(more_area)
        xys.append(more_xy)
    return np.concatenate(areas), np.concatenate(xys).reshape(-1, 2)
