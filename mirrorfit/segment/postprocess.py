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
    outers = [i for i in range(len(contours)) if hierarchy[i][3] < 0]
    if not outers:
        return labels
    if keep_largest:
        keep = [max(outers, key=lambda i: cv2.contourArea(contours[i]))]
        out = np.zeros_like(labels)
    else:
        keep, out = outers, labels.copy()
    for outer in keep:
        # A hole's border is traced on the person pixels around it: fill the hole's polygon
        # back to background, then redraw its border as person.
        holes = []
        child = hierarchy[outer][2]
        while child >= 0:
            holes.append(child)
            child = hierarchy[child][0]
        if keep_largest:
            cv2.drawContours(out, [contours[outer]], 0, 1, cv2.FILLED)
            big = [
                h
                for h in holes
                if max_hole_area <= 0
                or _hole_pixels(labels, contours[h], max_hole_area) > max_hole_area
            ]
        else:
            small = [
                h
                for h in holes
                if _hole_pixels(labels, contours[h], max_hole_area) <= max_hole_area
            ]
            for h in small:
                cv2.drawContours(out, [contours[h]], 0, 1, cv2.FILLED)
            big = []
        for h in big:
            cv2.drawContours(out, [contours[h]], 0, 0, cv2.FILLED)
            cv2.drawContours(out, [contours[h]], 0, 1, 1)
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
