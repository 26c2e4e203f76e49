import json

import numpy as np
import pytest

from mirrorfit.io.features import FeatureSet, FrameFeatures
from mirrorfit.rvm.descriptors import FrameDescriptor, box_values
from mirrorfit.rvm.histograms import FC_BINS, feature_context, shape_context
from mirrorfit.skeleton.pose_vector import NotFittedError


def frame(xy, classes, box, hog=None, contour=None) -> FrameFeatures:
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    return FrameFeatures(
        has_person=True,
        box=np.asarray(box, np.float32),
        marker_xy=xy,
        marker_class=np.asarray(classes, np.int8),
        marker_area=np.full(len(xy), 30.0, np.float32),
        hog=np.zeros((16, 16, 36), np.float32) if hog is None else hog.astype(np.float32),
        contour_xy=xy if contour is None else np.asarray(contour, np.float32),
    )


def random_features(n_frames=30, seed=0, size=(640, 480), empty=(5,)) -> FeatureSet:
    """Frames of random markers inside a box, random HOG blocks, contour on an ellipse."""
    rng = np.random.default_rng(seed)
    frames = []
    for f in range(n_frames):
        if f in empty:
            frames.append(FrameFeatures.empty())
            continue
        h = rng.uniform(200, 400)
        w = h * rng.uniform(0.3, 0.7)
        x0, y0 = rng.uniform(0, size[0] - w), rng.uniform(0, size[1] - h)
        m = rng.integers(20, 60)
        xy = np.stack([x0 + rng.uniform(0, w, m), y0 + rng.uniform(0, h, m)], axis=1)
        hog = rng.exponential(1.0, (16, 16, 36)) * (rng.uniform(size=(16, 16, 1)) < 0.6)
        hog /= np.maximum(np.linalg.norm(hog, axis=2, keepdims=True), 1e-12)
        t = np.linspace(0, 2 * np.pi, 100, endpoint=False) + rng.normal(0, 0.05, 100)
        contour = np.stack(
            [x0 + w / 2 * (1 + np.cos(t)), y0 + h / 2 * (1 + np.sin(t) * rng.uniform(0.8, 1))], 1
        )
        frames.append(frame(xy, rng.integers(0, 3, m), [x0, y0, w, h], hog, contour))
    return FeatureSet.from_frames(frames, size, 25.0)


def scaled(features: FeatureSet, k: float) -> FeatureSet:
    return FeatureSet(
        frame_size=(features.frame_size[0] * k, features.frame_size[1] * k),
        fps=features.fps,
        has_person=features.has_person,
        box=features.box * k,
        marker_xy=features.marker_xy * k,
        marker_class=features.marker_class,
        marker_area=features.marker_area * k * k,
        marker_offsets=features.marker_offsets,
        hog=features.hog,
        contour_xy=features.contour_xy * k,
        contour_offsets=features.contour_offsets,
    )


def test_feature_context_of_a_hand_built_layout_fills_the_expected_bins():
    # R = 0.5 * box height 200 = 100 px; log-radius bins over [8, 100] px.
    xy = [[100, 100], [120, 100], [100, 140], [300, 100]]
    features = FeatureSet.from_frames([frame(xy, [0, 1, 2, 1], [50, 50, 100, 200])], (640, 480), 25)
    radius = np.array([100.0])
    hist, owner = feature_context(
        features.marker_xy, features.marker_class, features.marker_offsets, np.array([0]),
        radius, 0.08,
    )  # fmt: skip
    assert hist.shape == (4, FC_BINS) and np.all(owner == 0)

    def bin_of(dx, dy, colour):
        r = np.hypot(dx, dy) / 100.0
        radial = int(np.clip(np.floor(5 * np.log(r / 0.08) / np.log(1 / 0.08)), 0, 4))
        angular = int(np.floor((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * 12)) % 12
        return (radial * 12 + angular) * 3 + colour

    # Marker 0 sees the purple one 20 px right (radial 1, angle 0: sector 6) and the red one
    # 40 px down (radial 3, angle pi/2: sector 9); the marker 200 px away is beyond R.
    assert bin_of(20, 0, 1) == (1 * 12 + 6) * 3 + 1
    assert bin_of(0, 40, 2) == (3 * 12 + 9) * 3 + 2
    expected = np.zeros(FC_BINS)
    expected[[bin_of(20, 0, 1), bin_of(0, 40, 2)]] = 0.5
    np.testing.assert_array_equal(hist[0], expected)
    # Marker 1 sees marker 0 to its left (sector 0, colour cyan) and marker 2 down-left.
    assert hist[1, bin_of(-20, 0, 0)] == 0.5 and hist[1, bin_of(-20, 40, 2)] == 0.5
    assert not hist[3].any()  # the far marker has no neighbour within R


def test_shape_context_is_normalised_by_the_mean_point_distance():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], np.float32)
    offsets = np.array([0, 4, 8])
    xy = np.concatenate([square, square * 7 + 3])
    hist, owner = shape_context(xy, offsets, np.array([0, 1]), 0.125, 2.0)
    np.testing.assert_array_equal(owner, [0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(hist.sum(axis=1), 1.0)
    np.testing.assert_array_equal(hist[:4], hist[4:])


@pytest.mark.parametrize("kind,length", [("fc+hog", 304), ("fc", 204), ("hog", 104),
                                         ("silhouette", 104)])  # fmt: skip
def test_descriptor_lengths_scale_invariance_and_empty_frames(kind, length):
    features = random_features()
    descriptor = FrameDescriptor(kind=kind, n_fc=200, n_hog=100, n_sil=100).fit(features)
    x = descriptor.transform(features)
    assert x.shape == (30, length) and descriptor.n_features_ == length
    assert not x[5].any()  # the frame without a person
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(descriptor.transform(scaled(features, 2.0)), x, atol=1e-12)
    # Different poses get different descriptors.
    assert np.linalg.norm(x[0] - x[1]) > 0.1


def test_descriptor_parts_box_and_determinism():
    features = random_features(seed=1)
    a = FrameDescriptor(kind="fc+hog", n_fc=20, n_hog=10, random_state=4).fit(features)
    b = FrameDescriptor(kind="fc+hog", n_fc=20, n_hog=10, random_state=4).fit(features)
    xa = a.transform(features)
    np.testing.assert_array_equal(xa, b.transform(features))
    live = features.has_person
    np.testing.assert_allclose(np.linalg.norm(xa[live, :20], axis=1), 1.0)  # FC part
    np.testing.assert_allclose(np.linalg.norm(xa[live, 20:30], axis=1), 1.0)  # HOG part
    np.testing.assert_allclose(xa[live, 30:], box_values(features.box[live], (640, 480)))
    box = box_values(np.array([[100.0, 60.0, 50.0, 240.0]]), (640, 480))
    np.testing.assert_allclose(box, [[125 / 640, 180 / 480, 50 / 480, 240 / 480]])
    restored = FrameDescriptor.from_arrays(a.to_arrays())
    np.testing.assert_array_equal(restored.transform(features), xa)
    block = FrameDescriptor(kind="hog", n_hog=10, hog_mode="frame").fit(features)
    assert block.transform(features).shape == (30, 14)


def test_unfitted_and_bad_settings_are_refused():
    features = random_features(n_frames=6)
    with pytest.raises(NotFittedError):
        FrameDescriptor().transform(features)
    with pytest.raises(ValueError, match="kind"):
        FrameDescriptor(kind="sift").fit(features)
    nobody = FeatureSet.from_frames([FrameFeatures.empty()] * 3, (640, 480), 25.0)
    with pytest.raises(ValueError, match="person"):
        FrameDescriptor().fit(nobody)


def test_fc_hog_is_the_fc_and_hog_descriptors_side_by_side():
    features = random_features(seed=2)
    small = {"n_fc": 12, "n_hog": 8, "codebook_rows": 500}
    both = FrameDescriptor(kind="fc+hog", **small).fit(features).transform(features)
    fc = FrameDescriptor(kind="fc", **small).fit(features).transform(features)
    hog = FrameDescriptor(kind="hog", **small).fit(features).transform(features)
    np.testing.assert_array_equal(both, np.concatenate([fc[:, :12], hog[:, :8], fc[:, 12:]], 1))


def two_places(n_random=20) -> FeatureSet:
    """Random frames, then two frames with one box: the same five-marker cluster (same
    neighbourhoods) near the box's top, then near its bottom; the same HOG block at the top
    left, then at the bottom right."""
    random = random_features(n_frames=n_random, seed=3, empty=())
    box = [100.0, 50.0, 150.0, 300.0]
    cluster = np.array([[0, 0], [20, 0], [0, 20], [20, 20], [10, 10]], np.float64)
    block = np.random.default_rng(5).exponential(1.0, 36)
    placed = []
    for corner, cell in (([150.0, 70.0], (0, 0)), ([150.0, 300.0], (15, 15))):
        hog = np.zeros((16, 16, 36))
        hog[cell] = block / np.linalg.norm(block)
        placed.append(frame(cluster + corner, [0, 1, 2, 0, 1], box, hog))
    frames = [random.frame(i) for i in range(n_random)] + placed
    return FeatureSet.from_frames(frames, (640, 480), 25.0)


@pytest.mark.parametrize("norm", ["l2", "hellinger"])
def test_spatial_words_tell_one_pattern_at_two_places_apart(norm):
    features = two_places()
    a, b = features.n_frames - 2, features.n_frames - 1
    small = {"n_fc": 16, "n_hog": 8, "norm": norm, "fc_place": 0.0, "hog_place": 0.0}
    for part, weight, columns in (
        ("fc_place", 0.3, slice(0, 16)),
        ("hog_place", 0.5, slice(16, 24)),
    ):
        bag = FrameDescriptor(kind="fc+hog", **small).fit(features).transform(features)
        placed_d = FrameDescriptor(kind="fc+hog", **{**small, part: weight}).fit(features)
        placed = placed_d.transform(features)
        # Without places the two frames' words are the same; with them they differ.
        np.testing.assert_allclose(bag[a, columns], bag[b, columns], atol=1e-12)
        assert np.linalg.norm(placed[a, columns] - placed[b, columns]) > 0.1
        np.testing.assert_allclose(np.linalg.norm(placed[:, columns], axis=1), 1.0)
        # Places are relative to the box: the descriptor does not depend on the frame's size.
        np.testing.assert_allclose(placed_d.transform(scaled(features, 2.0)), placed, atol=1e-9)
        restored = FrameDescriptor.from_arrays(placed_d.to_arrays())
        np.testing.assert_array_equal(restored.transform(features), placed)


def test_a_model_saved_before_spatial_words_loads_as_a_bag_of_words():
    features = random_features(n_frames=12, seed=4, empty=())
    small = {"n_fc": 8, "n_hog": 4, "fc_place": 0.0, "hog_place": 0.0}
    bag = FrameDescriptor(kind="fc+hog", **small).fit(features)
    arrays = bag.to_arrays()
    params = json.loads(str(arrays["params"]))
    for key in ("fc_place", "hog_place", "norm"):
        del params[key]
    arrays["params"] = np.array(json.dumps(params))
    old = FrameDescriptor.from_arrays(arrays)
    np.testing.assert_array_equal(old.transform(features), bag.transform(features))


def test_fc_class_tells_markers_with_the_same_neighbours_but_own_colours_apart():
    # Two clusters farther apart than R: a class-0 and a class-1 centre, each ringed by the
    # same four class-2 markers, so the two centres' neighbour histograms are the same.
    ring = np.array([[0, 0], [25, 0], [-25, 0], [0, 25], [0, -25]], np.float64)
    xy = np.concatenate([ring + [150, 100], ring + [150, 300]])
    classes = [0, 2, 2, 2, 2, 1, 2, 2, 2, 2]
    features = FeatureSet.from_frames(
        [frame(xy, classes, [100.0, 50.0, 150.0, 350.0])], (640, 480), 25.0
    )
    frames = np.array([0])
    plain, _ = FrameDescriptor(fc_place=0.0, fc_class=0.0)._fc_rows(features, frames)
    np.testing.assert_array_equal(plain[0], plain[5])
    coloured, _ = FrameDescriptor(fc_place=0.0, fc_class=0.3)._fc_rows(features, frames)
    assert coloured.shape[1] == FC_BINS + 3
    np.testing.assert_allclose(coloured[0, -3:], [0.3, 0, 0])
    np.testing.assert_allclose(coloured[5, -3:], [0, 0.3, 0])
    np.testing.assert_array_equal(coloured[:, :FC_BINS], plain)
