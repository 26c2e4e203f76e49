"""`synth` end to end on small frames: the files, their agreement, determinism, atomicity."""

import json

import cv2
import numpy as np
import pytest

from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.camera import read_camera
from mirrorfit.io.masks import read_masks
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig

SMALL = (320, 240)


def small(**kwargs) -> SynthConfig:
    return SynthConfig(size=SMALL, **kwargs)


@pytest.fixture(scope="module", autouse=True)
def same_body_once():
    """Build each (skeleton, reference pose) body once in this module: runs differ elsewhere."""
    built = {}
    real = stage.build_body

    def cached(skeleton, config=None, reference_values=None, unit_cm=None):
        key = (tuple(skeleton.names), skeleton.offsets.tobytes(), reference_values.tobytes())
        if key not in built:
            built[key] = real(skeleton, config, reference_values, unit_cm)
        return built[key]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(stage, "build_body", cached)
        yield


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("motion") / "walk.bvh"
    write_bvh(path, generate("walk", 30, seed=2))
    return path


@pytest.fixture(scope="module")
def clip_dir(walk_bvh, tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "clip"
    calls = []
    stage.run(walk_bvh, out, small(), progress=lambda d, t, label: calls.append((d, t)))
    return out, calls


def test_writes_the_five_artifacts_frame_for_frame(clip_dir, walk_bvh):
    out, calls = clip_dir
    assert sorted(p.name for p in out.iterdir()) == [
        "camera.json",
        "markers.npz",
        "masks",
        "meta.json",
        "pose.bvh",
        "skin",
        "video.mp4",
    ]
    source = read_bvh(walk_bvh)
    pose = read_bvh(out / "pose.bvh")
    # 30 frames at 30 fps last 29/30 s: 25 fps gives frames at 0, 0.04, ..., 0.96 s.
    assert pose.n_frames == 25
    assert pose.frame_time == pytest.approx(1 / 25)
    assert pose.skeleton.names == source.skeleton.names
    assert pose.skeleton.channels == source.skeleton.channels
    np.testing.assert_allclose(pose.skeleton.offsets, source.skeleton.offsets)
    frames = list(read_frames(out / "video.mp4"))
    assert len(frames) == 25 and frames[0].shape == (240, 320, 3)
    assert sorted(read_masks(out / "masks")) == list(range(25))
    meta = json.loads((out / "meta.json").read_text())
    assert meta["n_frames"] == 25 and meta["fps"] == 25 and meta["seed"] == 0
    assert meta["config"]["size"] == [320, 240] and meta["background"] == "dynamic"
    assert meta["root"] == "center" and meta["source_motion"] == str(walk_bvh)
    assert set(meta["versions"]) >= {"mirrorfit", "numpy", "moderngl", "gl_renderer"}
    assert len(meta["suit"]["cells"]) > 0 and set("".join(meta["suit"]["cells"])) == set("012")
    assert read_camera(out / "camera.json").image_size == SMALL
    assert calls[-1] == (25, 25) and [d for d, _ in calls] == list(range(1, 26))


def test_video_and_masks_show_the_same_body(walk_bvh, tmp_path):
    """On the plain grey backdrop, the video differs from grey exactly where the mask says."""
    out = tmp_path / "clip"
    stage.run(walk_bvh, out, small(background="plain"))
    masks = read_masks(out / "masks")
    kernel = np.ones((5, 5), np.uint8)
    for index, frame in enumerate(read_frames(out / "video.mp4")):
        body = masks[index]
        away = np.abs(frame.astype(int) - 128).max(axis=2) > 24
        inner = cv2.erode(body, kernel) == 255
        outer = cv2.dilate(body, kernel) == 0  # beyond H.264's blur of the edge
        assert 0.03 < np.mean(body == 255) < 0.5
        # Purple and yellow-green are complementary: the anti-aliased rim of a purple square
        # (and H.264's halved chroma) passes through grey in a few pixels.
        assert np.mean(away[inner]) > 0.97
        assert np.mean(away[outer]) < 0.001


def test_subject_stays_in_view_and_drift_is_removed(tmp_path):
    """A walk of several metres: --root center keeps it mid-frame; keep shows the whole path."""
    motion = generate("walk", 60, seed=0)
    bvh = tmp_path / "walk.bvh"
    write_bvh(bvh, motion)
    hips = find_roles(motion.skeleton)["hips"]
    source_path = forward_kinematics(motion.skeleton, motion.values)[0][:, hips]
    assert np.ptp(source_path[:, 2]) > 150  # it really walks off
    for root in ("center", "keep"):
        out = tmp_path / root
        stage.run(bvh, out, small(root=root, background="plain"))
        pose = read_bvh(out / "pose.bvh")
        path = forward_kinematics(pose.skeleton, pose.values)[0][:, hips]
        travel = np.ptp(path[:, [0, 2]], axis=0).max()
        if root == "center":
            assert travel < 25  # sway and step rhythm stay, the drift is gone
        else:
            assert travel > 150
        for mask in read_masks(out / "masks").values():
            ys, xs = np.nonzero(mask)
            assert len(xs) > 0
            assert xs.min() > 0 and ys.min() > 0 and xs.max() < 319 and ys.max() < 239


def test_frames_option_selects_source_frames(walk_bvh, tmp_path):
    out = tmp_path / "clip"
    stage.run(walk_bvh, out, small(frames="5:20", background="plain"))
    meta = json.loads((out / "meta.json").read_text())
    assert meta["source_frames"] == [5, 20]
    pose = read_bvh(out / "pose.bvh")
    assert pose.n_frames == 12  # 15 frames at 30 fps last 14/30 s -> 12 frames at 25 fps
    source = read_bvh(walk_bvh)
    hips_rot = slice(3, 6)
    np.testing.assert_allclose(pose.values[0, hips_rot], source.values[5, hips_rot], atol=1e-4)


def test_same_seed_same_files_other_seed_other_suit(walk_bvh, tmp_path):
    config = small(frames="0:8")
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    stage.run(walk_bvh, a, config)
    stage.run(walk_bvh, b, config)
    stage.run(walk_bvh, c, small(frames="0:8", seed=1))
    names = ["video.mp4", "pose.bvh", "camera.json", "meta.json"] + [
        f"masks/{p.name}" for p in sorted((a / "masks").iterdir())
    ]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    meta_a = json.loads((a / "meta.json").read_text())
    meta_c = json.loads((c / "meta.json").read_text())
    assert meta_a["suit"]["cells"] != meta_c["suit"]["cells"]
    assert meta_a["light"] != meta_c["light"]
    first_a = next(read_frames(a / "video.mp4")).astype(int)
    first_c = next(read_frames(c / "video.mp4")).astype(int)
    assert np.abs(first_a - first_c).mean() > 10  # another room, suit and light


def test_backgrounds_plain_static_dynamic(walk_bvh, tmp_path):
    """plain is flat grey; static is the same room in every frame; dynamic has moving objects."""
    change = {}
    for mode in ("plain", "static", "dynamic"):
        out = tmp_path / mode
        stage.run(walk_bvh, out, small(background=mode, frames="0:16"))
        masks = read_masks(out / "masks")
        frames = list(read_frames(out / "video.mp4"))
        free = cv2.dilate(masks[0] | masks[12], np.ones((9, 9), np.uint8)) == 0
        first, last = frames[0].astype(int), frames[12].astype(int)
        change[mode] = np.mean(np.abs(first - last).max(axis=2)[free] > 25)
        if mode == "plain":
            assert np.abs(first[free] - 128).mean() < 3
        else:
            assert first[free].std() > 15  # textured
    assert change["plain"] < 0.002 and change["static"] < 0.002
    assert change["dynamic"] > 0.02


def test_an_error_mid_clip_leaves_the_old_output_untouched(walk_bvh, tmp_path, monkeypatch):
    out = tmp_path / "clip"
    out.mkdir()
    (out / "video.mp4").write_bytes(b"old")

    def broken(self, frame):
        if self.frames_written >= 3:
            raise OSError(28, "No space left on device")
        self.frames_written += 1

    monkeypatch.setattr(stage.VideoWriter, "write", broken)
    with pytest.raises(OSError):
        stage.run(walk_bvh, out, small())
    assert [p.name for p in out.iterdir()] == ["video.mp4"]
    assert (out / "video.mp4").read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["clip"]  # no temporary left behind
