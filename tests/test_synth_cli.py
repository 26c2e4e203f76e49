"""`mirrorfit synth` on the command line: options, config precedence, and clean failures."""

import dataclasses
import json
import tomllib

import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner

from cli.main import main
from mirrorfit.config import from_dict
from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import write_bvh
from mirrorfit.skeleton.procedural import generate
from mirrorfit.synth.config import SynthConfig, load_synth_config

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("motion") / "wave.bvh"
    write_bvh(path, generate("wave", 12, seed=0))
    return path


def invoke(*args):
    return CliRunner().invoke(main, ["synth", *map(str, args)])


def test_runs_and_reports(bvh, tmp_path):
    out = tmp_path / "clip"
    result = invoke("--motion", bvh, "--out", out, "--size", "160x120", "--fps", "10", "--seed", 4)
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and "frames" in result.output
    meta = json.loads((out / "meta.json").read_text())
    assert meta["fps"] == 10 and meta["size"] == [160, 120] and meta["seed"] == 4
    assert meta["n_frames"] == 4  # 12 frames at 30 fps last 11/30 s


def test_quiet_prints_nothing(bvh, tmp_path):
    result = invoke("--motion", bvh, "--out", tmp_path / "c", "--size", "160x120", "--quiet")
    assert result.exit_code == 0 and result.output == ""


def test_help_shows_the_defaults():
    result = CliRunner().invoke(main, ["synth", "--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for shown in ("25", "1440x1080", "dynamic", "center"):
        assert f"[default: ({shown})]" in text
    for option in ("--motion", "--out", "--frames", "--background", "--root", "--seed", "--config"):
        assert option in text


def test_malformed_bvh_is_one_error_with_its_line_and_no_output(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n")
    out = tmp_path / "clip"
    line = one_error_line(invoke("--motion", bad, "--out", out))
    assert "bad.bvh" in line and "line 4" in line
    assert not out.exists()


def test_missing_motion_is_one_error_and_no_output(tmp_path):
    out = tmp_path / "clip"
    line = one_error_line(invoke("--motion", tmp_path / "nope.bvh", "--out", out))
    assert "nope.bvh" in line
    assert not out.exists()


def test_unwritable_output_is_one_error_and_no_output(bvh, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("a regular file")
    line = one_error_line(invoke("--motion", bvh, "--out", blocker / "clip", "--size", "160x120"))
    assert "file.txt" in line
    assert blocker.read_text() == "a regular file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--size", "1440by1080"], "WIDTHxHEIGHT"),
        (["--size", "1441x1080"], "even"),
        (["--frames", "9:3"], "after the start"),
        (["--frames", "a:b"], "A:B"),
        (["--frames", "500:"], "selects nothing"),
        (["--fps", "0"], "fps"),
        (["--background", "sky"], "sky"),
    ],
)
def test_bad_options_are_one_clear_error(bvh, tmp_path, args, words):
    out = tmp_path / "clip"
    line = one_error_line(invoke("--motion", bvh, "--out", out, *args))
    assert words in line
    assert not out.exists()


def test_config_files_match_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "synth.toml").read_text())["synth"]
    data["suit"] = tomllib.loads((ROOT / "configs" / "suit.toml").read_text())["suit"]
    data["camera"] = tomllib.loads((ROOT / "configs" / "camera.toml").read_text())["camera"]
    assert from_dict(SynthConfig, data) == SynthConfig()
    shipped = {f.name for f in dataclasses.fields(SynthConfig)} - {"body"}
    assert set(data) == shipped  # every default is in the files


def test_config_precedence_and_bad_fields(bvh, tmp_path):
    cfg = tmp_path / "mine.toml"
    cfg.write_text('[synth]\nfps = 10\nbackground = "plain"\n[suit]\nsquare_cm = 5.0\n')
    config = load_synth_config(cfg, {"fps": 12.0, "background": None})
    assert config.fps == 12 and config.background == "plain" and config.suit.square_cm == 5
    assert config.suit.gap_cm == SynthConfig().suit.gap_cm
    bad = tmp_path / "bad.toml"
    bad.write_text("[synth]\nfpss = 3\n")
    with pytest.raises(ConfigError, match="fpss"):
        load_synth_config(bad)
    line = one_error_line(invoke("--motion", bvh, "--out", tmp_path / "c", "--config", bad))
    assert "fpss" in line
