"""Marker detection against synth's truth (markers.npz), and describe's cost per frame.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_markers.py CLIPDIR... [--min-area 30]
        [--frames A:B] [--config describe.toml] [--json out.json]

Each CLIPDIR is a `synth` output (video.mp4, masks/, markers.npz). The detector sees only the
video and the masks, as `describe` does; the truth is read only to score it. Detections and
visible squares are paired one to one (Hungarian assignment on distance), a pair counting
when the centroids are within `radius` = 0.6 x the square's visible side + 1.5 px (squares
are 1.75 sides apart, centre to centre). Reported:

- precision: paired detections / all detections (a detection paired with any visible
  square, however small, is a real marker);
- recall: paired squares / visible squares of >= min-area pixels;
- class right: of those pairs, the share whose detected hue class is the square's.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from mirrorfit.describe import frame_features
from mirrorfit.describe.stream import read_masks_ahead
from mirrorfit.io.video import read_frames
from mirrorfit.stages.describe import load_describe_config
from mirrorfit.synth.config import parse_frames
from mirrorfit.synth.truth import read_markers


def match_frame(det_xy, det_class, true_xy, true_area, hue_class, min_area):
    """Counts for one frame: detections, paired detections, counted squares, paired counted
    squares, and those of the latter with the right class."""
    visible = np.flatnonzero(true_area > 0)
    n_det = len(det_xy)
    counted = true_area[visible] >= min_area
    if n_det == 0 or len(visible) == 0:
        return np.array([n_det, 0, counted.sum(), 0, 0])
    side = np.sqrt(true_area[visible])
    radius = 0.6 * side + 1.5
    distance = np.linalg.norm(det_xy[:, None, :] - true_xy[visible][None, :, :], axis=2)
    cost = distance / radius[None, :]
    rows, cols = linear_sum_assignment(np.minimum(cost, 2.0))
    ok = cost[rows, cols] <= 1.0
    rows, cols = rows[ok], cols[ok]
    paired_counted = counted[cols]
    right = det_class[rows][paired_counted] == hue_class[visible][cols][paired_counted]
    return np.array([n_det, len(rows), counted.sum(), paired_counted.sum(), right.sum()])


def score(counts):
    n_det, paired, n_counted, paired_counted, right = (int(v) for v in counts)
    return {
        "detections": n_det,
        "squares_counted": n_counted,
        "precision": paired / n_det if n_det else float("nan"),
        "recall": paired_counted / n_counted if n_counted else float("nan"),
        "class_right": right / paired_counted if paired_counted else float("nan"),
    }


def bench_clip(clip: Path, config, frames, min_area):
    truth = read_markers(clip / "markers.npz")
    n_frames = truth["area_px"].shape[0]
    start, stop = frames
    stop = n_frames if stop is None else min(stop, n_frames)
    counts = np.zeros(5, np.int64)
    seconds = []
    masks = read_masks_ahead(clip / "masks", range(start, stop), config.mask_threads)
    for index, rgb in enumerate(read_frames(clip / "video.mp4")):
        if index < start:
            continue
        if index >= stop:
            break
        mask = next(masks)
        clock = time.perf_counter()
        features = frame_features(rgb, mask, config)
        seconds.append(time.perf_counter() - clock)
        counts += match_frame(
            features.marker_xy,
            features.marker_class,
            truth["centroid_px"][index],
            truth["area_px"][index],
            truth["hue_class"],
            min_area,
        )
    masks.close()
    result = score(counts)
    result["frames"] = len(seconds)
    result["ms_per_frame_median"] = 1000 * float(np.median(seconds))
    return result, counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="+", type=Path)
    parser.add_argument("--min-area", type=float, default=30.0)
    parser.add_argument("--frames", default=":")
    parser.add_argument("--config", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    config = load_describe_config(args.config)
    frames = parse_frames(args.frames)
    total = np.zeros(5, np.int64)
    rows = {}
    print(
        "| clip | frames | detections | squares >= min area | precision | recall | class right "
        "| describe ms/frame |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for clip in args.clips:
        result, counts = bench_clip(clip, config, frames, args.min_area)
        total += counts
        rows[str(clip)] = result
        print(
            f"| {clip.name} | {result['frames']} | {result['detections']} | "
            f"{result['squares_counted']} | {result['precision']:.4f} | {result['recall']:.4f} | "
            f"{result['class_right']:.4f} | {result['ms_per_frame_median']:.2f} |"
        )
    overall = score(total)
    print(
        f"| all | | {overall['detections']} | {overall['squares_counted']} | "
        f"{overall['precision']:.4f} | {overall['recall']:.4f} | {overall['class_right']:.4f} | |"
    )
    if args.json:
        args.json.write_text(json.dumps({"clips": rows, "all": overall}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
