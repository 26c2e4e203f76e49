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
    mask: np.ndarray, config: DescribeConfig, frame_area: float | None = None
) -> tuple[tuple[int, int, int, int], float, np.ndarray] | None:
    """(box x0, y0, w, h; the person's area; its largest component's outer contour in frame
    pixels) of a 0/255 mask, or None when it holds no person.

    Components much smaller than the largest are stray and stay out of the box.
    `frame_area`: the whole frame's pixels when `mask` is a crop of it (default: the mask's).
    """
    height, width = mask.shape
    x0, y0, bw, bh = cv2.boundingRect(mask)
    if bw == 0:
        return None
    frame_area = width * height if frame_area is None else frame_area
    min_area = max(config.person.min_area_px, config.person.min_area_fraction * frame_area)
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
    origin: tuple[int, int] = (0, 0),
    frame_size: tuple[int, int] | None = None,
) -> FrameFeatures:
    """Markers, box, HOG, contour samples (and skin blobs, given a classifier) of one frame.

    rgb: (H, W, 3) uint8; mask: (H, W), nonzero = person (uint8 0/255 is fastest).
    A crop of the frame gives the same features when it holds the whole person and the skin
    search's margin around it (`crop_margin_px`): `origin` is the crop's (x0, y0) in the
    frame and `frame_size` the frame's (width, height); coordinates come out in frame pixels.
    """
    config = config or DescribeConfig()
    mask = np.asarray(mask)
    if mask.dtype != np.uint8 or mask.shape != rgb.shape[:2]:
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"mask {mask.shape} and frame {rgb.shape[:2]} differ in size")
        mask = np.where(mask > 0, np.uint8(255), np.uint8(0))
    frame_area = None if frame_size is None else float(frame_size[0] * frame_size[1])
    found = person_box(mask, config, frame_area)
    if found is None:
        return FrameFeatures.empty(with_skin=skin is not None)
    (x0, y0, bw, bh), area, contour = found
    ox, oy = origin
    crop_rgb = rgb[y0 : y0 + bh, x0 : x0 + bw]
    crop_mask = mask[y0 : y0 + bh, x0 : x0 + bw]
    if crop_mask.max() != 255:  # a mask of 1s (or other values): 0/255 for the masking below
        crop_mask = np.where(crop_mask > 0, np.uint8(255), np.uint8(0))
    markers = detect_markers(crop_rgb, crop_mask, config.markers, area, offset=(x0 + ox, y0 + oy))
    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    if config.hog.masked:
        grey = cv2.bitwise_and(grey, crop_mask)
    hog = hog_histograms(grey, config.hog)
    result = FrameFeatures(
        has_person=True,
        box=np.array([x0 + ox, y0 + oy, bw, bh], np.float32),
        marker_xy=markers.xy,
        marker_class=markers.hue_class,
        marker_area=markers.area,
        hog=hog,
        contour_xy=sample_contour(contour + np.array([ox, oy]), config.contour_points),
    )
    if skin is not None:
        skin_xy, result.skin_area = detect_skin_blobs(
            rgb, mask, skin, config.skin, box=(x0, y0, bw, bh)
        )
        result.skin_xy = (skin_xy + np.array([ox, oy], np.float32)).astype(np.float32)
    return result


def crop_margin_px(config: DescribeConfig, box_height: int) -> int:
    """Pixels around a person's box (of at most `box_height`) that `frame_features` reads:
    the skin search's dilated margin (`detect_skin_blobs`)."""
    return int(np.ceil(config.skin.dilate_fraction * box_height)) + 1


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


def cropped_frame_features(
    frame,
    mask: np.ndarray,
    config: DescribeConfig | None = None,
    skin: SkinClassifier | None = None,
) -> FrameFeatures:
    """`frame_features` looking only at the mask's bounding box and the skin search's margin:
    `frame` is an RGB array or a `YuvFrame` (converted to RGB there alone); `mask` (H, W)
    uint8 holds grey values (above 127 = person), thresholded inside the box only. The same
    features as `frame_features` on the whole frame (of an RGB array)."""
    config = config or DescribeConfig()
    height, width = frame.shape[:2]
    x0, y0, bw, bh = cv2.boundingRect(mask)
    if bw == 0:
        return FrameFeatures.empty(with_skin=skin is not None)
    pad = crop_margin_px(config, bh)
    x0, y0, x1, y1 = x0 - pad, y0 - pad, x0 + bw + pad, y0 + bh + pad
    if isinstance(frame, np.ndarray):
        x0, y0 = max(0, x0), max(0, y0)
        rgb = frame[y0:y1, x0:x1]
    else:
        rgb, (x0, y0) = frame.rgb(x0, y0, x1, y1)
    crop = mask[y0 : y0 + rgb.shape[0], x0 : x0 + rgb.shape[1]]
    crop = cv2.threshold(crop, 127, 255, cv2.THRESH_BINARY)[1]
    return frame_features(rgb, crop, config, skin, origin=(x0, y0), frame_size=(width, height))
