"""Video and mask files: H.264 out (atomic, browser-playable), frames and masks back in."""

import imageio_ffmpeg
import numpy as np
import pytest

from mirrorfit.errors import InputError
from mirrorfit.io.masks import mask_name, read_mask, read_masks, write_mask
from mirrorfit.io.video import VideoWriter, read_frames

W, H = 160, 96


def moving_square(n: int) -> list[np.ndarray]:
    ramp = np.linspace(30, 220, W, dtype=np.float32)
    frames = []
    for i in range(n):
        frame = np.empty((H, W, 3), np.uint8)
        frame[...] = ramp[None, :, None].astype(np.uint8)
        frame[30:60, 10 + 8 * i : 40 + 8 * i] = (200, 40, 90)
        frames.append(frame)
    return frames


def test_written_video_reads_back_as_the_same_frames(tmp_path):
    frames = moving_square(8)
    path = tmp_path / "v.mp4"
    with VideoWriter(path, 25, (W, H)) as video:
        for frame in frames:
            video.write(frame)
    back = list(read_frames(path))
    assert len(back) == len(frames)
    for a, b in zip(frames, back, strict=True):
        assert b.shape == (H, W, 3)
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 4


def test_video_is_h264_yuv420p_with_the_index_up_front(tmp_path):
    path = tmp_path / "v.mp4"
    with VideoWriter(path, 25, (W, H)) as video:
        for frame in moving_square(3):
            video.write(frame)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    reader.close()
    assert meta["codec"] == "h264"
    assert meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == 25
    data = path.read_bytes()
    assert data.index(b"moov") < data.index(b"mdat")  # +faststart: streams in a browser


def test_failed_writing_leaves_no_file(tmp_path):
    path = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError):
        with VideoWriter(path, 25, (W, H)) as video:
            video.write(moving_square(1)[0])
            raise RuntimeError("renderer died")
    assert list(tmp_path.iterdir()) == []


def test_wrong_frames_are_refused(tmp_path):
    with pytest.raises(ValueError):
        VideoWriter(tmp_path / "v.mp4", 25, (W + 1, H))
    with VideoWriter(tmp_path / "v.mp4", 25, (W, H)) as video:
        with pytest.raises(ValueError):
            video.write(np.zeros((H, W), np.uint8))
        video.write(moving_square(1)[0])


def test_frames_from_an_image_folder_in_name_order(tmp_path):
    import cv2

    frames = moving_square(3)
    for i, frame in reversed(list(enumerate(frames))):
        cv2.imwrite(str(tmp_path / f"f{i:03d}.png"), frame[..., ::-1])
    back = list(read_frames(tmp_path))
    assert len(back) == 3
    for a, b in zip(frames, back, strict=True):
        np.testing.assert_array_equal(a, b)


def test_missing_or_broken_video_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no such"):
        list(read_frames(tmp_path / "nope.mp4"))
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(InputError, match="bad.mp4"):
        list(read_frames(bad))


def test_masks_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(0)
    masks = {i: (rng.random((H, W)) > 0.5) for i in (0, 3, 17)}
    for i, mask in masks.items():
        write_mask(tmp_path, i, mask)
    assert sorted(p.name for p in tmp_path.iterdir()) == [mask_name(i) for i in (0, 3, 17)]
    back = read_masks(tmp_path)
    assert sorted(back) == [0, 3, 17]
    for i, mask in masks.items():
        assert back[i].dtype == np.uint8
        np.testing.assert_array_equal(back[i], np.where(mask, 255, 0))


def test_mask_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match="no masks"):
        read_masks(tmp_path)
    (tmp_path / "000001.png").write_bytes(b"junk")
    with pytest.raises(InputError, match="000001.png"):
        read_mask(tmp_path / "000001.png")
