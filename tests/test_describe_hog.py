"""HOG block histograms: layout, normalisation, orientation bins and soft voting."""

import numpy as np
import pytest

from mirrorfit.describe import HogConfig, hog_histograms
from mirrorfit.errors import ConfigError

SIZE = HogConfig().size_px


def ramp(angle_deg, size=SIZE):
    """An image whose gradient points at `angle_deg` (atan2(gy, gx), y down) everywhere."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    a = np.radians(angle_deg)
    return (100 + 0.3 * (x * np.cos(a) + y * np.sin(a))).astype(np.float32)


def bin_of(angle_deg):
    return int(((angle_deg + 180) % 360) // 10)


def test_shape_and_each_textured_block_has_unit_norm_flat_blocks_zero():
    rng = np.random.default_rng(0)
    image = rng.uniform(0, 255, (300, 200)).astype(np.uint8)
    image[:150] = 77  # flat top half
    hist = hog_histograms(image, HogConfig())
    assert hist.shape == (16, 16, 36) and hist.dtype == np.float32
    norms = np.linalg.norm(hist, axis=2)
    assert np.allclose(norms[10:], 1.0, atol=1e-3)  # textured blocks
    assert norms[:7].max() < 1e-3  # flat blocks away from the step stay empty
    assert (hist >= 0).all()


@pytest.mark.parametrize("angle", [-175.0, -95.0, 5.0, 45.0, 135.0, 175.0])
def test_a_ramp_votes_into_the_bin_of_its_gradient_direction(angle):
    hist = hog_histograms(ramp(angle), HogConfig())
    inner = hist[2:-2, 2:-2].sum(axis=(0, 1))  # away from the resampled border
    assert int(inner.argmax()) == bin_of(angle)
    assert inner[bin_of(angle)] > 0.99 * inner.sum()  # at a bin centre all goes into one bin


def test_votes_are_shared_linearly_between_the_two_nearest_bins():
    # 37.5 degrees: a quarter of the way from bin centre 35 to 45 (bins 21 and 22).
    inner = hog_histograms(ramp(37.5), HogConfig())[2:-2, 2:-2].sum(axis=(0, 1))
    share = inner[22] / (inner[21] + inner[22])
    assert share == pytest.approx(0.25, abs=0.02)
    # across the wrap at +-180 degrees: bins 35 and 0 share equally
    inner = hog_histograms(ramp(180.0), HogConfig())[2:-2, 2:-2].sum(axis=(0, 1))
    assert inner[0] == pytest.approx(inner[35], rel=0.02)
    assert inner[0] + inner[35] > 0.99 * inner.sum()


def test_rotating_the_image_a_quarter_turn_shifts_the_bins_by_nine():
    rng = np.random.default_rng(1)
    image = rng.uniform(0, 255, (SIZE, SIZE)).astype(np.float32)
    hist = hog_histograms(image, HogConfig()).sum(axis=(0, 1))
    # np.rot90 (counter-clockwise on screen) maps a gradient at theta to theta - 90 degrees
    rotated = hog_histograms(np.ascontiguousarray(np.rot90(image)), HogConfig()).sum(axis=(0, 1))
    np.testing.assert_allclose(rotated, np.roll(hist, -9), rtol=1e-3, atol=1e-3)
    assert not np.allclose(rotated, hist, rtol=1e-2)


def test_box_size_does_not_change_the_descriptor_much():
    rng = np.random.default_rng(2)
    small = rng.uniform(0, 255, (48, 48)).astype(np.uint8)
    import cv2

    small = cv2.resize(small, (SIZE, SIZE), interpolation=cv2.INTER_CUBIC)
    big = cv2.resize(small, (3 * SIZE, 3 * SIZE), interpolation=cv2.INTER_CUBIC)
    a, b = hog_histograms(small, HogConfig()), hog_histograms(big, HogConfig())
    cosine = (a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum())
    assert cosine > 0.9


def test_the_layout_is_fixed_by_the_features_file():
    with pytest.raises(ConfigError, match="16"):
        HogConfig(grid=8).validate()
    with pytest.raises(ConfigError, match="multiple"):
        HogConfig(size_px=100).validate()
