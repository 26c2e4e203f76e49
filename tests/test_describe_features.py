"""features.npz: round trip, ragged access, and refusal of wrong or inconsistent files."""

import numpy as np
import pytest

from mirrorfit.errors import InputError
from mirrorfit.io.features import (
    FeatureSet,
    FrameFeatures,
    read_features,
    write_features,
)


def _frame(rng, n_markers, n_contour, skin=True):
    return FrameFeatures(
        has_person=True,
        box=rng.uniform(0, 100, 4).astype(np.float32),
        marker_xy=rng.uniform(0, 100, (n_markers, 2)).astype(np.float32),
        marker_class=rng.integers(0, 3, n_markers).astype(np.int8),
        marker_area=rng.uniform(10, 50, n_markers).astype(np.float32),
        hog=rng.uniform(0, 1, (16, 16, 36)).astype(np.float32),
        contour_xy=rng.uniform(0, 100, (n_contour, 2)).astype(np.float32),
        skin_xy=rng.uniform(0, 100, (2, 2)).astype(np.float32) if skin else None,
        skin_area=rng.uniform(0, 100, 2).astype(np.float32) if skin else None,
    )


def _set(skin=True):
    rng = np.random.default_rng(0)
    frames = [
        _frame(rng, 5, 100, skin),
        FrameFeatures.empty(with_skin=skin),
        _frame(rng, 0, 7, skin),
    ]
    return FeatureSet.from_frames(frames, (640, 480), 25.0, {"hog": {"grid": 16}})


@pytest.mark.parametrize("skin", [True, False])
def test_round_trip_keeps_every_array_and_the_ragged_frames(tmp_path, skin):
    features = _set(skin)
    path = write_features(tmp_path / "features.npz", features)
    back = read_features(path)
    assert back.n_frames == 3 and back.frame_size == (640, 480) and back.fps == 25.0
    assert back.config == {"hog": {"grid": 16}}
    for name, value in features.to_arrays().items():
        if name not in ("format", "mirrorfit_version", "config"):
            np.testing.assert_array_equal(back.to_arrays()[name], value, err_msg=name)
    assert back.has_person.tolist() == [True, False, True]
    xy, cls, area = back.markers(0)
    assert xy.shape == (5, 2) and cls.shape == (5,) and area.shape == (5,)
    assert back.markers(1)[0].shape == (0, 2) and back.contour(2).shape == (7, 2)
    assert (back.skin(0) is not None) == skin
    sub = back.subset(np.array([2, 0]))
    np.testing.assert_array_equal(sub.contour(1), back.contour(0))


def test_same_features_give_the_same_bytes(tmp_path):
    a = write_features(tmp_path / "a.npz", _set()).read_bytes()
    b = write_features(tmp_path / "b.npz", _set()).read_bytes()
    assert a == b


def test_wrong_format_newer_version_and_bad_offsets_are_refused(tmp_path):
    other = tmp_path / "other.npz"
    np.savez(other, format=np.array("mirrorfit.cloth"), format_version=np.array(1))
    with pytest.raises(InputError, match="not a features file"):
        read_features(other)

    arrays = _set().to_arrays()
    arrays["format_version"] = np.array(99)
    newer = tmp_path / "newer.npz"
    np.savez(newer, **arrays)
    with pytest.raises(InputError, match="newer"):
        read_features(newer)

    arrays = _set().to_arrays()
    arrays["marker_offsets"] = arrays["marker_offsets"][::-1].copy()
    broken = tmp_path / "broken.npz"
    np.savez(broken, **arrays)
    with pytest.raises(InputError, match="marker_offsets"):
        read_features(broken)

    with pytest.raises(InputError, match="no such"):
        read_features(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(InputError, match="readable"):
        read_features(tmp_path / "junk.npz")


def test_the_streaming_writer_writes_what_the_in_memory_set_holds(tmp_path):
    from mirrorfit.io.features import FeatureWriter

    rng = np.random.default_rng(3)
    frames = [_frame(rng, int(rng.integers(0, 9)), 100) for _ in range(7)]
    frames[2] = FrameFeatures.empty(with_skin=True)
    write_features(tmp_path / "a.npz", FeatureSet.from_frames(frames, (64, 48), 30.0, {"k": 1}))
    with FeatureWriter(tmp_path / "b.npz", with_skin=True) as writer:
        for frame in frames:
            writer.add(frame)
        writer.write((64, 48), 30.0, {"k": 1})
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = read_features(tmp_path / "b.npz")
    np.testing.assert_array_equal(back.hog[5], frames[5].hog)
