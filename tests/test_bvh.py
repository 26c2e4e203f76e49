import time

import numpy as np
import pytest

from mirrorfit.errors import InputError
from mirrorfit.io.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion

# Unusual but valid: rotation-first root with a Y X Z order, a 3-channel joint,
# a 2-channel joint, a joint with no channels and End Sites, braces on the header line.
SMALL = """HIERARCHY
ROOT Pelvis
{
\tOFFSET 1 2 3
\tCHANNELS 6 Yrotation Xrotation Zrotation Xposition Yposition Zposition
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
\tJOINT Leg {
\t\tOFFSET 5 -2.5 0
\t\tCHANNELS 2 Xrotation Zrotation
\t\tJOINT Knee
\t\t{
\t\t\tOFFSET 0 -40 0
\t\t\tCHANNELS 0
\t\t\tEnd Site {
\t\t\t\tOFFSET 0 -40 1e1
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
10 20 30 1.5 95 -2 1 2 3 4 5
-10 -20 -30 2.5 96 -3 -1 -2 -3 -4 -5
"""


def test_parses_channel_orders_end_sites_and_layout():
    motion = parse_bvh(SMALL)
    sk = motion.skeleton
    assert sk.names == ["Pelvis", "Spine", "Leg", "Knee"]
    assert sk.parents.tolist() == [-1, 0, 0, 2]
    assert sk.channels[0] == (
        "Yrotation",
        "Xrotation",
        "Zrotation",
        "Xposition",
        "Yposition",
        "Zposition",
    )
    assert sk.rotation_order(0) == "YXZ"
    assert sk.channels[2] == ("Xrotation", "Zrotation")
    assert sk.channels[3] == ()
    np.testing.assert_array_equal(sk.offsets[2], [5, -2.5, 0])
    np.testing.assert_array_equal(sk.end_sites[1], [0, 5, 0])
    np.testing.assert_array_equal(sk.end_sites[3], [0, -40, 10])
    assert motion.values.shape == (2, 11)
    np.testing.assert_array_equal(motion.values[1, :6], [-10, -20, -30, 2.5, 96, -3])
    assert motion.frame_time == pytest.approx(0.04)
    # Position channels placed the root even though they follow the rotations.
    pos, _ = forward_kinematics(sk, motion.values)
    np.testing.assert_allclose(pos[0, 0], [1.5, 95, -2])


def test_crlf_tabs_blank_lines_and_spaced_frame_time_parse_the_same():
    messy = (
        "\n\n"
        + SMALL.replace("\t", "  ")
        .replace("Frame Time: 0.04", "Frame Time:\t\t0.04")
        .replace("Frames: 2", "Frames:\t2\n\n")
        .replace("\n-10", "\n\n   \n-10")
        .replace(" 4 5\n", "\t4\t5   \n")
    ).replace("\n", "\r\n")
    a, b = parse_bvh(SMALL), parse_bvh(messy)
    assert b.skeleton.names == a.skeleton.names
    np.testing.assert_array_equal(b.values, a.values)
    assert b.frame_time == a.frame_time


def test_three_channel_root_and_zero_frames():
    text = SMALL.replace(
        "CHANNELS 6 Yrotation Xrotation Zrotation Xposition Yposition Zposition",
        "CHANNELS 3 Zrotation Yrotation Xrotation",
    )
    text = text[: text.index("Frames:")] + "Frames: 0\nFrame Time: 0.0333333\n"
    motion = parse_bvh(text)
    assert motion.skeleton.channels[0] == ("Zrotation", "Yrotation", "Xrotation")
    assert motion.values.shape == (0, 8)
    again = parse_bvh(format_bvh(motion))
    assert again.n_frames == 0 and again.skeleton.channels == motion.skeleton.channels


def test_write_format_tabs_lf_frame_time_and_round_trip(tmp_path):
    motion = parse_bvh(SMALL)
    path = tmp_path / "out" / "small.bvh"
    write_bvh(path, motion)
    raw = path.read_bytes()
    assert b"\r" not in raw
    text = raw.decode()
    assert "\tJOINT Spine\n" in text and "\t\t\tOFFSET 0 5 0\n" in text
    assert "Frame Time:\t0.04000000\n" in text
    again = read_bvh(path)
    assert again.skeleton.names == motion.skeleton.names
    assert again.skeleton.channels == motion.skeleton.channels
    np.testing.assert_array_equal(again.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_allclose(again.skeleton.offsets, motion.skeleton.offsets, atol=1e-6)
    assert again.skeleton.end_sites.keys() == motion.skeleton.end_sites.keys()
    np.testing.assert_allclose(again.values, motion.values, atol=1e-6)
    assert list(tmp_path.joinpath("out").iterdir()) == [path]  # no temp file left


def test_random_values_round_trip_to_1e_4():
    rng = np.random.default_rng(3)
    skeleton = builtin_skeleton()
    values = rng.uniform(-180, 180, (7, skeleton.n_channels)) * rng.choice([1e-7, 1, 1e3], (7, 1))
    motion = Motion(skeleton, values, 1 / 25)
    again = parse_bvh(format_bvh(motion))
    np.testing.assert_allclose(again.values, values, atol=1e-4, rtol=0)
    assert again.frame_time == pytest.approx(1 / 25, abs=1e-8)


def test_every_bandai_clip_round_trips(mocap_dir):
    files = sorted(mocap_dir.glob("*.bvh"))
    for path in files:
        motion = read_bvh(path)
        assert motion.skeleton.n_joints == 22 and motion.n_frames > 0, path.name
        again = parse_bvh(format_bvh(motion), path.name)
        assert again.skeleton.names == motion.skeleton.names, path.name
        assert again.skeleton.channels == motion.skeleton.channels, path.name
        np.testing.assert_array_equal(again.skeleton.parents, motion.skeleton.parents)
        np.testing.assert_allclose(again.skeleton.offsets, motion.skeleton.offsets, atol=1e-4)
        np.testing.assert_allclose(again.values, motion.values, atol=1e-4, err_msg=path.name)
        assert again.frame_time == pytest.approx(motion.frame_time, abs=1e-8)


def test_long_clip_parses_quickly():
    skeleton = builtin_skeleton()
    values = np.random.default_rng(0).uniform(-180, 180, (2000, skeleton.n_channels))
    text = format_bvh(Motion(skeleton, values, 1 / 30))
    start = time.perf_counter()
    motion = parse_bvh(text)
    assert time.perf_counter() - start < 0.5
    assert motion.n_frames == 2000


def _lines(text: str) -> list[str]:
    return text.split("\n")


def _replace_line(number: int, new: str) -> str:
    lines = _lines(SMALL)
    lines[number - 1] = new
    return "\n".join(lines)


def _line_of(fragment: str) -> int:
    return next(i + 1 for i, line in enumerate(_lines(SMALL)) if fragment in line)


MALFORMED = [
    # (description, text, line, words in the message)
    ("unknown keyword", _replace_line(4, "\tOFSET 1 2 3"), 4, "unknown keyword 'OFSET'"),
    ("missing HIERARCHY", "\n" + SMALL.replace("HIERARCHY\n", ""), 2, "HIERARCHY"),
    ("missing MOTION", SMALL[: SMALL.index("MOTION")], 27, "missing MOTION"),
    (
        "unclosed brace",
        SMALL.replace("\t\t}\n\t}\n}\nMOTION", "\t\t}\n\t}\nMOTION"),
        _line_of("MOTION") - 1,
        "unbalanced braces",
    ),
    ("extra brace", SMALL.replace("}\nMOTION", "}\n}\nMOTION"), _line_of("MOTION"), "unbalanced"),
    ("no brace after JOINT", _replace_line(7, "\t\tOFFSET 0 10 0"), 7, "expected '{'"),
    (
        "CHANNELS count",
        _replace_line(9, "\t\tCHANNELS 3 Yrotation Xrotation"),
        9,
        "says 3 but names 2",
    ),
    (
        "unknown channel",
        _replace_line(9, "\t\tCHANNELS 3 Yrotation Xrotation Wrotation"),
        9,
        "unknown channel 'Wrotation'",
    ),
    ("OFFSET with 2 numbers", _replace_line(8, "\t\tOFFSET 0 10"), 8, "OFFSET needs 3 numbers"),
    ("OFFSET not a number", _replace_line(8, "\t\tOFFSET 0 ten 0"), 8, "'ten' is not a number"),
    ("End Site without OFFSET", _replace_line(12, ""), 13, "End Site has no OFFSET"),
    (
        "motion line too short",
        SMALL.replace(" 4 5\n", " 4\n"),
        _line_of("1.5 95"),
        "too few values",
    ),
    (
        "motion line too long",
        SMALL.replace("-4 -5\n", "-4 -5 6\n"),
        _line_of("2.5 96"),
        "too many values",
    ),
    ("motion non-number", SMALL.replace("2.5 96", "2.5 x96"), _line_of("2.5 96"), "'x96'"),
    ("motion nan", SMALL.replace("2.5 96", "2.5 nan"), _line_of("2.5 96"), "finite"),
    ("Frames too many", SMALL.replace("Frames: 2", "Frames: 3"), _line_of("Frames"), "says 3"),
    ("Frames too few", SMALL.replace("Frames: 2", "Frames: 1"), _line_of("Frames"), "says 1"),
    ("Frames not a number", SMALL.replace("Frames: 2", "Frames: two"), _line_of("Frames"), "two"),
    ("missing Frame Time", SMALL.replace("Frame Time: 0.04\n", ""), _line_of("Frame Time"), "Time"),
    ("zero Frame Time", SMALL.replace("Time: 0.04", "Time: 0"), _line_of("Frame Time"), "positive"),
    ("duplicate joint", SMALL.replace("JOINT Knee", "JOINT Spine"), 18, "duplicate joint name"),
]


@pytest.mark.parametrize(
    "text, line, words", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_malformed_input_names_file_and_line(text, line, words):
    with pytest.raises(InputError) as caught:
        parse_bvh(text, "clip.bvh")
    message = str(caught.value)
    assert caught.value.line == line, message
    assert message.startswith(f"clip.bvh, line {line}: "), message
    assert words in message


def test_empty_file_missing_file_and_non_utf8(tmp_path):
    empty = tmp_path / "empty.bvh"
    empty.write_text(" \n\n")
    with pytest.raises(InputError, match="empty"):
        read_bvh(empty)
    with pytest.raises(InputError, match="no such file"):
        read_bvh(tmp_path / "missing.bvh")
    latin = tmp_path / "latin.bvh"
    latin.write_bytes(SMALL.replace("JOINT Knee", "JOINT Kn\xe9e").encode("latin-1"))
    with pytest.raises(InputError, match=r"latin\.bvh, line 18: .*UTF-8"):
        read_bvh(latin)
