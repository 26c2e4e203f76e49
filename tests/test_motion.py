"""Built-in procedural motions and the `motion` subcommand."""

import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import main
from mirrorfit.skeleton import forward_kinematics
from mirrorfit.skeleton.procedural import LIMITS, generate


@pytest.mark.parametrize("kind", ["babble", "walk", "wave"])
def test_same_seed_same_motion(kind):
    a = generate(kind, 60, seed=3)
    b = generate(kind, 60, seed=3)
    c = generate(kind, 60, seed=4)
    assert a.values.shape == (60, a.skeleton.n_channels)
    assert np.array_equal(a.values, b.values)
    assert not np.allclose(a.values, c.values)


def test_babble_covers_joint_limits():
    motion = generate("babble", 900, seed=0)
    sk = motion.skeleton
    starts = sk.channel_start()
    for name, axes in LIMITS.items():
        j = sk.index(name)
        for axis, (lo, hi) in axes.items():
            col = starts[j] + sk.channels[j].index(f"{axis}rotation")
            values = motion.values[:, col]
            assert values.min() >= lo - 1e-9 and values.max() <= hi + 1e-9, (name, axis)
            # Smooth random trajectories must reach both ends of each limit, not hover mid-range.
            assert values.max() - values.min() >= 0.8 * (hi - lo), (name, axis)
    assert np.abs(np.diff(motion.values[:, 3:], axis=0)).max() < 20  # smooth: < 20 deg per frame


def test_walk_moves_forward_and_alternates_feet():
    motion = generate("walk", 150, seed=0)
    pos, _ = forward_kinematics(motion.skeleton, motion.values)
    sk = motion.skeleton
    speed = (pos[-1, 0, 2] - pos[0, 0, 2]) / ((motion.n_frames - 1) * motion.frame_time)
    assert 100 < speed < 140  # cm/s
    left = pos[:, sk.index("LeftFoot"), 2] - pos[:, 0, 2]
    right = pos[:, sk.index("RightFoot"), 2] - pos[:, 0, 2]
    assert np.corrcoef(left, right)[0, 1] < -0.5  # one foot forward while the other is back


def test_wave_raises_right_hand_above_head_height():
    motion = generate("wave", 90, seed=0)
    pos, _ = forward_kinematics(motion.skeleton, motion.values)
    sk = motion.skeleton
    assert pos[-1, sk.index("RightHand"), 1] > pos[-1, sk.index("Neck"), 1]
    assert pos[-1, sk.index("LeftHand"), 1] < pos[-1, sk.index("Spine1"), 1]


def test_motion_command_writes_bvh(tmp_path):
    from mirrorfit.io.bvh import read_bvh

    out = tmp_path / "walk.bvh"
    result = CliRunner().invoke(main, ["motion", "walk", "--frames", "40", "--out", str(out)])
    assert result.exit_code == 0, result.output
    motion = read_bvh(out)
    assert motion.n_frames == 40
    assert motion.skeleton.n_joints == 20
    assert np.allclose(motion.values, generate("walk", 40, 0).values, atol=1e-4)


def test_motion_command_bad_input(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    runner = CliRunner()
    result = runner.invoke(main, ["motion", "walk", "--out", str(blocker / "sub" / "w.bvh")])
    assert result.exit_code == 1
    assert (
        result.output.strip().startswith("error:") and len(result.output.strip().splitlines()) == 1
    )
    result = runner.invoke(main, ["motion", "jump", "--out", str(tmp_path / "j.bvh")])
    assert result.exit_code == 1 and "error:" in result.output
    result = runner.invoke(main, ["motion", "--frames", "0", "--out", str(tmp_path / "z.bvh")])
    assert result.exit_code == 1 and "frames" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_config_file_sits_between_defaults_and_options(tmp_path):
    from mirrorfit.io.bvh import read_bvh

    cfg = tmp_path / "m.toml"
    cfg.write_text('[motion]\nkind = "wave"\nframes = 12\n')
    out = tmp_path / "a.bvh"
    args = ["motion", "--config", str(cfg), "--out", str(out)]
    assert CliRunner().invoke(main, args).exit_code == 0
    assert read_bvh(out).n_frames == 12
    assert CliRunner().invoke(main, args + ["--frames", "7"]).exit_code == 0
    assert read_bvh(out).n_frames == 7
