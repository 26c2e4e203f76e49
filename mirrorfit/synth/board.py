"""A calibration clip's checkerboard: its printed layout and its path through a fixed camera's view.

Board coordinates (world units): inner corner (i, j) at (i s, j s, 0), i along a row of
`cols` corners, j down the `rows`; z = x cross y points into the board, away from a viewer
of its printed side. The square outside corner 0 is black (a square is black where
floor(x / s) + floor(y / s) is even), so with one odd and one even corner count the printed
board tells its corner 0 from the others. A white border `margin` squares wide surrounds
the squares.

The clip: the board lies flat on the floor, printed side up, its grid centre at the world
origin, rows along world +X and columns along +Z (board z = world -Y), for the first
`floor_frames` frames (frame 0 is the origin frame); then it is lifted and carried through a
sequence of key poses spread over the image, at distances where it covers a good share of the
frame, tilted up to `max_tilt_deg`, and smoothly interpolated between them.
"""

import re
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from mirrorfit.errors import ConfigError
from mirrorfit.io.camera import Camera
from mirrorfit.synth.board_config import BoardClipConfig
from mirrorfit.synth.camera_fit import intrinsics, look_at

# Board axes in the world when it lies on the floor (columns of board -> world rotation).
FLOOR_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class Board:
    cols: int  # inner corners along a row
    rows: int  # inner corners down a column
    square: float  # world units
    margin: float = 1.0  # white border, in squares

    def object_points(self) -> np.ndarray:
        """(rows * cols, 3) inner corners in board coordinates, row after row (OpenCV's order)."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * self.square

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.cols - 1) / 2, (self.rows - 1) / 2, 0.0]) * self.square

    def printed_extent(self) -> tuple[float, float, float, float]:
        """x0, y0, x1, y1 of the printed sheet (squares plus border) in board coordinates."""
        out = (1.0 + self.margin) * self.square
        return (
            -out,
            -out,
            (self.cols - 1) * self.square + out,
            (self.rows - 1) * self.square + out,
        )

    def outline(self) -> np.ndarray:
        """(4, 3) corners of the printed sheet."""
        x0, y0, x1, y1 = self.printed_extent()
        return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)

    @property
    def width(self) -> float:
        x0, _, x1, _ = self.printed_extent()
        return x1 - x0


def parse_board(text: str) -> tuple[int, int]:
    """'9x6' -> (9, 6): inner corners along a row and down a column."""
    m = re.match(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$", text or "")
    if not m:
        raise ConfigError(
            f"board must look like COLSxROWS of inner corners (e.g. 9x6), got {text!r}"
        )
    cols, rows = int(m.group(1)), int(m.group(2))
    if not (3 <= cols <= 64 and 3 <= rows <= 64):
        raise ConfigError(f"board {text!r}: each count of inner corners must be within 3..64")
    return cols, rows


def floor_pose(board: Board) -> np.ndarray:
    """(4, 4) board -> world on the floor: grid centre at the origin, rows along +X."""
    pose = np.eye(4)
    pose[:3, :3] = FLOOR_ROTATION
    pose[:3, 3] = -FLOOR_ROTATION @ board.centre
    return pose


def board_camera(
    board: Board,
    image_size: tuple[int, int],
    hfov_deg: float,
    height: float,
    config: BoardClipConfig,
    rng: np.random.Generator,
    world_unit_m: float,
) -> Camera:
    """A camera at `height` (world units) looking at the floor board at the origin, from a
    random azimuth and from as far as makes the board `origin_fill` of the image width
    (nearer views would look down more steeply than `max_elevation_deg`)."""
    K = intrinsics(image_size, hfov_deg)
    distance = K[0, 0] * board.width / (config.origin_fill * image_size[0])
    distance = max(distance, height / np.sin(np.radians(config.max_elevation_deg)))
    horizontal = np.sqrt(max(distance**2 - height**2, 1e-6))
    azimuth = rng.uniform(0.0, 2 * np.pi)
    eye = np.array([horizontal * np.sin(azimuth), height, horizontal * np.cos(azimuth)])
    R, t = look_at(eye, np.zeros(3))
    return Camera(image_size=image_size, K=K, R=R, t=t, world_unit_m=world_unit_m)


def _in_view(camera: Camera, points_world: np.ndarray, margin_px: float) -> bool:
    pixels, depth = camera.project(points_world)
    w, h = camera.image_size
    inside = (pixels >= margin_px) & (pixels <= np.array([w - 1, h - 1]) - margin_px)
    return bool(np.all(depth > 0) and np.all(inside))


def _key_pose(
    board: Board, camera: Camera, config: BoardClipConfig, target_px: np.ndarray, rng
) -> np.ndarray | None:
    """A carried pose near `target_px`, wholly in view; None if none found in a few tries."""
    w, _ = camera.image_size
    fx = camera.K[0, 0]
    outline = board.outline() - board.centre
    for attempt in range(40):
        shrink = 0.97**attempt  # later tries: smaller and nearer the image centre
        fill = rng.uniform(*config.fill) * shrink
        depth = fx * board.width / (fill * w)
        centre_px = (1 - (1 - shrink) * 4) * target_px + (1 - shrink) * 4 * camera.K[:2, 2]
        if attempt > 25:
            centre_px = camera.K[:2, 2]
        ray = np.linalg.solve(camera.K, np.array([*centre_px, 1.0]))
        centre_cam = ray / ray[2] * depth
        # Facing the camera (board z along the ray), then tilted about a random in-plane axis.
        forward = centre_cam / np.linalg.norm(centre_cam)
        roll = np.radians(rng.uniform(-config.max_roll_deg, config.max_roll_deg))
        tilt = np.radians(rng.uniform(config.min_tilt_deg, config.max_tilt_deg))
        axis_angle = rng.uniform(0, 2 * np.pi)
        facing = Rotation.align_vectors([forward], [[0.0, 0.0, 1.0]])[0]
        tilt_axis = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
        rot_cam = (
            facing * Rotation.from_rotvec(tilt * tilt_axis) * Rotation.from_rotvec([0, 0, roll])
        ).as_matrix()
        corners_cam = outline @ rot_cam.T + centre_cam
        corners_world = (corners_cam - camera.t) @ camera.R
        if _in_view(camera, corners_world, margin_px=4.0):
            pose = np.eye(4)
            pose[:3, :3] = camera.R.T @ rot_cam
            pose[:3, 3] = camera.R.T @ (centre_cam - camera.t) - pose[:3, :3] @ board.centre
            return pose
    return None


def _smooth(s: np.ndarray) -> np.ndarray:
    return s * s * (3 - 2 * s)


def board_path(
    board: Board, camera: Camera, config: BoardClipConfig, rng: np.random.Generator
) -> np.ndarray:
    """(n_frames, 4, 4) board -> world per frame: on the floor, then carried through key poses."""
    w, h = camera.image_size
    n_keys = int(np.ceil((config.n_frames - config.floor_frames) / config.key_every)) + 1
    # Key positions stratified over a 3 x 3 grid of the image (its corners matter for the
    # lens), visited in a random order, jittered within their cells.
    cells = np.stack(np.meshgrid(np.arange(3), np.arange(3)), -1).reshape(-1, 2)
    targets = []
    while len(targets) < n_keys:
        for cell in rng.permutation(cells):
            jitter = rng.uniform(-0.5, 0.5, 2)
            targets.append((cell + 0.5 + jitter * 0.6) / 3.0 * np.array([w, h]))
    keys = [floor_pose(board)]
    for target in targets[:n_keys]:
        pose = _key_pose(board, camera, config, np.asarray(target), rng)
        keys.append(pose if pose is not None else keys[-1])
    rotations = Rotation.from_matrix(np.stack([k[:3, :3] for k in keys]))
    # Interpolate the grid centre (not corner 0), so the board turns about its middle.
    centres = np.stack([k[:3, :3] @ board.centre + k[:3, 3] for k in keys])
    # The key times: the floor key holds through floor_frames, then one key every key_every.
    key_times = np.array([config.floor_frames - 1 + i * config.key_every for i in range(len(keys))])
    frames = np.arange(config.n_frames)
    seg = np.clip(np.searchsorted(key_times, frames, side="right") - 1, 0, len(keys) - 2)
    local = np.clip((frames - key_times[seg]) / config.key_every, 0.0, 1.0)
    eased = _smooth(local)
    slerp = Slerp(np.arange(len(keys)), rotations)
    rot = slerp(np.clip(seg + eased, 0, len(keys) - 1)).as_matrix()
    centre = centres[seg] + eased[:, None] * (centres[seg + 1] - centres[seg])
    poses = np.tile(np.eye(4), (config.n_frames, 1, 1))
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = centre - np.einsum("fab,b->fa", rot, board.centre)
    poses[: config.floor_frames] = keys[0]
    return poses


def corner_truth(board: Board, camera: Camera, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frames, N, 2) true inner-corner pixels through the camera (lens included), and (frames,)
    whether the whole printed sheet is in view in front of the camera."""
    corners = board.object_points()
    outline = board.outline()
    pixels = np.empty((len(poses), len(corners), 2))
    in_view = np.zeros(len(poses), dtype=bool)
    for f, pose in enumerate(poses):
        world = corners @ pose[:3, :3].T + pose[:3, 3]
        pixels[f] = camera.project(world)[0]
        in_view[f] = _in_view(camera, outline @ pose[:3, :3].T + pose[:3, 3], 0.0)
    return pixels, in_view
