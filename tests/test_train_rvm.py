import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner

from cli.main import main
from mirrorfit.config import to_dict
from mirrorfit.errors import InputError
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.camera import Camera, write_camera
from mirrorfit.io.features import FeatureSet, FrameFeatures, read_features, write_features
from mirrorfit.io.rvm_model import load_pose_model, pose_model_arrays, save_pose_model
from mirrorfit.rvm.config import TrainRVMConfig
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import end_site_positions, forward_kinematics
from mirrorfit.skeleton.model import Motion

ROOT = Path(__file__).resolve().parents[1]
SIZE = (480, 360)


def look_at(eye, target) -> Camera:
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    K = [[400.0, 0, SIZE[0] / 2], [0, 400.0, SIZE[1] / 2], [0, 0, 1]]
    return Camera(SIZE, K, R, -R @ eye, world_unit_m=0.01)


def arm_motion(n_frames: int, seed: int) -> Motion:
    """The builtin skeleton waving its arms and bending a knee (a 2-D family of poses)."""
    skeleton = builtin_skeleton()
    rng = np.random.default_rng(seed)
    values = np.zeros((n_frames, skeleton.n_channels))
    values[:, :3] = [0.0, 95.0, 0.0]
    phase = rng.uniform(0, 2 * np.pi, 2) + np.linspace(0, 6 * np.pi, n_frames)[:, None] * [1, 0.7]
    starts = skeleton.channel_start()
    values[:, starts[skeleton.index("LeftArm")]] = 60 * np.sin(phase[:, 0])  # Z rotation
    values[:, starts[skeleton.index("RightArm")]] = -60 * np.sin(phase[:, 1])
    values[:, starts[skeleton.index("LeftLeg")] + 1] = 40 + 40 * np.sin(phase[:, 1])  # X
    values[:, 5] = 10 * np.sin(phase[:, 0] / 3)  # the hips turn a little (Y rotation)
    return Motion(skeleton, values, 1 / 25)


def render_features(motion: Motion, camera: Camera, empty=()) -> FeatureSet:
    """Markers along the bones (class by bone), HOG from bone directions, contour = points."""
    pos, rot = forward_kinematics(motion.skeleton, motion.values)
    ends = end_site_positions(motion.skeleton, pos, rot)
    parents = motion.skeleton.parents
    frames = []
    t = np.linspace(0.1, 0.9, 4)
    for f in range(motion.n_frames):
        if f in empty:
            frames.append(FrameFeatures.empty())
            continue
        starts = [pos[f, parents[j]] for j in range(1, len(parents))]
        stops = [pos[f, j] for j in range(1, len(parents))]
        starts += [pos[f, j] for j in ends]
        stops += [e[f] for e in ends.values()]
        a, b = np.array(starts), np.array(stops)
        points = (a[:, None] + t[None, :, None] * (b - a)[:, None]).reshape(-1, 3)
        xy, _ = camera.project(points)
        classes = np.repeat(np.arange(len(a)) % 3, len(t))
        low, high = xy.min(axis=0) - 5, xy.max(axis=0) + 5
        box = np.concatenate([low, high - low])
        cell = np.clip(((xy - low) / (high - low) * 16).astype(int), 0, 15)
        seg_a, _ = camera.project(a)
        seg_b, _ = camera.project(b)
        angle = np.repeat(np.arctan2(*(seg_b - seg_a).T[::-1]), len(t))
        hog = np.zeros((16, 16, 36))
        np.add.at(
            hog,
            (cell[:, 1], cell[:, 0], ((angle + np.pi) / (2 * np.pi) * 36).astype(int) % 36),
            1.0,
        )
        hog /= np.maximum(np.linalg.norm(hog, axis=2, keepdims=True), 1e-12)
        frames.append(
            FrameFeatures(
                has_person=True,
                box=box.astype(np.float32),
                marker_xy=xy.astype(np.float32),
                marker_class=classes.astype(np.int8),
                marker_area=np.full(len(xy), 20.0, np.float32),
                hog=hog.astype(np.float32),
                contour_xy=xy.astype(np.float32),
            )
        )
    return FeatureSet.from_frames(frames, SIZE, 25.0, {"contour_points": 100})


def make_clip(folder: Path, seed: int, eye, n_frames=120, empty=(7, 8)) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    motion = arm_motion(n_frames, seed)
    camera = look_at(eye, [0.0, 90.0, 0.0])
    write_features(folder / "features.npz", render_features(motion, camera, empty))
    write_bvh(folder / "pose.bvh", motion)
    write_camera(folder / "camera.json", camera)
    return ["--features", str(folder / "features.npz"), "--pose", str(folder / "pose.bvh"),
            "--camera", str(folder / "camera.json")]  # fmt: skip


@pytest.fixture
def small_config(tmp_path) -> list[str]:
    cfg = tmp_path / "small.toml"
    cfg.write_text(
        "[train_rvm.descriptor]\nn_fc = 30\nn_hog = 20\nn_sil = 20\ncodebook_rows = 5000\n"
        "kmeans_iter = 10\n"
    )
    return ["--config", str(cfg)]


def test_train_rvm_cli_on_two_clips_with_their_own_cameras(tmp_path, small_config):
    clip_a = make_clip(tmp_path / "a", seed=0, eye=[60, 120, 420])
    clip_b = make_clip(tmp_path / "b", seed=1, eye=[-250, 110, 330])
    out = tmp_path / "rvm.npz"
    result = CliRunner().invoke(
        main, ["train-rvm", *clip_a, *clip_b, "--out", str(out), "--basis", "120", *small_config]
    )
    assert result.exit_code == 0, result.output
    assert "236 training frames from 2 clip(s) (4 without a person left out)" in result.output
    assert "fc+hog descriptor of 54 values" in result.output
    assert "of 120 basis functions relevant" in result.output
    model = load_pose_model(out)
    assert model.skin is None and model.describe_config == {"contour_points": 100}
    assert model.encoder.skeleton_.names == builtin_skeleton().names
    assert model.regressor.n_relevant_ < 120
    # On its training frames the model reproduces the angles it was trained on.
    features = read_features(tmp_path / "b" / "features.npz")
    vectors = model.predict_vectors(features)
    assert vectors.shape == (120, model.encoder.n_features_) and np.isfinite(vectors).all()
    motion = arm_motion(120, 1)
    camera = look_at([-250, 110, 330], [0.0, 90.0, 0.0])
    live = features.has_person
    truth = model.encoder.encode(
        Motion(motion.skeleton, motion.values[live], 0.04), camera, features.box[live]
    )
    angle_error = np.abs(vectors[live, 3:] - truth[:, 3:]).mean()
    assert angle_error < 0.05  # of (sin, cos) values in [-1, 1]


def test_model_round_trip_same_predictions_and_format_refusals(tmp_path, small_config):
    clip = make_clip(tmp_path / "a", seed=2, eye=[60, 120, 420], n_frames=60)
    out = tmp_path / "rvm.npz"
    args = ["train-rvm", *clip, "--out", str(out), "--descriptor", "silhouette", "--basis", "40"]
    result = CliRunner().invoke(main, [*args, "--kernel", "linear", *small_config, "-q"])
    assert result.exit_code == 0, result.output
    model = load_pose_model(out)
    assert model.descriptor.kind == "silhouette" and model.regressor.kernel == "linear"
    features = read_features(tmp_path / "a" / "features.npz")
    again = tmp_path / "again.npz"
    save_pose_model(again, model, {"note": "copy"})
    np.testing.assert_array_equal(
        load_pose_model(again).predict_vectors(features), model.predict_vectors(features)
    )
    with pytest.raises(InputError, match="not an RVM pose model"):
        load_pose_model(tmp_path / "a" / "features.npz")
    arrays = pose_model_arrays(model, {})
    arrays["format_version"] = np.array(99)
    np.savez(tmp_path / "newer.npz", **arrays)
    with pytest.raises(InputError, match="newer"):
        load_pose_model(tmp_path / "newer.npz")
    with pytest.raises(InputError, match="no such"):
        load_pose_model(tmp_path / "missing.npz")
    # Version 1 models (before part scaling) still load, their columns unscaled.
    old = {k: v for k, v in pose_model_arrays(model, {}).items() if "column_scale" not in k}
    old["format_version"] = np.array(1)
    np.savez(tmp_path / "v1.npz", **old)
    np.testing.assert_array_equal(load_pose_model(tmp_path / "v1.npz").regressor.column_scale_, 1)
    del arrays["regressor_column_scale"]
    arrays["format_version"] = np.array(2)
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(InputError, match="column_scale"):
        load_pose_model(tmp_path / "broken.npz")


def test_bad_inputs_give_one_error_line_and_no_model(tmp_path):
    clip = make_clip(tmp_path / "a", seed=3, eye=[60, 120, 420], n_frames=30)
    out = tmp_path / "rvm.npz"
    runner = CliRunner()
    short = arm_motion(25, 3)
    write_bvh(tmp_path / "short.bvh", short)
    bad_pose = list(clip)
    bad_pose[3] = str(tmp_path / "short.bvh")
    line = one_error_line(runner.invoke(main, ["train-rvm", *bad_pose, "--out", str(out)]))
    assert "25 frames" in line and "30" in line
    bad_features = list(clip)
    bad_features[1] = clip[5]  # camera.json is no npz
    line = one_error_line(runner.invoke(main, ["train-rvm", *bad_features, "--out", str(out)]))
    assert "camera.json" in line
    line = one_error_line(runner.invoke(main, ["train-rvm", *clip, *clip[:2], "--out", str(out)]))
    assert "once per clip" in line
    nobody = FeatureSet.from_frames([FrameFeatures.empty()] * 30, SIZE, 25.0)
    write_features(tmp_path / "nobody.npz", nobody)
    no_person = list(clip)
    no_person[1] = str(tmp_path / "nobody.npz")
    line = one_error_line(runner.invoke(main, ["train-rvm", *no_person, "--out", str(out)]))
    assert "person" in line
    assert not out.exists()


def test_defaults_equal_configs_rvm_toml():
    data = tomllib.loads((ROOT / "configs" / "rvm.toml").read_text())["train_rvm"]
    assert data == to_dict(TrainRVMConfig())
