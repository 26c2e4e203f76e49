"""The whole pipeline in-process on a small sample clip, as `make demo` runs it: a regression
test of its three figures.

motion (training: walk + wave + babble; test: another wave) -> synth (320x240, one room and
suit for both) -> train-seg (20 frames of the training clip's masks) -> segment (test clip) ->
describe (both) -> train-rvm -> reconstruct -> simulate (T-shirt on the reconstructed pose,
20 substeps) -> composite (--pose reconstructed) -> evaluate (against the true pose.bvh).

Thresholds are the figures measured on this clip (in each comment) with a margin: tight enough
that a stage losing accuracy fails, loose enough for floating-point noise across machines.
Everything is seeded, so the figures repeat run to run (two runs: the same to the last digit).
It costs 56 s of CPU (user + system, ffmpeg included; 5 min of wall time on the shared 2-core
machine under a load average of 23-28, where it got 18 % of a core).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import main
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.masks import mask_name, read_mask
from mirrorfit.io.video import probe_video, read_frames
from mirrorfit.skeleton.procedural import generate

ROOT = Path(__file__).resolve().parents[1]

SIZE = "320x240"
TRAIN = (("walk", 45), ("wave", 75), ("babble", 45))  # motion, frames at 30 fps (seed 1)
TEST = ("wave", 72)  # seed 2: another waving rate; 60 frames at synth's 25 fps
CHANGED = 40  # 8-bit levels: the garment changes a pixel by more; H.264 noise stays far below


def mirrorfit(*args) -> None:
    result = CliRunner().invoke(main, [*map(str, args), "--quiet"])
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("pipeline")
    train_bvh = []
    for kind, frames in TRAIN:
        train_bvh += ["--motion", d / f"train_{kind}.bvh"]
        mirrorfit("motion", kind, "--frames", frames, "--seed", 1, "--out", train_bvh[-1])
    mirrorfit("motion", TEST[0], "--frames", TEST[1], "--seed", 2, "--out", d / "test.bvh")
    mirrorfit("synth", *train_bvh, "--size", SIZE, "--seed", 0, "--out", d / "train")
    mirrorfit("synth", "--motion", d / "test.bvh", "--size", SIZE, "--seed", 0, "--out", d / "test")
    train, test = d / "train", d / "test"
    mirrorfit("train-seg", "--video", train / "video.mp4", "--masks", train / "masks",
              "--frames", "0:20", "--out", d / "seg.npz")  # fmt: skip
    mirrorfit("segment", "--video", test / "video.mp4", "--model", d / "seg.npz",
              "--out", d / "test_masks")  # fmt: skip
    mirrorfit("describe", "--video", train / "video.mp4", "--masks", train / "masks",
              "--out", d / "train_features.npz")  # fmt: skip
    mirrorfit("describe", "--video", test / "video.mp4", "--masks", d / "test_masks",
              "--out", d / "test_features.npz")  # fmt: skip
    mirrorfit("train-rvm", "--features", d / "train_features.npz", "--pose", train / "pose.bvh",
              "--camera", train / "camera.json", "--video", train / "video.mp4",
              "--skin-masks", train / "skin", "--out", d / "rvm.npz")  # fmt: skip
    mirrorfit("reconstruct", "--video", test / "video.mp4", "--rvm", d / "rvm.npz",
              "--camera", test / "camera.json", "--features", d / "test_features.npz",
              "--out", d / "reconstructed.bvh")  # fmt: skip
    # 20 solver steps a frame instead of 50: the cloth's own tests hold its quality; here the
    # garment need only follow the reconstructed body (it saves a third of the test's time).
    mirrorfit("simulate", "--pose", d / "reconstructed.bvh", "--garment", "tshirt",
              "--substeps", 20, "--out", d / "cloth.npz")  # fmt: skip
    mirrorfit("composite", "--video", test / "video.mp4", "--cloth", d / "cloth.npz",
              "--camera", test / "camera.json", "--pose", d / "reconstructed.bvh",
              "--out", d / "composite.mp4")  # fmt: skip
    mirrorfit("evaluate", "--pred", d / "reconstructed.bvh", "--truth", test / "pose.bvh",
              "--json", d / "evaluate.json")  # fmt: skip
    return d


def test_every_stage_writes_its_output(demo):
    n_frames = probe_video(demo / "test" / "video.mp4").n_frames
    assert n_frames == 60
    assert probe_video(demo / "composite.mp4").n_frames == n_frames
    assert len(list((demo / "test_masks").glob("*.png"))) == n_frames
    assert not list(demo.rglob("*partial*")), "a stage left a partial file"


def test_segmentation_matches_the_true_masks(demo):
    ious = []
    for path in sorted((demo / "test" / "masks").glob("*.png")):
        truth = read_mask(path) > 0
        found = read_mask(demo / "test_masks" / path.name) > 0
        ious.append((truth & found).sum() / max((truth | found).sum(), 1))
    # Measured: mean IoU 0.843, worst frame 0.766 (320x240: the silhouette's one-pixel fringe
    # weighs more than at 1440x1080).
    assert np.mean(ious) >= 0.80
    assert np.min(ious) >= 0.70


def test_reconstructed_pose_error(demo):
    figures = json.loads((demo / "evaluate.json").read_text())["predictions"][0]
    # Measured: mean angular error 1.90 deg, PA-MPJPE 35.2 mm (the test wave is another rate
    # of a motion the model saw, so the bar is low; a broken descriptor gives several degrees).
    assert figures["mean_angular_error_deg"] <= 2.5
    assert figures["pa_mpjpe_mm"] <= 45.0


def garment_pixels(source: np.ndarray, result: np.ndarray) -> np.ndarray:
    """Where the composite changed the input: the garment, as it was blended in."""
    return np.abs(result.astype(np.int16) - source.astype(np.int16)).max(axis=-1) > CHANGED


def dilated_person(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The mask dilated by 5 % of the person's height (composite's agreement bar), and its
    area before dilation."""
    rows = np.flatnonzero(mask.any(axis=1))
    height = int(rows[-1] - rows[0] + 1) if len(rows) else 0
    radius = max(1, round(0.05 * height))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), disc) > 0, int(mask.sum())


def test_garment_sits_on_the_person(demo):
    """Driven by the reconstructed pose, the garment's pixels lie on the (truly) dilated
    person, and it covers a torso's worth of the person in every frame after the lead-in."""
    inside = total = 0
    coverage = []
    videos = zip(
        read_frames(demo / "test" / "video.mp4"), read_frames(demo / "composite.mp4"), strict=True
    )
    for index, (source, result) in enumerate(videos):
        garment = garment_pixels(source, result)
        allowed, person_px = dilated_person(
            read_mask(demo / "test" / "masks" / mask_name(index)) > 0
        )
        inside += int((garment & allowed).sum())
        total += int(garment.sum())
        coverage.append(garment.sum() / max(person_px, 1))
    # Measured: 0.99990 of the garment's pixels inside; the garment's pixels are 0.298 (least)
    # and 0.391 (median) of the person's in a frame.
    assert inside / max(total, 1) >= 0.995
    assert np.min(coverage) >= 0.2


def test_a_stage_killed_mid_write_leaves_no_output(tmp_path):
    """What `make demo` relies on to resume: a stage killed (SIGKILL, as `timeout -s KILL`
    does) while writing leaves no output under the target's name, only a hidden .partial
    beside it (which the Makefile removes before it runs the stage again)."""
    write_bvh(tmp_path / "walk.bvh", generate("walk", 600, seed=0))
    out = tmp_path / "clip"
    command = [sys.executable, "-c", "from cli.main import main; main()", "synth", "-q"]
    command += ["--motion", str(tmp_path / "walk.bvh"), "--size", "160x120", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(command, cwd=ROOT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob(".clip.*.partial/masks/*.png")):
            assert proc.poll() is None, "synth ended before it was killed"
            assert time.monotonic() < deadline, "synth wrote no frame within 60 s"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not out.exists()
    assert list(tmp_path.glob(".clip.*.partial"))
