"""`mirrorfit describe` end to end on a tiny synth clip, and its refusals of bad input."""

import shutil

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import main
from mirrorfit.config import load_config
from mirrorfit.describe import DescribeConfig, SkinClassifier, frame_features
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.features import read_features
from mirrorfit.io.masks import read_mask, write_mask
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.procedural import generate
from mirrorfit.stages import describe as stage
from mirrorfit.stages import synth
from mirrorfit.synth.config import SynthConfig

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
N_FRAMES = 20


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    root = tmp_path_factory.mktemp("describe")
    bvh = root / "walk.bvh"
    write_bvh(bvh, generate("walk", N_FRAMES, seed=3))
    synth.run(bvh, root / "clip", SynthConfig(size=(320, 240), fps=30.0))
    return root / "clip"


def describe(*args):
    result = CliRunner().invoke(main, ["describe", *map(str, args)])
    return result.exit_code, result.output


def copy_masks(clip, dest, keep=None):
    dest.mkdir()
    for path in sorted((clip / "masks").iterdir()):
        if keep is None or keep(int(path.stem)):
            shutil.copy(path, dest / path.name)
    return dest


def test_writes_every_frames_features(clip, tmp_path):
    out = tmp_path / "features.npz"
    code, output = describe("--video", clip / "video.mp4", "--masks", clip / "masks", "--out", out)
    assert code == 0, output
    assert "warning" not in output
    features = read_features(out)
    frames = list(read_frames(clip / "video.mp4"))
    assert features.n_frames == len(frames) == N_FRAMES
    assert features.frame_size == (320, 240) and features.fps == pytest.approx(30.0)
    assert features.has_person.all()
    for i in range(N_FRAMES):
        mask = read_mask(clip / "masks" / f"{i:06d}.png")
        ys, xs = np.nonzero(mask)
        x0, y0, w, h = features.box[i]
        assert (x0, y0, x0 + w - 1, y0 + h - 1) == (xs.min(), ys.min(), xs.max(), ys.max())
        xy, classes, area = features.markers(i)
        assert len(xy) >= 5 and set(classes.tolist()) <= {0, 1, 2} and (area >= 6).all()
        inside = mask[np.round(xy[:, 1]).astype(int), np.round(xy[:, 0]).astype(int)] > 0
        assert inside.mean() > 0.9
        contour = features.contour(i)
        assert contour.shape == (100, 2)
        # contour samples lie on the silhouette's edge: within a pixel of both inside and out
        edge = cv2.morphologyEx(mask, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
        px = np.round(contour).astype(int)
        assert (edge[px[:, 1], px[:, 0]] > 0).mean() > 0.95
    norms = np.linalg.norm(features.hog, axis=3)
    assert np.all((np.abs(norms - 1) < 1e-2) | (norms < 1e-2))
    assert (norms > 0.5).mean() > 0.3


def test_a_frame_range_gives_those_frames(clip, tmp_path):
    full, part = tmp_path / "full.npz", tmp_path / "part.npz"
    video, masks = clip / "video.mp4", clip / "masks"
    assert describe("--video", video, "--masks", masks, "--out", full, "-q")[0] == 0
    assert describe("--video", video, "--masks", masks, "--out", part, "--frames", "5:9")[0] == 0
    a, b = read_features(full), read_features(part)
    assert b.n_frames == 4
    np.testing.assert_array_equal(b.box, a.box[5:9])
    np.testing.assert_array_equal(b.markers(2)[0], a.markers(7)[0])
    np.testing.assert_array_equal(b.hog, a.hog[5:9])


def test_frames_without_a_person_are_named_in_a_warning(clip, tmp_path):
    masks = copy_masks(clip, tmp_path / "masks")
    blank = np.zeros((240, 320), np.uint8)
    for i in (3, 4, 11):
        write_mask(masks, i, blank)
    out = tmp_path / "f.npz"
    code, output = describe("--video", clip / "video.mp4", "--masks", masks, "--out", out)
    assert code == 0, output
    warnings = [line for line in output.splitlines() if line.startswith("warning")]
    assert len(warnings) == 1 and "3-4, 11" in warnings[0]
    features = read_features(out)
    assert np.flatnonzero(~features.has_person).tolist() == [3, 4, 11]
    assert (features.box[3] == 0).all() and (features.hog[4] == 0).all()
    assert len(features.markers(11)[0]) == 0 and len(features.contour(3)) == 0


@pytest.mark.parametrize("case", ["one_short", "one_extra", "gap", "no_person", "size"])
def test_bad_masks_give_one_error_line_and_no_output(clip, tmp_path, case):
    if case == "one_short":
        masks = copy_masks(clip, tmp_path / "masks", keep=lambda i: i < N_FRAMES - 1)
        expect = f"{N_FRAMES - 1} masks, but the video has more frames"
    elif case == "one_extra":
        masks = copy_masks(clip, tmp_path / "masks")
        write_mask(masks, N_FRAMES, read_mask(masks / "000000.png"))
        expect = f"{N_FRAMES + 1} masks, but the video has {N_FRAMES} frames"
    elif case == "gap":
        masks = copy_masks(clip, tmp_path / "masks", keep=lambda i: i != 7)
        expect = "frame 7"
    elif case == "no_person":
        masks = tmp_path / "masks"
        for i in range(N_FRAMES):
            masks.mkdir(exist_ok=True)
            write_mask(masks, i, np.zeros((240, 320), np.uint8))
        expect = "no person"
    else:
        masks = tmp_path / "masks"
        masks.mkdir()
        for i in range(N_FRAMES):
            write_mask(masks, i, np.full((120, 160), 255, np.uint8))
        expect = "160x120"
    out = tmp_path / "features.npz"
    code, output = describe("--video", clip / "video.mp4", "--masks", masks, "--out", out)
    assert code == 1
    lines = output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and expect in lines[0], output
    assert not out.exists() and not list(tmp_path.glob(".features*"))


def test_a_missing_video_or_mask_folder_is_one_error_line(clip, tmp_path):
    code, output = describe(
        "--video", tmp_path / "none.mp4", "--masks", clip / "masks", "--out", tmp_path / "f.npz"
    )
    assert code == 1 and output.startswith("error:") and "none.mp4" in output
    code, output = describe(
        "--video", clip / "video.mp4", "--masks", tmp_path / "nomasks", "--out", tmp_path / "f.npz"
    )
    assert code == 1 and output.startswith("error:") and "nomasks" in output


def test_skin_blobs_are_stored_when_a_classifier_is_given(clip, tmp_path):
    frame = next(iter(read_frames(clip / "video.mp4")))
    mask = read_mask(clip / "masks" / "000000.png")
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV_FULL)
    skin_like = (hsv[..., 0] < 25) & (hsv[..., 1] > 60) & (hsv[..., 1] < 140) & (mask > 0)
    model = SkinClassifier().fit(frame.reshape(-1, 3), skin_like.ravel())
    out = tmp_path / "f.npz"
    stage.run(clip / "video.mp4", clip / "masks", out, frames=(0, 5), skin=model)
    features = read_features(out)
    assert features.skin_offsets is not None and len(features.skin_offsets) == 6
    xy, area = features.skin(0)
    assert len(xy) >= 1 and (area > 0).all()
    assert read_features(out).to_arrays().keys() >= {"skin_xy", "skin_area", "skin_offsets"}


def test_a_mask_of_ones_or_bools_describes_like_a_mask_of_255(clip):
    frame = next(iter(read_frames(clip / "video.mp4")))
    mask = read_mask(clip / "masks" / "000000.png")
    a = frame_features(frame, mask)
    for other in (mask > 0, (mask > 0).astype(np.uint8)):
        b = frame_features(frame, other)
        np.testing.assert_array_equal(a.box, b.box)
        np.testing.assert_array_equal(a.marker_xy, b.marker_xy)
        np.testing.assert_allclose(a.hog, b.hog, atol=1e-6)


def test_config_file_mirrors_the_defaults_and_bad_fields_are_refused(clip, tmp_path):
    assert load_config(DescribeConfig, ROOT / "configs" / "describe.toml") == DescribeConfig()
    bad = tmp_path / "bad.toml"
    bad.write_text("[markers]\nmin_saturation = 2.0\n")
    code, output = describe(
        "--video", clip / "video.mp4", "--masks", clip / "masks", "--out", tmp_path / "f.npz",
        "--config", bad,
    )  # fmt: skip
    assert code == 1 and "min_saturation" in output
