"""The histogram Bayes skin classifier and the skin blobs it finds inside a person's mask."""

import cv2
import numpy as np
import pytest

from mirrorfit.describe import SkinClassifier, SkinConfig, detect_skin_blobs, sample_skin_pixels

SKIN = np.array([215, 150, 120])
SUIT = np.array([[160, 230, 45], [45, 215, 230], [140, 45, 230], [230, 45, 45]])  # ground, markers


def colours(rng, centre, n, spread=12):
    return np.clip(rng.normal(centre, spread, (n, 3)), 0, 255).astype(np.uint8)


def training_set(rng, n=20000):
    skin = colours(rng, SKIN * rng.uniform(0.5, 1.1, (n, 1)), n)  # under light and shade
    suit = SUIT[rng.integers(0, 4, n)] * rng.uniform(0.4, 1.1, (n, 1))
    other = np.concatenate([colours(rng, suit, n), rng.integers(0, 256, (n, 3)).astype(np.uint8)])
    rgb = np.concatenate([skin, other])
    return rgb, np.arange(len(rgb)) < n


def scene(rng):
    """A suit-green person with a head and two hands of skin; skin-like wood in the room."""
    image = np.zeros((240, 200, 3), np.uint8) + np.array([110, 120, 125], np.uint8)  # wall
    image[100:200, 5:30] = [120, 95, 70]  # a wooden shelf, away from the person
    mask = np.zeros((240, 200), np.uint8)
    cv2.rectangle(mask, (60, 40), (140, 230), 255, -1)
    image[mask > 0] = SUIT[0]
    truth = np.zeros_like(mask)
    cv2.circle(truth, (100, 25), 14, 255, -1)  # head, partly outside the (tight) mask
    cv2.circle(truth, (66, 150), 7, 255, -1)
    cv2.circle(truth, (134, 150), 7, 255, -1)
    mask |= truth
    image[truth > 0] = SKIN
    noisy = image + rng.normal(0, 2, image.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8), mask, truth


def test_learns_skin_from_labelled_pixels_and_tells_it_apart():
    rng = np.random.default_rng(0)
    rgb, is_skin = training_set(rng)
    model = SkinClassifier(bins=32).fit(rgb, is_skin)
    test_rgb, test_skin = training_set(np.random.default_rng(1))
    predicted = model.predict(test_rgb)
    assert (predicted == test_skin).mean() > 0.95
    ratio = model.predict_log_ratio(test_rgb)
    assert ratio.shape == (len(test_rgb),) and np.isfinite(ratio).all()
    assert model.predict_log_ratio(test_rgb.reshape(300, 200, 3)).shape == (300, 200)
    # a prior of skin being rare raises the bar by its log odds
    rare = SkinClassifier(bins=32, prior=0.1).fit(rgb, is_skin)
    np.testing.assert_allclose(
        rare.predict_log_ratio(test_rgb), ratio + np.log(0.1 / 0.9), atol=1e-5
    )


def test_arrays_round_trip_gives_the_same_predictions():
    rng = np.random.default_rng(2)
    rgb, is_skin = training_set(rng)
    model = SkinClassifier(bins=16, threshold=0.5, prior=0.3).fit(rgb, is_skin)
    arrays = model.to_arrays()
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    back = SkinClassifier.from_arrays(arrays)
    assert (back.bins, back.threshold, back.prior) == (16, 0.5, 0.3)
    np.testing.assert_array_equal(back.predict_log_ratio(rgb), model.predict_log_ratio(rgb))
    prefixed = SkinClassifier.from_arrays({f"skin_{k}": v for k, v in arrays.items()})
    np.testing.assert_array_equal(prefixed.predict(rgb), model.predict(rgb))
    with pytest.raises(ValueError, match="lack"):
        SkinClassifier.from_arrays({"bins": arrays["bins"]})


def test_unfitted_and_bad_hyperparameters_are_refused():
    with pytest.raises(RuntimeError, match="not fitted"):
        SkinClassifier().predict_log_ratio(np.zeros((2, 3), np.uint8))
    rgb = np.zeros((4, 3), np.uint8)
    with pytest.raises(ValueError, match="divide"):
        SkinClassifier(bins=30).fit(rgb, np.array([1, 0, 1, 0], bool))
    with pytest.raises(ValueError, match="both"):
        SkinClassifier().fit(rgb, np.ones(4, bool))


def test_blobs_are_the_head_and_hands_inside_the_dilated_mask():
    rng = np.random.default_rng(3)
    image, mask, truth = scene(rng)
    rgb, is_skin = training_set(rng)
    model = SkinClassifier().fit(rgb, is_skin)
    tight = mask.copy()
    tight[:20] = 0  # the head's top is outside the mask: the dilation takes it in
    xy, area = detect_skin_blobs(image, tight, model, SkinConfig(dilate_fraction=0.05))
    assert len(xy) == 3
    order = np.argsort(xy[:, 0])
    np.testing.assert_allclose(xy[order], [[66, 150], [100, 25], [134, 150]], atol=1.5)
    assert area[0] == pytest.approx(np.pi * 14**2, rel=0.15)  # largest first: the head
    assert model.predict(image[150, 10][None])[0]  # the shelf looks like skin, but it is
    # outside the person's (dilated) mask
    # scaled to a working height, the answer is in frame pixels all the same
    big = cv2.resize(image, None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST)
    big_mask = cv2.resize(tight, None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST)
    xy3, area3 = detect_skin_blobs(big, big_mask, model, SkinConfig(dilate_fraction=0.05))
    np.testing.assert_allclose(np.sort(xy3[:, 0]), np.sort(xy[:, 0]) * 3 + 1, atol=4)
    assert area3[0] == pytest.approx(9 * area[0], rel=0.15)


def test_a_skin_like_room_around_the_person_gives_no_blobs_of_its_own():
    rng = np.random.default_rng(5)
    image, mask, truth = scene(rng)
    image[mask == 0] = [150, 105, 85]  # a wall of the skin's own colour all round
    rgb, is_skin = training_set(rng)
    model = SkinClassifier().fit(rgb, is_skin)
    xy, area = detect_skin_blobs(image, mask, model, SkinConfig(dilate_fraction=0.05))
    # the dilated ring is all 'skin' and joins head and hands to the wall; their parts
    # inside the mask are found all the same, and the ring itself is no blob
    assert len(xy) == 3
    order = np.argsort(xy[:, 0])
    np.testing.assert_allclose(xy[order], [[66, 150], [100, 25], [134, 150]], atol=3)


def test_sampled_pixels_are_half_skin_with_the_right_labels():
    rng = np.random.default_rng(4)
    image, mask, truth = scene(rng)
    rgb, is_skin = sample_skin_pixels(image, truth, mask, rng, 600)
    assert len(rgb) == 600 and is_skin.sum() == 300
    skin_like = np.abs(rgb.astype(int) - SKIN).max(axis=1) < 12
    assert (skin_like == is_skin).mean() > 0.97
