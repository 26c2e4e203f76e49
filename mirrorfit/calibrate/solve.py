"""Intrinsics and lens from many board views (OpenCV), and the world frame from one view."""

from dataclasses import dataclass

import cv2
import numpy as np

CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass
class Intrinsics:
    K: np.ndarray  # (3, 3)
    dist: np.ndarray  # (5,) k1 k2 p1 p2 k3
    rms_px: float  # over every corner of the views used
    view_rms_px: np.ndarray  # (n_views,)
    views: np.ndarray  # indices (into the views given) used in the final fit


def _fit(object_points, image_points, image_size, flags):
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [object_points.astype(np.float32)] * len(image_points),
        [p.astype(np.float32).reshape(-1, 1, 2) for p in image_points],
        tuple(int(v) for v in image_size),
        None,
        None,
        flags=flags,
        criteria=CALIB_CRITERIA,
    )
    view_rms = np.empty(len(image_points))
    for k, (points, rvec, tvec) in enumerate(zip(image_points, rvecs, tvecs, strict=True)):
        projected = cv2.projectPoints(object_points, rvec, tvec, K, dist)[0].reshape(-1, 2)
        view_rms[k] = np.sqrt(np.mean(np.sum((projected - points) ** 2, axis=1)))
    return float(rms), K, np.asarray(dist, dtype=np.float64).reshape(-1)[:5], view_rms


def calibrate_intrinsics(
    object_points: np.ndarray,
    image_points: list[np.ndarray],
    image_size: tuple[int, int],
    fix_k3: bool = True,
    fix_tangential: bool = True,
    outlier_factor: float = 3.0,
    min_views: int = 5,
) -> Intrinsics:
    """cv2.calibrateCamera over the views; views with an RMS above `outlier_factor` times the
    median (a mis-ordered or mis-refined detection) are dropped once and the fit is redone."""
    flags = 0
    if fix_k3:
        flags |= cv2.CALIB_FIX_K3
    if fix_tangential:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    views = np.arange(len(image_points))
    rms, K, dist, view_rms = _fit(object_points, image_points, image_size, flags)
    keep = view_rms <= outlier_factor * np.median(view_rms)
    if not np.all(keep) and keep.sum() >= min_views:
        views = views[keep]
        rms, K, dist, view_rms = _fit(
            object_points, [image_points[k] for k in views], image_size, flags
        )
    out = np.zeros(5)
    out[: len(dist)] = dist
    return Intrinsics(K, out, rms, view_rms, views)


def world_axes(up: str) -> np.ndarray:
    """(3, 3) board -> world rotation of a board lying on the floor of a world whose `up` is
    one of +y, -y, +z, ...: board x along the first world axis across `up`, board z = -up
    (into the floor: the printed side faces up), y = z cross x."""
    sign = -1.0 if up[0] == "-" else 1.0
    axis = "xyz".index(up[1])
    up_vec = np.zeros(3)
    up_vec[axis] = sign
    x = np.eye(3)[0 if axis != 0 else 1]
    z = -up_vec
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def world_pose(
    K: np.ndarray,
    dist: np.ndarray,
    object_points: np.ndarray,
    corners: np.ndarray,
    board_centre: np.ndarray,
    up: str,
) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, rms_px): the camera in the world of a board on the floor, its grid centre at the
    origin. PnP gives board -> camera (x_cam = Rb X_board + tb); with X_board = M^T X_world +
    c: R = Rb M^T, t = Rb c + tb."""
    ok, rvec, tvec = cv2.solvePnP(
        object_points, corners.reshape(-1, 1, 2), K, dist, flags=cv2.SOLVEPNP_IPPE
    )
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(object_points, corners.reshape(-1, 1, 2), K, dist)
    rvec, tvec = cv2.solvePnPRefineLM(object_points, corners.reshape(-1, 1, 2), K, dist, rvec, tvec)
    projected = cv2.projectPoints(object_points, rvec, tvec, K, dist)[0].reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((projected - corners) ** 2, axis=1))))
    Rb = cv2.Rodrigues(rvec)[0]
    M = world_axes(up)
    R = Rb @ M.T
    t = Rb @ board_centre + tvec.reshape(3)
    return R, t, rms
