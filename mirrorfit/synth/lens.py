"""Render through a distorting lens: draw an ideal pinhole image, then remap it.

OpenCV's lens model (k1 k2 p1 p2 k3, `Camera.dist`) maps ideal normalised coordinates to
observed ones. To make the observed frame, each of its pixels looks up the ideal pixel it
came from (undistortion of the pixel grid, once per clip) in a pinhole render. Barrel
distortion (k1 < 0) shows more of the scene than the pinhole of the same K, so the pinhole
render is drawn on a canvas padded to cover every looked-up pixel (its principal point moves
by the pad; focal lengths stay). RGB and coverage alpha are remapped together, bilinearly,
so the mask (alpha >= 1/2) stays exact to within the resampling.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.errors import ConfigError
from mirrorfit.io.camera import Camera

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
PAD_MARGIN_PX = 2  # beyond the farthest looked-up pixel, for the bilinear neighbours


def undistort_points(camera: Camera, pixels: np.ndarray, K_out: np.ndarray | None = None):
    """Observed (distorted) pixels (..., 2) -> ideal pinhole pixels through K_out (default K)."""
    pixels = np.asarray(pixels, dtype=np.float64)
    flat = pixels.reshape(-1, 1, 2)
    K_out = camera.K if K_out is None else K_out
    ideal = cv2.undistortPoints(flat, camera.K, camera.dist, P=K_out, criteria=UNDISTORT_CRITERIA)
    return ideal.reshape(pixels.shape)


def check_monotonic(camera: Camera) -> None:
    """Refuse a radial polynomial that folds back inside the image (no unique inverse there)."""
    k1, k2, _, _, k3 = camera.dist
    w, h = camera.image_size
    fx, fy = camera.K[0, 0], camera.K[1, 1]
    corner = max(abs(-camera.K[0, 2]), abs(w - 1 - camera.K[0, 2])) / fx
    corner_y = max(abs(-camera.K[1, 2]), abs(h - 1 - camera.K[1, 2])) / fy
    r = np.linspace(0.0, 1.3 * np.hypot(corner, corner_y), 400)
    r_dist = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    if np.any(np.diff(r_dist) <= 0) or np.any(r_dist[1:] <= 0):
        raise ConfigError(
            f"distortion {list(np.round(camera.dist, 4))} folds the image back on itself within"
            " the frame; use smaller coefficients"
        )


@dataclass
class Lens:
    """The remap from a padded pinhole render to the observed (distorted) frame."""

    camera: Camera  # the true camera, with its distortion
    render_camera: Camera  # pinhole (dist 0) on the padded canvas
    pad: tuple[int, int, int, int]  # left, top, right, bottom
    _map1: np.ndarray
    _map2: np.ndarray

    def pad_image(self, image: np.ndarray) -> np.ndarray:
        """A frame-sized backdrop widened to the render canvas (its edges mirrored)."""
        left, top, right, bottom = self.pad
        return cv2.copyMakeBorder(image, top, bottom, left, right, cv2.BORDER_REFLECT_101)

    def remap(self, image: np.ndarray) -> np.ndarray:
        """An image of the render canvas (RGB, RGBA or a mask) as the distorting lens sees it."""
        return cv2.remap(
            image, self._map1, self._map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )

    def remap_labels(self, labels: np.ndarray) -> np.ndarray:
        """A label image of the render canvas (e.g. marker ids) through the lens, unblended."""
        return cv2.remap(
            labels, self._map1, self._map2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
        )

    def remap_mask(self, mask: np.ndarray) -> np.ndarray:
        """A 0/255 mask of the render canvas through the lens, thresholded at one half."""
        return np.where(self.remap(mask) >= 128, 255, 0).astype(np.uint8)


def make_lens(camera: Camera) -> Lens | None:
    """The lens of `camera`; None for a pinhole (dist all zero): render directly."""
    if not np.any(camera.dist):
        return None
    check_monotonic(camera)
    w, h = camera.image_size
    # Where every observed pixel looks in the ideal image of the same K.
    us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = undistort_points(camera, np.stack([us, vs], axis=-1))
    left = max(0, int(np.ceil(-ideal[..., 0].min())) + PAD_MARGIN_PX)
    top = max(0, int(np.ceil(-ideal[..., 1].min())) + PAD_MARGIN_PX)
    right = max(0, int(np.ceil(ideal[..., 0].max() - (w - 1))) + PAD_MARGIN_PX)
    bottom = max(0, int(np.ceil(ideal[..., 1].max() - (h - 1))) + PAD_MARGIN_PX)
    K_render = camera.K.copy()
    K_render[0, 2] += left
    K_render[1, 2] += top
    render_camera = Camera(
        image_size=(w + left + right, h + top + bottom),
        K=K_render,
        R=camera.R,
        t=camera.t,
        world_unit_m=camera.world_unit_m,
    )
    map_x = (ideal[..., 0] + left).astype(np.float32)
    map_y = (ideal[..., 1] + top).astype(np.float32)
    map1, map2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)  # fixed point: faster remap
    return Lens(camera, render_camera, (left, top, right, bottom), map1, map2)
