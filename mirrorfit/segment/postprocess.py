"""Clean-up of a label image: keep the largest person component, fill small holes.

Both work on the contours OpenCV traces (8-connected person, 4-connected holes, as
Suzuki's border following defines them): tracing and filling a few polygons is about ten
times faster than labelling every pixel's component with its statistics.
"""

import cv2
import numpy as np


def _contours(labels: np.ndarray):
    found = cv2.findContours(labels, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    contours, hierarchy = found[-2], found[-1]
    return contours, (hierarchy[0] if hierarchy is not None else np.zeros((0, 4), int))


def clean(labels: np.ndarray, keep_largest: bool = True, max_hole_area: int = 0) -> np.ndarray:
    """0/1 labels (uint8, contiguous) with only the largest 8-connected person component
    (by the area its outer border encloses) when keep_largest, and the background holes of
    the person no larger than max_hole_area pixels filled."""
    if not keep_largest and max_hole_area <= 0:
        return labels
    contours, hierarchy = _contours(labels)
    parents = hierarchy[:, 3]
    outers = np.flatnonzero(parents < 0)
    if not len(outers):
        return labels
    if keep_largest:
        keep = [max(outers, key=lambda i: cv2.contourArea(contours[i]))]
        out = np.zeros_like(labels)
        cv2.drawContours(out, [contours[keep[0]]], 0, 1, cv2.FILLED)
    else:
        keep, out = outers, labels.copy()
    # A hole's border is traced on the person pixels around it. One of n points is at most
    # n sqrt(2) long, so it encloses at most n^2 / (2 pi) + 1 pixels: most holes are
    # smaller than max_hole_area by that bound alone, without measuring them.
    sure_small = int(np.sqrt(2 * np.pi * max(max_hole_area - 1, 0)))

    def small(h: int) -> bool:
        border = contours[h]
        return len(border) <= sure_small or (
            _hole_pixels(labels, border, max_hole_area) <= max_hole_area
        )

    holes = np.flatnonzero(np.isin(parents, keep))
    if keep_largest:
        # Fill the big holes' polygons back to background, then redraw their borders.
        big = [contours[h] for h in holes if max_hole_area <= 0 or not small(h)]
        if big:
            cv2.drawContours(out, big, -1, 0, cv2.FILLED)
            cv2.drawContours(out, big, -1, 1, 1)
    else:
        filled = [contours[h] for h in holes if small(h)]
        if filled:
            cv2.drawContours(out, filled, -1, 1, cv2.FILLED)
    return out


def _hole_pixels(labels: np.ndarray, hole: np.ndarray, max_hole_area: int) -> int:
    """Background pixels inside a hole's border. Its polygon runs through the centres of the
    person pixels around the hole, so by Pick's theorem it holds at most area + 1 pixels:
    only larger polygons need counting."""
    area = cv2.contourArea(hole)
    if area + 1 <= max_hole_area:
        return int(area)
    x, y, w, h = cv2.boundingRect(hole)
    region = np.zeros((h, w), np.uint8)
    cv2.drawContours(region, [hole - (x, y)], 0, 1, cv2.FILLED)
    return int(np.count_nonzero(region & (labels[y : y + h, x : x + w] == 0)))


def largest_component(labels: np.ndarray) -> np.ndarray:
    """0/1 labels with only the largest 8-connected foreground component kept."""
    return clean(np.ascontiguousarray(labels), keep_largest=True, max_hole_area=0)


def fill_holes(labels: np.ndarray, max_area: int) -> np.ndarray:
    """Background components enclosed by the person and no larger than max_area become person."""
    return clean(np.ascontiguousarray(labels), keep_largest=False, max_hole_area=max_area)


def snap_edges(
    gray: np.ndarray, labels: np.ndarray, radius: int, window: int, min_contrast: float
) -> np.ndarray:
    """0/1 labels whose boundary is moved to where the luma says half of a pixel is person.

    Video keeps luma at full resolution but chroma at half (4:2:0), and a silhouette pixel's
    value is the mix of person and background by the share of it the person covers. Each
    pixel within `radius` of the boundary is compared with the mean luma of the person
    pixels (F) and of the background pixels (B) at least one pixel away from the boundary
    in its (2 window + 1)^2 neighbourhood: alpha = (I - B) / (F - B) >= 1/2 makes it person.
    Where F and B differ by less than min_contrast gray levels the cut's label stays.
    """
    if radius <= 0 or not labels.any():
        return labels
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    inner = cv2.erode(labels, cross)
    outer = cv2.erode(1 - labels, cross)
    ring_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    ring = cv2.dilate(labels, ring_kernel) != cv2.erode(labels, ring_kernel)
    size = (2 * window + 1, 2 * window + 1)
    # Integer sums: 8-bit luma over windows up to 15 x 15 fits in 16 bits (255 * 225 < 2^16).
    depth = cv2.CV_16U if (2 * window + 1) ** 2 * 255 < 65536 else cv2.CV_32F

    # The four window sums (person and background counts, and their luma) in one filter
    # pass over a 4-channel image, and one gather at the ring's pixels.
    channels = [inner, outer, cv2.multiply(gray, inner), cv2.multiply(gray, outer)]
    sums = cv2.boxFilter(cv2.merge(channels), depth, size, normalize=False)
    pix = np.flatnonzero(ring)
    n_in, n_out, sum_in, sum_out = sums.reshape(-1, 4)[pix].astype(np.float32).T
    seen = (n_in > 0) & (n_out > 0)
    pix, n_in, n_out, sum_in, sum_out = (v[seen] for v in (pix, n_in, n_out, sum_in, sum_out))
    f = sum_in / n_in
    b = sum_out / n_out
    contrast = f - b
    keep = np.abs(contrast) >= min_contrast
    pix, f, b, contrast = pix[keep], f[keep], b[keep], contrast[keep]
    alpha = (gray.ravel()[pix] - b) / contrast
    out = labels.copy()
    out.ravel()[pix] = alpha >= 0.5
    return out


def cut_thin_parts(labels: np.ndarray, radius: int) -> np.ndarray:
    """0/1 labels without the parts thinner than 2 radius + 1 pixels that hang off the
    largest component (an object's 1-2 px anti-aliased rim that touches the person): the
    largest component of the opened labels, grown back by radius + 1, masks the labels, so
    the silhouette keeps its own pixels."""
    if radius <= 0 or not labels.any():
        return labels
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    core = clean(cv2.morphologyEx(labels, cv2.MORPH_OPEN, kernel), True, 0)
    if not core.any():
        return labels
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 3, 2 * radius + 3))
    return cv2.bitwise_and(labels, cv2.dilate(core, grow))
