"""markers.npz and skin/: the truth synth writes beside its clip agrees with what is drawn."""

import cv2
import numpy as np
import pytest

from mirrorfit.errors import InputError
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.camera import read_camera
from mirrorfit.io.masks import read_masks
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig
from mirrorfit.synth.truth import read_markers

HUES = (180.0, 270.0, 0.0)  # cyan, purple, red: hue_class 0, 1, 2


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("truth")
    bvh = folder / "wave.bvh"
    write_bvh(bvh, generate("wave", 20, seed=4))
    out = folder / "clip"
    stage.run(bvh, out, SynthConfig(size=(480, 360), background="plain", noise=0.0, crf=12))
    return out


def test_markers_file_has_the_documented_layout(clip_dir):
    markers = read_markers(clip_dir / "markers.npz")
    n_frames = read_bvh(clip_dir / "pose.bvh").n_frames
    centroid, area, hue = markers["centroid_px"], markers["area_px"], markers["hue_class"]
    assert str(markers["format"]) == "mirrorfit.markers" and int(markers["format_version"]) == 1
    assert centroid.dtype == np.float32 and hue.dtype == np.int8
    assert centroid.shape == (n_frames, len(hue), 2) and area.shape == (n_frames, len(hue))
    assert set(np.unique(hue)) <= {0, 1, 2}
    seen = area > 0
    assert seen.sum(axis=1).min() >= 30  # a frontal body shows many squares
    assert np.all(centroid[~seen] == 0)
    xs, ys = centroid[seen][:, 0], centroid[seen][:, 1]
    assert xs.min() >= 0 and xs.max() <= 479 and ys.min() >= 0 and ys.max() <= 359
    masks = read_masks(clip_dir / "masks")
    for f in (0, n_frames - 1):
        cols, rows = np.rint(centroid[f][seen[f]]).astype(int).T
        assert np.mean(masks[f][rows, cols] == 255) > 0.97  # squares lie on the body


def test_square_truth_centroid_sits_on_pixels_of_its_colour(clip_dir):
    markers = read_markers(clip_dir / "markers.npz")
    frame = next(iter(read_frames(clip_dir / "video.mp4")))
    area, centroid, hue = markers["area_px"][0], markers["centroid_px"][0], markers["hue_class"]
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV_FULL).astype(float)
    frame_hue = hsv[..., 0] * 360 / 256
    coloured = hsv[..., 1] > 100
    biggest = np.argsort(area)[::-1][:10]
    assert area[biggest[-1]] >= 12
    for k in biggest:
        near = np.abs((frame_hue - HUES[hue[k]] + 180) % 360 - 180) < 30
        layer = (coloured & near).astype(np.uint8)
        _, labels, stats, centres = cv2.connectedComponentsWithStats(layer, connectivity=4)
        x, y = np.rint(centroid[k]).astype(int)
        label = labels[y, x]
        assert label > 0, k  # the truth centroid lies on a blob of the square's colour
        assert np.linalg.norm(centres[label] - centroid[k]) < 1.0
        assert abs(stats[label, cv2.CC_STAT_AREA] - area[k]) <= 0.5 * area[k] + 4


def test_skin_masks_cover_the_head_and_lie_inside_the_person(clip_dir):
    skin = read_masks(clip_dir / "skin")
    masks = read_masks(clip_dir / "masks")
    pose = read_bvh(clip_dir / "pose.bvh")
    assert sorted(skin) == sorted(masks) == list(range(pose.n_frames))
    camera = read_camera(clip_dir / "camera.json")
    world, _ = forward_kinematics(pose.skeleton, pose.values)
    head, _ = camera.project(world[:, find_roles(pose.skeleton)["head"]])
    for f in range(pose.n_frames):
        assert np.all(masks[f][skin[f] == 255] == 255)
        x, y = np.rint(head[f]).astype(int)
        window = skin[f][y - 3 : y + 4, x - 3 : x + 4]
        assert (window == 255).mean() > 0.5, f  # the head is bare skin
    total = sum((m == 255).sum() for m in skin.values())
    person = sum((m == 255).sum() for m in masks.values())
    assert 0.03 < total / person < 0.4  # head and hands, not the suit


def test_reading_a_file_of_another_format_is_a_clear_error(clip_dir, tmp_path):
    other = tmp_path / "other.npz"
    np.savez(other, format=np.array("mirrorfit.cloth"), format_version=np.array(1))
    with pytest.raises(InputError, match="not a markers file"):
        read_markers(other)
    newer = tmp_path / "newer.npz"
    np.savez(newer, format=np.array("mirrorfit.markers"), format_version=np.array(9))
    with pytest.raises(InputError, match="newer"):
        read_markers(newer)
