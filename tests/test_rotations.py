"""The numpy rotation conversions and the small assignment solver agree with scipy's."""

from itertools import permutations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

from mirrorfit.reconstruct.assign import min_cost_pairs
from mirrorfit.skeleton.rotations import euler_to_matrix, matrix_to_euler, rotvec_to_matrix

ORDERS = ["".join(p) for p in permutations("XYZ")]


@pytest.mark.parametrize("order", ORDERS + ["ZX", "Y"])
def test_euler_to_matrix_matches_scipy(order):
    angles = np.random.default_rng(0).uniform(-180, 180, (200, len(order)))
    expected = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    np.testing.assert_allclose(euler_to_matrix(order, angles), expected, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_to_euler_matches_scipy_and_round_trips(order):
    rng = np.random.default_rng(1)
    angles = np.c_[
        rng.uniform(-179, 179, 300), rng.uniform(-89, 89, 300), rng.uniform(-179, 179, 300)
    ]
    matrices = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    ours = matrix_to_euler(matrices, order)
    np.testing.assert_allclose(ours, angles, atol=1e-9)
    np.testing.assert_allclose(
        ours, Rotation.from_matrix(matrices).as_euler(order, degrees=True), atol=1e-9
    )


@pytest.mark.parametrize("order", ORDERS)
def test_gimbal_lock_gives_the_same_rotation(order):
    rng = np.random.default_rng(2)
    angles = np.c_[rng.uniform(-180, 180, 50), np.full(50, 90.0), rng.uniform(-180, 180, 50)]
    angles[::2, 1] = -90.0
    matrices = euler_to_matrix(order, angles)
    back = matrix_to_euler(matrices, order)
    assert np.all(back[:, 2] == 0.0)
    np.testing.assert_allclose(euler_to_matrix(order, back), matrices, atol=1e-12)


def test_repeated_axis_orders_fall_back_to_scipy():
    matrices = Rotation.from_euler("ZXZ", [[10.0, 20.0, 30.0]], degrees=True).as_matrix()
    np.testing.assert_allclose(matrix_to_euler(matrices, "ZXZ"), [[10.0, 20.0, 30.0]], atol=1e-9)


def test_rotvec_to_matrix_matches_scipy():
    rotvecs = np.random.default_rng(3).normal(size=(100, 3))
    rotvecs[0] = 0.0
    expected = Rotation.from_rotvec(rotvecs).as_matrix()
    np.testing.assert_allclose(rotvec_to_matrix(rotvecs), expected, atol=1e-12)


def test_min_cost_pairs_keeps_the_hungarian_pairs_within_the_gate():
    rng = np.random.default_rng(4)
    far = 1e12
    for _ in range(500):
        n_rows, n_cols = rng.integers(1, 8, 2)
        cost = rng.uniform(0, 100, (n_rows, n_cols))
        cost[rng.uniform(size=cost.shape) < 0.4] = far
        rows, cols = min_cost_pairs(cost)
        ref_rows, ref_cols = linear_sum_assignment(cost)
        assert len(rows) == min(n_rows, n_cols)
        assert len(set(cols.tolist())) == len(cols) and np.all(np.diff(rows) > 0)
        assert cost[rows, cols].sum() == pytest.approx(cost[ref_rows, ref_cols].sum())
        kept, ref_kept = cost[rows, cols] < far, cost[ref_rows, ref_cols] < far
        np.testing.assert_array_equal(rows[kept], ref_rows[ref_kept])
        np.testing.assert_array_equal(cols[kept], ref_cols[ref_kept])


def test_min_cost_pairs_hands_large_matrices_to_scipy():
    cost = np.random.default_rng(5).uniform(0, 1, (9, 12))
    rows, cols = min_cost_pairs(cost)
    ref_rows, ref_cols = linear_sum_assignment(cost)
    np.testing.assert_array_equal(rows, ref_rows)
    np.testing.assert_array_equal(cols, ref_cols)
