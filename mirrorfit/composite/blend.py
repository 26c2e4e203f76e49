"""Blend a premultiplied garment layer over a frame, inside the layer's box only."""

import cv2
import numpy as np


def over(frame: np.ndarray, box: tuple[int, int, int, int], rgba: np.ndarray) -> None:
    """frame[box] = rgb + frame[box] * (1 - alpha), in place; rgba (h, w, 4) is premultiplied.

    OpenCV's saturating uint8 arithmetic keeps this a few passes over the box, whatever the
    frame's size.
    """
    x, y, w, h = box
    region = frame[y : y + h, x : x + w]
    keep = cv2.cvtColor(255 - rgba[..., 3], cv2.COLOR_GRAY2RGB)
    cv2.multiply(region, keep, dst=region, scale=1.0 / 255.0)
    cv2.add(region, np.ascontiguousarray(rgba[..., :3]), dst=region)
