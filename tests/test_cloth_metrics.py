"""The drape measure: exact signed distance to a closed mesh, strain both ways."""

import numpy as np
import pytest
from mesh_oracles import solid_angle_winding

from mirrorfit.cloth.mesh_distance import (
    point_triangle_distance,
    signed_distance,
    winding_numbers,
)
from mirrorfit.cloth.metrics import drape_stats, frame_stats


def cube(lo=(0.0, 0.0, 0.0), size=1.0, n=4):
    """A closed box of (n x n quads) x 6 sides, faces counter-clockwise seen from outside."""
    lo = np.asarray(lo, float)
    verts, faces = [], []
    g = np.linspace(0.0, 1.0, n + 1)
    u, v = np.meshgrid(g, g, indexing="ij")
    for axis in range(3):
        for side in (0.0, 1.0):
            pts = np.zeros(((n + 1) ** 2, 3))
            a, b = (axis + 1) % 3, (axis + 2) % 3
            pts[:, axis] = side
            pts[:, a], pts[:, b] = u.ravel(), v.ravel()
            base = sum(len(p) for p in verts)
            idx = base + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(
                -1, 4
            )
            tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
            if side == 0.0:
                tris = tris[:, ::-1]  # (a x b) points along +axis: flip on the low side
            verts.append(pts)
            faces.append(tris)
    verts = lo + size * np.concatenate(verts)
    # Weld the shared edges so the mesh is closed.
    _, first, inverse = np.unique(
        np.round(verts, 9), axis=0, return_index=True, return_inverse=True
    )
    return verts[first], inverse.ravel()[np.concatenate(faces)]


def test_cube_inside_outside_and_depth():
    verts, faces = cube()
    points = np.array(
        [
            [0.5, 0.5, 0.5],  # centre: 0.5 deep
            [0.5, 0.5, 0.9],  # 0.1 under the top
            [0.2, 0.7, 1.3],  # 0.3 above the top
            [1.2, 1.2, 0.5],  # beside an edge: sqrt(0.08)
            [-0.1, -0.2, -0.2],  # beyond a corner: 0.3
        ]
    )
    d = signed_distance(points, verts, faces)
    np.testing.assert_allclose(d, [-0.5, -0.1, 0.3, np.sqrt(0.08), 0.3], atol=1e-9)


def test_winding_matches_solid_angles_and_counts_overlaps():
    a_v, a_f = cube((0.0, 0.0, 0.0), 1.0, 3)
    b_v, b_f = cube((0.6, 0.3, 0.2), 1.0, 3)  # passes through the first box
    verts = np.concatenate([a_v, b_v])
    faces = np.concatenate([a_f, b_f + len(a_v)])
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.3, 1.9, (400, 3))
    w = winding_numbers(points, verts, faces)
    np.testing.assert_array_equal(w, np.round(solid_angle_winding(points, verts, faces)))
    assert w.max() == 2  # inside both boxes: still inside
    overlap = np.array([[0.8, 0.6, 0.6]])
    assert signed_distance(overlap, verts, faces)[0] < 0


def test_point_triangle_distance_regions():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    points = np.array([[0.2, 0.2, 0.5], [-1.0, -1.0, 0.0], [0.5, -0.3, 0.0], [1.0, 1.0, 0.0]])
    d = point_triangle_distance(points, a[None], b[None], c[None])
    np.testing.assert_allclose(d, [0.5, np.sqrt(2), 0.3, np.sqrt(0.5)], atol=1e-12)


def test_drape_stats_counts_what_is_inside_and_strain_both_ways():
    verts, faces = cube(n=6)
    # A "garment": a flat grid above the box, its middle row pushed 2 cm into the box.
    g = np.linspace(0.1, 0.9, 9)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    rest = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.01)])
    idx = np.arange(81).reshape(9, 9)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    g_faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    frame = rest.copy()
    frame[idx[4], 2] = 0.98  # 9 of 81 vertices 2 cm deep
    frame[idx[0], 0] += 0.02  # the first column squeezed toward the second: compression
    positions = np.stack([rest, frame])
    stats = drape_stats(positions, g_faces, rest, np.stack([verts, verts]), faces)
    assert stats.worst_penetrating_fraction == pytest.approx(9 / 81)
    assert stats.max_depth_m == pytest.approx(0.02, abs=1e-9)
    assert stats.frames_with_penetration == 1
    assert stats.max_compression == pytest.approx(0.2, abs=1e-9)  # 0.1 -> 0.08
    assert stats.max_strain >= stats.max_compression
    assert stats.frames_strain_ok == 0.5
    assert stats.max_distance_m == pytest.approx(0.01, abs=1e-9)
    per = frame_stats(positions, g_faces, rest, lambda f0, f1: np.stack([verts] * 2)[f0:f1], faces)
    np.testing.assert_allclose(per.penetrating_fraction, [0.0, 9 / 81])
