"""Biovision BVH files: parse into a Motion, format a Motion back to text.

The hierarchy is parsed line by line (it is short); the motion block is converted
to numbers in one numpy call and only then checked line by line.
"""

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit.errors import InputError
from mirrorfit.io.atomic import atomic_file
from mirrorfit.skeleton.model import ALL_CHANNELS, Motion, Skeleton

_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_FRAMES = re.compile(r"Frames\s*:\s*(\S*)\s*(.*)$")
_FRAME_TIME = re.compile(r"Frame\s+Time\s*:\s*(\S*)\s*(.*)$")
_TRAILING_ZEROS = re.compile(r"0+(?=[ \n])")


@dataclass
class _Block:
    """A ROOT / JOINT / End Site block while it is being parsed."""

    kind: str  # "ROOT", "JOINT" or "End Site"
    name: str
    line: int
    parent: int  # joint index of the enclosing joint, -1 at the top
    index: int = -1  # joint index (joints only)
    opened: bool = False
    offset: np.ndarray | None = None
    channels: tuple[str, ...] | None = None
    end_site: np.ndarray | None = field(default=None)

    @property
    def label(self) -> str:
        return f"{self.kind} {self.name}".strip()


class _Parser:
    def __init__(self, lines: list[str], source: str):
        self.lines = lines
        self.source = source

    def fail(self, line: int | None, problem: str) -> InputError:
        return InputError(self.source, problem, line)

    def numbers(self, tokens: list[str], line: int, what: str) -> np.ndarray:
        try:
            values = np.array([float(t) for t in tokens])
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise self.fail(line, f"{what}: {bad!r} is not a number") from None
        if not np.all(np.isfinite(values)):
            raise self.fail(line, f"{what}: values must be finite numbers")
        return values

    def parse(self) -> Motion:
        first = _next_content(self.lines, 0)
        if first is None:
            raise self.fail(None, "empty file")
        if self.lines[first].split() != ["HIERARCHY"]:
            raise self.fail(first + 1, "expected HIERARCHY at the start of a BVH file")
        skeleton, motion_at = self.parse_hierarchy(first + 1)
        return self.parse_motion(skeleton, motion_at)

    # --- hierarchy -------------------------------------------------------

    def parse_hierarchy(self, start: int) -> tuple[Skeleton, int]:
        names: list[str] = []
        parents: list[int] = []
        offsets: list[np.ndarray] = []
        channels: list[tuple[str, ...]] = []
        end_sites: dict[int, np.ndarray] = {}
        first_line: dict[str, int] = {}
        stack: list[_Block] = []

        def close(block: _Block, line: int) -> None:
            if block.offset is None:
                raise self.fail(line, f"{block.label} has no OFFSET")
            if block.kind == "End Site":
                owner = stack[-1]
                if owner.end_site is not None:
                    raise self.fail(block.line, f"joint {owner.name} has a second End Site")
                owner.end_site = block.offset
                end_sites[owner.index] = block.offset
            else:
                offsets[block.index] = block.offset
                channels[block.index] = block.channels or ()

        for i in range(start, len(self.lines)):
            number = i + 1
            tokens = self.lines[i].split()
            if not tokens:
                continue
            head = tokens[0]
            if stack and not stack[-1].opened and head != "{":
                block = stack[-1]
                raise self.fail(number, f"expected '{{' after {block.label}")
            if head in ("ROOT", "JOINT") or (head == "End" and tokens[1:2] == ["Site"]):
                kind = "End Site" if head == "End" else head
                rest = self.lines[i].strip()[len(kind) :].strip()
                opens = rest.endswith("{")
                name = rest[:-1].strip() if opens else rest
                if kind == "ROOT" and stack:
                    raise self.fail(number, "ROOT inside another joint")
                if kind != "ROOT" and not stack:
                    raise self.fail(number, f"{kind} outside any ROOT")
                if stack and stack[-1].kind == "End Site":
                    raise self.fail(number, "an End Site cannot contain joints")
                if kind == "End Site":
                    if name:
                        raise self.fail(number, f"unexpected text after End Site: {name!r}")
                    block = _Block(kind, "", number, stack[-1].index)
                else:
                    if not name:
                        raise self.fail(number, f"{kind} without a name")
                    if name in first_line:
                        raise self.fail(
                            number,
                            f"duplicate joint name {name!r} (first on line {first_line[name]})",
                        )
                    first_line[name] = number
                    parent = stack[-1].index if stack else -1
                    block = _Block(kind, name, number, parent, index=len(names))
                    names.append(name)
                    parents.append(parent)
                    offsets.append(np.zeros(3))
                    channels.append(())
                block.opened = opens
                stack.append(block)
            elif head == "{":
                if not stack or stack[-1].opened:
                    raise self.fail(number, "'{' without a ROOT, JOINT or End Site before it")
                stack[-1].opened = True
                if len(tokens) > 1:
                    raise self.fail(number, f"unexpected text after '{{': {tokens[1]!r}")
            elif head == "}":
                if len(tokens) > 1:
                    raise self.fail(number, f"unexpected text after '}}': {tokens[1]!r}")
                if not stack:
                    raise self.fail(number, "unbalanced braces: '}' closes nothing")
                block = stack.pop()
                close(block, number)
            elif head == "OFFSET":
                if not stack:
                    raise self.fail(number, "OFFSET outside any joint")
                block = stack[-1]
                if block.offset is not None:
                    raise self.fail(number, "second OFFSET in one block")
                if len(tokens) != 4:
                    raise self.fail(number, f"OFFSET needs 3 numbers, found {len(tokens) - 1}")
                block.offset = self.numbers(tokens[1:], number, "OFFSET")
            elif head == "CHANNELS":
                if not stack:
                    raise self.fail(number, "CHANNELS outside any joint")
                block = stack[-1]
                if block.kind == "End Site":
                    raise self.fail(number, "an End Site has no CHANNELS")
                if block.channels is not None:
                    raise self.fail(number, "second CHANNELS in one joint")
                block.channels = self.parse_channels(tokens, number)
            elif head == "MOTION":
                if stack:
                    raise self.fail(
                        number,
                        f"unbalanced braces: MOTION before {stack[-1].label} "
                        f"(line {stack[-1].line}) was closed",
                    )
                if len(tokens) > 1:
                    raise self.fail(number, f"unexpected text after MOTION: {tokens[1]!r}")
                if not names:
                    raise self.fail(number, "the HIERARCHY has no ROOT joint")
                return Skeleton(names, parents, np.array(offsets), channels, end_sites), i + 1
            else:
                raise self.fail(number, f"unknown keyword {head!r}")
        end = len(self.lines)
        if stack:
            raise self.fail(
                end,
                f"unbalanced braces: {stack[-1].label} (line {stack[-1].line}) is never closed",
            )
        raise self.fail(end, "missing MOTION section")

    def parse_channels(self, tokens: list[str], number: int) -> tuple[str, ...]:
        if len(tokens) < 2:
            raise self.fail(number, "CHANNELS needs a count")
        try:
            count = int(tokens[1])
        except ValueError:
            raise self.fail(number, f"CHANNELS count {tokens[1]!r} is not a whole number") from None
        found = tokens[2:]
        if count != len(found):
            raise self.fail(number, f"CHANNELS says {count} but names {len(found)} channels")
        for name in found:
            if name not in ALL_CHANNELS:
                raise self.fail(
                    number, f"unknown channel {name!r} (expected one of {', '.join(ALL_CHANNELS)})"
                )
        if len(set(found)) != len(found):
            raise self.fail(number, "a channel is named twice")
        return tuple(found)

    # --- motion ----------------------------------------------------------

    def parse_motion(self, skeleton: Skeleton, start: int) -> Motion:
        frames_at = _next_content(self.lines, start)
        if frames_at is None:
            raise self.fail(len(self.lines), "missing 'Frames:' line after MOTION")
        match = _FRAMES.match(self.lines[frames_at].strip())
        if not match or match.group(2):
            raise self.fail(frames_at + 1, "expected 'Frames: <count>' after MOTION")
        try:
            n_frames = int(match.group(1))
        except ValueError:
            raise self.fail(
                frames_at + 1, f"frame count {match.group(1)!r} is not a whole number"
            ) from None
        if n_frames < 0:
            raise self.fail(frames_at + 1, "frame count is negative")

        time_at = _next_content(self.lines, frames_at + 1)
        if time_at is None:
            raise self.fail(len(self.lines), "missing 'Frame Time:' line")
        match = _FRAME_TIME.match(self.lines[time_at].strip())
        if not match or match.group(2):
            raise self.fail(time_at + 1, "expected 'Frame Time: <seconds>'")
        frame_time = self.numbers([match.group(1)], time_at + 1, "Frame Time")[0]
        if frame_time <= 0:
            raise self.fail(time_at + 1, "Frame Time must be positive")

        body = self.lines[time_at + 1 :]
        rows = [k for k, text in enumerate(body) if text.strip()]
        width = skeleton.n_channels
        tokens_per_row = [body[k].split() for k in rows]
        for k, tokens in zip(rows, tokens_per_row, strict=True):
            if len(tokens) != width:
                many = "many" if len(tokens) > width else "few"
                raise self.fail(
                    time_at + 2 + k,
                    f"too {many} values in a motion line: {len(tokens)}, the hierarchy has "
                    f"{width} channels",
                )
        if len(rows) != n_frames:
            raise self.fail(
                frames_at + 1, f"'Frames:' says {n_frames} but there are {len(rows)} motion lines"
            )
        flat = [t for tokens in tokens_per_row for t in tokens]
        try:
            values = np.array(flat, dtype=np.float64).reshape(n_frames, width)
        except ValueError:
            values = None
        if values is None or not np.all(np.isfinite(values)):
            for k, tokens in zip(rows, tokens_per_row, strict=True):
                self.numbers(tokens, time_at + 2 + k, "motion line")
        return Motion(skeleton, values, float(frame_time))


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _next_content(lines: list[str], start: int) -> int | None:
    """Index of the first non-blank line at or after `start`."""
    for i in range(start, len(lines)):
        if lines[i].strip():
            return i
    return None


def parse_bvh(text: str, source: str = "<string>") -> Motion:
    """Parse BVH text; malformed input raises InputError naming `source` and the line."""
    lines = _LINE_BREAK.split(text)
    if lines and not lines[-1]:
        lines.pop()  # the final line break ends the last line, it does not start one
    return _Parser(lines, source).parse()


def read_bvh(path: str | os.PathLike) -> Motion:
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except IsADirectoryError:
        raise InputError(path, "is a folder, not a BVH file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(path, "not UTF-8 text (is this a BVH file?)", line) from None
    return parse_bvh(text, str(path))


def _format_numbers(values: np.ndarray, per_line: int) -> str:
    """%.6f numbers, `per_line` to a line, trailing zeros (and a bare point) trimmed."""
    # Rounding first and adding 0.0 turns tiny negatives into a plain "0".
    values = np.round(np.asarray(values, dtype=np.float64).ravel(), 6) + 0.0
    if values.size == 0:
        return ""
    row = " ".join(["%.6f"] * per_line)
    text = "\n".join([row] * (values.size // per_line)) % tuple(values.tolist()) + "\n"
    # Every number has a point, so zeros before a separator are fractional.
    text = _TRAILING_ZEROS.sub("", text).replace(". ", " ").replace(".\n", "\n")
    return text[:-1]


def _depth_first(skeleton: Skeleton) -> list[int]:
    order: list[int] = []
    pending = [j for j in range(skeleton.n_joints) if skeleton.parents[j] < 0][::-1]
    while pending:
        joint = pending.pop()
        order.append(joint)
        pending.extend(skeleton.children(joint)[::-1])
    return order


def format_bvh(motion: Motion) -> str:
    """BVH text: tab indentation, LF line ends, numbers to 6 decimals."""
    skeleton = motion.skeleton
    order = _depth_first(skeleton)
    out = ["HIERARCHY"]

    def write_joint(joint: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if skeleton.parents[joint] < 0 else "JOINT"
        chans = skeleton.channels[joint]
        out.append(f"{pad}{kind} {skeleton.names[joint]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {_format_numbers(skeleton.offsets[joint], 3)}")
        out.append(f"{pad}\tCHANNELS {len(chans)}" + "".join(f" {c}" for c in chans))
        for child in skeleton.children(joint):
            write_joint(child, depth + 1)
        if joint in skeleton.end_sites:
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t{{")
            out.append(f"{pad}\t\tOFFSET {_format_numbers(skeleton.end_sites[joint], 3)}")
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    for joint in order:
        if skeleton.parents[joint] < 0:
            write_joint(joint, 0)
    # Joints are written depth first; reorder the columns to match if the skeleton is not.
    starts = skeleton.channel_start()
    columns = np.concatenate(
        [np.arange(starts[j], starts[j] + len(skeleton.channels[j])) for j in order]
        + [np.zeros(0, dtype=np.int64)]
    ).astype(np.int64)
    out += ["MOTION", f"Frames:\t{motion.n_frames}", f"Frame Time:\t{motion.frame_time:.8f}"]
    text = "\n".join(out) + "\n"
    if motion.n_frames and skeleton.n_channels:
        text += _format_numbers(motion.values[:, columns], skeleton.n_channels) + "\n"
    return text


def write_bvh(path: str | os.PathLike, motion: Motion) -> None:
    with atomic_file(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as handle:
        handle.write(format_bvh(motion))
