"""Marker detection on drawn images with known squares: positions, classes, light changes."""

import colorsys

import numpy as np
import pytest

from mirrorfit.markers import MarkerConfig, detect_markers, hue_class_lut

HUES = {0: 180.0, 1: 270.0, 2: 0.0}  # class -> hue in degrees
GROUND = 90.0


def rgb_of(hue_deg, saturation=0.8, value=0.9):
    return np.array(colorsys.hsv_to_rgb(hue_deg / 360.0, saturation, value)) * 255.0


def suit_image(brightness=1.0, gradient=0.0, seed=0, side=12):
    """A green 'person' of squares at known places; returns image, mask, centres, classes.

    brightness scales every pixel (flicker); gradient darkens towards the bottom (shading).
    """
    rng = np.random.default_rng(seed)
    height, width = 400, 300
    image = np.zeros((height, width, 3)) + [90.0, 90.0, 100.0]  # grey room
    mask = np.zeros((height, width), np.uint8)
    mask[20:380, 40:260] = 255
    image[mask > 0] = rgb_of(GROUND)
    centres, classes = [], []
    for row in range(8):
        for col in range(6):
            x0, y0 = 52 + col * 34, 32 + row * 43
            cls = int(rng.integers(0, 3))
            image[y0 : y0 + side, x0 : x0 + side] = rgb_of(HUES[cls])
            centres.append((x0 + (side - 1) / 2, y0 + (side - 1) / 2))
            classes.append(cls)
    # a skin-coloured patch (hue ~18 degrees, saturation ~0.42) on the person: not a marker
    image[352:376, 60:120] = rgb_of(18.0, 0.42, 0.85)
    # a red square in the room, outside the mask: not the person's
    image[100:112, 10:22] = rgb_of(0.0)
    shade = 1.0 - gradient * np.linspace(0, 1, height)[:, None, None]
    image = image * brightness * shade + rng.normal(0, 2.0, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8), mask, np.array(centres), np.array(classes)


def match(found_xy, centres):
    distance = np.linalg.norm(found_xy[:, None] - centres[None], axis=2)
    return distance.argmin(axis=1), distance.min(axis=1)


@pytest.mark.parametrize(
    "brightness, gradient", [(1.0, 0.0), (0.45, 0.0), (1.1, 0.0), (1.0, 0.6), (0.6, 0.5)]
)
def test_every_square_is_found_once_in_place_with_its_class(brightness, gradient):
    image, mask, centres, classes = suit_image(brightness, gradient)
    markers = detect_markers(image, mask, MarkerConfig())
    assert len(markers) == len(centres)
    nearest, distance = match(markers.xy, centres)
    assert sorted(nearest.tolist()) == list(range(len(centres)))  # each square once
    assert distance.max() < 0.3
    assert (markers.hue_class == classes[nearest]).all()
    assert np.allclose(markers.area, 144, atol=4)


def test_downsampled_detection_finds_the_same_squares_in_frame_pixels():
    image, mask, centres, classes = suit_image(0.7, 0.3)
    config = MarkerConfig(downsample=2, downsample_above_px=0)
    markers = detect_markers(image, mask, config)
    assert len(markers) == len(centres)
    nearest, distance = match(markers.xy, centres)
    assert distance.max() < 0.6 and (markers.hue_class == classes[nearest]).all()
    assert np.allclose(markers.area, 144, atol=25)  # squares straddle 2x2 blocks


def test_crop_offset_gives_frame_coordinates():
    image, mask, centres, classes = suit_image()
    x0, y0 = 40, 20
    crop = detect_markers(image[y0:, x0:], mask[y0:, x0:], MarkerConfig(), offset=(x0, y0))
    full = detect_markers(image, mask, MarkerConfig())
    order_crop, order_full = np.lexsort(crop.xy.T), np.lexsort(full.xy.T)
    np.testing.assert_allclose(crop.xy[order_crop], full.xy[order_full], atol=1e-4)


def test_size_filter_drops_specks_and_blobs_larger_than_a_square():
    image, mask, _, _ = suit_image(side=2)  # 4-pixel specks
    assert len(detect_markers(image, mask, MarkerConfig())) == 0
    image, mask, _, _ = suit_image()
    image[150:250, 60:240] = rgb_of(HUES[1])  # a purple patch a tenth of the person
    found = detect_markers(image, mask, MarkerConfig(max_area_fraction=0.05))
    assert (found.area < 1000).all()
    assert len(found) < 48


def test_hue_table_picks_the_nearest_suit_hue():
    lut = hue_class_lut(MarkerConfig())
    at = lambda deg: int(lut[int(deg / 360 * 256) % 256])  # noqa: E731
    assert at(90) == 0 and at(120) == 0  # ground
    assert at(180) == 1 and at(160) == 1 and at(265) == 2 and at(359) == 3 and at(10) == 3
    assert at(45) == 0  # halfway between red and the ground: neither
