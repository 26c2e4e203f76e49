"""Place the synthetic camera in front of the subject so the whole motion stays in view."""

import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.synth.config import CameraConfig

UP = np.array([0.0, 1.0, 0.0])  # BVH convention: Y up


def intrinsics(image_size: tuple[int, int], hfov_deg: float) -> np.ndarray:
    """Square pixels, principal point at the image centre (OpenCV pixel centres)."""
    width, height = image_size
    focal = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    return np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]])


def look_at(
    eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP
) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a camera at `eye` looking at `target` (x right, y down, z forward)."""
    forward = target - eye
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down
        right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right = right / np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward])
    return R, -R @ eye


def facing_direction(world_pos: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """Horizontal unit vector the subject faces, from its shoulders (or hips) in one frame."""
    for left, right in (
        ("upper_arm_l", "upper_arm_r"),
        ("shoulder_l", "shoulder_r"),
        ("thigh_l", "thigh_r"),
    ):
        if left in roles and right in roles:
            across = world_pos[roles[left]] - world_pos[roles[right]]
            across = across - UP * (across @ UP)
            if np.linalg.norm(across) > 1e-6:
                forward = np.cross(across, UP)
                return forward / np.linalg.norm(forward)
    return np.array([0.0, 0.0, 1.0])


def _rotate_about_up(vector: np.ndarray, angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    x, _, z = vector
    return np.array([c * x + s * z, 0.0, -s * x + c * z])


def fit_camera(
    points: np.ndarray,
    forward: np.ndarray,
    config: CameraConfig,
    image_size: tuple[int, int],
    unit_cm: float,
    rng: np.random.Generator,
) -> Camera:
    """A camera in front of the subject whose view holds every point (plus a margin).

    points: (N, 3) world positions over the whole motion (e.g. the body's extremes). The camera
    stands at `height_m`, looks at the centre of the points' bounding box, and is pulled back
    just far enough for all points to lie inside the central `fill` x `width_fill` of the image.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    per_m = 100.0 / unit_cm  # world units per metre
    margin = config.margin_m * per_m
    near = config.near_m * per_m
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    target = centre
    ground = np.array([centre[0], 0.0, centre[2]])
    jitter = np.radians(config.azimuth_jitter_deg) * rng.uniform(-1.0, 1.0)
    toward_camera = _rotate_about_up(np.asarray(forward, dtype=np.float64), jitter)
    toward_camera = toward_camera / np.linalg.norm(toward_camera)
    height = config.height_m * per_m
    K = intrinsics(image_size, config.hfov_deg)
    width_px, height_px = image_size
    u_band = 0.5 * config.width_fill * width_px
    v_band = 0.5 * config.fill * height_px

    def pose_at(distance: float) -> tuple[np.ndarray, np.ndarray]:
        return look_at(ground + toward_camera * distance + UP * height, target)

    def fits(distance: float) -> bool:
        R, t = pose_at(distance)
        cam = points @ R.T + t
        z = cam[:, 2] - margin  # the flesh nearest the camera
        if np.any(z <= near):
            return False
        # Offsets from the image centre (the principal point) in pixels.
        u_far = K[0, 0] * (np.abs(cam[:, 0]) + margin) / z
        v_far = K[1, 1] * (np.abs(cam[:, 1]) + margin) / z
        return bool(np.all(u_far <= u_band) and np.all(v_far <= v_band))

    extent = float(np.linalg.norm(hi - lo)) + 2 * margin + near
    far = max(extent, per_m)
    while not fits(far):
        far *= 2.0
        if far > 1e4 * per_m:
            raise ValueError("cannot fit the motion in view")
    close = 0.0
    for _ in range(40):
        middle = 0.5 * (close + far)
        if fits(middle):
            far = middle
        else:
            close = middle
    R, t = pose_at(far)
    return Camera(image_size=image_size, K=K, R=R, t=t, world_unit_m=unit_cm / 100.0)
