"""Segmentation (paper 3.1.1): the learned tables, and `train-seg` + `segment` on a small clip."""

import dataclasses
import json
import shutil
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner

from cli.main import main
from mirrorfit.config import from_dict
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.video import VideoWriter, count_frames, read_frames
from mirrorfit.segment.config import SegmentConfig, TablesConfig
from mirrorfit.segment.model import load_model
from mirrorfit.segment.segmenter import Segmenter
from mirrorfit.segment.tables import NotFittedError, SegmentationTables
from mirrorfit.skeleton.procedural import generate
from mirrorfit.stages.segment import rgb_frames

ROOT = Path(__file__).resolve().parents[1]
N_FRAMES = 30


def invoke(*args):
    return CliRunner().invoke(main, [*map(str, args)])


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    """A 320x240 synth clip (dynamic room) of a walk, with its true masks."""
    root = tmp_path_factory.mktemp("seg")
    bvh = root / "walk.bvh"
    write_bvh(bvh, generate("walk", 40, seed=1))
    out = root / "clip"
    result = invoke(
        "synth", "--motion", bvh, "--out", out, "--size", "320x240", "--seed", 5, "--quiet"
    )
    assert result.exit_code == 0, result.output
    assert len(list((out / "masks").glob("*.png"))) >= N_FRAMES
    return out


@pytest.fixture(scope="module")
def user_masks(clip, tmp_path_factory) -> Path:
    """What a user draws: masks for 12 successive frames only."""
    folder = tmp_path_factory.mktemp("drawn") / "masks"
    folder.mkdir()
    for i in range(12):
        shutil.copy(clip / "masks" / f"{i:06d}.png", folder)
    return folder


@pytest.fixture(scope="module")
def model(clip, user_masks, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("model") / "seg.npz"
    result = invoke("train-seg", "--video", clip / "video.mp4", "--masks", user_masks, "--out", out)
    assert result.exit_code == 0, result.output
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_tables_are_finite_normalised_likelihoods(model):
    loaded = load_model(model)
    assert loaded.frame_size == (320, 240)
    assert sorted(loaded.tables) == list(TablesConfig().scales)
    for tables in loaded.tables.values():
        for name in ("C", "G"):
            p = np.exp(-tables[name].astype(np.float64))
            assert np.isfinite(tables[name]).all()
            np.testing.assert_allclose(p.sum(axis=-1), 1.0, rtol=1e-4)  # per label
        for name in ("N", "M"):
            p = np.exp(-tables[name].astype(np.float64))
            np.testing.assert_allclose(p.sum(axis=-1), np.ones((2, 2)), rtol=1e-4)
        t = np.exp(-tables["T"].astype(np.float64))
        np.testing.assert_allclose(t.sum(axis=0), np.ones((2, 2)), rtol=1e-6)
        # A pixel that was the person twice most likely stays the person.
        assert t[1, 1, 1] > 0.9 and t[0, 0, 0] > 0.9


def test_an_unfitted_model_refuses():
    with pytest.raises(NotFittedError):
        SegmentationTables().check_fitted()


def test_segments_the_clip_with_high_iou(clip, model, tmp_path):
    out = tmp_path / "pred"
    small = tmp_path / "small.toml"  # 1/8 of 320x240 is too coarse a start
    small.write_text("[segment]\nscales = [4, 1]\nband_px = [4]\n")
    result = invoke(
        "segment", "--video", clip / "video.mp4", "--model", model, "--out", out,
        "--config", small,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in out.glob("*.png"))
    n = len(list((clip / "masks").glob("*.png")))
    assert names == [f"{i:06d}.png" for i in range(n)]
    scores = []
    for name in names:
        pred = cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED)
        assert pred.dtype == np.uint8 and pred.ndim == 2 and set(np.unique(pred)) <= {0, 255}
        truth = cv2.imread(str(clip / "masks" / name), cv2.IMREAD_GRAYSCALE) > 127
        scores.append(iou(pred > 0, truth))
    # 320x240 from 12 masks: the silhouette is thin, so its boundary weighs heavily in IoU.
    assert np.mean(scores) > 0.85 and min(scores) > 0.75, scores


def test_frames_select_and_name_by_frame_index(clip, model, tmp_path):
    out = tmp_path / "pred"
    result = invoke(
        "segment", "--video", clip / "video.mp4", "--model", model, "--out", out,
        "--frames", "5:9", "--quiet",
    )  # fmt: skip
    assert result.exit_code == 0 and result.output == ""
    assert sorted(p.name for p in out.glob("*.png")) == [f"{i:06d}.png" for i in range(5, 9)]


def _write_png(path: Path, image: np.ndarray) -> None:
    assert cv2.imwrite(str(path), image)


@pytest.fixture
def bad_masks(clip, tmp_path):
    def make(kind: str) -> Path:
        folder = tmp_path / f"masks_{kind}"
        folder.mkdir()
        for i in range(6):
            shutil.copy(clip / "masks" / f"{i:06d}.png", folder)
        target = folder / "000003.png"
        if kind == "gaps":
            for i in (1, 3, 4):
                (folder / f"{i:06d}.png").unlink()
        elif kind == "rgb":
            _write_png(target, cv2.cvtColor(cv2.imread(str(target)), cv2.COLOR_BGR2RGB))
        elif kind == "16bit":
            _write_png(target, cv2.imread(str(target), 0).astype(np.uint16) * 257)
        elif kind == "empty":
            _write_png(target, np.zeros((240, 320), np.uint8))
        return folder

    return make


@pytest.mark.parametrize(
    "kind, words",
    [
        ("gaps", "at least 3 successive masked frames"),
        ("rgb", "single-channel 8-bit"),
        ("16bit", "single-channel 8-bit"),
        ("empty", "empty"),
    ],
)
def test_bad_masks_are_one_error_naming_the_file_and_no_model(
    clip, bad_masks, tmp_path, kind, words
):
    folder = bad_masks(kind)
    out = tmp_path / "seg.npz"
    line = one_error_line(
        invoke("train-seg", "--video", clip / "video.mp4", "--masks", folder, "--out", out)
    )
    assert words in line and str(folder) in line
    assert not out.exists()


def test_too_few_successive_masks_within_frames(clip, user_masks, tmp_path):
    out = tmp_path / "seg.npz"
    line = one_error_line(
        invoke(
            "train-seg", "--video", clip / "video.mp4", "--masks", user_masks, "--out", out,
            "--frames", "10:20",
        )
    )  # fmt: skip
    assert "successive" in line and "10:20" in line and not out.exists()


@pytest.mark.parametrize("command", ["train-seg", "segment"])
def test_frames_outside_the_video(clip, user_masks, model, tmp_path, command):
    out = tmp_path / "out"
    source = ["--masks", user_masks] if command == "train-seg" else ["--model", model]
    video = clip / "video.mp4"
    args = [command, "--video", video, *source, "--out", out, "--frames", "5:500"]
    line = one_error_line(invoke(*args))
    assert "outside the video" in line and str(video) in line
    assert not out.exists()


def _model_with(model: Path, tmp_path: Path, **changes) -> Path:
    with np.load(model, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update({k: np.array(v) for k, v in changes.items()})
    path = tmp_path / "changed.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"format": "mirrorfit.rvm"}, "not a segmentation model"),
        ({"format_version": 99}, "newer"),
    ],
)
def test_wrong_or_newer_model_is_one_error(clip, model, tmp_path, changes, words):
    bad = _model_with(model, tmp_path, **changes)
    out = tmp_path / "pred"
    line = one_error_line(
        invoke("segment", "--video", clip / "video.mp4", "--model", bad, "--out", out)
    )
    assert words in line and str(bad) in line and not out.exists()


def test_frame_size_mismatch_is_one_error(model, tmp_path):
    video = tmp_path / "small.mp4"
    with VideoWriter(video, 25, (160, 120)) as writer:
        for _ in range(4):
            writer.write(np.full((120, 160, 3), 90, np.uint8))
    out = tmp_path / "pred"
    line = one_error_line(invoke("segment", "--video", video, "--model", model, "--out", out))
    assert "160x120" in line and "320x240" in line and str(video) in line
    assert not out.exists()


def test_config_file_matches_the_defaults():
    data = tomllib.loads((ROOT / "configs" / "segmentation.toml").read_text())
    assert from_dict(TablesConfig, data["train_seg"]) == TablesConfig()
    assert from_dict(SegmentConfig, data["segment"]) == SegmentConfig()
    assert set(data["train_seg"]) == {f.name for f in dataclasses.fields(TablesConfig)}
    assert set(data["segment"]) == {f.name for f in dataclasses.fields(SegmentConfig)}


def test_config_is_stored_in_the_model_and_read_back(clip, user_masks, tmp_path):
    cfg = tmp_path / "mine.toml"
    cfg.write_text("[train_seg]\nhue_bins = 16\nscales = [1, 4]\n")
    out = tmp_path / "seg.npz"
    result = invoke(
        "train-seg", "--video", clip / "video.mp4", "--masks", user_masks, "--out", out,
        "--config", cfg, "--quiet",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    loaded = load_model(out)
    assert loaded.config.hue_bins == 16 and sorted(loaded.tables) == [1, 4]
    with np.load(out, allow_pickle=False) as data:
        assert json.loads(str(data["config"]))["hue_bins"] == 16
        assert str(data["format"]) == "mirrorfit.segmentation"
    # A coarse factor the model has no tables for is a clear error.
    seg_cfg = tmp_path / "seg.toml"
    seg_cfg.write_text("[segment]\nscales = [8, 2, 1]\nband_px = [3, 2]\n")
    pred = tmp_path / "pred"
    line = one_error_line(
        invoke(
            "segment", "--video", clip / "video.mp4", "--model", out, "--out", pred,
            "--config", seg_cfg,
        )
    )  # fmt: skip
    assert "1/8" in line and not pred.exists()


def test_video_frames_stream(clip):
    # The fixture's video is what the tests above read: it decodes to 320x240 RGB.
    frame = next(iter(read_frames(clip / "video.mp4")))
    assert frame.shape == (240, 320, 3)


def _checker_frames(n: int, intruder: range = range(0)):
    """A red/green checked 'person' drifting right over grey noise; in the frames of
    `intruder`, a checked board in the same colours stands touching its right side."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:192, 0:256]
    checker = np.where(((yy // 6 + xx // 6) % 2)[..., None] == 0, [200, 40, 40], [40, 160, 40])
    for i in range(n):
        frame = rng.normal(110, 6, (192, 256, 3)).clip(0, 255)
        mask = np.zeros((192, 256), np.uint8)
        x0 = 60 + 2 * i
        mask[40:170, x0 : x0 + 40] = 1
        if i in intruder:
            board = np.zeros_like(mask)
            board[60:140, x0 + 40 : x0 + 130] = 1
            frame[board > 0] = checker[board > 0]
        frame[mask > 0] = checker[mask > 0]
        yield frame.astype(np.uint8), mask


def test_shape_prior_keeps_a_suit_coloured_object_touching_the_person_out():
    train = list(_checker_frames(12))
    tables = SegmentationTables(scales=(1, 4)).fit([f for f, _ in train], [m for _, m in train])
    run = list(_checker_frames(12, intruder=range(8, 9)))

    def object_pixels(**config) -> list[int]:
        cfg = SegmentConfig(scales=(4, 1), band_px=(3,), **config)
        segmenter = Segmenter(tables.tables_, tables.config(), cfg)
        return [int((segmenter(f) & ~m.astype(bool)).sum()) for f, m in run]

    without = object_pixels(shape_weight=0.0)
    with_prior = object_pixels(shape_weight=40.0, shape_margin_px=8.0)
    board = 80 * 90
    # Colour alone cannot tell the board from the person: it joins the person's component.
    assert without[8] > board / 2, without
    # The prior keeps out what lies beyond its margin from the previous silhouette. (It
    # only slows an object that stays: each frame's silhouette is the next one's prior.)
    assert with_prior[8] < without[8] / 3, with_prior
    assert max(with_prior[:8] + with_prior[9:]) < 200, with_prior


def test_search_window_gives_the_same_masks_on_a_steady_clip():
    frames = list(_checker_frames(10))
    tables = SegmentationTables(scales=(1, 4)).fit([f for f, _ in frames], [m for _, m in frames])

    def masks(margin: int) -> list[np.ndarray]:
        cfg = SegmentConfig(scales=(4, 1), band_px=(3,), search_margin_px=margin)
        segmenter = Segmenter(tables.tables_, tables.config(), cfg)
        return [segmenter(f) for f, _ in frames]

    for near, everywhere, (_, truth) in zip(masks(48), masks(0), frames, strict=True):
        assert iou(near > 0, truth > 0) > 0.9
        assert np.array_equal(near, everywhere)


def test_the_command_writes_what_the_segmenter_gives_frame_by_frame(clip, model, tmp_path):
    # segment decodes, cuts and writes on threads of their own: the masks must be those of
    # the plain frame-by-frame call.
    out = tmp_path / "pred"
    small = tmp_path / "small.toml"
    small.write_text("[segment]\nscales = [4, 1]\nband_px = [4]\n")
    result = invoke(
        "segment", "--video", clip / "video.mp4", "--model", model, "--out", out,
        "--config", small, "--frames", "0:12", "--quiet",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    loaded = load_model(model)
    cfg = SegmentConfig(scales=(4, 1), band_px=(4,))
    segmenter = Segmenter(loaded.tables, loaded.config, cfg, loaded.backgrounds)
    for index, frame in zip(range(12), rgb_frames(clip / "video.mp4"), strict=False):
        written = cv2.imread(str(out / f"{index:06d}.png"), cv2.IMREAD_GRAYSCALE)
        assert np.array_equal(written > 0, segmenter(frame) > 0), index


def _room_frames(frames: range, board_x: int, wall=(110, 110, 110)):
    """A checked 'person' drifting right over a noisy wall of colour `wall` beside a static
    board in the same colours at columns board_x.. (no board: None)."""
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:192, 0:256]
    checker = np.where(((yy // 6 + xx // 6) % 2)[..., None] == 0, [200, 40, 40], [40, 160, 40])
    for i in frames:
        frame = rng.normal(wall, 4, (192, 256, 3)).clip(0, 255)
        if board_x is not None:
            frame[50:150, board_x : board_x + 70] = checker[50:150, board_x : board_x + 70]
        mask = np.zeros((192, 256), np.uint8)
        x0 = 60 + 2 * i
        mask[40:170, x0 : x0 + 40] = 1
        frame[mask > 0] = checker[mask > 0]
        yield frame.astype(np.uint8), mask


def test_the_rooms_background_keeps_a_static_suit_coloured_board_out():
    train = list(_room_frames(range(12), board_x=132))
    tables = SegmentationTables(scales=(1, 4)).fit([f for f, _ in train], [m for _, m in train])
    assert 4 in tables.backgrounds_ and 1 not in tables.backgrounds_
    run = list(_room_frames(range(12, 16), board_x=132))  # the person nears the board

    def board_pixels(**config) -> tuple[list[int], int]:
        cfg = SegmentConfig(scales=(4, 1), band_px=(3,), shape_weight=0.0, **config)
        segmenter = Segmenter(tables.tables_, tables.config(), cfg, tables.backgrounds_)
        wrong = [int((segmenter(f) & ~m.astype(bool)).sum()) for f, m in run]
        return wrong, segmenter.background_used

    without, used_without = board_pixels(background_weight=0.0)
    with_room, used = board_pixels()
    assert used_without == 0 and used == len(run)
    # The board's checks look like the suit's (colour and texture): it becomes the person.
    assert min(without) > 70 * 100 / 2, without
    # The room's image knows it from the masked frames.
    assert max(with_room) < 300, with_room


def test_another_rooms_background_is_not_used():
    train = list(_room_frames(range(12), board_x=132))
    tables = SegmentationTables(scales=(1, 4)).fit([f for f, _ in train], [m for _, m in train])
    other = [f for f, _ in _room_frames(range(12, 17), board_x=20, wall=(60, 80, 120))]
    cfg = SegmentConfig(scales=(4, 1), band_px=(3,))
    with_room = Segmenter(tables.tables_, tables.config(), cfg, tables.backgrounds_)
    plain = Segmenter(tables.tables_, tables.config(), cfg)
    for frame in other:
        assert np.array_equal(with_room(frame), plain(frame))
    assert with_room.background_used == 0


def test_a_version_1_model_without_a_background_still_loads(model, tmp_path):
    with np.load(model, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if "background" not in k}
    arrays["format_version"] = np.array(1)
    old = tmp_path / "v1.npz"
    np.savez(old, **arrays)
    loaded = load_model(old)
    assert loaded.backgrounds == {} and sorted(loaded.tables) == sorted(load_model(model).tables)


def test_count_frames_agrees_with_decoding(clip):
    assert count_frames(clip / "video.mp4") == sum(1 for _ in read_frames(clip / "video.mp4"))


@pytest.mark.parametrize("on_border", [True, False])
def test_a_band_cut_equals_the_whole_image_cut_with_the_rest_held(on_border, connectivity=4):
    # The band graph folds the pairs with fixed pixels into unaries (and touches the image
    # border): it must give the labels of one cut over every pixel where the pixels
    # outside the band are held at their labels by huge unaries.
    from mirrorfit.segment.energy import LevelTables, solve
    from mirrorfit.segment.features import FrameFeatures, Quantiser

    frames = list(_checker_frames(6))
    tables = SegmentationTables(scales=(1,)).fit([f for f, _ in frames], [m for _, m in frames])
    cfg = SegmentConfig(scales=(1,), band_px=(), connectivity=connectivity)
    level = LevelTables.build(tables.tables_[1], cfg)
    rng = np.random.default_rng(3)
    frame = frames[2][0]
    feats = FrameFeatures(frame, Quantiser(tables.config()))
    fixed = np.zeros(frame.shape[:2], np.uint8)
    fixed[40:170, 60:100] = 1
    nodes = cv2.dilate(fixed, np.ones((7, 7), np.uint8)) != cv2.erode(fixed, np.ones((7, 7)))
    if on_border:  # the image border too (the graph on the padded image)
        nodes[:, :2] = nodes[-3:, :] = True
    else:  # the usual band, inside its box (the graph on the image's own coordinates)
        assert not (nodes[0].any() or nodes[-1].any() or nodes[:, 0].any() or nodes[:, -1].any())
    cost = rng.normal(0, 2, int(nodes.sum())).astype(np.float32)
    band = solve(level, feats, nodes, fixed, cost, connectivity)
    held = np.where(fixed > 0, -1e6, 1e6).astype(np.float32)
    held[nodes] = cost
    whole = solve(level, feats, np.ones_like(nodes), fixed, held.ravel(), connectivity)
    assert np.array_equal(band, whole)
    assert np.array_equal(band[~nodes], fixed[~nodes]) and not np.array_equal(band, fixed)


def test_a_pyramid_box_is_the_pyramid_of_the_frames_box():
    # The segmenter crops the decoder's whole images where it scaled crops before: halving
    # by area averaging over whole blocks makes the two the same, pixel for pixel.
    from mirrorfit.segment.features import Pyramid, scaled

    frame = np.random.default_rng(4).integers(0, 256, (96, 128, 3), dtype=np.uint8)
    pyramid = Pyramid(frame, (8, 2, 1))
    assert sorted(pyramid.rgb) == [1, 2, 8] and pyramid.rgb[8].shape == (12, 16, 3)
    for scale in (2, 8):
        y0, y1, x0, x1 = 1, 9, 2, 11  # a box at 1/scale
        crop = np.ascontiguousarray(frame[y0 * scale : y1 * scale, x0 * scale : x1 * scale])
        assert np.array_equal(pyramid.rgb[scale][y0:y1, x0:x1], Pyramid(crop, (scale,)).rgb[scale])
        gray = cv2.cvtColor(pyramid.rgb[scale], cv2.COLOR_RGB2GRAY)
        assert np.array_equal(pyramid.gray[scale], gray)
    # Halving three times is one 8 x 8 area average up to rounding.
    assert np.abs(pyramid.rgb[8].astype(int) - scaled(frame, 8)).max() <= 1


def test_the_room_gain_median_is_numpys():
    from mirrorfit.segment.segmenter import _median

    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 1000):
        values = rng.normal(1, 0.1, n).astype(np.float32)
        assert _median(values) == pytest.approx(float(np.median(values)), rel=1e-6)


def test_the_thin_parts_cut_takes_an_objects_rim_off_the_mask():
    # A 2 px rim of something touching the person (an anti-aliased object edge) goes; the
    # person's own pixels stay.
    from mirrorfit.segment.postprocess import cut_thin_parts

    person = np.zeros((120, 120), np.uint8)
    person[20:100, 40:70] = 1
    rim = person.copy()
    rim[50:52, 70:110] = 1  # 2 px thick, hanging on the person's side
    cut = cut_thin_parts(rim, 2)
    assert cut[50:52, 75:110].sum() == 0
    assert np.array_equal(cut & person, person)
