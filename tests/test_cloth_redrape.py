"""`simulate` through pose jumps: cuts found or named re-drape the garment; jitter is carried."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from cli.main import main
from mirrorfit.cloth.track import key_world_poses, schedule, split_jitter
from mirrorfit.config import from_dict, to_dict
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.cloth import read_cloth
from mirrorfit.skeleton.cuts import find_cuts
from mirrorfit.skeleton.kinematics import local_rotations
from mirrorfit.skeleton.model import ROTATION_CHANNELS, Motion
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages.simulate import SimulateConfig

ROOT = Path(__file__).resolve().parents[1]
PIECE = 8  # frames of each walk joined below
QUICK = "[simulate]\nlead_in_s = 0.2\nsettle_s = 0.0\nsubsteps = 4\n"


def joined(*motions: Motion) -> Motion:
    values = np.concatenate([m.values for m in motions])
    return Motion(motions[0].skeleton, values, motions[0].frame_time)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("redrape")
    walk = generate("walk", PIECE, 0)
    write_bvh(root / "walk.bvh", walk)
    write_bvh(root / "twice.bvh", joined(walk, walk))  # restarts where it began: a jump
    # The re-drape's lead-in as long as the first: a cut then looks like a fresh start.
    (root / "quick.toml").write_text(
        QUICK + "[simulate.redrape]\nlead_in_s = 0.2\nsettle_s = 0.0\n"
    )
    (root / "coarse.toml").write_text(
        'kind = "tshirt"\nresolution_cm = 3.0\nrelax_iterations = 10\n'
    )
    return root


def simulate(files: Path, pose: str, out: Path, *extra: str):
    args = ["simulate", "--pose", str(files / pose), "--out", str(out), "--arch", "cpu"]
    args += ["--config", str(files / "quick.toml"), "--garment", str(files / "coarse.toml")]
    return CliRunner().invoke(main, [*args, *extra])


@pytest.fixture(scope="module")
def twice(files):
    out = files / "twice.npz"
    result = simulate(files, "twice.bvh", out)
    assert result.exit_code == 0, result.output
    return read_cloth(out), result.output


def test_a_jump_is_found_by_the_shared_cut_test_and_reported(files, twice):
    cloth, output = twice
    motion = joined(generate("walk", PIECE, 0), generate("walk", PIECE, 0))
    hips = find_roles(motion.skeleton)["hips"]
    expected = find_cuts(motion, hips, config=SimulateConfig().cuts).tolist()
    assert expected == [PIECE] == find_cuts(motion, hips).tolist()  # synth's bounds agree
    assert cloth["redrape_frames"].tolist() == expected
    assert cloth["config"]["redrape_frames"] == expected
    assert f"re-draped at 1 cut(s), frames {PIECE}" in output


def test_after_a_cut_the_garment_is_draped_afresh_as_at_the_start(files, twice):
    cloth, _ = twice
    alone = files / "walk.npz"
    result = simulate(files, "walk.bvh", alone, "--quiet")
    assert result.exit_code == 0, result.output
    fresh = read_cloth(alone)["positions"]
    both = cloth["positions"]
    assert len(both) == 2 * PIECE
    # Both halves are the walk from its start, each draped from the fitted garment.
    np.testing.assert_array_equal(both[:PIECE], fresh)
    np.testing.assert_array_equal(both[PIECE:], fresh)


def test_named_cuts_re_drape_there_and_none_are_found_when_detection_is_off(files, tmp_path):
    config = tmp_path / "named.toml"
    config.write_text(QUICK + "[simulate.redrape]\ndetect = false\n")
    out = tmp_path / "cloth.npz"
    args = ["--config", str(config), "--cuts", "3,6", "--quiet"]
    result = simulate(files, "twice.bvh", out, *args)
    assert result.exit_code == 0, result.output
    cloth = read_cloth(out)
    assert cloth["redrape_frames"].tolist() == [3, 6]  # the join at 8 goes unnoticed
    assert cloth["config"]["cut_source_frames"] == [3, 6]
    assert np.isfinite(cloth["positions"]).all() and len(cloth["positions"]) == 2 * PIECE


@pytest.mark.parametrize("cuts", ["0", f"{2 * PIECE}", "4,x"])
def test_a_cut_outside_the_motion_or_not_a_number_is_one_error(files, tmp_path, cuts):
    out = tmp_path / "cloth.npz"
    line = one_error_line(simulate(files, "twice.bvh", out, "--cuts", cuts))
    assert "--cuts" in line
    assert not out.exists()


def _noisy(motion: Motion, degrees: float, seed: int = 0) -> Motion:
    names = [c for joint in motion.skeleton.channels for c in joint]
    cols = [i for i, c in enumerate(names) if c in ROTATION_CHANNELS]
    values = motion.values.copy()
    values[:, cols] += np.random.default_rng(seed).normal(0.0, degrees, (len(values), len(cols)))
    return Motion(motion.skeleton, values, motion.frame_time)


def _keys(motion: Motion):
    skeleton = motion.skeleton
    hips = find_roles(skeleton)["hips"]
    start = local_rotations(skeleton, motion.values[:1])[0]
    return skeleton, hips, schedule(skeleton, motion.values, start, hips, lead_in=4, settle=2)


def test_jitter_split_puts_the_body_back_exactly_and_drives_a_smoother_hips_path():
    skeleton, hips, keys = _keys(_noisy(generate("walk", 60, 0), 3.0))
    split = split_jitter(skeleton, keys, hips, sigma_keys=1.5)
    raw_pos, raw_rot = key_world_poses(skeleton, keys, np.arange(len(keys.quat)))
    pos, rot = key_world_poses(skeleton, split.keys, np.arange(len(keys.quat)))
    # Every joint, not only the hips, lands back on the raw pose.
    back = np.einsum("kab,kjb->kja", split.rot, pos) + split.pos[:, None]
    np.testing.assert_allclose(back, raw_pos, atol=1e-6)
    np.testing.assert_allclose(split.rot[:, None] @ rot, raw_rot, atol=1e-9)

    def shake(quat):  # mean |second difference| of the hips' rotation: angular acceleration
        return np.linalg.norm(np.diff(quat, 2, axis=0), axis=1).mean()

    assert shake(_quat(rot[:, hips])) < 0.5 * shake(_quat(raw_rot[:, hips]))


def _quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions, signs chosen so consecutive ones take the short way round."""
    quat = Rotation.from_matrix(rot).as_quat()
    for k in range(1, len(quat)):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    return quat


def test_steady_motion_is_barely_touched_by_the_jitter_split():
    skeleton, hips, keys = _keys(generate("walk", 60, 0))
    split = split_jitter(skeleton, keys, hips, sigma_keys=1.5)
    raw_pos = key_world_poses(skeleton, keys, np.arange(len(keys.quat)))[0]
    pos = key_world_poses(skeleton, split.keys, np.arange(len(keys.quat)))[0]
    # The body the solver sees strays from the real one by millimetres (cm units).
    assert np.linalg.norm(pos - raw_pos, axis=-1).max() < 0.5
    off = split_jitter(skeleton, keys, hips, sigma_keys=0.0)
    np.testing.assert_array_equal(off.keys.quat, keys.quat)


def test_config_file_holds_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "simulate.toml").read_text())
    assert to_dict(from_dict(SimulateConfig, data)) == to_dict(SimulateConfig())
    assert {"cuts", "redrape"} <= set(data)


def test_at_another_frame_rate_each_piece_is_resampled_alone_and_the_cut_follows():
    from mirrorfit.stages.simulate import resample_pieces

    walk = generate("walk", 31, 0)  # 1 s at 30 fps
    both = joined(walk, walk)
    resampled, cuts = resample_pieces(both, [31], 10.0)
    assert cuts == [11] and resampled.n_frames == 22  # 11 frames a second, each piece
    # No frame blends the end of one piece with the start of the next.
    np.testing.assert_allclose(resampled.values[11], walk.values[0], atol=1e-6)
    np.testing.assert_allclose(resampled.values[10], walk.values[30], atol=1e-6)
