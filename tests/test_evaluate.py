"""`mirrorfit evaluate`: known errors give known figures; bad input fails cleanly."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from cli.main import main
from mirrorfit.config import to_dict
from mirrorfit.evaluate import pa_mpjpe, similarity_align, wrap_degrees
from mirrorfit.io.bvh import write_bvh
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.procedural import generate
from mirrorfit.stages.evaluate import EvaluateConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def truth(tmp_path_factory) -> tuple[Path, Motion]:
    motion = generate("babble", 24, seed=3)
    path = tmp_path_factory.mktemp("truth") / "truth.bvh"
    write_bvh(path, motion)
    return path, motion


def invoke(*args):
    return CliRunner().invoke(main, ["evaluate", *map(str, args)])


def column(skeleton: Skeleton, joint: str, channel: str) -> int:
    j = skeleton.index(joint)
    return int(skeleton.channel_start()[j]) + skeleton.channels[j].index(channel)


def with_values(motion: Motion, values: np.ndarray) -> Motion:
    return Motion(motion.skeleton, values, motion.frame_time)


def evaluate_json(tmp_path, truth_path, *preds: tuple[str, Motion]) -> dict:
    args = []
    for label, motion in preds:
        path = tmp_path / f"{label}.bvh"
        write_bvh(path, motion)
        args += ["--pred", path, "--label", label]
    out = tmp_path / "figures.json"
    result = invoke(*args, "--truth", truth_path, "--json", out)
    assert result.exit_code == 0, result.output
    return json.loads(out.read_text())


# --- the metrics on arrays -----------------------------------------------------------


def test_wrap_degrees_takes_the_short_way_round():
    assert np.allclose(wrap_degrees([350.0, -190.0, 10.0, 720.0 + 5]), [-10.0, 170.0, 10.0, 5.0])


def test_procrustes_removes_a_similarity_but_not_a_shape_change():
    rng = np.random.default_rng(1)
    truth = rng.normal(size=(5, 13, 3)) * 300
    rot = Rotation.random(5, random_state=2).as_matrix()
    moved = 0.6 * np.einsum("fij,fkj->fki", rot, truth) + rng.normal(size=(5, 1, 3)) * 1000
    assert np.allclose(similarity_align(moved, truth), truth, atol=1e-6)
    assert pa_mpjpe(moved, truth).max() < 1e-6
    bent = moved.copy()
    bent[:, 0] += 50.0  # one joint off: Procrustes cannot hide it
    assert pa_mpjpe(bent, truth)[:, 0].mean() > 20.0


def test_procrustes_never_mirrors():
    truth = np.random.default_rng(3).normal(size=(1, 13, 3))
    mirrored = truth * np.array([-1.0, 1.0, 1.0])
    assert pa_mpjpe(mirrored, truth).mean() > 0.1


# --- the command --------------------------------------------------------------------


def test_a_known_rotation_error_gives_the_known_degrees(truth, tmp_path):
    truth_path, motion = truth
    values = motion.values.copy()
    values[:, column(motion.skeleton, "LeftForeArm", "Zrotation")] += 30.0
    values[:, column(motion.skeleton, "RightLeg", "Xrotation")] += 350.0  # wraps to 10
    data = evaluate_json(tmp_path, truth_path, ("off", with_values(motion, values)))
    joints = data["predictions"][0]["joints"]
    assert joints["LeftForeArm"]["euler_deg"] == pytest.approx(10.0)  # 30 on 1 of 3 channels
    assert joints["LeftForeArm"]["geodesic_deg"] == pytest.approx(30.0)
    assert joints["RightLeg"]["euler_deg"] == pytest.approx(10.0 / 3)
    assert joints["RightLeg"]["geodesic_deg"] == pytest.approx(10.0)
    untouched = [v for name, v in joints.items() if name not in ("LeftForeArm", "RightLeg")]
    assert max(v["euler_deg"] for v in untouched) < 1e-4
    regressed = sum(v["regressed"] for v in joints.values())
    mean = data["predictions"][0]["mean_angular_error_deg"]
    assert mean == pytest.approx((10.0 + 10.0 / 3) / regressed, abs=1e-4)
    positions = data["predictions"][0]["positions"]
    # The forearm turns the wrist only: 30 degrees about the elbow, forearm 25 cm.
    assert positions["elbow_l"]["mpjpe_mm"] < 1e-3
    assert 0 < positions["wrist_l"]["mpjpe_mm"] <= 2 * 250 * np.sin(np.radians(15)) + 1e-3


def test_a_moved_turned_and_scaled_body_has_no_procrustes_error(truth, tmp_path):
    truth_path, motion = truth
    sk = motion.skeleton
    values = motion.values.copy()
    values[:, column(sk, "Hips", "Xposition")] += 80.0
    values[:, column(sk, "Hips", "Yrotation")] += 40.0
    # The whole skeleton 1.3 times larger, in the same unit (a taller person, same pose).
    bigger = Skeleton(sk.names, sk.parents, sk.offsets * 1.3, sk.channels, sk.end_sites)
    for axis in "XYZ":
        values[:, column(sk, "Hips", f"{axis}position")] *= 1.3
    data = evaluate_json(tmp_path, truth_path, ("similar", Motion(bigger, values, 1 / 30)))
    pred = data["predictions"][0]
    assert pred["pa_mpjpe_mm"] < 1e-3
    assert pred["mpjpe_mm"] > 50.0  # the turn and the size stay after root alignment
    assert pred["root_error_mm"] > 800.0  # moved 80 cm, and scaled
    assert pred["joints"]["Hips"]["euler_deg"] == pytest.approx(40.0 / 3)


def test_table_on_stdout_and_plot_with_one_bar_set_per_prediction(truth, tmp_path):
    truth_path, motion = truth
    noisy = motion.values + np.random.default_rng(0).normal(0, 2.0, motion.values.shape)
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    write_bvh(a, motion)
    write_bvh(b, with_values(motion, noisy))
    plot = tmp_path / "errors.png"
    result = invoke("--pred", a, "--pred", b, "--label", "exact", "--truth", truth_path,
                    "--plot", plot)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "PA-MPJPE" in result.output and "LeftForeArm" in result.output
    summary = {line.split()[0]: line.split() for line in result.output.splitlines() if line}
    assert float(summary["exact"][1]) == 0.0  # the default label of the second is its stem
    assert float(summary["b"][1]) > 0.5
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_channel_layouts_may_differ_joints_match_by_name(truth, tmp_path):
    """A prediction in XYZ order with extra joints compares by name, through rotations."""
    truth_path, motion = truth
    sk = motion.skeleton
    from mirrorfit.skeleton.kinematics import local_rotations

    rot = local_rotations(sk, motion.values)
    channels = [
        tuple(c for c in ch if "position" in c) + ("Xrotation", "Yrotation", "Zrotation")
        for ch in sk.channels
    ]
    names = [*sk.names, "Extra"]
    parents = [*sk.parents.tolist(), sk.index("Head")]
    offsets = np.vstack([sk.offsets, [0.0, 5.0, 0.0]])
    other = Skeleton(names, parents, offsets, [*channels, ("Zrotation",)], {})
    values = np.zeros((motion.n_frames, other.n_channels))
    starts = other.channel_start()
    for j in range(sk.n_joints):
        n_pos = sum("position" in c for c in channels[j])
        values[:, starts[j] : starts[j] + n_pos] = motion.values[
            :, sk.channel_start()[j] : sk.channel_start()[j] + n_pos
        ]
        values[:, starts[j] + n_pos : starts[j] + n_pos + 3] = Rotation.from_matrix(
            rot[:, j]
        ).as_euler("XYZ", degrees=True)
    data = evaluate_json(tmp_path, truth_path, ("xyz", Motion(other, values, 1 / 30)))
    pred = data["predictions"][0]
    assert "Extra" not in pred["joints"]
    assert pred["mean_angular_error_deg"] < 1e-4 and pred["pa_mpjpe_mm"] < 1e-3


def test_checked_by_an_independent_bvh_reader(truth, tmp_path):
    """The Euler errors agree with ones computed from the files' text by a minimal reader."""
    truth_path, motion = truth
    noisy = motion.values + np.random.default_rng(5).normal(0, 4.0, motion.values.shape)
    pred_path = tmp_path / "noisy.bvh"
    write_bvh(pred_path, with_values(motion, noisy))
    out = tmp_path / "f.json"
    assert invoke("--pred", pred_path, "--truth", truth_path, "--json", out).exit_code == 0
    joints = json.loads(out.read_text())["predictions"][0]["joints"]

    def minimal_read(path: Path) -> tuple[list[tuple[str, list[str]]], np.ndarray]:
        tokens = path.read_text().split()
        layout, i = [], 0
        while tokens[i] != "MOTION":
            if tokens[i] in ("ROOT", "JOINT"):
                layout.append((tokens[i + 1], []))
            elif tokens[i] == "CHANNELS":
                count = int(tokens[i + 1])
                layout[-1][1].extend(tokens[i + 2 : i + 2 + count])
                i += count
            i += 1
        n_frames = int(tokens[i + 2])
        width = sum(len(ch) for _, ch in layout)
        rows = np.array(tokens[i + 6 :], dtype=float).reshape(n_frames, width)
        return layout, rows

    layout, truth_rows = minimal_read(truth_path)
    layout_p, pred_rows = minimal_read(pred_path)
    assert layout == layout_p
    at = 0
    for name, chans in layout:
        rot = [at + k for k, c in enumerate(chans) if c.endswith("rotation")]
        diff = (pred_rows[:, rot] - truth_rows[:, rot] + 180.0) % 360.0 - 180.0
        assert joints[name]["euler_deg"] == pytest.approx(np.abs(diff).mean(), abs=1e-4)
        at += len(chans)


# --- bad input ----------------------------------------------------------------------


def test_frame_count_mismatch_is_one_error_and_no_output(truth, tmp_path):
    truth_path, motion = truth
    short = tmp_path / "short.bvh"
    write_bvh(short, motion.slice(0, 10))
    out, plot = tmp_path / "f.json", tmp_path / "p.png"
    line = one_error_line(
        invoke("--pred", short, "--truth", truth_path, "--json", out, "--plot", plot)
    )
    assert "short.bvh" in line and "10 frames" in line and "24" in line
    assert not out.exists() and not plot.exists()


def test_a_malformed_prediction_is_one_error_naming_it(truth, tmp_path):
    truth_path, _ = truth
    bad = tmp_path / "bad.bvh"
    bad.write_text("not a bvh\n")
    out = tmp_path / "f.json"
    line = one_error_line(invoke("--pred", bad, "--truth", truth_path, "--json", out))
    assert "bad.bvh" in line
    assert not out.exists()


def test_more_labels_than_predictions_is_an_error(truth):
    truth_path, _ = truth
    one_error_line(invoke("--pred", truth_path, "--label", "a", "--label", "b",
                          "--truth", truth_path))  # fmt: skip


def test_configs_evaluate_toml_equals_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "evaluate.toml").read_text())["evaluate"]
    assert data == to_dict(EvaluateConfig())
