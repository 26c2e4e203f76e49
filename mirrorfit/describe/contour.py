"""The silhouette's outer contour, sampled at points evenly spaced along its length."""

import cv2
import numpy as np


def outer_contours(mask: np.ndarray) -> list[np.ndarray]:
    """The outer contours of a 0/255 mask's components, each (n, 2) int32 (x, y)."""
    found, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return [c.reshape(-1, 2) for c in found]


def sample_contour(contour: np.ndarray, n_points: int) -> np.ndarray:
    """(n_points, 2) float32 points evenly spaced by arc length along a closed contour."""
    points = np.asarray(contour, np.float64).reshape(-1, 2)
    if len(points) == 0:
        return np.zeros((0, 2), np.float32)
    closed = np.vstack([points, points[:1]])
    step = np.hypot(*np.diff(closed, axis=0).T)
    length = np.concatenate([[0.0], np.cumsum(step)])
    if length[-1] <= 0:
        return np.repeat(points[:1], n_points, axis=0).astype(np.float32)
    at = np.arange(n_points) * (length[-1] / n_points)
    x = np.interp(at, length, closed[:, 0])
    y = np.interp(at, length, closed[:, 1])
    return np.stack([x, y], axis=1).astype(np.float32)
