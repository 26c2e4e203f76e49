import json

import numpy as np
import pytest

from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.camera import Camera
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion
from mirrorfit.skeleton.pose_vector import NotFittedError, PoseEncoder, undistort_pixels


def look_at(eye, target, dist=(0, 0, 0, 0, 0)) -> Camera:
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    K = [[900.0, 0, 640], [0, 900.0, 360], [0, 0, 1]]
    return Camera((1280, 720), K, R, -R @ eye, dist, world_unit_m=0.01)


def silhouette_boxes(motion: Motion, camera: Camera) -> np.ndarray:
    pixels, _ = camera.project(forward_kinematics(motion.skeleton, motion.values)[0])
    low, high = pixels.min(axis=1) - 10, pixels.max(axis=1) + 10
    return np.concatenate([low, high - low], axis=1)


def random_builtin_motion(n_frames=40, seed=0) -> Motion:
    skeleton = builtin_skeleton()
    rng = np.random.default_rng(seed)
    values = rng.uniform(-180, 180, (n_frames, skeleton.n_channels))
    values[:, :3] = [0, 95, 0] + rng.normal(0, 20, (n_frames, 3))
    return Motion(skeleton, values, 1 / 25)


def assert_same_positions(a: Motion, b: Motion, rtol=1e-6):
    pa, ra = forward_kinematics(a.skeleton, a.values)
    pb, rb = forward_kinematics(b.skeleton, b.values)
    scale = np.abs(pa).max()
    np.testing.assert_allclose(pb, pa, rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(rb, ra, rtol=0, atol=1e-9)


def test_builtin_skeleton_vector_has_123_values_and_round_trips():
    motion = random_builtin_motion()
    camera = look_at([150, 120, 450], [0, 95, 0])
    boxes = silhouette_boxes(motion, camera)
    encoder = PoseEncoder().fit(motion)
    assert encoder.n_features_ == 123
    assert encoder.root_joint_ == "Hips"
    assert encoder.regressed_joints_ == motion.skeleton.names
    vectors = encoder.encode(motion, camera, boxes)
    assert vectors.shape == (40, 123)
    decoded = encoder.decode(vectors, camera, boxes, motion.frame_time)
    assert decoded.frame_time == motion.frame_time
    assert_same_positions(motion, decoded)


@pytest.mark.parametrize("root_pose", [None, [50.0, -5.0, 20.0, 30.0, 10.0, -20.0]])
def test_bandai_clip_round_trips_with_hips_as_root(mocap_dir, root_pose):
    motion = read_bvh(mocap_dir / "dataset-1_walk-left_normal_001.bvh")
    if root_pose is not None:  # a still but moved and turned joint_Root above Hips
        motion.values[:, :6] = root_pose
    hips = motion.skeleton.index("Hips")
    centre = forward_kinematics(motion.skeleton, motion.values)[0][:, hips].mean(axis=0)
    camera = look_at(centre + [500, 40, 300], centre)
    boxes = silhouette_boxes(motion, camera)
    encoder = PoseEncoder().fit(motion)
    # joint_Root never moves, so Hips is the root and joint_Root is carried, not regressed.
    assert encoder.root_joint_ == "Hips"
    assert "joint_Root" not in encoder.regressed_joints_
    assert encoder.n_features_ == 3 + 6 * len(encoder.regressed_joints_)
    decoded = encoder.decode(encoder.encode(motion, camera, boxes), camera, boxes, 1 / 30)
    np.testing.assert_array_equal(decoded.values[:, :6], motion.values[:, :6])
    assert_same_positions(motion, decoded)


def test_layout_root_relative_to_box_depth_in_metres_and_interleaved_angles():
    motion = random_builtin_motion(n_frames=3)
    motion.values[:, :3] = [0, 95, 0]
    motion.values[0, :3] = [0, 95, 1]  # the root must move for Hips to be the default root
    camera = look_at([0, 95, 500], [0, 95, 0])
    boxes = np.array([[590.0, 260.0, 100.0, 400.0]] * 3)  # centred on the principal point
    encoder = PoseEncoder().fit(motion)
    vectors = encoder.encode(motion, camera, boxes)
    np.testing.assert_allclose(vectors[1:, :3], [[0.5, 0.25, 5.0]] * 2, atol=1e-12)
    assert vectors[0, 2] == pytest.approx(4.99)
    head = motion.skeleton.index("Head")
    angles = np.radians(motion.values[:, motion.skeleton.channel_start()[head] :][:, :3])
    at = 3 + 6 * head  # every builtin joint rotates here, so joint k holds slots 3+6k..3+6k+5
    np.testing.assert_allclose(vectors[:, at : at + 6 : 2], np.sin(angles))
    np.testing.assert_allclose(vectors[:, at + 1 : at + 6 : 2], np.cos(angles))


def test_decode_renormalises_pairs_and_distortion_is_undone():
    motion = random_builtin_motion(seed=4)
    camera = look_at([-200, 150, 400], [0, 95, 0], dist=(-0.2, 0.05, 0.001, -0.002, 0.0))
    boxes = silhouette_boxes(motion, camera)
    encoder = PoseEncoder().fit(motion)
    vectors = encoder.encode(motion, camera, boxes)
    pair_lengths = np.random.default_rng(1).uniform(0.5, 2.0, (1, (vectors.shape[1] - 3) // 2))
    vectors[:, 3:] *= np.repeat(pair_lengths, 2, axis=1)  # as a regressor might scale them
    assert_same_positions(motion, encoder.decode(vectors, camera, boxes, 0.04))
    pixels, _ = camera.project(camera.unproject(np.array([[100.0, 650.0]]), np.array([300.0])))
    np.testing.assert_allclose(undistort_pixels(camera, pixels), [[100.0, 650.0]], atol=1e-6)


def test_constant_joints_are_carried_not_regressed():
    motion = random_builtin_motion(seed=2)
    sk = motion.skeleton
    starts = sk.channel_start()
    still = {"LeftHand": [12.0, 5.0, -3.0], "RightFoot": [0.0, 0.0, 0.0]}
    for name, angles in still.items():
        motion.values[:, starts[sk.index(name)] :][:, :3] = angles
    camera = look_at([0, 120, 500], [0, 95, 0])
    boxes = silhouette_boxes(motion, camera)
    encoder = PoseEncoder().fit(motion)
    assert set(still).isdisjoint(encoder.regressed_joints_)
    assert len(encoder.regressed_joints_) == 18 and encoder.n_features_ == 111
    decoded = encoder.decode(encoder.encode(motion, camera, boxes), camera, boxes, 0.04)
    for name, angles in still.items():
        np.testing.assert_array_equal(
            decoded.values[:, starts[sk.index(name)] :][:, :3], [angles] * 40
        )
    assert_same_positions(motion, decoded)


def test_root_below_the_placed_joint_and_saved_state():
    motion = random_builtin_motion(seed=3)
    camera = look_at([100, 200, 450], [0, 110, 0])
    boxes = silhouette_boxes(motion, camera)
    encoder = PoseEncoder(root="Chest").fit(motion)
    assert encoder.root_joint_ == "Chest"
    vectors = encoder.encode(motion, camera, boxes)
    chest = forward_kinematics(motion.skeleton, motion.values)[0][:, motion.skeleton.index("Chest")]
    np.testing.assert_allclose(
        vectors[:, :2] * boxes[:, 2:] + boxes[:, :2], camera.project(chest)[0]
    )
    assert_same_positions(motion, encoder.decode(vectors, camera, boxes, 0.04))

    restored = PoseEncoder.from_dict(json.loads(json.dumps(encoder.to_dict())))
    assert restored.regressed_joints_ == encoder.regressed_joints_
    assert restored.root == "Chest" and restored.n_features_ == encoder.n_features_
    np.testing.assert_array_equal(restored.carried_values_, encoder.carried_values_)
    np.testing.assert_allclose(restored.encode(motion, camera, boxes), vectors)


def test_unfitted_and_bad_arguments_raise_clear_errors():
    motion = random_builtin_motion(n_frames=5)
    camera = look_at([0, 120, 500], [0, 95, 0])
    boxes = silhouette_boxes(motion, camera)
    with pytest.raises(NotFittedError, match="fit"):
        PoseEncoder().encode(motion, camera, boxes)
    with pytest.raises(ConfigError, match="Pelvis"):
        PoseEncoder(root="Pelvis").fit(motion)
    with pytest.raises(TypeError):
        PoseEncoder("Hips")  # keyword-only, as in scikit-learn
    encoder = PoseEncoder().fit(motion)
    with pytest.raises(ValueError, match="boxes"):
        encoder.encode(motion, camera, boxes[:4])
    with pytest.raises(ValueError, match="123"):
        encoder.decode(np.zeros((5, 120)), camera, boxes, 0.04)


def turn_about(camera: Camera, centre: np.ndarray, yaw_deg: float) -> Camera:
    """The camera moved on a circle about the vertical axis through `centre`."""
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("y", yaw_deg, degrees=True).as_matrix()
    R = camera.R @ turn.T
    eye = centre + turn @ (camera.center - centre)
    return Camera(camera.image_size, camera.K, R, -R @ eye, camera.dist, camera.world_unit_m)


@pytest.mark.parametrize("yaw", [35.0, -120.0])
def test_root_rotation_is_relative_to_the_camera(yaw):
    motion = random_builtin_motion(seed=5)
    centre = np.array([0.0, 95.0, 0.0])
    camera_a = look_at([150, 120, 450], centre)
    camera_b = turn_about(camera_a, centre, yaw)
    boxes = silhouette_boxes(motion, camera_a)
    encoder = PoseEncoder().fit(motion)
    assert encoder.camera_relative_
    vectors = encoder.encode(motion, camera_a, boxes)
    # What camera A sees of the pose, camera B sees of the pose turned with it about `centre`.
    decoded = encoder.decode(vectors, camera_b, boxes, motion.frame_time)
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("y", yaw, degrees=True).as_matrix()
    pa, ra = forward_kinematics(motion.skeleton, motion.values)
    pb, rb = forward_kinematics(decoded.skeleton, decoded.values)
    np.testing.assert_allclose(pb, centre + (pa - centre) @ turn.T, atol=1e-6 * np.abs(pa).max())
    np.testing.assert_allclose(rb, turn @ ra, atol=1e-9)
    # The same pose seen through the turned camera encodes to the same vector.
    turned = Motion(motion.skeleton, decoded.values, motion.frame_time)
    np.testing.assert_allclose(encoder.encode(turned, camera_b, boxes), vectors, atol=1e-9)
    # A world-rotation encoder decodes the same vector to a pose that is not turned.
    world = PoseEncoder(camera_relative=False).fit(motion)
    unturned = world.decode(world.encode(motion, camera_a, boxes), camera_b, boxes, 0.04)
    _, rw = forward_kinematics(unturned.skeleton, unturned.values)
    np.testing.assert_allclose(rw, ra, atol=1e-9)
