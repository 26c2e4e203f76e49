"""A grid of a few frames of a `mirrorfit synth` clip, for the README or a quick look.

    .venv/bin/python benchmarks/contact_sheet.py CLIP_DIR --out sheet.png [--count 6]
        [--columns 3] [--width 480] [--outline/--no-outline]

Frames are picked evenly over the clip (streamed, never all in memory); with --outline the
mask's contour from masks/ is drawn on each tile, so a reader can check they agree.
"""

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mirrorfit.io.masks import mask_name, read_mask  # noqa: E402
from mirrorfit.io.video import read_frames  # noqa: E402


def pick(n_frames: int, count: int) -> list[int]:
    count = max(1, min(count, n_frames))
    return sorted({int(round(i)) for i in np.linspace(0, n_frames - 1, count)})


def tile(frame: np.ndarray, mask: np.ndarray | None, index: int, width: int) -> np.ndarray:
    image = np.ascontiguousarray(frame[..., ::-1])  # RGB -> BGR for OpenCV drawing
    if mask is not None:
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        thickness = max(1, image.shape[1] // 480)
        cv2.drawContours(image, contours, -1, (255, 255, 255), thickness)
    height = int(round(image.shape[0] * width / image.shape[1]))
    image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    label = f"frame {index}"
    cv2.putText(image, label, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(
        image, label, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA
    )
    return image


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clip", type=Path, help="a folder written by `mirrorfit synth`")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--count", type=int, default=6)
    parser.add_argument("--columns", type=int, default=3)
    parser.add_argument("--width", type=int, default=480, help="tile width in pixels")
    parser.add_argument("--outline", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args()
    meta = json.loads((args.clip / "meta.json").read_text())
    wanted = pick(int(meta["n_frames"]), args.count)
    tiles = []
    for index, frame in enumerate(read_frames(args.clip / "video.mp4")):
        if index in wanted:
            mask_path = args.clip / "masks" / mask_name(index)
            mask = read_mask(mask_path) if args.outline and mask_path.exists() else None
            tiles.append(tile(frame, mask, index, args.width))
        if len(tiles) == len(wanted):
            break
    columns = max(1, min(args.columns, len(tiles)))
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    rows = [np.concatenate(tiles[r : r + columns], axis=1) for r in range(0, len(tiles), columns)]
    sheet = np.concatenate(rows, axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), sheet):
        print(f"error: cannot write {args.out}", file=sys.stderr)
        return 1
    print(f"wrote {args.out} ({len(wanted)} frames of {meta['n_frames']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
