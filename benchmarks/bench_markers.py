"""Marker detection against synth's truth (markers.npz), and describe's cost per frame.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_markers.py CLIPDIR... [--min-area 30]
        [--frames A:B] [--config describe.toml] [--json out.json]
        [--skin-train TRAINCLIP...] [--profile]

Each CLIPDIR is a `synth` output (video.mp4, masks/, markers.npz). The detector sees only the
video and the masks, as `describe` does; the truth is read only to score it. Detections and
visible squares are paired one to one (Hungarian assignment on distance), a pair counting
when the centroids are within `radius` = 0.6 x the square's visible side + 1.5 px (squares
are 1.75 sides apart, centre to centre). Reported:

- precision: paired detections / all detections (a detection paired with any visible
  square, however small, is a real marker);
- recall: paired squares / visible squares of >= min-area pixels;
- class right: of those pairs, the share whose detected hue class is the square's.

--skin-train fits the skin classifier on pixels sampled from the given clips' skin/ truth
(train-split clips), then scores the skin blobs on CLIPDIR's frames against their skin/
masks: pixel precision/recall of the classifier inside the person's mask, the share of blobs
whose centroid lies on truth skin (within 3 px), and the share of truth skin regions of
>= 0.5 % of the person's area (head, hands, feet) that hold a blob centroid.
--profile gives describe's cost per part and frame (best of 5 runs of each frame: the
figure least disturbed by other work on the machine), one core.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from mirrorfit.describe import SkinClassifier, detect_skin_blobs, frame_features, sample_skin_pixels
from mirrorfit.describe.stream import read_masks_ahead
from mirrorfit.io.masks import mask_name, read_mask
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


def fit_skin(clips, frames_step=5, per_frame=4000, seed=0) -> SkinClassifier:
    rng = np.random.default_rng(seed)
    pixels, labels = [], []
    for clip in clips:
        for index, rgb in enumerate(read_frames(clip / "video.mp4")):
            if index % frames_step:
                continue
            mask = read_mask(clip / "masks" / mask_name(index))
            skin = read_mask(clip / "skin" / mask_name(index))
            rgb_s, is_skin = sample_skin_pixels(rgb, skin, mask, rng, per_frame)
            pixels.append(rgb_s)
            labels.append(is_skin)
    return SkinClassifier().fit(np.concatenate(pixels), np.concatenate(labels))


def bench_skin(clip: Path, model: SkinClassifier, config, frames):
    start, stop = frames
    pix = np.zeros(3, np.int64)  # predicted & truth, predicted, truth (inside the mask)
    blobs = np.zeros(4, np.int64)  # blobs, blobs on skin, truth regions, regions found
    for index, rgb in enumerate(read_frames(clip / "video.mp4")):
        if index < start or (stop is not None and index >= stop):
            continue
        mask = read_mask(clip / "masks" / mask_name(index))
        truth = read_mask(clip / "skin" / mask_name(index))
        x0, y0, w, h = cv2.boundingRect(mask)
        if w == 0:
            continue
        box = (slice(y0, y0 + h), slice(x0, x0 + w))
        person = mask[box] > 0
        predicted = model.predict(rgb[box]) & person
        on = (truth[box] > 0) & person
        pix += [(predicted & on).sum(), predicted.sum(), on.sum()]
        xy, _ = detect_skin_blobs(rgb, mask, model, config.skin)
        near = cv2.dilate(truth, np.ones((7, 7), np.uint8))
        p = np.clip(np.round(xy).astype(int), 0, [rgb.shape[1] - 1, rgb.shape[0] - 1])
        n, labels, stats, _ = cv2.connectedComponentsWithStats(truth, connectivity=8)
        big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= 0.005 * (mask > 0).sum()) + 1
        hit = set(labels[p[:, 1], p[:, 0]].tolist())
        blobs += [len(xy), (near[p[:, 1], p[:, 0]] > 0).sum(), len(big), len(hit & set(big))]
    return {
        "pixel_precision": pix[0] / max(pix[1], 1),
        "pixel_recall": pix[0] / max(pix[2], 1),
        "blobs_on_skin": blobs[1] / max(blobs[0], 1),
        "regions_found": blobs[3] / max(blobs[2], 1),
        "blobs": int(blobs[0]),
        "regions": int(blobs[2]),
    }


def profile(clip: Path, config, frames, model=None, reps=5, n_frames=20):
    """ms per frame of each part, best of `reps` runs of each frame, one OpenCV thread."""
    from mirrorfit.describe import hog as hog_module
    from mirrorfit.describe.contour import sample_contour
    from mirrorfit.describe.frame import person_box
    from mirrorfit.markers import detect_markers

    cv2.setNumThreads(1)
    start, _ = frames
    data = []
    for index, rgb in enumerate(read_frames(clip / "video.mp4")):
        if index < start:
            continue
        if len(data) >= n_frames:
            break
        data.append((rgb.copy(), read_mask(clip / "masks" / mask_name(index))))

    def best(fn):
        per_frame = []
        for rgb, mask in data:
            times = []
            for _ in range(reps):
                clock = time.perf_counter()
                fn(rgb, mask)
                times.append(time.perf_counter() - clock)
            per_frame.append(min(times))
        return 1000 * float(np.mean(per_frame))

    def crop(rgb, mask):
        (x0, y0, w, h), area, contour = person_box(mask, config)
        return rgb[y0 : y0 + h, x0 : x0 + w], mask[y0 : y0 + h, x0 : x0 + w], area, contour

    def markers_part(rgb, mask):
        r, m, area, _ = crop(rgb, mask)
        detect_markers(r, m, config.markers, area)

    def hog_part(rgb, mask):
        r, m, _, _ = crop(rgb, mask)
        grey = cv2.bitwise_and(cv2.cvtColor(r, cv2.COLOR_RGB2GRAY), m)
        hog_module.hog_histograms(grey, config.hog)

    rows = {
        "box + contour (person_box)": best(lambda r, m: person_box(m, config)),
        "markers (on the box crop)": best(markers_part),
        "HOG (grey, mask, resample, Sobel, bins)": best(hog_part),
        "contour samples": best(lambda r, m: sample_contour(crop(r, m)[3], 100)),
        "frame_features, no skin": best(lambda r, m: frame_features(r, m, config)),
    }
    rows["contour samples"] -= rows["box + contour (person_box)"]
    rows["markers (on the box crop)"] -= rows["box + contour (person_box)"]
    rows["HOG (grey, mask, resample, Sobel, bins)"] -= rows["box + contour (person_box)"]
    if model is not None:
        rows["skin blobs"] = (
            best(
                lambda r, m: detect_skin_blobs(
                    r, m, model, config.skin, box=person_box(m, config)[0]
                )
            )
            - rows["box + contour (person_box)"]
        )
        rows["frame_features, with skin"] = best(lambda r, m: frame_features(r, m, config, model))
    return rows, data[0][0].shape


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="+", type=Path)
    parser.add_argument("--min-area", type=float, default=30.0)
    parser.add_argument("--frames", default=":")
    parser.add_argument("--config", default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--skin-train", nargs="+", type=Path, default=None)
    parser.add_argument("--profile", action="store_true")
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
    report = {"clips": rows, "all": overall}
    model = None
    if args.skin_train:
        model = fit_skin(args.skin_train)
        print("\n| clip | skin pixel precision | pixel recall | blobs on skin | regions found |")
        print("|---|---|---|---|---|")
        report["skin"] = {}
        for clip in args.clips:
            result = bench_skin(clip, model, config, frames)
            report["skin"][str(clip)] = result
            print(
                f"| {clip.name} | {result['pixel_precision']:.4f} | {result['pixel_recall']:.4f}"
                f" | {result['blobs_on_skin']:.4f} ({result['blobs']}) | "
                f"{result['regions_found']:.4f} ({result['regions']}) |"
            )
    if args.profile:
        parts, shape = profile(args.clips[0], config, frames, model)
        print(f"\n| part ({shape[1]}x{shape[0]}, one core, best of 5) | ms per frame |")
        print("|---|---|")
        for name, ms in parts.items():
            print(f"| {name} | {ms:.2f} |")
        report["profile_ms"] = parts
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
