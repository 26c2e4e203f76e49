"""Cut detection: joins of clips are found, continuous motion (even fast) is not cut."""

import copy

import numpy as np
from scipy.spatial.transform import Rotation

from mirrorfit.io.bvh import read_bvh
from mirrorfit.skeleton.cuts import CutConfig, find_cuts, split_at
from mirrorfit.skeleton.model import Motion
from mirrorfit.skeleton.procedural import generate
from mirrorfit.skeleton.roles import find_roles


def hips_of(motion: Motion) -> int:
    return find_roles(motion.skeleton)["hips"]


def joined(*motions: Motion) -> Motion:
    return Motion(
        motions[0].skeleton, np.concatenate([m.values for m in motions]), motions[0].frame_time
    )


def test_continuous_motion_has_no_cuts():
    for kind in ("walk", "wave", "babble"):
        motion = generate(kind, 120, seed=3)
        assert len(find_cuts(motion, hips_of(motion))) == 0, kind


def test_a_walk_restarting_at_its_start_is_cut_there():
    walk = generate("walk", 90, seed=1)  # 1.2 m/s along +Z: ends 0.9 m from its start
    both = joined(walk, walk, walk)
    assert find_cuts(both, hips_of(both)).tolist() == [90, 180]
    assert split_at(both, np.array([90, 180])) == [(0, 90), (90, 180), (180, 270)]


def test_a_sudden_turn_in_place_is_a_cut_a_slow_one_is_not():
    wave = generate("wave", 60, seed=2)
    hips = hips_of(wave)
    start = wave.skeleton.channel_start()[0]
    order = wave.skeleton.rotation_order(0)
    rot_cols = [
        start + i for i, c in enumerate(wave.skeleton.channels[0]) if c.endswith("rotation")
    ]

    def turned(degrees: np.ndarray) -> Motion:
        values = wave.values.copy()
        base = Rotation.from_euler(order, values[:, rot_cols], degrees=True)
        spin = Rotation.from_euler("y", degrees[:, None], degrees=True)
        values[:, rot_cols] = (spin * base).as_euler(order, degrees=True)
        return Motion(wave.skeleton, values, wave.frame_time)

    sudden = turned(np.where(np.arange(60) >= 30, 90.0, 0.0))  # 90 deg in one frame
    assert find_cuts(sudden, hips).tolist() == [30]
    slow = turned(np.linspace(0.0, 360.0, 60))  # one turn in two seconds
    assert len(find_cuts(slow, hips)) == 0


def test_bounds_are_in_metres_whatever_the_skeleton_unit():
    walk = generate("walk", 60, seed=1)
    hips = hips_of(walk)
    shifted = walk.values.copy()
    shifted[30:, 0] += 30.0  # 30 cm sideways in one frame (9 m/s at 30 fps)
    jump = Motion(walk.skeleton, shifted, walk.frame_time)
    assert find_cuts(jump, hips).tolist() == [30]
    # The same in metres: offsets and position channels / 100, the unit guessed from the size.
    skeleton = copy.deepcopy(walk.skeleton)
    skeleton.offsets = skeleton.offsets / 100.0
    skeleton.end_sites = {j: off / 100.0 for j, off in skeleton.end_sites.items()}
    metres = shifted.copy()
    start = skeleton.channel_start()
    for j, channels in enumerate(skeleton.channels):
        for i, name in enumerate(channels):
            if name.endswith("position"):
                metres[:, start[j] + i] /= 100.0
    assert find_cuts(Motion(skeleton, metres, walk.frame_time), hips).tolist() == [30]
    assert len(find_cuts(jump, hips, unit_cm=0.1)) == 0  # read as mm: 0.3 mm per frame
    assert len(find_cuts(jump, hips, config=CutConfig(max_speed_m_s=12.0))) == 0


def test_bandai_clips_have_no_cuts_inside_and_big_joins_are_found(mocap_dir):
    names = ("walk_normal_001", "dash_active_001", "bow_normal_001", "dance-short_normal_001")
    clips = [read_bvh(mocap_dir / f"dataset-1_{name}.bvh") for name in names]
    hips = hips_of(clips[0])
    for clip in clips:
        assert len(find_cuts(clip, hips)) == 0
    both = joined(clips[0], clips[1])  # the walk ends metres from where the dash starts
    assert find_cuts(both, hips).tolist() == [clips[0].n_frames]


def _jittered(motion: Motion, degrees: float, seed: int) -> Motion:
    names = [c for joint in motion.skeleton.channels for c in joint]
    cols = [i for i, c in enumerate(names) if c.endswith("rotation")]
    values = motion.values.copy()
    values[:, cols] += np.random.default_rng(seed).normal(0.0, degrees, (len(values), len(cols)))
    return Motion(motion.skeleton, values, motion.frame_time)


def test_abrupt_steps_are_cuts_and_jitter_however_fast_is_not():
    from mirrorfit.stages.simulate import SimulateConfig

    abrupt = SimulateConfig().cuts  # lower bounds, but a step must stand out from its neighbours
    assert abrupt.min_ratio > 0 and CutConfig().min_ratio == 0  # synth's test stays absolute
    walk = generate("walk", 60, seed=1)
    hips = hips_of(walk)
    for seed in range(3):
        noisy = _jittered(walk, 3.0, seed)
        assert len(find_cuts(noisy, hips, config=abrupt)) == 0
        # A restart of the jittery walk still stands out.
        assert find_cuts(joined(noisy, noisy), hips, config=abrupt).tolist() == [60]
    wave = generate("wave", 60, seed=1)  # standing in place
    shifted = wave.values.copy()
    shifted[30:, 0] += 10.0  # 10 cm sideways in one frame: below synth's bound, abrupt
    small = Motion(wave.skeleton, shifted, wave.frame_time)
    assert len(find_cuts(small, hips)) == 0
    assert find_cuts(small, hips, config=abrupt).tolist() == [30]
    for kind in ("walk", "wave", "babble"):  # continuous motion stays whole
        motion = generate(kind, 120, seed=3)
        assert len(find_cuts(motion, hips_of(motion), config=abrupt)) == 0, kind


def test_report_joins_are_found_by_the_abrupt_test_alone(mocap_dir):
    from mirrorfit.stages.simulate import SimulateConfig

    names = ("walk_happy_001", "walk_happy_002", "run_proud_001", "bow_tired_001")
    clips = [read_bvh(mocap_dir / f"dataset-1_{name}.bvh") for name in names]
    hips = hips_of(clips[0])
    both = joined(*clips)
    joins = np.cumsum([c.n_frames for c in clips])[:-1].tolist()
    assert find_cuts(both, hips, config=SimulateConfig().cuts).tolist() == joins
