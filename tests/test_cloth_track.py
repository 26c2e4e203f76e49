"""The pose schedule the cloth follows before and during the motion."""

import numpy as np

from mirrorfit.cloth.track import key_world_poses, schedule
from mirrorfit.skeleton.kinematics import forward_kinematics, local_rotations
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles


def test_a_clip_that_starts_walking_is_met_at_its_walking_speed():
    motion = generate("walk", 40, 0)
    skeleton = motion.skeleton
    hips = find_roles(skeleton)["hips"]
    start = local_rotations(skeleton, motion.values[:1])[0]
    keys = schedule(skeleton, motion.values, start, hips, lead_in=10, settle=5)
    n_pre = 15
    key_hips = key_world_poses(skeleton, keys, np.arange(n_pre + 2))[0][:, hips]
    motion_hips = forward_kinematics(skeleton, motion.values[:6])[0][:, hips]
    speed = (motion_hips[5] - motion_hips[0]) / 5
    assert np.linalg.norm(speed[[0, 2]]) > 0.5  # the walk moves (world units a frame)
    glide = np.diff(key_hips[: n_pre + 1], axis=0)
    assert np.allclose(glide[:, [0, 2]], speed[[0, 2]], atol=1e-6)  # steady ground speed
    assert np.allclose(glide[:, 1], 0.0, atol=1e-6)  # no vertical drift
    assert np.allclose(key_hips[n_pre], motion_hips[0])  # frame 0 where the motion has it
    assert np.allclose(key_hips[n_pre + 1], motion_hips[1])
