"""`mirrorfit simulate` end to end: files written, exports, determinism, bad input."""

import hashlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import main
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.cloth import read_cloth, read_pc2
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.procedural import generate

FRAMES = 4


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A short built-in walk, a quick stage config and a coarse garment (to keep this fast)."""
    root = tmp_path_factory.mktemp("simulate")
    write_bvh(root / "walk.bvh", generate("walk", FRAMES, 0))
    (root / "quick.toml").write_text("[simulate]\nlead_in_s = 0.2\nsettle_s = 0.0\nsubsteps = 4\n")
    (root / "coarse.toml").write_text(
        'kind = "tshirt"\nresolution_cm = 3.0\nrelax_iterations = 10\n'
    )
    return root


def simulate(files: Path, out: Path, *extra: str):
    args = ["simulate", "--pose", str(files / "walk.bvh"), "--out", str(out), "--quiet"]
    args += ["--config", str(files / "quick.toml"), "--arch", "cpu", *extra]
    return CliRunner().invoke(main, args)


@pytest.fixture(scope="module")
def first_run(files):
    out = files / "run1"
    result = simulate(
        files, out / "cloth.npz", "--garment", str(files / "coarse.toml"),
        "--export-obj", str(out / "obj"), "--export-pc2", str(out / "cloth.pc2"),
        "--export-body", str(out / "body"),
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return out


def test_cloth_file_has_every_frame_and_the_mesh(first_run):
    cloth = read_cloth(first_run / "cloth.npz")
    pos, rest = cloth["positions"], cloth["rest_vertices"]
    assert pos.shape == (FRAMES, *rest.shape) and pos.dtype == np.float32
    assert np.isfinite(pos).all()
    assert cloth["faces"].max() < len(rest) and cloth["uvs"].shape == (len(rest), 2)
    assert cloth["config"]["garment"]["resolution_cm"] == 3.0
    assert cloth["config"]["simulate"]["substeps"] == 4
    # In the pose's units (cm): the shirt hangs around the hips' height, not at the origin.
    assert 80 < np.median(pos[-1][:, 1]) < 160


def test_exports_match_the_cloth_file(first_run):
    cloth = read_cloth(first_run / "cloth.npz")
    np.testing.assert_array_equal(read_pc2(first_run / "cloth.pc2"), cloth["positions"])
    objs = sorted((first_run / "obj").glob("*.obj"))
    assert len(objs) == FRAMES
    last = objs[-1].read_text().splitlines()
    verts = np.array([list(map(float, line.split()[1:])) for line in last if line.startswith("v ")])
    np.testing.assert_allclose(verts, cloth["positions"][-1], atol=1e-4)
    assert sum(line.startswith("vt ") for line in last) == len(verts)
    assert len(sorted((first_run / "body").glob("body_*.obj"))) == FRAMES


def test_same_inputs_give_the_same_file_bit_for_bit(files, first_run):
    out = files / "run2" / "cloth.npz"
    result = simulate(files, out, "--garment", str(files / "coarse.toml"))
    assert result.exit_code == 0, result.output

    def digest(path: Path) -> str:
        return hashlib.sha256(path.read_bytes()).hexdigest()

    assert digest(out) == digest(first_run / "cloth.npz")


def test_a_bvh_without_the_garments_joints_is_an_error_naming_them(files, tmp_path):
    full = builtin_skeleton()
    keep = [j for j, n in enumerate(full.names) if "Arm" not in n and "Hand" not in n]
    remap = {j: k for k, j in enumerate(keep)}
    armless = Skeleton(
        [full.names[j] for j in keep],
        [remap.get(int(full.parents[j]), -1) for j in keep],
        full.offsets[keep],
        [full.channels[j] for j in keep],
    )
    values = np.zeros((2, armless.n_channels))
    values[:, 1] = 95.0
    write_bvh(tmp_path / "armless.bvh", Motion(armless, values, 1 / 30))
    out = tmp_path / "cloth.npz"
    result = CliRunner().invoke(
        main, ["simulate", "--pose", str(tmp_path / "armless.bvh"), "--out", str(out)]
    )
    assert result.exit_code == 1
    assert "error:" in result.output and "upper_arm_l" in result.output
    assert "armless.bvh" in result.output
    assert not out.exists()


def test_a_garment_file_with_a_bad_field_is_an_error(files, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[solver]\nfriction = 'sticky'\n")
    out = tmp_path / "cloth.npz"
    result = simulate(files, out, "--garment", str(bad))
    assert result.exit_code == 1
    assert "error:" in result.output and "friction" in result.output
    assert not out.exists()
