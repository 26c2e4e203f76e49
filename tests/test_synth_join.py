"""Training clips from many motions: joined through one camera, split at cuts, framed."""

import copy
import json

import numpy as np
from click.testing import CliRunner

from cli.main import main
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.masks import read_masks
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.resample import resample
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig

SMALL = (160, 120)


def small(**kwargs) -> SynthConfig:
    return SynthConfig(**{"size": SMALL, "background": "plain", **kwargs})


def test_motions_render_one_after_another_as_one_clip(tmp_path):
    walk, wave = generate("walk", 30, seed=1), generate("wave", 45, seed=2)
    paths = [tmp_path / "walk.bvh", tmp_path / "wave.bvh"]
    write_bvh(paths[0], walk)
    write_bvh(paths[1], wave)
    out = tmp_path / "clip"
    result = CliRunner().invoke(
        main,
        ["synth", "--motion", paths[0], "--motion", paths[1], "--out", out, "--size", "160x120"],
    )
    assert result.exit_code == 0, result.output
    meta = json.loads((out / "meta.json").read_text())
    n_walk, n_wave = resample(walk, 25).n_frames, resample(wave, 25).n_frames
    assert [s["frames"] for s in meta["segments"]] == [[0, n_walk], [n_walk, n_walk + n_wave]]
    assert [s["source"] for s in meta["segments"]] == [str(p) for p in paths]
    assert [s["source_frames"] for s in meta["segments"]] == [[0, 30], [0, 45]]
    pose = read_bvh(out / "pose.bvh")
    assert pose.n_frames == meta["n_frames"] == n_walk + n_wave
    assert len(read_masks(out / "masks")) == pose.n_frames
    # The second segment is the wave's own joint rotations (channels after the root's).
    np.testing.assert_allclose(pose.values[n_walk, 6:], wave.values[0, 6:], atol=1e-4)


def test_a_bvh_with_a_cut_is_split_and_each_piece_recentred(tmp_path):
    walk = generate("walk", 75, seed=1)  # 1.2 m/s: 3 s walk ~3.6 m, restarting at its start
    looped = Motion(walk.skeleton, np.concatenate([walk.values] * 2), walk.frame_time)
    bvh = tmp_path / "looped.bvh"
    write_bvh(bvh, looped)
    out = tmp_path / "clip"
    stage.run(bvh, out, small(frames="0:150"))
    meta = json.loads((out / "meta.json").read_text())
    assert [s["source_frames"] for s in meta["segments"]] == [[0, 75], [75, 150]]
    pose = read_bvh(out / "pose.bvh")
    hips = find_roles(pose.skeleton)["hips"]
    path = forward_kinematics(pose.skeleton, pose.values)[0][:, hips]
    # No excursion at the join: the hips stay put (sway, steps) over both pieces.
    assert np.ptp(path[:, [0, 2]], axis=0).max() < 30
    assert meta["planned_height_share"]["min"] >= 0.6


def test_motions_of_different_skeletons_are_one_clear_error(tmp_path):
    walk = generate("walk", 20, seed=1)
    other = copy.deepcopy(walk.skeleton)
    other.names = [*other.names[:-1], "Elsewhere"]
    paths = [tmp_path / "a.bvh", tmp_path / "b.bvh"]
    write_bvh(paths[0], walk)
    write_bvh(paths[1], Motion(other, walk.values, walk.frame_time))
    out = tmp_path / "clip"
    result = CliRunner().invoke(
        main, ["synth", "--motion", paths[0], "--motion", paths[1], "--out", out]
    )
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 1 and len(lines) == 1, result.output
    assert lines[0].startswith("error: ") and "b.bvh" in lines[0] and "skeleton" in lines[0]
    assert not out.exists()


def test_joined_mocap_keeps_the_subject_between_60_and_85_percent(mocap_dir, tmp_path):
    """Walk, bow, arms up and the deep crouch of the dance: the drawn height, every frame."""
    takes = [
        ("walk_normal_001", 0, 60),
        ("bow_normal_001", 40, 100),
        ("byebye_active_001", 120, 180),
        ("dance-short_normal_001", 1200, 1300),  # down to a crouch half the standing height
    ]
    pieces = []
    for name, a, b in takes:
        path = mocap_dir / f"dataset-1_{name}.bvh"
        pieces.append(stage.SourcePiece(read_bvh(path).slice(a, b), str(path), a))
    out = tmp_path / "clip"
    stage.synthesize(pieces, out, small(size=(192, 144), noise=0.0))
    meta = json.loads((out / "meta.json").read_text())
    assert len(meta["segments"]) == 4
    shares = []
    for mask in read_masks(out / "masks").values():
        rows = np.flatnonzero(mask.any(axis=1))
        assert rows[0] > 0 and rows[-1] < 143  # wholly in view
        shares.append((rows[-1] - rows[0] + 1) / 144)
    assert 0.6 <= min(shares) and max(shares) <= 0.85, (min(shares), max(shares))
