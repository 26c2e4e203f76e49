"""`synth` and `simulate` on the rigs users bring: Character Creator (`CC_Base_*`, with twist,
share and finger bones) and Mixamo (`mixamorig:*`), from the small BVHs in tests/data/."""

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner
from rigs import FIXTURE_MOTION, FIXTURES, retarget

from cli.main import main
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.cloth import read_cloth
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles

DATA = Path(__file__).resolve().parent / "data"
RIGS = sorted(FIXTURES)
QUICK = "[simulate]\nlead_in_s = 0.2\nsettle_s = 0.0\nsubsteps = 4\n"
# (the bounds on these rigs are measured by bench_cloth_jumps.py)
COARSE = 'kind = "tshirt"\nresolution_cm = 3.0\nrelax_iterations = 10\n'


@pytest.mark.parametrize("rig", RIGS)
def test_the_stored_rigs_move_as_the_walk_they_were_made_from(rig):
    source = generate(*FIXTURE_MOTION)
    stored = read_bvh(DATA / FIXTURES[rig])
    assert stored.n_frames == source.n_frames
    src_roles, rig_roles = find_roles(source.skeleton), find_roles(stored.skeleton)
    assert set(src_roles) <= set(rig_roles)
    src_pos = forward_kinematics(source.skeleton, source.values)[0]
    rig_pos = forward_kinematics(stored.skeleton, stored.values)[0]
    for role, j in src_roles.items():  # every role's joint where the walk has it (cm)
        np.testing.assert_allclose(rig_pos[:, rig_roles[role]], src_pos[:, j], atol=0.05)
    # The helper bones are there and play no role.
    helpers = set(range(stored.skeleton.n_joints)) - set(rig_roles.values())
    names = " ".join(stored.skeleton.names[j] for j in helpers)
    assert ("Twist" in names and "ShareBone" in names) if rig == "cc" else "HandIndex" in names


@pytest.fixture(scope="module")
def configs(tmp_path_factory):
    root = tmp_path_factory.mktemp("rigs")
    (root / "quick.toml").write_text(QUICK)
    (root / "coarse.toml").write_text(COARSE)
    return root


@pytest.mark.parametrize("rig", RIGS)
def test_synth_renders_the_rig(rig, tmp_path):
    out = tmp_path / "clip"
    args = ["synth", "--motion", str(DATA / FIXTURES[rig]), "--out", str(out)]
    args += ["--size", "160x120", "--fps", "10", "--frames", "0:7", "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    meta = json.loads((out / "meta.json").read_text())
    assert meta["n_frames"] == 3  # source frames 0..6 at 30 fps: 0.2 s
    pose = read_bvh(out / "pose.bvh")
    assert pose.skeleton.names == read_bvh(DATA / FIXTURES[rig]).skeleton.names


@pytest.mark.parametrize("rig", RIGS)
def test_simulate_dresses_the_rig(rig, configs, tmp_path):
    out = tmp_path / "cloth.npz"
    args = ["simulate", "--pose", str(DATA / FIXTURES[rig]), "--out", str(out), "--arch", "cpu"]
    args += ["--config", str(configs / "quick.toml"), "--garment", str(configs / "coarse.toml")]
    result = CliRunner().invoke(main, [*args, "--quiet"])
    assert result.exit_code == 0, result.output
    cloth = read_cloth(out)
    pos = cloth["positions"]
    assert pos.shape[0] == 16 and np.isfinite(pos).all()
    assert cloth["redrape_frames"].tolist() == []  # a walk has no jumps
    # The shirt hangs on the torso (cm): around the hips' height, near the hips in plan.
    motion = read_bvh(DATA / FIXTURES[rig])
    hips = forward_kinematics(motion.skeleton, motion.values)[0][
        :, find_roles(motion.skeleton)["hips"]
    ]
    assert 80 < np.median(pos[-1][:, 1]) < 160
    assert np.linalg.norm(np.median(pos[-1], axis=0)[[0, 2]] - hips[-1, [0, 2]]) < 15


def _renamed(motion: Motion, names: dict[str, str]) -> Motion:
    s = motion.skeleton
    skeleton = Skeleton(
        [names.get(n, n) for n in s.names], s.parents, s.offsets, s.channels, s.end_sites
    )
    return Motion(skeleton, motion.values, motion.frame_time)


def test_roles_the_names_do_not_reveal_can_be_given_in_the_config(configs, tmp_path):
    # A Character Creator rig whose arm bones were renamed in an export.
    names = {"CC_Base_L_Upperarm": "Bone_012", "CC_Base_L_Forearm": "Bone_013"}
    bvh = tmp_path / "renamed.bvh"
    write_bvh(bvh, _renamed(retarget(generate("walk", 6, 0), "cc"), names))
    out = tmp_path / "cloth.npz"
    base = ["simulate", "--pose", str(bvh), "--out", str(out), "--arch", "cpu"]
    base += ["--config", str(configs / "quick.toml"), "--quiet"]
    line = one_error_line(
        CliRunner().invoke(main, [*base, "--garment", str(configs / "coarse.toml")])
    )
    assert "upper_arm_l" in line and not out.exists()
    garment = tmp_path / "mapped.toml"
    garment.write_text(COARSE + '[roles]\nupper_arm_l = "Bone_012"\nforearm_l = "Bone_013"\n')
    result = CliRunner().invoke(main, [*base, "--garment", str(garment)])
    assert result.exit_code == 0, result.output
    assert np.isfinite(read_cloth(out)["positions"]).all()
    # synth takes the same roles from its [body.roles] table.
    synth_config = tmp_path / "synth.toml"
    synth_config.write_text('[body.roles]\nupper_arm_l = "Bone_012"\nforearm_l = "Bone_013"\n')
    args = ["synth", "--motion", str(bvh), "--out", str(tmp_path / "clip"), "--size", "160x120"]
    result = CliRunner().invoke(
        main, [*args, "--fps", "10", "--quiet", "--config", str(synth_config)]
    )
    assert result.exit_code == 0, result.output
