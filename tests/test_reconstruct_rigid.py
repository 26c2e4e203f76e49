"""The rigid correction and the gap filling of `reconstruct`, on hand-made poses."""

import numpy as np
import pytest

from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.config import RigidConfig
from mirrorfit.reconstruct.fill import frame_ranges, nearest_valid
from mirrorfit.reconstruct.rigid import (
    anchor_points,
    assign_blobs,
    rigid_shifts,
    shift_body,
    skin_anchors,
)
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate


def front_camera() -> Camera:
    """640x480, 3 m in front of a body at the origin (world in cm, Y up, body faces +Z)."""
    R = np.diag([1.0, -1.0, -1.0])
    centre = np.array([0.0, 100.0, 300.0])
    K = [[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]]
    return Camera((640, 480), K, R, -R @ centre)


@pytest.fixture(scope="module")
def posed():
    motion = generate("wave", 6, seed=1)
    world_pos, world_rot = forward_kinematics(motion.skeleton, motion.values)
    anchors = skin_anchors(motion.skeleton, 1.0, RigidConfig())
    return motion, world_pos, world_rot, anchors


def test_nearest_valid_frame_fills_gaps_from_both_sides():
    valid = np.array([False, True, False, False, True, False])
    assert nearest_valid(valid).tolist() == [1, 1, 1, 4, 4, 4]
    with pytest.raises(ValueError):
        nearest_valid(np.zeros(3, bool))
    assert frame_ranges(np.array([3, 7, 8, 9, 12])) == "3, 7-9, 12"


def test_skin_anchors_sit_on_head_hands_and_feet(posed):
    motion, world_pos, world_rot, anchors = posed
    assert anchors.parts == ["head", "hand_l", "hand_r", "foot_l", "foot_r"]
    points = anchor_points(anchors, world_pos, world_rot)
    sk = motion.skeleton
    head = points[:, 0]
    # The head's centre lies above the skull base, the hands' beyond the wrists.
    assert np.all(head[:, 1] > world_pos[:, sk.index("Head"), 1])
    # The built-in skeleton's hands have End Sites: their skin centre is half way to them.
    hand = points[:, 1] - world_pos[:, sk.index("LeftHand")]
    half = 0.5 * np.linalg.norm(sk.end_sites[sk.index("LeftHand")])
    assert np.allclose(np.linalg.norm(hand, axis=1), half)


def box_of(pixels: np.ndarray) -> np.ndarray:
    lo, hi = pixels.min(axis=0), pixels.max(axis=0)
    return np.array([lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]]) * 1.0


def test_shift_moves_the_parts_onto_their_blobs(posed):
    motion, world_pos, world_rot, anchors = posed
    camera = front_camera()
    config = RigidConfig()
    points = anchor_points(anchors, world_pos, world_rot)
    true_shift = np.array([6.0, -4.0, 0.0])  # cm, parallel to the image plane
    blobs_px, _ = camera.project(points + true_shift)
    pixels, _ = camera.project(world_pos)
    boxes = np.array([box_of(p) for p in pixels])
    rng = np.random.default_rng(0)
    blobs, areas = [], []
    for f in range(motion.n_frames):
        found = blobs_px[f][rng.permutation(5)]  # in no particular order
        stray = np.array([[5.0, 5.0]])  # far from every part: never assigned
        blobs.append(np.vstack([found, stray]))
        areas.append(np.full(6, 100.0))
    shifts, matched = rigid_shifts(points, blobs, areas, boxes, camera, config)
    assert matched.tolist() == [5] * motion.n_frames
    assert np.allclose(shifts, true_shift, atol=1e-6)

    moved = shift_body(motion.skeleton, motion.values, world_rot, shifts)
    pos2, rot2 = forward_kinematics(motion.skeleton, moved)
    again, _ = camera.project(anchor_points(anchors, pos2, rot2))
    assert np.abs(again - blobs_px).max() < 1e-6


def test_one_wrong_blob_is_outvoted(posed):
    motion, world_pos, world_rot, anchors = posed
    camera = front_camera()
    points = anchor_points(anchors, world_pos, world_rot)[:1]
    pixels, _ = camera.project(world_pos[:1])
    box = box_of(pixels[0])
    blobs, _ = camera.project(points[0] + np.array([3.0, 0, 0]))
    blobs[4] += np.array([0.1, 0.0]) * box[3]  # a foot blob 10 % of the body away
    shifts, matched = rigid_shifts(points, [blobs], [np.ones(5)], box[None], camera, RigidConfig())
    assert matched[0] == 5
    assert abs(shifts[0, 0] - 3.0) < 0.6 and abs(shifts[0, 1]) < 0.3  # plain mean: 4.5, 0


def test_blobs_beyond_the_gate_leave_the_frame_where_it_is(posed):
    motion, world_pos, world_rot, anchors = posed
    camera = front_camera()
    points = anchor_points(anchors, world_pos, world_rot)[:1]
    pixels, _ = camera.project(world_pos[:1])
    box = box_of(pixels[0])
    far, _ = camera.project(points[0] + np.array([400.0, 0, 0]))
    shifts, matched = rigid_shifts(points, [far], [np.ones(5)], box[None], camera, RigidConfig())
    assert matched[0] == 0 and np.all(shifts == 0)


def test_assignment_is_one_to_one():
    parts = np.array([[0.0, 0.0], [10.0, 0.0]])
    blobs = np.array([[9.0, 0.0], [1.0, 0.0], [4.0, 0.0]])
    p, b = assign_blobs(parts, blobs, gate_px=5.0)
    assert dict(zip(p.tolist(), b.tolist(), strict=True)) == {0: 1, 1: 0}
