"""Frames kept in yuv420p and converted in the person's box: the same pixels and features."""

import cv2
import imageio_ffmpeg
import numpy as np
import pytest

from mirrorfit.describe import DescribeConfig, frame_features
from mirrorfit.describe.frame import cropped_frame_features
from mirrorfit.describe.yuv import VideoFrames, YuvFrame
from mirrorfit.rvm.kmeans import nearest


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """A 6-frame 160x120 H.264 clip of coloured gradients and squares."""
    path = tmp_path_factory.mktemp("yuv") / "clip.mp4"
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:120, 0:160]
    writer = imageio_ffmpeg.write_frames(str(path), (160, 120), fps=25, macro_block_size=1)
    writer.send(None)
    for i in range(6):
        frame = np.stack([x * 1.5, y * 2.0, (x + y + 20 * i) % 256], axis=2).astype(np.uint8)
        for _ in range(8):
            cx, cy = rng.integers(10, 150), rng.integers(10, 110)
            frame[cy - 5 : cy + 5, cx - 5 : cx + 5] = rng.integers(0, 256, 3)
        writer.send(np.ascontiguousarray(frame))
    writer.close()
    return path


def test_yuv_frames_match_ffmpegs_rgb_within_two_levels(video):
    rgb_frames = [
        np.frombuffer(raw, np.uint8).reshape(120, 160, 3)
        for raw in list(imageio_ffmpeg.read_frames(str(video)))[1:]
    ]
    frames = list(VideoFrames(video))
    assert len(frames) == len(rgb_frames) == 6
    for frame, reference in zip(frames, rgb_frames, strict=True):
        assert isinstance(frame, YuvFrame) and frame.shape == (120, 160, 3)
        whole, origin = frame.rgb()
        assert origin == (0, 0)
        diff = np.abs(whole.astype(int) - reference.astype(int))
        assert diff.max() <= 2 and diff.mean() < 0.7
        # A region (odd bounds widen to even ones) is that part of the whole conversion.
        part, (x0, y0) = frame.rgb(31, 17, 97, 88)
        assert (x0, y0) == (30, 16) and part.shape == (72, 68, 3)
        assert np.array_equal(part, whole[16:88, 30:98])


def test_features_of_the_box_crop_equal_the_whole_frames():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    mask = np.zeros((240, 320), np.uint8)
    cv2.ellipse(mask, (170, 120), (40, 90), 0, 0, 360, 255, -1)
    cv2.circle(mask, (250, 40), 6, 200, -1)  # a stray speck, values other than 255
    rgb[mask > 0] = (60, 200, 40)  # suit ground
    for cx, cy, colour in [(160, 80, (0, 200, 220)), (180, 150, (150, 0, 220))]:
        rgb[cy - 4 : cy + 4, cx - 4 : cx + 4] = colour
    config = DescribeConfig()
    whole = frame_features(rgb, np.where(mask > 127, 255, 0).astype(np.uint8), config)
    cropped = cropped_frame_features(rgb, mask, config)
    assert whole.has_person and cropped.has_person
    for name in ("box", "marker_xy", "marker_class", "marker_area", "hog", "contour_xy"):
        assert np.allclose(getattr(whole, name), getattr(cropped, name), atol=1e-3), name
    assert len(cropped.marker_xy) == 2


def test_nearest_by_argmin_agrees_with_a_full_sort():
    rng = np.random.default_rng(2)
    x, centres = rng.random((300, 7)), rng.random((40, 7))
    index, dist = nearest(x, centres, 5)
    d2 = ((x[:, None, :] - centres[None]) ** 2).sum(axis=2)
    order = np.argsort(d2, axis=1)[:, :5]
    assert np.array_equal(index, order)
    assert np.allclose(dist, np.take_along_axis(d2, order, axis=1))


def test_read_ahead_gives_the_same_frames_and_stops_when_closed(video):
    plain = [frame.data.copy() for frame in VideoFrames(video)]
    ahead = VideoFrames(video, read_ahead=2)
    assert ahead.size == (160, 120) and ahead.fps == pytest.approx(25)
    assert [frame.data.tobytes() for frame in ahead] == [d.tobytes() for d in plain]
    early = VideoFrames(video, read_ahead=1)
    next(iter(early))
    early.close()  # ffmpeg still has frames to give: its reading thread must end
    assert not early._ahead._thread.is_alive()


def test_read_ahead_reports_an_unreadable_video_at_first_use(tmp_path):
    from mirrorfit.errors import InputError

    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    frames = VideoFrames(bad, read_ahead=4)  # ffmpeg starts in the reading thread
    with pytest.raises(InputError, match="not a readable video"):
        _ = frames.size
    with pytest.raises(InputError, match="not a readable video"):
        next(iter(frames))
