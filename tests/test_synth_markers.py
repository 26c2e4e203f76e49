"""At the paper's 1440x1080 a frontal subject shows many markers, each big enough to detect.

Counted the way a marker detector would: marker-coloured connected components in the decoded
video frame (after H.264), inside the person's mask.
"""

import json

import cv2
import numpy as np
import pytest

from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.masks import read_masks
from mirrorfit.io.video import read_frames
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.model import Motion
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig


def standing(n_frames: int = 3) -> Motion:
    """Facing the camera, arms lowered 40 degrees from a T."""
    skeleton = builtin_skeleton()
    values = np.zeros((n_frames, skeleton.n_channels))
    start = skeleton.channel_start()
    values[:, 1] = 95.0
    values[:, start[skeleton.index("LeftArm")]] = -40.0  # Z rotation
    values[:, start[skeleton.index("RightArm")]] = 40.0
    return Motion(skeleton, values, 1 / 30)


def marker_components(rgb: np.ndarray, region: np.ndarray) -> list[tuple[int, int]]:
    """(width, height) of each cyan, purple or red blob inside `region`."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL).astype(int)
    hue = hsv[..., 0] * 360 / 256
    coloured = (hsv[..., 1] > 100) & (hsv[..., 2] > 40) & region
    blobs = []
    for centre in (180, 270, 0):
        near = np.abs(((hue - centre) + 180) % 360 - 180) < 30
        layer = (coloured & near).astype(np.uint8)
        n, _, stats, _ = cv2.connectedComponentsWithStats(layer, connectivity=8)
        blobs += [(int(s[cv2.CC_STAT_WIDTH]), int(s[cv2.CC_STAT_HEIGHT])) for s in stats[1:]]
    return blobs


@pytest.mark.parametrize("background", ["dynamic"])
def test_frontal_frame_shows_sixty_markers_ten_pixels_across(tmp_path, background):
    bvh = tmp_path / "stand.bvh"
    write_bvh(bvh, standing())
    out = tmp_path / "clip"
    stage.run(bvh, out, SynthConfig(background=background))
    assert json.loads((out / "meta.json").read_text())["size"] == [1440, 1080]
    frame = list(read_frames(out / "video.mp4"))[1]
    mask = read_masks(out / "masks")[1]
    ys, _ = np.nonzero(mask)
    assert 0.75 < (ys.max() - ys.min() + 1) / 1080 <= 0.85  # framed at up to 82% of the height
    blobs = marker_components(frame, mask == 255)
    big = [b for b in blobs if min(b) >= 10]
    assert len(big) >= 60, (len(big), len(blobs))
    cv2.imwrite(str(tmp_path / "frame.png"), frame[..., ::-1])
