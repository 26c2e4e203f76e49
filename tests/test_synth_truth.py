"""pose.bvh is the truth of the picture: read back from the files, its joints land on the body."""

import numpy as np
import pytest

from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.camera import read_camera
from mirrorfit.io.masks import read_masks
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig

JOINTS = ("head", "hand_l", "hand_r", "foot_l", "foot_r")


@pytest.mark.parametrize(
    "clip, frames, root",
    [
        ("dataset-1_kick_normal_001.bvh", "0:150", "center"),
        ("dataset-1_walk_not-confident_001.bvh", "100:250", "keep"),
    ],
)
def test_head_hands_and_feet_project_into_the_mask(mocap_dir, tmp_path, clip, frames, root):
    out = tmp_path / "clip"
    config = SynthConfig(size=(480, 360), frames=frames, root=root, background="static")
    stage.run(mocap_dir / clip, out, config)
    pose = read_bvh(out / "pose.bvh")
    camera = read_camera(out / "camera.json")
    masks = read_masks(out / "masks")
    assert len(masks) == pose.n_frames == 125
    roles = find_roles(pose.skeleton)
    world, _ = forward_kinematics(pose.skeleton, pose.values)
    width, height = camera.image_size
    for role in JOINTS:
        pixels, depth = camera.project(world[:, roles[role]])
        assert np.all(depth > 0)
        cols, rows = np.rint(pixels[:, 0]).astype(int), np.rint(pixels[:, 1]).astype(int)
        in_frame = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        assert in_frame.all(), role
        hits = np.array([masks[i][rows[i], cols[i]] == 255 for i in range(pose.n_frames)])
        # Every body point is inside the silhouette, occluded or not.
        assert hits.mean() >= 0.99, (role, hits.mean())
