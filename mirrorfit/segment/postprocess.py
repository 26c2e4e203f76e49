"""Clean-up of a label image: keep the largest person component, fill small holes."""

import cv2
import numpy as np


def _components(binary: np.ndarray, connectivity: int):
    """cv2's components with stats, with 16-bit labels where they cannot overflow (faster):
    an image of n pixels has at most n / 4 8-connected or n / 2 4-connected components."""
    most = binary.size // (4 if connectivity == 8 else 2) + 1
    ltype = cv2.CV_16U if most < 65535 else cv2.CV_32S
    return cv2.connectedComponentsWithStats(binary, connectivity=connectivity, ltype=ltype)


def largest_component(labels: np.ndarray) -> np.ndarray:
    """0/1 labels with only the largest 8-connected foreground component kept."""
    count, comp, stats, _ = _components(labels, 8)
    if count <= 2:
        return labels
    keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return cv2.compare(comp, keep, cv2.CMP_EQ) & np.uint8(1)


def fill_holes(labels: np.ndarray, max_area: int) -> np.ndarray:
    """Background components not touching the border and no larger than max_area become person."""
    if max_area <= 0:
        return labels
    background = (labels == 0).astype(np.uint8)
    count, comp, stats, _ = _components(background, 4)
    if count <= 2:
        return labels
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    w, h = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    H, W = labels.shape
    inner = (x > 0) & (y > 0) & (x + w < W) & (y + h < H)
    small = inner & (stats[:, cv2.CC_STAT_AREA] <= max_area)
    small[0] = False  # label 0 is the person itself
    if not small.any():
        return labels
    return np.where(small[comp], np.uint8(1), labels)
