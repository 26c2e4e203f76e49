"""`--root center` framing: one fixed camera, the subject kept at 60-85 % of the image height.

A fixed camera fitted to a whole clip frames it by its most extreme pose, so a clip that
crouches, or many clips joined, shows the subject small most of the time. Instead the camera
stands level and still, and the subject is moved, smoothly and per segment, like a camera
operator would follow it: along the camera's axis so that its height in the image stays
within [min_fill, fill], and vertically so that its (smoothed) middle stays at the camera's
height. Both moves are pure translations of the root, so pose.bvh, which holds the rendered
motion, stays the exact truth of the picture. Where no distance gives both the minimum height
and a body fully in view (a pose much wider than tall), being in view wins.
"""

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from mirrorfit.io.camera import Camera
from mirrorfit.synth.camera_fit import UP, _rotate_about_up, intrinsics, look_at
from mirrorfit.synth.config import CameraConfig
from mirrorfit.synth.root import local_linear_smooth

VIEW_BAND = 0.96  # the body stays within this central share of the image height (any width)
SMOOTH_ROUNDS = 30  # smooth-then-clip rounds of the distance curve
BISECTION_STEPS = 40


@dataclass
class Framing:
    camera: Camera
    shift: np.ndarray  # (F, 3) world translation added to the subject in each frame
    predicted_share: np.ndarray  # (F,) planned height share from the view points


def _shares(
    cam: np.ndarray, distance: np.ndarray, K: np.ndarray, size, margin: float, near: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points (F, P, 3) in camera coordinates relative to the anchor plane and distances
    (F,): (height share with the margin, without it, whether everything is in view)."""
    width, height = size
    z = cam[..., 2] + distance[:, None]
    ok = np.all(z - margin > near, axis=1)
    z = np.maximum(z, near + margin + 1e-9)
    v = K[1, 1] * cam[..., 1] / z
    grown = K[1, 1] * margin / (z - margin)
    outer = (np.max(v + grown, axis=1) - np.min(v - grown, axis=1)) / height
    inner = (np.max(v, axis=1) - np.min(v, axis=1)) / height
    u_far = K[0, 0] * (np.abs(cam[..., 0]) + margin) / (z - margin)
    v_far = K[1, 1] * (np.abs(cam[..., 1]) + margin) / (z - margin)
    ok &= np.all(u_far <= 0.5 * width, axis=1) & np.all(v_far <= 0.5 * VIEW_BAND * height, axis=1)
    return outer, inner, ok


def _bisect(test, lo: np.ndarray, hi: np.ndarray, want_low: bool) -> np.ndarray:
    """Per frame, the boundary where test(d) flips; test is True at hi if want_low (smallest
    d passing), True at lo otherwise (largest d passing)."""
    lo, hi = lo.copy(), hi.copy()
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        passed = test(mid)
        if want_low:
            hi = np.where(passed, mid, hi)
            lo = np.where(passed, lo, mid)
        else:
            lo = np.where(passed, mid, lo)
            hi = np.where(passed, hi, mid)
    return hi if want_low else lo


def frame_subject(
    points: np.ndarray,
    segments: list[tuple[int, int]],
    forward: np.ndarray,
    config: CameraConfig,
    image_size: tuple[int, int],
    unit_cm: float,
    fps: float,
    smoothing_s: float,
    rng: np.random.Generator,
) -> Framing:
    """The camera and the per-frame subject shift for body surface points (F, P, 3)."""
    points = np.asarray(points, dtype=np.float64)
    n_frames = len(points)
    per_m = 100.0 / unit_cm
    margin, near = config.margin_m * per_m, config.near_m * per_m
    jitter = np.radians(config.azimuth_jitter_deg) * rng.uniform(-1.0, 1.0)
    toward = _rotate_about_up(np.asarray(forward, dtype=np.float64), jitter)
    toward /= np.linalg.norm(toward)
    look = -toward  # the camera's axis, level
    right = np.cross(look, UP)
    K = intrinsics(image_size, config.hfov_deg)
    sigma = max(smoothing_s * fps, 1e-3)

    # The subject's vertical middle, smoothed per segment: it is lifted to the camera's height.
    # Followed closely (a quarter of the drift's smoothing): a brief crouch seen from a camera
    # at standing height would otherwise sit so low that it could not be shown big enough.
    middle = 0.5 * (points[..., 1].max(axis=1) + points[..., 1].min(axis=1))
    smooth_middle = np.empty(n_frames)
    for a, b in segments:
        smooth_middle[a:b] = local_linear_smooth(middle[a:b, None], sigma / 4)[:, 0]
    camera_height = float(np.median(smooth_middle))
    lift = camera_height - smooth_middle

    # Camera coordinates relative to a camera at the anchor (x, z = 0) after the lift.
    cam = np.empty_like(points)
    cam[..., 0] = points @ right
    cam[..., 1] = smooth_middle[:, None] - points[..., 1]
    cam[..., 2] = points @ look

    def too_big_or_out(d):  # True where the body is small enough and wholly in view
        outer, _, ok = _shares(cam, d, K, image_size, margin, near)
        return ok & (outer <= config.fill)

    def big_enough(d):
        _, inner, _ = _shares(cam, d, K, image_size, margin, near)
        return inner >= config.min_fill

    reach = float(np.abs(cam).max()) + margin + near
    lo = np.full(n_frames, reach * 1e-3)
    hi = np.full(n_frames, reach)
    while not np.all(too_big_or_out(hi)):
        hi = np.where(too_big_or_out(hi), hi, hi * 2.0)
        if hi.max() > 1e4 * per_m:
            raise ValueError("cannot fit the motion in view")
    nearest = _bisect(too_big_or_out, lo, hi, want_low=True)
    farthest = _bisect(big_enough, np.maximum(nearest, lo), hi * 4.0, want_low=False)
    farthest = np.maximum(farthest, nearest)

    # A smooth distance curve inside [nearest, farthest], as near as it may be (bigger subject).
    low, high = np.log(nearest), np.log(farthest)
    curve = low.copy()
    for _ in range(SMOOTH_ROUNDS):
        for a, b in segments:
            curve[a:b] = gaussian_filter1d(curve[a:b], sigma / 2, mode="nearest")
        curve = np.maximum(np.minimum(curve, high), low)
    distance = np.exp(curve)
    _, predicted, _ = _shares(cam, distance, K, image_size, margin, near)

    camera_distance = float(np.median(distance))
    centre = toward * camera_distance + UP * camera_height
    R, t = look_at(centre, centre + look)
    shift = look[None] * (distance - camera_distance)[:, None] + UP[None] * lift[:, None]
    camera = Camera(image_size=image_size, K=K, R=R, t=t, world_unit_m=unit_cm / 100.0)
    return Framing(camera=camera, shift=shift, predicted_share=predicted)
