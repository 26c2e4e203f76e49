"""The input frame beside the composited frame, from `make demo`'s outputs, for the README.

    .venv/bin/python benchmarks/demo_pictures.py --demo out/demo --out docs/composite_frame.png
        [--frames 40,100] [--width 480]

One row per picked frame: the test clip's input frame (test/video.mp4) on the left, the same
frame of composite.mp4 (the T-shirt simulated on the reconstructed pose) on the right. By
default two frames at 1/3 and 3/4 of the clip (after the garment's lead-in).
"""

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mirrorfit.io.video import probe_video, read_frames  # noqa: E402


def label(image: np.ndarray, text: str) -> None:
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.55
    (width, height), _ = cv2.getTextSize(text, font, scale, 1)
    cv2.rectangle(image, (0, 0), (width + 14, height + 14), (0, 0, 0), -1)
    cv2.putText(image, text, (7, height + 7), font, scale, (255, 255, 255), 1, cv2.LINE_AA)


def side_by_side(source: np.ndarray, result: np.ndarray, index: int, width: int) -> np.ndarray:
    tiles = []
    for frame, name in ((source, "input"), (result, "composite")):
        image = np.ascontiguousarray(frame[..., ::-1])  # RGB -> BGR for OpenCV
        height = int(round(image.shape[0] * width / image.shape[1]))
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
        label(image, f"{name}, frame {index}")
        tiles.append(image)
    gap = np.full((tiles[0].shape[0], 4, 3), 255, np.uint8)
    return np.concatenate([tiles[0], gap, tiles[1]], axis=1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", type=Path, default=ROOT / "out" / "demo", help="demo folder")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--frames", default=None, help="frame indices, comma-separated")
    parser.add_argument("--width", type=int, default=480, help="width of each tile in pixels")
    args = parser.parse_args()
    source_path, result_path = args.demo / "test" / "video.mp4", args.demo / "composite.mp4"
    n_frames = probe_video(result_path).n_frames
    if args.frames:
        wanted = sorted({int(v) for v in args.frames.split(",")})
    else:
        wanted = sorted({int(n_frames / 3), int(3 * n_frames / 4)})
    if not wanted or wanted[0] < 0 or wanted[-1] >= n_frames:
        print(f"error: frames must lie within 0..{n_frames - 1}", file=sys.stderr)
        return 1
    rows = []
    pairs = zip(read_frames(source_path), read_frames(result_path), strict=True)
    for index, (source, result) in enumerate(pairs):
        if index in wanted:
            rows.append(side_by_side(source, result, index, args.width))
        if len(rows) == len(wanted):
            break
    gap = np.full((4, rows[0].shape[1], 3), 255, np.uint8)
    sheet = np.concatenate([part for row in rows for part in (row, gap)][:-1], axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.stem}.partial.png")
    if not cv2.imwrite(str(tmp), sheet):
        print(f"error: cannot write {args.out}", file=sys.stderr)
        return 1
    tmp.replace(args.out)
    print(f"wrote {args.out} (frames {', '.join(map(str, wanted))} of {n_frames})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
