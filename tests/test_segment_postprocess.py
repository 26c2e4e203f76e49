"""The segmentation's clean-up and edge snap (mirrorfit.segment.postprocess)."""

import cv2
import numpy as np
import pytest

from mirrorfit.errors import ConfigError
from mirrorfit.segment.config import SegmentConfig
from mirrorfit.segment.postprocess import clean, fill_holes, largest_component, snap_edges


def _by_components(labels: np.ndarray, max_hole: int) -> np.ndarray:
    """The reference: pixel components with their statistics (8-connected person, holes
    4-connected and off the border)."""
    count, comp, stats, _ = cv2.connectedComponentsWithStats(labels, connectivity=8)
    out = labels
    if count > 2:
        keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        out = (comp == keep).astype(np.uint8)
    count, comp, stats, _ = cv2.connectedComponentsWithStats(1 - out, connectivity=4)
    h, w = out.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    inner = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    small = inner & (stats[:, cv2.CC_STAT_AREA] <= max_hole)
    return np.where(small[comp], np.uint8(1), out)


@pytest.mark.parametrize("seed", range(6))
def test_clean_keeps_the_largest_person_and_fills_only_small_holes(seed):
    rng = np.random.default_rng(seed)
    labels = np.zeros((120, 90), np.uint8)
    cv2.ellipse(labels, (45, 60), (30, 50), 0, 0, 360, 1, -1)  # the person
    cv2.rectangle(labels, (2, 2), (12, 14), 1, -1)  # a smaller blob apart
    cv2.circle(labels, (45, 40), 9, 0, -1)  # a large hole
    cv2.circle(labels, (40, 80), 2, 0, -1)  # a small one
    specks = rng.random(labels.shape) < 0.01
    labels = np.where(specks, 1 - labels, labels).astype(np.uint8)
    for max_hole in (0, 20, 400):
        got = clean(labels.copy(), True, max_hole)
        assert np.array_equal(got, _by_components(labels, max_hole))
    assert np.array_equal(largest_component(labels), _by_components(labels, 0))
    filled = fill_holes(labels, 20)
    assert (filled >= labels).all() and filled[80, 40] == 1 and filled[40, 45] == 0


def test_edge_snap_puts_a_blurred_edge_where_half_the_pixel_is_person():
    # A vertical edge at x = 40.3 (person to the right), the image's values the pixels'
    # coverage mix of person (200) and background (60); the cut's labels are 2 px off.
    x = np.arange(80)
    coverage = np.clip(x + 0.5 - 40.3, 0, 1)
    gray = np.tile((60 + 140 * coverage).round().astype(np.uint8), (50, 1))
    truth = np.tile((coverage >= 0.5).astype(np.uint8), (50, 1))
    for offset in (-2, -1, 1, 2):
        cut = np.roll(truth, offset, axis=1)
        snapped = snap_edges(gray, cut, radius=2, window=3, min_contrast=10)
        assert np.array_equal(snapped[:, 5:-5], truth[:, 5:-5])
    # No contrast: the cut's labels stay.
    flat = np.full_like(gray, 90)
    cut = np.roll(truth, 2, axis=1)
    assert np.array_equal(snap_edges(flat, cut, 2, 3, 10), cut)


def test_no_full_resolution_cut_needs_the_edge_snap():
    SegmentConfig(band_px=(3, 0)).validate()
    with pytest.raises(ConfigError, match="edge snap"):
        SegmentConfig(band_px=(3, 0), edge_snap_px=0).validate()
    with pytest.raises(ConfigError, match="band_px"):
        SegmentConfig(band_px=(0, 2)).validate()
