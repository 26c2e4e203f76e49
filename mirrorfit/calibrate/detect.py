"""Find a checkerboard's inner corners in a frame, refine them, and judge the view.

The board is searched with OpenCV's quad-based detector on a frame shrunk to at most
`detect_width` pixels (the search is the expensive part and needs no full resolution), then
the corners are refined with cornerSubPix on the full-size frame. A view is kept only when
every inner corner was found (partial boards are not detected at all), no corner is within
`border_px` of the frame's edge, its edges are sharp and contrasted enough
(cv2.estimateChessboardSharpness: motion blur and defocus bias corners), and the checker
does not go on past the grid (then the grid is part of a larger board: --board is wrong).

Corner order: OpenCV may return the grid in any of its symmetric orders. `canonical_order`
fixes it from the pixels, so poses are comparable between views and the origin frame's board
axes are the printed board's: seen from the printed side, x (along a row) then y (down the
columns) turn clockwise in the image (z = x cross y points away from the camera), and the
square diagonally outside corner 0 is black (interior square (i, j) is black where i + j is
even). A board with an even corner count in both directions, or an odd one in both, looks the
same turned half way round: then x is taken pointing right in the image.
"""

from dataclasses import dataclass

import cv2
import numpy as np

SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK


@dataclass
class Detection:
    frame: int
    corners: np.ndarray  # (rows * cols, 2) float64 pixels, canonical order
    edge_width_px: float  # black-to-white transition width (10 % .. 90 %)
    contrast: float  # 8-bit levels between the black and the white squares
    usable: bool  # sharp, contrasted, away from the border, not part of a larger board
    reason: str = ""  # why not usable
    part_of_larger: bool = False  # the checker goes on past the grid: --board is too small


def find_corners(
    gray: np.ndarray, pattern: tuple[int, int], detect_width: int, thorough: bool = False
) -> np.ndarray | None:
    """(N, 2) float32 corners at full size, refined; None when the whole board is not found.

    thorough: when the search at `detect_width` fails, search again at full size, at twice
    the size, then with the sector-based detector (slow; for the origin frame, where the board
    lies on the floor, often far and steeply foreshortened)."""
    h, w = gray.shape
    scales = [min(1.0, detect_width / w)]
    if thorough:  # the quad search needs a few pixels per square edge
        scales += [s for s in (1.0, 2.0) if s > scales[0]]
    corners = None
    for scale in scales:
        corners = _find_at(gray, pattern, scale)
        if corners is not None:
            break
    if corners is None and thorough:
        found, corners = cv2.findChessboardCornersSB(
            gray, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        corners = corners.reshape(-1, 1, 2).astype(np.float32) if found else None
    if corners is None:
        return None
    spacing = _min_spacing(corners.reshape(-1, 2), pattern)
    half = int(np.clip(0.4 * spacing, 2, 11))
    corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), SUBPIX_CRITERIA)
    return corners.reshape(-1, 2)


def _find_at(gray: np.ndarray, pattern: tuple[int, int], scale: float) -> np.ndarray | None:
    """Unrefined corners (N, 1, 2) in full-size pixels, searched at `scale`; None if not found."""
    if scale == 1.0:
        image = gray
    else:
        interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
        image = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=interpolation)
    found, corners = cv2.findChessboardCorners(image, pattern, flags=FIND_FLAGS)
    if not found:
        return None
    # Pixel centres: x_full + 0.5 = (x_scaled + 0.5) / scale.
    return ((corners.reshape(-1, 1, 2) + 0.5) / scale - 0.5).astype(np.float32)


def _min_spacing(corners: np.ndarray, pattern: tuple[int, int]) -> float:
    cols, rows = pattern
    grid = corners.reshape(rows, cols, 2)
    along = np.linalg.norm(np.diff(grid, axis=1), axis=-1)
    down = np.linalg.norm(np.diff(grid, axis=0), axis=-1)
    return float(min(along.min(), down.min()))


def _sample(gray: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear grey values at (N, 2) pixel positions."""
    pts = points.astype(np.float32).reshape(-1, 1, 2)
    values = cv2.remap(
        gray, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return values.reshape(-1).astype(np.float64)


def canonical_order(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """The same corners in the printed board's own order (see the module's docstring)."""
    cols, rows = pattern
    grid = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    x_axis = grid[0, -1] - grid[0, 0]
    y_axis = grid[-1, 0] - grid[0, 0]
    if x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] < 0:  # mirrored: z towards the camera
        grid = grid[:, ::-1]
    if (cols + rows) % 2 == 0:  # half-turn symmetric board: x points right
        if grid[0, -1, 0] - grid[0, 0, 0] < 0:
            grid = grid[::-1, ::-1]
        return grid.reshape(-1, 2)
    # Interior square centres and their colour by parity: black where i + j is even.
    centres = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
    j, i = np.mgrid[0 : rows - 1, 0 : cols - 1]
    values = _sample(gray, centres.reshape(-1, 2))
    even = ((i + j) % 2 == 0).ravel()
    if values[even].mean() > values[~even].mean():  # the half-turned order
        grid = grid[::-1, ::-1]
    return grid.reshape(-1, 2)


def extends_beyond(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> bool:
    """Whether the checker pattern goes on past the found grid: then the printed board is
    larger than `pattern` and only part of it was found (a --board that does not match).

    The found corners give a homography from board coordinates (in squares) to the image;
    on each side, the row of squares one beyond the outer (partial) squares is sampled at
    its centres. A matching board has its border (or the scene) there; a larger one goes on
    alternating black and white in step with the grid.
    """
    cols, rows = pattern
    j, i = np.mgrid[0:rows, 0:cols]
    board = np.stack([i.ravel(), j.ravel()], axis=1).astype(np.float64)
    H, _ = cv2.findHomography(board, np.asarray(corners, dtype=np.float64))
    if H is None:
        return False
    inner = np.stack(np.mgrid[0 : rows - 1, 0 : cols - 1][::-1], -1).reshape(-1, 2) + 0.5
    sides = [
        np.stack([np.arange(-1, cols) + 0.5, np.full(cols + 1, -1.5)], 1),
        np.stack([np.arange(-1, cols) + 0.5, np.full(cols + 1, rows + 0.5)], 1),
        np.stack([np.full(rows + 1, -1.5), np.arange(-1, rows) + 0.5], 1),
        np.stack([np.full(rows + 1, cols + 0.5), np.arange(-1, rows) + 0.5], 1),
    ]
    h, w = gray.shape

    def contrast_at(points: np.ndarray) -> float:
        """Mean white-expected minus black-expected grey over the points that are in view."""
        pixels = cv2.perspectiveTransform(points.reshape(-1, 1, 2), H).reshape(-1, 2)
        inside = np.all((pixels >= 0) & (pixels <= np.array([w - 1, h - 1])), axis=1)
        black = ((np.floor(points[:, 0]) + np.floor(points[:, 1])) % 2 == 0)[inside]
        if black.all() or not black.any():
            return 0.0
        values = _sample(gray, pixels[inside])
        return float(values[~black].mean() - values[black].mean())

    # The sign follows the found grid's parity (a part of a larger board may start on white).
    contrast = contrast_at(inner)
    if contrast == 0:
        return False
    return any(contrast_at(side) / contrast > 0.5 for side in sides)


def judge_view(
    gray: np.ndarray,
    corners: np.ndarray,
    pattern: tuple[int, int],
    max_edge_width_px: float,
    min_contrast: float,
    border_px: float,
) -> tuple[float, float, str]:
    """(edge width, contrast, reason it is not usable or '')."""
    h, w = gray.shape
    stats = cv2.estimateChessboardSharpness(
        gray, pattern, corners.astype(np.float32).reshape(-1, 1, 2)
    )[0]
    edge_width, contrast = float(stats[0]), float(stats[2] - stats[1])
    near_edge = np.any(corners < border_px) or np.any(
        corners > np.array([w - 1, h - 1]) - border_px
    )
    if near_edge:
        return edge_width, contrast, "board touches the frame's edge"
    if not np.isfinite(edge_width) or edge_width > max_edge_width_px:
        return edge_width, contrast, f"blurred (edges {edge_width:.1f} px wide)"
    if contrast < min_contrast:
        return edge_width, contrast, f"low contrast ({contrast:.0f} levels)"
    return edge_width, contrast, ""


def detect_board(
    frame_rgb: np.ndarray,
    index: int,
    pattern: tuple[int, int],
    detect_width: int = 960,
    max_edge_width_px: float = 3.5,
    min_contrast: float = 20.0,
    border_px: float = 3.0,
    thorough: bool = False,
) -> Detection | None:
    """The board's corners in one RGB frame and whether the view is usable; None if not found."""
    gray = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2GRAY)
    corners = find_corners(gray, pattern, detect_width, thorough)
    if corners is None:
        return None
    corners = canonical_order(gray, corners, pattern)
    edge, contrast, reason = judge_view(
        gray, corners, pattern, max_edge_width_px, min_contrast, border_px
    )
    larger = extends_beyond(gray, corners, pattern)
    if larger:
        reason = "part of a larger board"
    return Detection(index, corners, edge, contrast, not reason, reason, larger)


def probe_board_size(frame_rgb: np.ndarray, detect_width: int = 960) -> tuple[int, int] | None:
    """(cols, rows) of whatever checkerboard the frame shows, for a clear error when --board
    does not match it; None when there is none."""
    gray = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2GRAY)
    scale = min(1.0, detect_width / gray.shape[1])
    if scale != 1.0:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    found, _, meta = cv2.findChessboardCornersSBWithMeta(gray, (3, 3), cv2.CALIB_CB_LARGER)
    if not found or meta is None:
        return None
    rows, cols = meta.shape[:2]
    return int(cols), int(rows)
