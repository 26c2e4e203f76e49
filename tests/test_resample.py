import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mirrorfit.io.bvh import read_bvh
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import forward_kinematics, local_rotations
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.resample import align_euler, resample


def _one_joint(channels=("Zrotation", "Xrotation", "Yrotation")) -> Skeleton:
    return Skeleton(["Bone"], [-1], [[0.0, 0.0, 0.0]], [channels], {0: np.array([10.0, 0, 0])})


def _clip(mocap_dir, name="dataset-1_walk_normal_001.bvh") -> Motion:
    return read_bvh(mocap_dir / name)


def test_same_rate_is_identity_on_a_clip_with_wrapping_angles(mocap_dir):
    motion = _clip(mocap_dir)
    assert np.abs(np.diff(motion.values, axis=0)).max() > 300  # the source wraps at +-180
    same = resample(motion, motion.fps)
    assert same.n_frames == motion.n_frames
    np.testing.assert_allclose(same.values, motion.values, atol=1e-6, rtol=0)
    # 30 fps for a 0.0333333 s frame time keeps the last frame too.
    assert resample(motion, 30.0).n_frames == motion.n_frames


def test_same_rate_is_identity_for_random_rotations():
    skeleton = builtin_skeleton()
    rng = np.random.default_rng(1)
    values = rng.uniform(-179, 179, (12, skeleton.n_channels))
    values[:, 4::3] = rng.uniform(-89, 89, (12, len(values[0, 4::3])))  # X is the middle angle
    motion = Motion(skeleton, values, 0.04)
    np.testing.assert_allclose(resample(motion, 25.0).values, values, atol=1e-6, rtol=0)


def test_30_to_25_fps_follows_the_source_positions(mocap_dir):
    motion = _clip(mocap_dir)
    out = resample(motion, 25.0)
    duration = (motion.n_frames - 1) * motion.frame_time
    assert out.n_frames == int(duration * 25 + 1e-6) + 1
    assert out.frame_time == pytest.approx(0.04)
    source_pos, _ = forward_kinematics(motion.skeleton, motion.values)
    out_pos, _ = forward_kinematics(out.skeleton, out.values)

    # Where an output instant meets a source frame (every 0.2 s, give or take the rounded
    # frame time), the pose is the source's.
    np.testing.assert_allclose(out_pos[::5], source_pos[::6][: len(out_pos[::5])], atol=1e-2)

    # Between frames, joints lie close to the straight line between the source positions.
    where = np.arange(out.n_frames) * 0.04 / motion.frame_time
    before = np.minimum(np.floor(where).astype(int), motion.n_frames - 1)
    after = np.minimum(before + 1, motion.n_frames - 1)
    weight = (where - before)[:, None, None]
    expected = source_pos[before] * (1 - weight) + source_pos[after] * weight
    error_cm = np.linalg.norm(out_pos - expected, axis=-1)
    assert error_cm.max() < 1.0
    # ...and the resampled channels stay as continuous as the source's.
    assert np.abs(np.diff(out.values[:, :6], axis=0)).max() < 1e-6  # static joint_Root


def test_rotation_from_170_to_minus_170_passes_through_180():
    motion = Motion(_one_joint(), [[170.0, 0, 0], [-170.0, 0, 0]], 1.0)
    out = resample(motion, 4.0)
    assert out.n_frames == 5
    z = out.values[:, 0]
    # Slerp takes the short way: 170, 175, 180, 185, 190 (mod 360); Euler lerp would hit 0.
    np.testing.assert_allclose(np.mod(z, 360), [170, 175, 180, 185, 190], atol=1e-6)
    np.testing.assert_allclose(out.values[:, 1:], 0, atol=1e-6)
    tip = forward_kinematics(out.skeleton, out.values)[1][:, 0] @ [10.0, 0, 0]
    np.testing.assert_allclose(tip[2], [-10, 0, 0], atol=1e-6)


def test_slerp_matches_scipy_for_three_axis_rotations():
    rng = np.random.default_rng(7)
    angles = np.stack([rng.uniform(-180, 180, 2), rng.uniform(-80, 80, 2), rng.uniform(-90, 90, 2)])
    motion = Motion(_one_joint(), angles.T, 0.5)
    out = resample(motion, 8.0)  # 0.5 s in steps of 1/8 s
    ends = Rotation.from_euler("ZXY", angles.T, degrees=True)
    step = ends[0].inv() * ends[1]
    expected = np.stack([(ends[0] * step**w).as_matrix() for w in np.arange(5) / 4])
    np.testing.assert_allclose(local_rotations(out.skeleton, out.values)[:, 0], expected, atol=1e-9)


def test_positions_lerp_and_edge_lengths():
    skeleton = _one_joint(("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation"))
    motion = Motion(skeleton, [[0, 90, 0, 0, 0], [10, 100, -20, 40, 0]], 0.1)
    out = resample(motion, 40.0)
    expected = np.linspace([0, 90, 0], [10, 100, -20], 5)
    np.testing.assert_allclose(out.values[:, :3], expected)
    np.testing.assert_allclose(out.values[:, 3], [0, 10, 20, 30, 40], atol=1e-9)
    assert resample(motion, 15.0).n_frames == 2  # 0 and 1/15 s; 2/15 s is past the end
    assert resample(motion.slice(0, 1), 60.0).n_frames == 1
    assert resample(motion.slice(0, 0), 60.0).n_frames == 0
    with pytest.raises(ValueError):
        resample(motion, 0.0)


def test_align_euler_picks_the_equivalent_triple_nearest_the_reference():
    skeleton = _one_joint()
    values = np.array([[10.0, 20.0, 30.0]])
    other = np.array([[190.0, 160.0, 210.0]])  # the same rotation, written the other way
    same = local_rotations(skeleton, values)
    np.testing.assert_allclose(local_rotations(skeleton, other), same, atol=1e-12)
    np.testing.assert_allclose(align_euler(skeleton, values, other - 355.0), other - 360.0)
    np.testing.assert_allclose(align_euler(skeleton, other, values + 1.0), values)
