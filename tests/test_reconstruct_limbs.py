"""Limb swing: an arm swung about its shoulder onto its hand blob, its bend kept."""

import numpy as np

from mirrorfit.body.bind import guess_unit_cm
from mirrorfit.io.camera import Camera
from mirrorfit.reconstruct.config import RigidConfig
from mirrorfit.reconstruct.limbs import swing_limbs
from mirrorfit.reconstruct.rigid import anchor_points, skin_anchors
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles


def front_camera(centre_y: float, distance: float) -> Camera:
    """A camera `distance` in front of the origin (world Y up, looking along -Z)."""
    rotation = np.diag([1.0, -1.0, -1.0])
    position = np.array([0.0, centre_y, distance])
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    return Camera((640, 480), K, rotation, -rotation @ position)


def test_a_matched_hand_is_swung_onto_its_blob_and_the_elbow_keeps_its_bend():
    truth = generate("wave", 4, seed=0)
    skeleton = truth.skeleton
    anchors = skin_anchors(skeleton, guess_unit_cm(skeleton), RigidConfig())
    roles = find_roles(skeleton)
    shoulder, elbow = roles["upper_arm_l"], roles["forearm_l"]
    starts = skeleton.channel_start()
    wrong = truth.values.copy()
    wrong[:, starts[shoulder] : starts[shoulder] + 3] += 12.0  # the upper arm off by ~20 deg
    world_pos, world_rot = forward_kinematics(skeleton, truth.values)
    camera = front_camera(float(world_pos[0, :, 1].mean()), 6 * float(np.ptp(world_pos[0, :, 1])))
    true_points = anchor_points(anchors, world_pos, world_rot)
    hand = anchors.parts.index("hand_l")
    blobs = [camera.project(true_points[f, hand : hand + 1])[0] for f in range(len(wrong))]
    boxes = np.tile([0.0, 0.0, 100.0, 300.0], (len(wrong), 1))

    def hand_error(values):
        pos, rot = forward_kinematics(skeleton, values)
        pixels = camera.project(anchor_points(anchors, pos, rot)[:, hand])[0]
        return np.linalg.norm(pixels - np.concatenate(blobs), axis=1)

    full, n_full = swing_limbs(skeleton, wrong, anchors, blobs, boxes, camera, 1.0, 90.0)
    half, _ = swing_limbs(skeleton, wrong, anchors, blobs, boxes, camera, 1.0, 90.0, share=0.5)
    assert n_full == len(wrong)  # one hand, matched in every frame
    before = hand_error(wrong)
    assert np.all(before > 5.0)
    assert np.all(hand_error(full) < 0.5)  # on the blob's ray
    assert np.all(hand_error(half) < 0.7 * before)  # part of the way
    # Only the upper arm's channels change: the elbow's bend and the other limbs stay.
    changed = np.flatnonzero(np.any(np.abs(full - wrong) > 1e-9, axis=0))
    assert set(changed) <= set(range(starts[shoulder], starts[shoulder] + 3))
    np.testing.assert_array_equal(full[:, starts[elbow] : starts[elbow] + 3],
                                  wrong[:, starts[elbow] : starts[elbow] + 3])  # fmt: skip
    # A swing beyond the limit is left out (a far blob is more likely another part's).
    kept, n_kept = swing_limbs(skeleton, wrong, anchors, blobs, boxes, camera, 1.0, 1.0)
    assert n_kept == 0 and np.array_equal(kept, wrong)
