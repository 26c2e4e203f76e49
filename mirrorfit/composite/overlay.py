"""The debug video's drawings: the mask's outline, detected markers, the reprojected skeleton."""

import cv2
import numpy as np

# RGB: the suit's marker classes 0 cyan, 1 purple, 2 red (as markers.npz's hue_class).
MARKER_RGB = ((0, 255, 255), (170, 60, 255), (255, 40, 40))
OUTLINE_RGB = (255, 255, 0)
BONE_RGB = (255, 255, 255)
JOINT_RGB = (255, 140, 0)


def line_width(height: int) -> int:
    """Stroke width in pixels for a frame of this height (2 at 1080 rows, at least 1)."""
    return max(1, round(height / 540))


def draw_mask_outline(image: np.ndarray, mask: np.ndarray) -> None:
    """The outer contours of the mask's person, in place."""
    contours, _ = cv2.findContours(
        (mask > 127).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    cv2.drawContours(image, contours, -1, OUTLINE_RGB, line_width(image.shape[0]), cv2.LINE_AA)


def draw_markers(image: np.ndarray, xy: np.ndarray, hue_class: np.ndarray) -> None:
    """A ring in its class's colour around each detected marker centroid, in place."""
    width = line_width(image.shape[0])
    radius = 3 * width + 2
    for (x, y), cls in zip(np.asarray(xy).tolist(), np.asarray(hue_class).tolist(), strict=True):
        colour = MARKER_RGB[int(cls)] if 0 <= int(cls) < len(MARKER_RGB) else (255, 255, 255)
        centre = (round(x), round(y))
        cv2.circle(image, centre, radius, (0, 0, 0), width + 2, cv2.LINE_AA)
        cv2.circle(image, centre, radius, colour, width, cv2.LINE_AA)


def draw_skeleton(
    image: np.ndarray, joints_px: np.ndarray, parents: np.ndarray, in_front: np.ndarray
) -> None:
    """Bones (parent to child) and joints projected into the image, in place.

    in_front: (J,) bool, joints in front of the camera; bones touching others are skipped.
    """
    width = line_width(image.shape[0])
    points = np.round(np.asarray(joints_px)).astype(np.int64)
    for child, parent in enumerate(np.asarray(parents).tolist()):
        if parent >= 0 and in_front[child] and in_front[parent]:
            a, b = tuple(points[parent].tolist()), tuple(points[child].tolist())
            cv2.line(image, a, b, BONE_RGB, width, cv2.LINE_AA)
    for joint in np.flatnonzero(in_front).tolist():
        cv2.circle(image, tuple(points[joint].tolist()), 2 * width + 1, JOINT_RGB, -1, cv2.LINE_AA)
