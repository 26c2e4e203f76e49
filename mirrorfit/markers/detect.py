"""Find the suit's squares from pixels: hue classes, then connected components by size.

The suit has four hues 90 degrees apart in HSV: the yellowish-green ground and three marker
colours. Shading and flicker scale a pixel's RGB, which leaves hue and saturation nearly as
they were, so the classes are decided by hue (nearest of the four) and saturation, and value
only has to exclude pixels too dark for their hue to mean anything.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.errors import ConfigError

MARKER_CLASSES = ("cyan", "purple", "red")  # codes 0, 1, 2, as markers.npz's hue_class


@dataclass
class MarkerConfig:
    ground_hue_deg: float = 90.0  # the suit's ground (yellowish green)
    marker_hues_deg: tuple[float, float, float] = (180.0, 270.0, 0.0)  # cyan, purple, red
    hue_tolerance_deg: float = 40.0  # a marker pixel's hue is within this of its class's
    min_saturation: float = 0.5  # skin (~0.42) and grey fringes stay out; markers are ~0.8
    min_value: float = 0.12  # darker pixels have no reliable hue
    # A marker's pixels average at least this saturation: skin's edge against a dark room,
    # blurred by the video's halved chroma, passes min_saturation as reddish specks, but
    # weakly (~0.5), while every square has a core near the suit's 0.8.
    min_blob_saturation: float = 0.6
    min_area_px: float = 6.0  # smallest marker kept, in pixels...
    min_area_fraction: float = 1.5e-4  # ...or this share of the silhouette's area, if larger
    max_area_fraction: float = 0.03  # larger blobs are not one square
    erode_mask_px: int = 0  # shrink the person mask first (for segmentation's ragged edges)
    # Look at every pixel (1), or average k x k blocks first when the box is taller than
    # downsample_above_px (H.264 keeps colour at half resolution anyway).
    downsample: int = 1
    downsample_above_px: int = 600

    def validate(self) -> None:
        if not 0 < self.hue_tolerance_deg <= 45:
            raise ConfigError("markers.hue_tolerance_deg must be within (0, 45]")
        if not all(0 <= v < 1 for v in (self.min_saturation, self.min_value)):
            raise ConfigError("markers.min_saturation and min_value must be within [0, 1)")
        if not 0 <= self.min_blob_saturation < 1:
            raise ConfigError("markers.min_blob_saturation must be within [0, 1)")
        if self.min_area_px < 1 or not 0 <= self.min_area_fraction < self.max_area_fraction <= 1:
            raise ConfigError(
                "markers: need min_area_px >= 1 and 0 <= min_area_fraction < max_area_fraction <= 1"
            )
        if self.erode_mask_px < 0:
            raise ConfigError("markers.erode_mask_px must not be negative")
        if not 1 <= self.downsample <= 4 or self.downsample_above_px < 0:
            raise ConfigError("markers.downsample must be within 1..4, downsample_above_px >= 0")


@dataclass
class Markers:
    """One frame's detected markers, in the frame's pixel coordinates."""

    xy: np.ndarray  # (m, 2) float32 centroids (x, y), pixel centres at integers
    hue_class: np.ndarray  # (m,) int8: 0 cyan, 1 purple, 2 red
    area: np.ndarray  # (m,) float32 pixels

    @classmethod
    def empty(cls) -> "Markers":
        return cls(np.zeros((0, 2), np.float32), np.zeros(0, np.int8), np.zeros(0, np.float32))

    def __len__(self) -> int:
        return len(self.hue_class)


_LUT_CACHE: dict[tuple, np.ndarray] = {}


def hue_class_lut(config: MarkerConfig) -> np.ndarray:
    """(256,) uint8 over OpenCV's full-range hue (0..255 = 0..360 degrees): 1 + class for the
    hues within tolerance of a marker colour and nearer to it than to the ground, else 0."""
    key = (config.ground_hue_deg, tuple(config.marker_hues_deg), config.hue_tolerance_deg)
    if key not in _LUT_CACHE:
        hue_deg = (np.arange(256) + 0.5) * (360.0 / 256.0)
        centres = np.array([config.ground_hue_deg, *config.marker_hues_deg])
        distance = np.abs((hue_deg[:, None] - centres[None, :] + 180.0) % 360.0 - 180.0)
        nearest = distance.argmin(axis=1)
        ok = (nearest > 0) & (distance.min(axis=1) <= config.hue_tolerance_deg)
        _LUT_CACHE[key] = np.where(ok, nearest, 0).astype(np.uint8)
    return _LUT_CACHE[key]


def marker_class_image(
    rgb: np.ndarray, mask: np.ndarray, config: MarkerConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) uint8: 1 + class where a pixel inside `mask` has a marker's colour, else 0;
    and the (H, W) uint8 saturation."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
    low = (0, round(255 * config.min_saturation), round(255 * config.min_value))
    keep = cv2.bitwise_and(cv2.inRange(hsv, low, (255, 255, 255)), mask)
    classes = cv2.LUT(cv2.extractChannel(hsv, 0), hue_class_lut(config))
    classes = cv2.bitwise_and(classes, classes, mask=keep)
    return classes, cv2.extractChannel(hsv, 1)


def detect_markers(
    rgb: np.ndarray,
    mask: np.ndarray,
    config: MarkerConfig,
    person_area: float | None = None,
    offset: tuple[int, int] = (0, 0),
) -> Markers:
    """Markers in `rgb` (H, W, 3) uint8 inside `mask` (H, W), nonzero = person.

    Pass the crop around the person for speed with `offset` = the crop's (x0, y0) in the
    frame; `person_area` (pixels) sets the size filter (default: the mask's own area).
    """
    mask = np.asarray(mask)
    if mask.dtype != np.uint8:
        mask = (mask > 0).view(np.uint8)
    if config.erode_mask_px:
        k = 2 * config.erode_mask_px + 1
        mask = cv2.erode(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    if person_area is None:
        person_area = float(cv2.countNonZero(mask))
    if person_area <= 0:
        return Markers.empty()
    min_area = max(config.min_area_px, config.min_area_fraction * person_area)
    max_area = config.max_area_fraction * person_area
    k = config.downsample if mask.shape[0] > config.downsample_above_px else 1
    if k > 1:
        height, width = (mask.shape[0] // k) * k, (mask.shape[1] // k) * k
        shrink = dict(fx=1.0 / k, fy=1.0 / k, interpolation=cv2.INTER_AREA)
        rgb = cv2.resize(rgb[:height, :width], None, **shrink)
        mask = cv2.resize(mask[:height, :width], None, **shrink)
        mask = cv2.threshold(mask, 127, 255, cv2.THRESH_BINARY)[1]
        min_area, max_area = min_area / k**2, max_area / k**2
    classes, sat = marker_class_image(rgb, mask, config)
    # One labelling of all marker pixels (OpenCV's labelling without stats is several times
    # faster than with), then one group per (component, class): squares of two colours that
    # touch through a blurred gap come apart again, and a fringe of another hue on a square's
    # edge forms a small group that the size filter drops.
    n_labels, labels = cv2.connectedComponents(classes, connectivity=8, ltype=cv2.CV_32S)
    points = cv2.findNonZero(classes)  # (n, 1, 2) x, y; much faster than np.flatnonzero
    if points is None:
        return Markers.empty()
    points = points.reshape(-1, 2)
    x, y = points[:, 0], points[:, 1]
    flat = y * classes.shape[1] + x
    key = labels.ravel()[flat] * 3 + (classes.ravel()[flat] - 1)
    n_keys = 3 * n_labels
    area = np.bincount(key, minlength=n_keys)
    sum_x = np.bincount(key, weights=x, minlength=n_keys)
    sum_y = np.bincount(key, weights=y, minlength=n_keys)
    sum_sat = np.bincount(key, weights=sat.ravel()[flat], minlength=n_keys)
    saturated = sum_sat >= (255 * config.min_blob_saturation) * area
    groups = np.flatnonzero((area >= min_area) & (area <= max_area) & saturated)
    area = area[groups]
    xy = np.stack([sum_x[groups], sum_y[groups]], axis=1) / area[:, None]
    if k > 1:  # block j covers pixels j k .. j k + k - 1
        xy, area = xy * k + (k - 1) / 2, area * k**2
    xy += np.asarray(offset)
    return Markers(xy.astype(np.float32), (groups % 3).astype(np.int8), area.astype(np.float32))
