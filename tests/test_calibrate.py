"""`mirrorfit calibrate` against `synth --calibration-board` clips with a known camera."""

import dataclasses
import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner

from cli.main import main
from mirrorfit.calibrate.config import CalibrateConfig
from mirrorfit.config import from_dict
from mirrorfit.io.camera import read_camera
from mirrorfit.io.video import read_frames

ROOT = Path(__file__).resolve().parents[1]
SHORT_CLIP = """
[synth.board]
n_frames = 60
floor_frames = 4
key_every = 6
"""


def invoke(*args):
    return CliRunner().invoke(main, [*map(str, args)])


def render_board(folder: Path, *extra) -> Path:
    config = folder.parent / f"{folder.name}.toml"
    config.write_text(SHORT_CLIP)
    result = invoke(
        "synth", "--calibration-board", "9x6", "--square", "0.03", "--size", "640x480",
        "--out", folder, "--config", config, "--quiet", *extra,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return folder


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    return render_board(tmp_path_factory.mktemp("board") / "clip")


@pytest.fixture(scope="module")
def frames(clip, tmp_path_factory) -> list[np.ndarray]:
    return list(read_frames(clip / "video.mp4"))


@pytest.fixture(scope="module")
def calibrated(clip, tmp_path_factory) -> tuple[Path, str]:
    """camera.json calibrated from the clip's video with the defaults, and the CLI's output."""
    out = tmp_path_factory.mktemp("calibrated") / "camera.json"
    result = calibrate(clip / "video.mp4", out)
    assert result.exit_code == 0, result.output
    return out, result.output


def write_folder(folder: Path, images) -> Path:
    folder.mkdir()
    for k, image in enumerate(images):
        cv2.imwrite(str(folder / f"{k:06d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return folder


def calibrate(video, out, *extra):
    return invoke(
        "calibrate", "--video", video, "--board", "9x6", "--square", "0.03", "--out", out, *extra
    )


def camera_errors(truth, got) -> dict:
    turn = got.R @ truth.R.T
    return {
        "focal": np.abs(np.diag(got.K)[:2] / np.diag(truth.K)[:2] - 1).max(),
        "centre": np.abs(got.K[:2, 2] / truth.K[:2, 2] - 1).max(),
        "position_cm": np.linalg.norm(got.center - truth.center) * got.world_unit_m * 100,
        "rotation_deg": np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))),
    }


def test_the_clip_names_its_origin_frame_and_truth(clip):
    meta = json.loads((clip / "meta.json").read_text())
    assert meta["kind"] == "calibration-board" and meta["origin_frame"] == 0
    assert meta["board"] == {
        "size": [9, 6], "square_m": 0.03, "margin_squares": 1.0, "corner0_square": "black"
    }  # fmt: skip
    truth = np.load(clip / "board.npz")
    assert truth["corners_px"].shape == (60, 54, 2) and truth["in_view"].all()
    assert len(list((clip / "masks").iterdir())) == 60
    camera = read_camera(clip / "camera.json")
    assert camera.image_size == (640, 480) and camera.world_unit_m == 0.01
    # On the floor at the origin: the grid centre is the world origin, board z is world -y.
    floor = truth["board_to_world"][0]
    centre = floor[:3, :3] @ np.array([4 * 3.0, 2.5 * 3.0, 0]) + floor[:3, 3]
    assert np.allclose(centre, 0, atol=1e-9) and np.allclose(floor[:3, 2], [0, -1, 0])


def test_recovers_the_true_camera(clip, calibrated):
    out, output = calibrated
    assert "RMS" in output
    got, truth = read_camera(out), read_camera(clip / "camera.json")
    errors = camera_errors(truth, got)
    assert errors["focal"] < 0.01 and errors["centre"] < 0.01, errors
    assert errors["position_cm"] < 1.0 and errors["rotation_deg"] < 0.5, errors
    assert got.extra["rms_px"] < 0.5 and 5 <= got.extra["n_views"] <= 40
    assert got.image_size == truth.image_size and got.world_unit_m == 0.01
    assert np.abs(got.dist[:2]).max() < 0.05  # a pinhole clip: next to no distortion


def test_detected_corners_follow_the_printed_board(clip, frames):
    """The canonical corner order is the board's own: corner 0 where the renderer put it."""
    from mirrorfit.calibrate.detect import detect_board

    truth = np.load(clip / "board.npz")["corners_px"]
    for index in (0, 20, 45):
        found = detect_board(frames[index], index, (9, 6), thorough=True)
        assert found is not None and found.usable
        assert np.abs(found.corners - truth[index]).max() < 0.5


def test_a_frame_folder_works_like_the_video(calibrated, frames, tmp_path):
    folder = write_folder(tmp_path / "frames", frames)
    result = calibrate(folder, tmp_path / "a.json", "-q")
    assert result.exit_code == 0 and result.output == ""
    a, b = read_camera(tmp_path / "a.json"), read_camera(calibrated[0])
    assert np.allclose(a.K, b.K) and np.allclose(a.R, b.R) and np.allclose(a.t, b.t)


def test_world_up_and_unit_map_the_world(clip, calibrated, tmp_path):
    result = calibrate(
        clip / "video.mp4", tmp_path / "z.json", "-q", "--world-up", "+z", "--world-unit", "m"
    )
    assert result.exit_code == 0, result.output
    y_up, z_up = read_camera(calibrated[0]), read_camera(tmp_path / "z.json")
    assert z_up.world_unit_m == 1.0
    x, y, z = y_up.center / 100.0  # centimetres, y up -> metres, z up (x kept, y-up z = -y)
    assert np.allclose(z_up.center, [x, -z, y], atol=1e-6)
    assert z_up.center[2] > 0  # the camera is above the floor


def half_hidden(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The frame with the right half of the board painted over (a partial view)."""
    columns = np.nonzero(mask.any(axis=0))[0]
    hidden = frame.copy()
    hidden[:, (columns.min() + columns.max()) // 2 :] = 120
    return hidden


def test_blurred_and_partial_views_are_skipped(clip, frames, tmp_path):
    sharp = frames[8:60:4]  # 13 carried views
    blurred = [cv2.GaussianBlur(f, (0, 0), 3.0) for f in frames[10:60:8]]
    masks = [cv2.imread(str(clip / "masks" / f"{k:06d}.png"), 0) for k in range(9, 60, 8)]
    cut = [half_hidden(f, m) for f, m in zip(frames[9:60:8], masks, strict=True)]
    folder = write_folder(tmp_path / "mixed", [frames[0], *sharp, *blurred, *cut])
    result = calibrate(folder, tmp_path / "camera.json", "-q")
    assert result.exit_code == 0, result.output
    camera = read_camera(tmp_path / "camera.json")
    # No blurred or cut frame counts or is used; (nearly) every sharp one is.
    assert len(sharp) - 1 <= camera.extra["usable_views"] <= 1 + len(sharp)
    assert max(camera.extra["view_frames"]) <= len(sharp)


def test_no_board_found(frames, tmp_path):
    plain = [np.full_like(frames[0], 120) for _ in range(4)]
    out = tmp_path / "camera.json"
    line = one_error_line(calibrate(write_folder(tmp_path / "f", plain), out))
    assert "no 9x6 checkerboard found" in line and not out.exists()


def test_too_few_usable_views(frames, tmp_path):
    out = tmp_path / "camera.json"
    line = one_error_line(calibrate(write_folder(tmp_path / "f", frames[:3]), out))
    assert "only 3 usable views" in line and "at least 5" in line and not out.exists()


@pytest.mark.parametrize("claimed", ["8x6", "10x6"])
def test_board_size_that_does_not_match(frames, claimed, tmp_path):
    """Smaller claims can find part of the board in some views; larger ones find nothing."""
    out = tmp_path / "camera.json"
    folder = write_folder(tmp_path / "f", frames[::5])
    result = invoke(
        "calibrate", "--video", folder, "--board", claimed, "--square", "0.03", "--out", out
    )
    line = one_error_line(result)
    assert f"9x6 inner corners, not {claimed}" in line and not out.exists()


def test_origin_frame_without_the_board(frames, tmp_path):
    out = tmp_path / "camera.json"
    images = [np.full_like(frames[0], 120), *frames[8:60:5]]
    folder = write_folder(tmp_path / "f", images)
    line = one_error_line(calibrate(folder, out, "--origin-frame", "0"))
    assert "not found in --origin-frame 0" in line and not out.exists()
    line = one_error_line(calibrate(folder, out, "--origin-frame", "500"))
    assert "beyond the clip" in line and not out.exists()


def test_bad_options(clip, tmp_path):
    out = tmp_path / "camera.json"
    video = clip / "video.mp4"
    assert "COLSxROWS" in one_error_line(
        invoke("calibrate", "--video", video, "--board", "9", "--square", "0.03", "--out", out)
    )
    assert "world_unit" in one_error_line(calibrate(video, out, "--world-unit", "furlong"))
    assert "no such" in one_error_line(calibrate(tmp_path / "missing.mp4", out))
    assert not out.exists()


def test_config_file_matches_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "calibrate.toml").read_text())["calibrate"]
    assert from_dict(CalibrateConfig, data) == CalibrateConfig()
    assert set(data) == {f.name for f in dataclasses.fields(CalibrateConfig)}


def test_help_shows_the_defaults():
    result = invoke("calibrate", "--help")
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for option in ("--video", "--board", "--square", "--origin-frame", "--world-up", "--quiet"):
        assert option in text


def test_synth_takes_a_motion_or_a_board(tmp_path):
    out = tmp_path / "clip"
    assert "either --motion" in one_error_line(invoke("synth", "--out", out))
    both = invoke("synth", "--out", out, "--motion", "x.bvh", "--calibration-board", "9x6")
    assert "either --motion" in one_error_line(both)
    assert "COLSxROWS" in one_error_line(invoke("synth", "--out", out, "--calibration-board", "9"))
    assert not out.exists()
