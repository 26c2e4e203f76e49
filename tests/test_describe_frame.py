"""frame_features on drawn masks: what counts as the person, its box and its contour."""

import numpy as np

from mirrorfit.describe import DescribeConfig, frame_features


def frame_and_mask():
    rgb = np.full((480, 640, 3), 100, np.uint8)
    mask = np.zeros((480, 640), np.uint8)
    mask[100:400, 200:300] = 255  # body: 30000 px
    mask[250:280, 320:345] = 255  # a hand cut off from it: 750 px, 2.5 %
    mask[20:26, 600:606] = 255  # a speck of segmentation noise: 36 px
    return rgb, mask


def test_box_takes_in_a_detached_hand_but_not_a_speck():
    rgb, mask = frame_and_mask()
    features = frame_features(rgb, mask)
    assert features.has_person
    assert features.box.tolist() == [200, 100, 145, 300]


def test_contour_samples_run_evenly_along_the_largest_component():
    rgb, mask = frame_and_mask()
    contour = frame_features(rgb, mask).contour_xy
    assert contour.shape == (100, 2)
    assert (contour[:, 0] >= 200).all() and (contour[:, 0] <= 299).all()
    step = np.linalg.norm(np.diff(np.vstack([contour, contour[:1]]), axis=0), axis=1)
    spacing = 2 * (99 + 299) / 100  # the perimeter / 100
    assert abs(np.median(step) - spacing) < 1e-3
    assert (step > spacing / np.sqrt(2) - 1e-3).all()  # a chord across a corner at the least


def test_a_tiny_or_empty_mask_is_no_person():
    rgb, mask = frame_and_mask()
    config = DescribeConfig()
    small = np.zeros_like(mask)
    small[10:16, 10:16] = 255  # 36 px, below 0.1 % of the frame
    for m in (np.zeros_like(mask), small):
        features = frame_features(rgb, m, config)
        assert not features.has_person
        assert (features.box == 0).all() and features.hog.shape == (16, 16, 36)
        assert len(features.marker_xy) == 0 and len(features.contour_xy) == 0
