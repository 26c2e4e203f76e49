"""The clip's fixed choices: drift removal, camera placement, light, backdrop, objects."""

import numpy as np
import pytest

from mirrorfit.io.bvh import read_bvh
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.synth.background import make_flicker, make_objects, plain_image, room_image
from mirrorfit.synth.camera_fit import fit_camera
from mirrorfit.synth.config import CameraConfig, LightConfig, SceneConfig, SuitConfig
from mirrorfit.synth.lighting import make_light
from mirrorfit.synth.root import local_linear_smooth, remove_horizontal_drift
from mirrorfit.synth.suit import suit_palette


def test_smoothing_follows_a_steady_drift_to_the_clip_ends():
    t = np.arange(60.0)
    drift = np.stack([2.5 * t - 40, -0.7 * t], axis=1)
    sway = 3 * np.sin(t * 2 * np.pi / 15)[:, None]
    smooth = local_linear_smooth(drift + sway, sigma_frames=25)
    assert np.abs(smooth - drift).max() < 1.5  # the sway is kept out, the ends do not lag


@pytest.mark.parametrize("source", ["builtin", "bandai"])
def test_drift_removal_keeps_everything_but_the_path(source, request):
    if source == "bandai":
        motion = read_bvh(request.getfixturevalue("mocap_dir") / "dataset-1_walk_normal_001.bvh")
    else:
        motion = generate("walk", 150, seed=0)
    hips = find_roles(motion.skeleton)["hips"]
    centred = remove_horizontal_drift(motion, hips, sigma_s=1.0)
    before, before_rot = forward_kinematics(motion.skeleton, motion.values)
    after, after_rot = forward_kinematics(centred.skeleton, centred.values)
    assert np.ptp(before[:, hips, 2]) > 150 or np.ptp(before[:, hips, 0]) > 150
    assert np.ptp(after[:, hips][:, [0, 2]], axis=0).max() < 30
    np.testing.assert_allclose(after[:, hips, 1], before[:, hips, 1], atol=1e-6)
    np.testing.assert_allclose(after_rot, before_rot, atol=1e-9)
    # The whole body (the hips and all below them) moves by the hips' shift: the pose is kept.
    body = [j for j in range(motion.skeleton.n_joints) if _descends(motion.skeleton, j, hips)]
    assert len(body) >= 19
    rel_before = before[:, body] - before[:, hips : hips + 1]
    rel_after = after[:, body] - after[:, hips : hips + 1]
    np.testing.assert_allclose(rel_after, rel_before, atol=1e-6)


def _descends(skeleton, joint: int, ancestor: int) -> bool:
    while joint >= 0:
        if joint == ancestor:
            return True
        joint = int(skeleton.parents[joint])
    return False


def standing_points(height_cm=180.0) -> np.ndarray:
    rng = np.random.default_rng(0)
    pts = rng.uniform([-25, 0, -15], [25, height_cm, 15], size=(2000, 3))
    return np.concatenate([pts, [[0, 0, 0], [0, height_cm, 0]]])


def test_camera_frames_the_subject_at_the_fill_it_is_given():
    points = standing_points()
    config = CameraConfig()
    camera = fit_camera(
        points, np.array([0, 0, 1.0]), config, (1440, 1080), 1.0, np.random.default_rng(1)
    )
    pixels, depth = camera.project(points)
    assert np.all(depth > 0)
    extent = np.ptp(pixels[:, 1]) / 1080
    assert 0.75 < extent <= config.fill  # tight on the tallest limit, never beyond it
    assert pixels[:, 1].min() >= 0.1 * 1080 - 1 and pixels[:, 1].max() <= 0.9 * 1080 + 1
    assert camera.center[1] == pytest.approx(110.0)  # 1.1 m in centimetre units
    assert camera.center[2] > 100  # in front of the subject, who faces +Z
    assert abs(np.degrees(np.arctan2(camera.center[0], camera.center[2]))) <= 10.0
    metres = fit_camera(
        points / 100, np.array([0, 0, 1.0]), config, (1440, 1080), 100.0, np.random.default_rng(1)
    )
    np.testing.assert_allclose(metres.center * 100, camera.center, rtol=1e-6)
    assert metres.world_unit_m == 1.0 and camera.world_unit_m == 0.01


def test_light_comes_from_the_camera_side_and_changes_slowly():
    toward = np.array([0.0, 0.0, 1.0])
    config = LightConfig()
    for seed in range(5):
        light = make_light(toward, config, np.random.default_rng(seed))
        times = np.arange(0, 20, 0.04)
        dirs = np.array([light.at(t)[0] for t in times])
        strength = np.array([light.at(t)[1] for t in times])
        np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
        assert np.all(dirs @ toward > 0)  # never from behind the subject
        step = np.degrees(np.arccos(np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1, 1)))
        assert step.max() < 1.0  # slow between frames
        swing = np.degrees(np.arccos(np.clip(dirs @ dirs[0], -1, 1))).max()
        assert swing > 5 and np.ptp(strength) > 0.05 * strength.mean()  # but it does change


def test_room_is_textured_and_seeded():
    a = room_image((320, 240), np.random.default_rng(5))
    b = room_image((320, 240), np.random.default_rng(5))
    c = room_image((320, 240), np.random.default_rng(6))
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert np.abs(a.astype(int) - c).mean() > 10
    assert a.std() > 15
    grain = np.abs(np.diff(a.astype(int), axis=1)).mean()
    assert grain > 1.0  # texture at the pixel scale, not just flat panels
    plain = plain_image((32, 16), (0.5, 0.5, 0.5))
    assert plain.shape == (16, 32, 3) and np.all(plain == 128)


def test_objects_drift_wrap_around_and_wear_suit_colours():
    config = SceneConfig(n_objects=16, suit_coloured=0.5)
    palette = suit_palette(SuitConfig())
    objects = make_objects((640, 480), config, palette, np.random.default_rng(2))
    rows = objects.at(0.0)
    assert rows.shape == (16, 12)
    later = objects.at(1.0)
    moved = np.linalg.norm(later[:, :2] - rows[:, :2], axis=1)
    assert np.all(moved > 0)
    far = objects.at(1e4)
    assert np.all(far[:, 0] > -far[:, 2] - 1) and np.all(far[:, 0] < 640 + far[:, 2] + 1)
    suit_like = [np.min(np.abs(palette - c).sum(axis=1)) < 1e-6 for c in rows[:, 4:7]]
    assert 3 <= sum(suit_like) <= 13
    assert np.any(rows[:, 7] == 2)  # a board of suit-like squares


def test_flicker_is_a_seeded_gain_around_one():
    flicker = make_flicker(0.04, np.random.default_rng(0))
    gains = np.array([flicker.gain(i, 25.0) for i in range(250)])
    assert abs(gains.mean() - 1) < 0.02 and 0.02 < gains.std() < 0.06
    again = make_flicker(0.04, np.random.default_rng(0))
    assert [again.gain(i, 25.0) for i in range(5)] == list(gains[:5])
    assert make_flicker(0.0, np.random.default_rng(0)).gain(7, 25.0) == 1.0
