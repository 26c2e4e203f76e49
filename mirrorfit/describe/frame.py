"""One frame's raw features from its pixels and the person's mask."""

from collections.abc import Iterable, Iterator

import cv2
import numpy as np

from mirrorfit.describe.config import DescribeConfig
from mirrorfit.describe.contour import outer_contours, sample_contour
from mirrorfit.describe.hog import hog_histograms
from mirrorfit.describe.skin import SkinClassifier, detect_skin_blobs
from mirrorfit.io.features import FrameFeatures
from mirrorfit.markers import detect_markers


def person_box(
    mask: np.ndarray, config: DescribeConfig
) -> tuple[tuple[int, int, int, int], float, np.ndarray] | None:
    """(box x0, y0, w, h; the person's area; its largest component's outer contour in frame
    pixels) of a 0/255 mask, or None when it holds no person.

    Components much smaller than the largest are stray and stay out of the box.
    """
    height, width = mask.shape
    x0, y0, bw, bh = cv2.boundingRect(mask)
    if bw == 0:
        return None
    min_area = max(config.person.min_area_px, config.person.min_area_fraction * width * height)
    contours = outer_contours(mask[y0 : y0 + bh, x0 : x0 + bw])
    areas = np.array([cv2.contourArea(c) + 0.5 * len(c) for c in contours])
    largest = int(areas.argmax())
    keep = np.flatnonzero(areas >= config.person.keep_fraction * areas[largest])
    area = float(areas[keep].sum())
    if area < min_area:
        return None
    rects = np.array([cv2.boundingRect(contours[k]) for k in keep])
    kx0, ky0 = rects[:, :2].min(axis=0)
    kx1, ky1 = (rects[:, :2] + rects[:, 2:]).max(axis=0)
    contour = contours[largest] + np.array([x0, y0])
    return (int(x0 + kx0), int(y0 + ky0), int(kx1 - kx0), int(ky1 - ky0)), area, contour


def frame_features(
    rgb: np.ndarray,
    mask: np.ndarray,
    config: DescribeConfig | None = None,
    skin: SkinClassifier | None = None,
) -> FrameFeatures:
    """Markers, box, HOG, contour samples (and skin blobs, given a classifier) of one frame.

    rgb: (H, W, 3) uint8; mask: (H, W), nonzero = person (uint8 0/255 is fastest).
    """
    config = config or DescribeConfig()
    mask = np.asarray(mask)
    if mask.dtype != np.uint8 or mask.shape != rgb.shape[:2]:
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"mask {mask.shape} and frame {rgb.shape[:2]} differ in size")
        mask = np.where(mask > 0, np.uint8(255), np.uint8(0))
    found = person_box(mask, config)
    if found is None:
        return FrameFeatures.empty(with_skin=skin is not None)
    (x0, y0, bw, bh), area, contour = found
    crop_rgb = rgb[y0 : y0 + bh, x0 : x0 + bw]
    crop_mask = mask[y0 : y0 + bh, x0 : x0 + bw]
    if crop_mask.max() != 255:  # a mask of 1s (or other values): 0/255 for the masking below
        crop_mask = np.where(crop_mask > 0, np.uint8(255), np.uint8(0))
    markers = detect_markers(crop_rgb, crop_mask, config.markers, area, offset=(x0, y0))
    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    if config.hog.masked:
        grey = cv2.bitwise_and(grey, crop_mask)
    hog = hog_histograms(grey, config.hog)
    result = FrameFeatures(
        has_person=True,
        box=np.array([x0, y0, bw, bh], np.float32),
        marker_xy=markers.xy,
        marker_class=markers.hue_class,
        marker_area=markers.area,
        hog=hog,
        contour_xy=sample_contour(contour, config.contour_points),
    )
    if skin is not None:
        result.skin_xy, result.skin_area = detect_skin_blobs(
            rgb, mask, skin, config.skin, box=(x0, y0, bw, bh)
        )
    return result


def iter_frame_features(
    frames: Iterable[np.ndarray],
    masks: Iterable[np.ndarray],
    config: DescribeConfig | None = None,
    skin: SkinClassifier | None = None,
) -> Iterator[FrameFeatures]:
    """frame_features over paired frame and mask streams (they must be equally long)."""
    config = config or DescribeConfig()
    sentinel = object()
    frame_iter, mask_iter = iter(frames), iter(masks)
    index = 0
    while True:
        rgb = next(frame_iter, sentinel)
        mask = next(mask_iter, sentinel)
        if rgb is sentinel and mask is sentinel:
            return
        if rgb is sentinel or mask is sentinel:
            what = "frames" if rgb is sentinel else "masks"
            raise ValueError(f"the {what} ran out at frame {index}")
        yield frame_features(rgb, mask, config, skin)
        index += 1
