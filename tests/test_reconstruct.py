"""`mirrorfit reconstruct` end to end on a tiny synth clip, with a tiny model trained on it."""

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner

from cli.main import main
from mirrorfit.config import to_dict
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.masks import mask_indices, write_mask
from mirrorfit.reconstruct.config import ReconstructConfig
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles

ROOT = Path(__file__).resolve().parents[1]


def invoke(*args):
    return CliRunner().invoke(main, [*map(str, args)])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A 320x240 synth clip of the built-in wave, its features and a model trained on it."""
    base = tmp_path_factory.mktemp("reconstruct")
    motion = base / "wave.bvh"
    write_bvh(motion, generate("wave", 48, seed=0))
    clip = base / "clip"
    result = invoke("synth", "--motion", motion, "--out", clip, "--size", "320x240", "-q")
    assert result.exit_code == 0, result.output
    features = base / "features.npz"
    result = invoke(
        "describe", "--video", clip / "video.mp4", "--masks", clip / "masks", "--out", features,
        "-q",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    model = base / "rvm.npz"
    result = invoke(
        "train-rvm", "--features", features, "--pose", clip / "pose.bvh",
        "--camera", clip / "camera.json", "--video", clip / "video.mp4",
        "--skin-masks", clip / "skin", "--basis", 24, "--out", model, "-q",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return {"clip": clip, "features": features, "model": model, "base": base}


def reconstruct(trained, out, *extra, source=None):
    clip = trained["clip"]
    source = source or ("--masks", clip / "masks")
    return invoke(
        "reconstruct", "--video", clip / "video.mp4", "--rvm", trained["model"],
        "--camera", clip / "camera.json", *source, "--out", out, *extra,
    )  # fmt: skip


def minimal_bvh(path: Path) -> tuple[list[tuple[str, int, int]], float, np.ndarray]:
    """An independent reader: (name, depth, channel count) per joint, frame time, values."""
    lines = [line.strip() for line in path.read_text().splitlines()]
    joints, depth, i = [], 0, 0
    while lines[i] != "MOTION":
        words = lines[i].split()
        if words and words[0] in ("ROOT", "JOINT"):
            joints.append([words[1], depth, 0])
        elif words and words[0] == "CHANNELS":
            joints[-1][2] = int(words[1])
        elif words == ["{"]:
            depth += 1
        elif words == ["}"]:
            depth -= 1
        i += 1
    n_frames = int(lines[i + 1].split(":")[1])
    frame_time = float(lines[i + 2].split(":")[1])
    rows = [list(map(float, line.split())) for line in lines[i + 3 :] if line]
    assert len(rows) == n_frames
    return [tuple(j) for j in joints], frame_time, np.array(rows)


def test_writes_the_training_skeleton_one_frame_per_video_frame(trained, tmp_path):
    out = tmp_path / "pose.bvh"
    result = reconstruct(trained, out)
    assert result.exit_code == 0, result.output
    truth_path = trained["clip"] / "pose.bvh"
    joints, frame_time, values = minimal_bvh(out)
    truth_joints, truth_time, truth_values = minimal_bvh(truth_path)
    assert joints == truth_joints  # the same hierarchy, read by another reader
    assert values.shape == truth_values.shape  # one frame per video frame (40)
    assert frame_time == pytest.approx(1 / 25)
    assert np.all(np.isfinite(values))
    # On its own training clip the model is close (the paper's own protocol).
    ev = invoke("evaluate", "--pred", out, "--truth", truth_path)
    assert ev.exit_code == 0, ev.output
    mean = float(next(line for line in ev.output.splitlines() if line.startswith("pose"))
                 .split()[1])  # fmt: skip
    assert mean < 15.0


def test_features_give_the_same_poses_as_masks(trained, tmp_path):
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    assert reconstruct(trained, a, "--no-rigid").exit_code == 0
    result = reconstruct(trained, b, "--no-rigid", source=("--features", trained["features"]))
    assert result.exit_code == 0, result.output
    assert np.allclose(read_bvh(a).values, read_bvh(b).values, atol=1e-4)


def test_the_rigid_correction_moves_the_body_but_not_its_angles(trained, tmp_path):
    a, b, c = tmp_path / "rigid.bvh", tmp_path / "plain.bvh", tmp_path / "swung.bvh"
    no_swing = tmp_path / "no_swing.toml"
    no_swing.write_text("[reconstruct.limbs]\nenabled = false\n")
    assert reconstruct(trained, a, "--config", no_swing).exit_code == 0
    assert reconstruct(trained, b, "--no-rigid").exit_code == 0
    assert reconstruct(trained, c).exit_code == 0  # the defaults: rigid, then limb swing
    moved, plain, swung = read_bvh(a), read_bvh(b), read_bvh(c)
    sk = moved.skeleton
    starts = sk.channel_start()
    rotation = np.array([c.endswith("rotation") for ch in sk.channels for c in ch])
    assert np.allclose(moved.values[:, rotation], plain.values[:, rotation])
    root = starts[0] + np.arange(3)
    assert np.abs(moved.values[:, root] - plain.values[:, root]).max() > 0
    # The limb corrections turn upper arms, forearms, thighs and shins only, the rest as the
    # rigid correction left it.
    roles = find_roles(sk)
    limbs = ("upper_arm", "forearm", "thigh", "shin")
    pivots = [roles[f"{r}_{side}"] for r in limbs for side in "lr"]
    swing_columns = {starts[j] + k for j in pivots for k in range(len(sk.channels[j]))}
    changed = set(np.flatnonzero(np.any(np.abs(swung.values - moved.values) > 1e-6, axis=0)))
    assert changed and changed <= swing_columns


def test_frames_without_a_person_are_named_and_filled(trained, tmp_path):
    masks = tmp_path / "masks"
    shutil.copytree(trained["clip"] / "masks", masks)
    blank = np.zeros((240, 320), np.uint8)
    for index in (5, 6, 7):
        write_mask(masks, index, blank)
    out = tmp_path / "gaps.bvh"
    result = reconstruct(trained, out, source=("--masks", masks))
    assert result.exit_code == 0, result.output
    assert "warning:" in result.output and "5-7" in result.output
    values = read_bvh(out).values
    assert len(values) == len(mask_indices(masks)) and np.all(np.isfinite(values))
    assert np.array_equal(values[5], values[4]) and np.array_equal(values[7], values[8])


def test_a_video_with_no_person_at_all_is_an_error(trained, tmp_path):
    masks = tmp_path / "empty"
    masks.mkdir()
    for index in mask_indices(trained["clip"] / "masks"):
        write_mask(masks, index, np.zeros((240, 320), np.uint8))
    out = tmp_path / "none.bvh"
    line = one_error_line(reconstruct(trained, out, source=("--masks", masks)))
    assert "no person" in line
    assert not out.exists()


def test_wrong_format_model_or_features_is_one_error_and_no_output(trained, tmp_path):
    clip, out = trained["clip"], tmp_path / "x.bvh"
    line = one_error_line(
        invoke(
            "reconstruct",
            "--video",
            clip / "video.mp4",
            "--rvm",
            trained["features"],
            "--camera",
            clip / "camera.json",
            "--masks",
            clip / "masks",
            "--out",
            out,
        )  # fmt: skip
    )
    assert "features.npz" in line and "format" in line
    line = one_error_line(reconstruct(trained, out, source=("--features", trained["model"])))
    assert "rvm.npz" in line and "format" in line
    assert not out.exists()


def test_features_of_another_length_than_the_video_is_an_error(trained, tmp_path):
    from mirrorfit.io.features import read_features, write_features

    short = tmp_path / "short.npz"
    write_features(short, read_features(trained["features"]).subset(slice(0, 30)))
    out = tmp_path / "x.bvh"
    line = one_error_line(reconstruct(trained, out, source=("--features", short)))
    assert "30" in line and "40" in line
    assert not out.exists()


def test_seg_without_the_segment_stage_or_two_sources_is_an_error(trained, tmp_path):
    out = tmp_path / "x.bvh"
    clip = trained["clip"]
    line = one_error_line(
        reconstruct(
            trained, out, source=("--masks", clip / "masks", "--features", trained["features"])
        )  # fmt: skip
    )
    assert "exactly one" in line
    try:
        import mirrorfit.stages.segment  # noqa: F401
    except ImportError:
        line = one_error_line(reconstruct(trained, out, source=("--seg", trained["model"])))
        assert "segment" in line
    assert not out.exists()


def test_seg_model_gives_masks_through_the_segment_stage(trained, tmp_path):
    pytest.importorskip("mirrorfit.stages.segment")
    clip, seg = trained["clip"], tmp_path / "seg.npz"
    result = invoke("train-seg", "--video", clip / "video.mp4", "--masks", clip / "masks",
                    "--out", seg, "-q")  # fmt: skip
    assert result.exit_code == 0, result.output
    out = tmp_path / "seg.bvh"
    result = reconstruct(trained, out, source=("--seg", seg))
    assert result.exit_code == 0, result.output
    assert read_bvh(out).n_frames == read_bvh(clip / "pose.bvh").n_frames


def test_a_model_trained_at_one_size_runs_at_another(trained, tmp_path):
    """The same motion rendered at 480x360 reconstructs through its own camera."""
    clip = tmp_path / "big"
    motion = trained["base"] / "wave.bvh"
    rendered = invoke("synth", "--motion", motion, "--out", clip, "--size", "480x360", "-q")
    assert rendered.exit_code == 0, rendered.output
    out = tmp_path / "big.bvh"
    result = invoke(
        "reconstruct", "--video", clip / "video.mp4", "--rvm", trained["model"],
        "--camera", clip / "camera.json", "--masks", clip / "masks", "--out", out,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    ev = invoke("evaluate", "--pred", out, "--truth", clip / "pose.bvh")
    assert ev.exit_code == 0, ev.output
    mean = float(next(line for line in ev.output.splitlines() if line.startswith("big"))
                 .split()[1])  # fmt: skip
    assert mean < 20.0


def test_configs_reconstruct_toml_equals_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "reconstruct.toml").read_text())["reconstruct"]
    assert data == to_dict(ReconstructConfig())
