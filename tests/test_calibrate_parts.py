"""The parts of `calibrate` on drawn boards: corner order, world axes, view choice."""

import numpy as np
import pytest

from mirrorfit.calibrate.detect import detect_board, extends_beyond, probe_board_size
from mirrorfit.calibrate.select import spread_views
from mirrorfit.calibrate.solve import world_axes
from mirrorfit.errors import ConfigError
from mirrorfit.synth.board import parse_board

SQUARE_PX = 24
CORNER0 = np.array([70.0, 60.0])


def drawn_board(cols=9, rows=6, size=(400, 300)) -> np.ndarray:
    """RGB image of a printed board, axis-aligned: corner 0 at CORNER0, the square outside it
    black, a one-square white border, on grey."""
    w, h = size
    v, u = np.mgrid[0:h, 0:w]
    qx = (u + 0.5 - (CORNER0[0] + 0.5)) / SQUARE_PX
    qy = (v + 0.5 - (CORNER0[1] + 0.5)) / SQUARE_PX
    squares = (qx >= -1) & (qx < cols) & (qy >= -1) & (qy < rows)
    sheet = (qx >= -2) & (qx < cols + 1) & (qy >= -2) & (qy < rows + 1)
    black = (np.floor(qx) + np.floor(qy)) % 2 == 0
    grey = np.full((h, w), 110, np.uint8)
    grey[sheet] = 230
    grey[squares & black] = 20
    return np.repeat(grey[..., None], 3, axis=2)


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_corner_zero_is_the_printed_one_however_the_board_is_turned(quarter_turns):
    image = drawn_board()
    h, w = image.shape[:2]
    turned = np.ascontiguousarray(np.rot90(image, quarter_turns))
    found = detect_board(turned, 0, (9, 6))
    assert found is not None and found.usable
    # Where corner 0 went (np.rot90 turns counter-clockwise); the drawn edges fall between
    # pixels, half a pixel before CORNER0 in OpenCV's pixel-centre coordinates.
    x, y = CORNER0 - 0.5
    for _ in range(quarter_turns):
        x, y = y, w - 1 - x
        w, h = h, w
    assert np.allclose(found.corners[0], [x, y], atol=0.3)
    grid = found.corners.reshape(6, 9, 2)
    along, down = grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
    assert along[0] * down[1] - along[1] * down[0] > 0  # x then y turn clockwise on screen


def test_part_of_a_larger_board_is_told_apart():
    image = drawn_board()
    gray = image[..., 0]
    grid = detect_board(image, 0, (9, 6)).corners.reshape(6, 9, 2)
    assert not extends_beyond(gray, grid.reshape(-1, 2), (9, 6))
    for part, size in ((grid[:, :8], (8, 6)), (grid[:, 1:], (8, 6)), (grid[:5], (9, 5))):
        assert extends_beyond(gray, np.ascontiguousarray(part).reshape(-1, 2), size)


def test_probe_names_the_printed_size():
    assert sorted(probe_board_size(drawn_board())) == [6, 9]
    assert probe_board_size(np.full((300, 400, 3), 128, np.uint8)) is None


@pytest.mark.parametrize("up", ["+y", "-y", "+z", "-z", "+x", "-x"])
def test_world_axes_put_the_printed_side_up(up):
    M = world_axes(up)
    assert np.allclose(M.T @ M, np.eye(3)) and np.isclose(np.linalg.det(M), 1.0)
    up_vec = np.zeros(3)
    up_vec["xyz".index(up[1])] = -1.0 if up[0] == "-" else 1.0
    assert np.allclose(M[:, 2], -up_vec)  # board z points into the floor
    assert abs(M[:, 0] @ up_vec) < 1e-12


def test_y_up_world_axes_are_the_synth_floor():
    from mirrorfit.synth.board import FLOOR_ROTATION

    assert np.allclose(world_axes("+y"), FLOOR_ROTATION)


def test_spread_views_prefer_distinct_views():
    rng = np.random.default_rng(0)
    cluster = rng.normal(0, 0.01, (50, 5))  # the board lingering in one place
    distinct = np.eye(5)  # five very different views
    chosen = spread_views(np.concatenate([cluster, distinct]), 6)
    assert set(range(50, 55)) <= set(chosen.tolist()) and len(chosen) == 6
    assert np.array_equal(spread_views(cluster[:4], 10), np.arange(4))


@pytest.mark.parametrize("text", ["9", "9x", "2x6", "9x6x3", ""])
def test_malformed_board_sizes_are_refused(text):
    with pytest.raises(ConfigError):
        parse_board(text)
