"""The temporal prior of `reconstruct`: smoothing regressed pose vectors over frames."""

import numpy as np

from mirrorfit.reconstruct.smooth import smooth_vectors


def test_smoothing_removes_jitter_but_keeps_a_slow_motion():
    rng = np.random.default_rng(0)
    t = np.arange(200) / 25.0
    slow = np.stack([np.sin(2 * np.pi * 0.2 * t), np.cos(2 * np.pi * 0.2 * t)], axis=1)
    noisy = slow + rng.normal(0, 0.1, slow.shape)
    out = smooth_vectors(noisy, t, 0.1)
    assert np.abs(out - slow).mean() < 0.5 * np.abs(noisy - slow).mean()
    assert np.abs(out - slow)[10:-10].max() < 0.15  # the motion itself is not flattened


def test_zero_sigma_and_unselected_columns_are_left_alone():
    x = np.random.default_rng(1).normal(size=(30, 5))
    t = np.arange(30) / 25.0
    assert np.array_equal(smooth_vectors(x, t, 0.0), x)
    out = smooth_vectors(x, t, 0.1, slice(3, None))
    assert np.array_equal(out[:, :3], x[:, :3]) and not np.allclose(out[:, 3:], x[:, 3:])


def test_frames_across_a_long_gap_do_not_pull_each_other():
    t = np.r_[np.arange(10), np.arange(100, 110)] / 25.0  # two runs 3.6 s apart
    x = np.r_[np.zeros(10), np.ones(10)][:, None]
    out = smooth_vectors(x, t, 0.1)
    assert np.allclose(out[:10], 0) and np.allclose(out[10:], 1)


def test_a_clip_shorter_than_the_window_is_smoothed_over_what_it_has():
    vectors = np.arange(10.0).reshape(5, 2)
    out = smooth_vectors(vectors, np.arange(5) / 25.0, 0.12)  # a window of 19 frames
    assert out.shape == vectors.shape and np.all(np.isfinite(out))
    assert np.all(np.diff(out[:, 0]) > 0)  # still in order, pulled toward the middle
    assert np.ptp(out[:, 0]) < np.ptp(vectors[:, 0])
