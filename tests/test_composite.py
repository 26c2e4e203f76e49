"""`mirrorfit composite` end to end on a small synth clip: frames out, garment where it projects,
the posed body hiding what is behind it, the debug video, and clean failures on bad input."""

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
from mirrorfit.body import PARTS, build_body, guess_unit_cm, skin_vertices
from mirrorfit.composite.config import CompositeConfig, load_composite_config
from mirrorfit.config import from_dict
from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.camera import read_camera, write_camera
from mirrorfit.io.cloth import read_cloth, write_cloth
from mirrorfit.io.features import FeatureSet, FrameFeatures, write_features
from mirrorfit.io.masks import read_masks
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate

ROOT = Path(__file__).resolve().parents[1]
CHANGED = 40  # 8-bit levels: beyond any compression noise, far below garment-vs-suit contrast


def cloth_file(path, positions, faces, uvs, frame_time, kind="tshirt"):
    rest = positions[0]
    record = {"garment": {"kind": kind}}
    extra = {"world_unit_m": np.array(0.01)}
    write_cloth(path, rest, faces, uvs, positions, frame_time, record, extra)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 320x240 synth clip of the built-in wave, and two garments made without the solver:
    a shell 2 cm outside the body's torso (skinned with it), and a sheet 30 cm behind it."""
    root = tmp_path_factory.mktemp("composite")
    write_bvh(root / "wave.bvh", generate("wave", 16, seed=0))
    args = ["synth", "--motion", str(root / "wave.bvh"), "--out", str(root / "clip")]
    args += ["--size", "320x240", "--background", "static", "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    clip = root / "clip"
    motion = read_bvh(clip / "pose.bvh")
    body = build_body(motion.skeleton, None, motion.values[0], guess_unit_cm(motion.skeleton))
    pos, rot = forward_kinematics(motion.skeleton, motion.values)

    torso = body.vertex_part == PARTS.index("torso")
    faces = body.faces[torso[body.faces].all(axis=1)]
    used = np.unique(faces)
    shell = dataclasses.replace(body, vertices=body.vertices + 2.0 * body.normals)
    skinned = skin_vertices(shell, pos, rot)[:, used]
    remap = np.full(len(body.vertices), -1)
    remap[used] = np.arange(len(used))
    shell_faces = remap[faces].astype(np.int32)
    uvs = np.zeros((len(used), 2), np.float32)
    cloth_file(clip / "shell.npz", skinned, shell_faces, uvs, motion.frame_time)

    camera = read_camera(clip / "camera.json")
    hips = pos[:, 0].mean(axis=0)
    ray = hips - camera.center
    ray /= np.linalg.norm(ray)
    right, down = camera.R[0], camera.R[1]
    u, v = np.meshgrid(np.linspace(-1, 1, 13), np.linspace(-1, 1, 13))
    centre = hips + 30.0 * ray
    sheet = centre + 60.0 * u[..., None] * right + 110.0 * v[..., None] * down
    idx = np.arange(13 * 13).reshape(13, 13)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    sheet_faces = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)])
    sheet_positions = np.repeat(sheet.reshape(1, -1, 3), motion.n_frames, axis=0)
    sheet_uvs = np.stack([u, v], -1).reshape(-1, 2) * 0.5 + 0.5
    cloth_file(
        clip / "sheet.npz",
        sheet_positions.astype(np.float32),
        sheet_faces.reshape(-1, 3).astype(np.int32),
        sheet_uvs.astype(np.float32),
        motion.frame_time,
    )
    return clip


def composite(clip, out, cloth="shell.npz", *extra):
    args = ["composite", "--video", str(clip / "video.mp4"), "--cloth", str(clip / cloth)]
    args += ["--camera", str(clip / "camera.json"), "--out", str(out), *map(str, extra)]
    return CliRunner().invoke(main, args)


def frames_of(path) -> np.ndarray:
    return np.stack(list(read_frames(path)))


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1) > CHANGED


def projection_masks(clip, cloth_name) -> np.ndarray:
    """(F, H, W) bool: pixels inside the garment's projected triangles (cv2 rasterised)."""
    camera = read_camera(clip / "camera.json")
    cloth = read_cloth(clip / cloth_name)
    w, h = camera.image_size
    out = []
    for frame in cloth["positions"]:
        px, _ = camera.project(frame)
        tris = np.round(px[cloth["faces"]] * 16).astype(np.int32)  # 4 fractional bits
        mask = np.zeros((h, w), np.uint8)
        cv2.fillPoly(mask, list(tris), 255, cv2.LINE_8, shift=4)
        out.append(mask > 0)
    return np.stack(out)


def erode(masks: np.ndarray, px: int) -> np.ndarray:
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return np.stack([cv2.erode(m.astype(np.uint8), kernel) > 0 for m in masks])


def dilate(masks: np.ndarray, px: int) -> np.ndarray:
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in masks])


def test_every_frame_is_written_at_the_video_size_with_a_debug_video(clip, tmp_path):
    out, debug = tmp_path / "out.mp4", tmp_path / "debug.mp4"
    result = composite(
        clip, out, "shell.npz", "--pose", clip / "pose.bvh", "--debug-out", debug,
        "--masks", clip / "masks",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and "frames/s" in result.output
    source = frames_of(clip / "video.mp4")
    for path in (out, debug):
        frames = frames_of(path)
        assert frames.shape == source.shape  # (F, 240, 320, 3)
    # The debug video draws the mask's outline (yellow) along the person's edge.
    masks = np.stack(list(read_masks(clip / "masks").values())) > 0
    edge = dilate(masks, 2) & ~erode(masks, 2)
    yellow = (frames[..., 0] > 180) & (frames[..., 1] > 180) & (frames[..., 2] < 90)
    assert np.count_nonzero(yellow & edge) > 0.5 * np.count_nonzero(yellow)
    assert np.count_nonzero(yellow & edge) > 0.2 * np.count_nonzero(edge & ~dilate(masks, 0))


def test_debug_video_draws_the_detected_markers_and_checks_their_file(clip, tmp_path):
    n = len(read_cloth(clip / "shell.npz")["positions"])
    features = tmp_path / "features.npz"

    def markers_file(n_frames: int) -> None:  # two markers in every frame
        frame = dataclasses.replace(
            FrameFeatures.empty(),
            has_person=True,
            box=np.float32([40, 40, 240, 160]),
            marker_xy=np.float32([[60, 60], [260, 60]]),
            marker_class=np.int8([0, 2]),
            marker_area=np.float32([30, 30]),
        )
        write_features(features, FeatureSet.from_frames([frame] * n_frames, (320, 240), 25.0))

    markers_file(n)
    debug = tmp_path / "debug.mp4"
    result = composite(clip, tmp_path / "o.mp4", "shell.npz", "--debug-out", debug,
                       "--features", features)  # fmt: skip
    assert result.exit_code == 0, result.output
    frames = frames_of(debug).astype(int)
    ring = frames[:, 52:69, 52:69]  # around (60, 60): a cyan ring (class 0)
    cyan = (ring[..., 1] > 180) & (ring[..., 2] > 180) & (ring[..., 0] < 100)
    assert cyan.any(axis=(1, 2)).all()
    ring = frames[:, 52:69, 252:269]  # around (260, 60): red (class 2)
    red = (ring[..., 0] > 180) & (ring[..., 1] < 100) & (ring[..., 2] < 100)
    assert red.any(axis=(1, 2)).all()
    markers_file(1)
    out = tmp_path / "again.mp4"
    line = one_error_line(composite(clip, out, "shell.npz", "--debug-out", tmp_path / "d.mp4",
                                    "--features", features))  # fmt: skip
    assert "features.npz" in line and "frames" in line and not out.exists()


def test_garment_shows_where_it_projects_and_nowhere_far_from_it(clip, tmp_path):
    out = tmp_path / "out.mp4"
    result = composite(clip, out, "shell.npz", "--quiet")  # no --pose: nothing hides it
    assert result.exit_code == 0 and result.output == ""
    diff = changed(frames_of(out), frames_of(clip / "video.mp4"))
    projected = projection_masks(clip, "shell.npz")
    inside, far = erode(projected, 2), ~dilate(projected, 6)
    assert inside.sum() > 2000
    assert diff[inside].mean() > 0.97
    assert diff[far].mean() < 0.002


def test_the_posed_body_hides_the_garment_behind_it(clip, tmp_path):
    """A sheet 30 cm behind the person: with --pose the person stays the input video (the body
    is in the depth buffer only, never drawn); without it the sheet covers the person."""
    source = frames_of(clip / "video.mp4")
    person = np.stack(list(read_masks(clip / "masks").values())) > 0
    sheet = erode(projection_masks(clip, "sheet.npz"), 2)
    around = sheet & ~dilate(person, 3)
    inside_person = erode(person, 3) & sheet
    assert inside_person.sum() > 1000 and around.sum() > 1000

    hidden = tmp_path / "hidden.mp4"
    assert composite(clip, hidden, "sheet.npz", "--pose", clip / "pose.bvh").exit_code == 0
    diff = changed(frames_of(hidden), source)
    assert diff[inside_person].mean() < 0.01
    assert diff[around].mean() > 0.97

    open_ = tmp_path / "open.mp4"
    assert composite(clip, open_, "sheet.npz").exit_code == 0
    assert changed(frames_of(open_), source)[inside_person].mean() > 0.97


def _cloth_variant(clip, path, **changes) -> Path:
    cloth = read_cloth(clip / "shell.npz")
    positions = changes.get("positions", cloth["positions"])
    write_cloth(
        path, positions[0], cloth["faces"], cloth["uvs"], positions,
        changes.get("frame_time", float(cloth["frame_time"])), cloth["config"],
    )  # fmt: skip
    return path


def test_bad_inputs_are_one_error_line_and_no_output(clip, tmp_path):
    out = tmp_path / "out.mp4"
    cloth = read_cloth(clip / "shell.npz")
    short = _cloth_variant(clip, tmp_path / "short.npz", positions=cloth["positions"][:-1])
    cases = [(["--cloth", short], ["short.npz", "frames"])]
    other_rate = _cloth_variant(clip, tmp_path / "rate.npz", frame_time=1 / 30)
    cases.append((["--cloth", other_rate], ["rate.npz", "30"]))

    camera = read_camera(clip / "camera.json")
    camera.image_size = (640, 480)
    write_camera(tmp_path / "big.json", camera)
    cases.append((["--camera", tmp_path / "big.json"], ["big.json", "640x480", "320x240"]))

    not_cloth = tmp_path / "model.npz"
    np.savez(not_cloth, format=np.array("mirrorfit.rvm"), format_version=np.array(1))
    cases.append((["--cloth", not_cloth], ["model.npz", "not a cloth file"]))

    motion = read_bvh(clip / "pose.bvh")
    write_bvh(tmp_path / "short.bvh", motion.slice(0, motion.n_frames - 2))
    cases.append((["--pose", tmp_path / "short.bvh"], ["short.bvh", "frames"]))

    (tmp_path / "video.mp4").write_text("not a video")
    cases.append((["--video", tmp_path / "video.mp4"], ["video.mp4", "not a readable video"]))
    cases.append((["--camera", tmp_path / "nope.json"], ["nope.json", "no such file"]))

    base = {
        "--video": clip / "video.mp4",
        "--cloth": clip / "shell.npz",
        "--camera": clip / "camera.json",
    }
    for change, words in cases:
        given = {**base, change[0]: change[1]}
        args = ["composite", "--out", str(out)]
        for key, value in given.items():
            args += [key, str(value)]
        line = one_error_line(CliRunner().invoke(main, args))
        for word in words:
            assert word in line, (change, line)
        assert not out.exists()
        assert not [p for p in tmp_path.iterdir() if "partial" in p.name]
    line = one_error_line(composite(clip, out, "shell.npz", "--mesh", "proxy"))
    assert "shell.npz" in line and "proxy" in line and not out.exists()


def test_config_file_matches_the_defaults_and_options_win(clip, tmp_path):
    data = tomllib.loads((ROOT / "configs" / "composite.toml").read_text())["composite"]
    assert from_dict(CompositeConfig, data) == CompositeConfig()
    assert set(data) == {f.name for f in dataclasses.fields(CompositeConfig)} - {"body"}
    mine = tmp_path / "mine.toml"
    mine.write_text('[composite]\nsamples = 2\npreset = "ultrafast"\n[body]\nscale = 1.1\n')
    config = load_composite_config(mine, {"samples": 8, "preset": None})
    assert config.samples == 8 and config.preset == "ultrafast" and config.body.scale == 1.1
    bad = tmp_path / "bad.toml"
    bad.write_text("[composite]\nsampels = 2\n")
    with pytest.raises(ConfigError, match="sampels"):
        load_composite_config(bad)
    line = one_error_line(composite(clip, tmp_path / "o.mp4", "shell.npz", "--config", bad))
    assert "sampels" in line
    line = one_error_line(composite(clip, tmp_path / "o.mp4", "shell.npz", "--samples", "3"))
    assert "samples" in line and not (tmp_path / "o.mp4").exists()
    json.dumps(dataclasses.asdict(config))  # the config is recordable as JSON


def test_yuv420p_frames_read_and_write_as_rgb_does(clip, tmp_path):
    """composite keeps frames in I420 (io.video's pix_fmt): same pictures as the RGB path."""
    from mirrorfit.io.video import VideoWriter

    rgb = frames_of(clip / "video.mp4")
    yuv = np.stack(list(read_frames(clip / "video.mp4", "yuv420p")))
    assert yuv.shape == (len(rgb), 360, 320)
    as_rgb = np.stack([cv2.cvtColor(f, cv2.COLOR_YUV2RGB_I420) for f in yuv])
    assert np.abs(as_rgb.astype(int) - rgb).mean() < 2.0
    with VideoWriter(tmp_path / "again.mp4", 25, (320, 240), 18, pix_fmt_in="yuv420p") as out:
        for frame in yuv:
            out.write(frame)
    again = frames_of(tmp_path / "again.mp4")
    assert again.shape == rgb.shape and np.abs(again.astype(int) - rgb).mean() < 3.0
