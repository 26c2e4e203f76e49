"""Markers found in a rendered synth clip against the renderer's own truth (markers.npz).

The detector sees only the video and the masks; markers.npz is read only to score it.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from mirrorfit.describe import frame_features
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.masks import read_mask
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.procedural import generate
from mirrorfit.stages import synth
from mirrorfit.synth.config import SynthConfig
from mirrorfit.synth.truth import read_markers

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_markers import match_frame, score  # noqa: E402


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    root = tmp_path_factory.mktemp("markers")
    write_bvh(root / "walk.bvh", generate("walk", 6, seed=5))
    synth.run(root / "walk.bvh", root / "clip", SynthConfig(size=(640, 480), seed=4))
    return root / "clip"


def test_detections_match_the_visible_squares_with_their_classes(clip):
    truth = read_markers(clip / "markers.npz")
    counts = np.zeros(5, np.int64)
    for index, rgb in enumerate(read_frames(clip / "video.mp4")):
        mask = read_mask(clip / "masks" / f"{index:06d}.png")
        features = frame_features(rgb, mask)
        counts += match_frame(
            features.marker_xy,
            features.marker_class,
            truth["centroid_px"][index],
            truth["area_px"][index],
            truth["hue_class"],
            min_area=30,
        )
    result = score(counts)
    assert result["squares_counted"] > 100  # enough squares of >= 30 px to mean something
    assert result["precision"] >= 0.95
    assert result["recall"] >= 0.85
    assert result["class_right"] >= 0.98


def test_the_matching_counts_misses_strays_and_wrong_classes():
    true_xy = np.array([[[10.0, 10.0], [40.0, 10.0], [70.0, 10.0], [0.0, 0.0]]])[0]
    true_area = np.array([100, 100, 20, 0])
    hue = np.array([0, 1, 2, 0], np.int8)
    det_xy = np.array([[11.0, 10.0], [40.0, 12.0], [70.0, 10.0], [200.0, 200.0]])
    det_class = np.array([0, 2, 2, 1], np.int8)
    n_det, paired, counted, paired_counted, right = match_frame(
        det_xy, det_class, true_xy, true_area, hue, 30
    )
    # 4 detections, 3 paired (the stray is not), 2 squares of >= 30 px, both found, 1 right
    assert (n_det, paired, counted, paired_counted, right) == (4, 3, 2, 2, 1)
