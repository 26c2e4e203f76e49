"""Limb corrections: an arm swung about its shoulder onto its hand blob, its bend kept; the
forearm swung about the elbow; two-bone reach; the corrected rotations smoothed in time."""

import numpy as np

from mirrorfit.body.bind import guess_unit_cm
from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.config import RigidConfig
from mirrorfit.reconstruct.limbs import (
    limb_joints,
    reach_limbs,
    smooth_joint_rotations,
    swing_limbs,
)
from mirrorfit.reconstruct.rigid import anchor_points, skin_anchors
from mirrorfit.skeleton.kinematics import forward_kinematics, local_rotations
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles


def front_camera(centre_y: float, distance: float) -> Camera:
    """A camera `distance` in front of the origin (world Y up, looking along -Z)."""
    rotation = np.diag([1.0, -1.0, -1.0])
    position = np.array([0.0, centre_y, distance])
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    return Camera((640, 480), K, rotation, -rotation @ position)


def test_a_matched_hand_is_swung_onto_its_blob_and_the_elbow_keeps_its_bend():
    skeleton, wrong, args, hand_error, shoulder, elbow = _wrong_arm(12.0, 0.0)  # ~20 deg off
    anchors, blobs, boxes, camera = args[:4]
    full, n_full = swing_limbs(skeleton, wrong, *args)
    half, _ = swing_limbs(skeleton, wrong, *args, share=0.5)
    assert n_full == len(wrong)  # one hand, matched in every frame
    before = hand_error(wrong)
    assert np.all(before > 5.0)
    assert np.all(hand_error(full) < 0.5)  # on the blob's ray
    assert np.all(hand_error(half) < 0.7 * before)  # part of the way
    # Only the upper arm's channels change: the elbow's bend and the other limbs stay.
    changed = np.flatnonzero(np.any(np.abs(full - wrong) > 1e-9, axis=0))
    assert set(changed) <= shoulder
    elbow_columns = sorted(elbow)
    np.testing.assert_array_equal(full[:, elbow_columns], wrong[:, elbow_columns])
    # A swing beyond the limit is left out (a far blob is more likely another part's).
    kept, n_kept = swing_limbs(skeleton, wrong, anchors, blobs, boxes, camera, 1.0, 1.0)
    assert n_kept == 0 and np.array_equal(kept, wrong)


def _wrong_arm(offset_shoulder: float, offset_elbow: float):
    """A waving motion with its left upper arm (and optionally elbow) turned off, its true
    hand blobs, and a way to measure how far the hand lands from them."""
    truth = generate("wave", 4, seed=0)
    skeleton = truth.skeleton
    anchors = skin_anchors(skeleton, guess_unit_cm(skeleton), RigidConfig())
    roles = find_roles(skeleton)
    shoulder, elbow = roles["upper_arm_l"], roles["forearm_l"]
    starts = skeleton.channel_start()
    wrong = truth.values.copy()
    wrong[:, starts[shoulder] : starts[shoulder] + 3] += offset_shoulder
    wrong[:, starts[elbow] : starts[elbow] + 3] += offset_elbow
    world_pos, world_rot = forward_kinematics(skeleton, truth.values)
    camera = front_camera(float(world_pos[0, :, 1].mean()), 6 * float(np.ptp(world_pos[0, :, 1])))
    hand = anchors.parts.index("hand_l")
    true_points = anchor_points(anchors, world_pos, world_rot)
    blobs = [camera.project(true_points[f, hand : hand + 1])[0] for f in range(len(wrong))]
    boxes = np.tile([0.0, 0.0, 100.0, 300.0], (len(wrong), 1))

    def hand_error(values):
        pos, rot = forward_kinematics(skeleton, values)
        pixels = camera.project(anchor_points(anchors, pos, rot)[:, hand])[0]
        return np.linalg.norm(pixels - np.concatenate(blobs), axis=1)

    def columns(joint):
        return set(range(starts[joint], starts[joint] + 3))

    args = (anchors, blobs, boxes, camera, 1.0, 90.0)
    return skeleton, wrong, args, hand_error, columns(shoulder), columns(elbow)


def test_the_forearm_swings_about_the_elbow_and_nothing_else_moves():
    skeleton, wrong, args, hand_error, shoulder, elbow = _wrong_arm(0.0, 10.0)
    moved, n = swing_limbs(skeleton, wrong, *args, about_middle=True)
    assert n == len(wrong)
    assert np.all(hand_error(wrong) > 5.0)
    assert np.all(hand_error(moved) < 0.5)
    changed = set(np.flatnonzero(np.any(np.abs(moved - wrong) > 1e-9, axis=0)))
    assert changed and changed <= elbow


def test_reach_bends_the_elbow_and_swings_the_arm_onto_the_ray():
    skeleton, wrong, args, hand_error, shoulder, elbow = _wrong_arm(12.0, 10.0)
    full, n = reach_limbs(skeleton, wrong, *args)
    half, _ = reach_limbs(skeleton, wrong, *args, share=0.5)
    assert n == len(wrong)
    before = hand_error(wrong)
    assert np.all(hand_error(full) < 0.1 * before)
    assert np.all(hand_error(half) < 0.7 * before)
    changed = set(np.flatnonzero(np.any(np.abs(full - wrong) > 1e-9, axis=0)))
    assert changed & elbow and changed & shoulder and changed <= shoulder | elbow
    # A straight reach within the limit only: with a 1-degree limit nothing moves.
    kept, n_kept = reach_limbs(skeleton, wrong, *args[:-1], 1.0)
    assert n_kept == 0 and np.array_equal(kept, wrong)


def test_smoothing_the_limb_rotations_removes_flicker_and_keeps_the_rest():
    truth = generate("wave", 4, seed=0)
    skeleton = truth.skeleton
    joints = limb_joints(skeleton, ("hand_l", "hand_r"))
    assert len(joints) == 4  # both shoulders and elbows
    starts = skeleton.channel_start()
    noisy = truth.values.copy()
    rng = np.random.default_rng(0)
    cols = [starts[j] + k for j in joints for k in range(3)]
    noisy[:, cols] += rng.normal(0.0, 4.0, (len(noisy), len(cols)))
    times = np.arange(len(noisy)) / 25.0
    smoothed = smooth_joint_rotations(skeleton, noisy, joints, times, 0.08)

    def rotation_error(values):
        a = local_rotations(skeleton, values)[:, joints]
        b = local_rotations(skeleton, truth.values)[:, joints]
        cos = (np.einsum("fjab,fjab->fj", a, b) - 1.0) / 2.0
        return np.degrees(np.arccos(np.clip(cos, -1, 1))).mean()

    assert rotation_error(smoothed) < 0.6 * rotation_error(noisy)
    others = [c for c in range(noisy.shape[1]) if c not in cols]
    np.testing.assert_array_equal(smoothed[:, others], noisy[:, others])
    assert np.array_equal(smooth_joint_rotations(skeleton, noisy, joints, times, 0.0), noisy)


def test_parts_left_over_may_share_a_blob_within_the_gate():
    from mirrorfit.reconstruct.limbs import _match_blobs

    camera = front_camera(0.0, 10.0)
    # Two hands close together (one skin blob between them) and a foot far below.
    points = np.array([[[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, -3.0, 0.0]]])
    blob = camera.project(np.array([[0.0, 0.0, 0.0]]))[0]
    boxes = np.array([[0.0, 0.0, 100.0, 200.0]])
    alone = _match_blobs(points, [blob], boxes, camera, 0.25)
    shared = _match_blobs(points, [blob], boxes, camera, 0.25, shared=True)
    assert len(alone) == 1
    assert sorted(part for _, part, _ in shared) == [0, 1]  # both hands, not the far foot
