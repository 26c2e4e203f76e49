"""`reconstruct` from masks: CPU ms per frame of each stage, one thread, and the stage's fps.

Per stage, on one clip (video.mp4, masks/, camera.json), each frame in turn on one thread:
ffmpeg's decoding (its own process's CPU time, measured apart by decoding to nothing), the
pipe read, the mask PNG, the box, the RGB conversion of the box, markers, HOG, contour,
skin blobs, then the descriptor, the kernel regression and the pose decoding with the rigid
correction and the BVH write over all frames. Then `reconstruct` itself (its threads, ffmpeg
beside them) `--repeat` times: wall frames/s and CPU ms per frame, as it reports them.

    PYTHONPATH=$PWD python benchmarks/bench_reconstruct_speed.py \\
        --clip /work/data/pose720/report_1440/dataset-1_bow_happy_001 \\
        --rvm /work/data/pose_bench_v2/models/rvm_fc+hog_1500.npz --out /work/data/pose3/speed

`--legacy` times the path before the yuv420p pipe and the box crop (full rgb24 frames,
masks thresholded whole) for comparison; the totals of `reconstruct` are always the current
code's.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mirrorfit.describe.contour import sample_contour  # noqa: E402
from mirrorfit.describe.frame import crop_margin_px, person_box  # noqa: E402
from mirrorfit.describe.hog import hog_histograms  # noqa: E402
from mirrorfit.describe.skin import detect_skin_blobs  # noqa: E402
from mirrorfit.describe.yuv import YuvFrame  # noqa: E402
from mirrorfit.io.features import FeatureSet, FrameFeatures  # noqa: E402
from mirrorfit.io.masks import mask_name  # noqa: E402
from mirrorfit.markers import detect_markers  # noqa: E402
from mirrorfit.stages import reconstruct  # noqa: E402


def ffmpeg_cpu_s(video: Path, pix_fmt: str) -> float:
    """CPU seconds of ffmpeg decoding `video` to raw `pix_fmt` frames thrown away."""
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        [exe, "-v", "error", "-i", str(video), "-f", "rawvideo", "-pix_fmt", pix_fmt, "-"],
        stdout=subprocess.DEVNULL,
        check=True,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def stage_times(clip: Path, rvm: Path, legacy: bool) -> tuple[dict[str, float], int]:
    """Seconds per stage over the clip, one thread (OpenCV's threads off)."""
    cv2.setNumThreads(1)
    times: dict[str, float] = defaultdict(float)
    model = reconstruct._load_model(rvm)
    describe = reconstruct._describe_config(model)
    skin = model.skin
    pix_fmt = "rgb24" if legacy else "yuv420p"
    times["video decode (ffmpeg process)"] = ffmpeg_cpu_s(clip / "video.mp4", pix_fmt)
    reader = imageio_ffmpeg.read_frames(
        str(clip / "video.mp4"), pix_fmt=pix_fmt, bits_per_pixel=24 if legacy else 12
    )
    width, height = next(reader)["size"]
    frames = []
    clock = time.thread_time
    n = 0
    while True:
        t = clock()
        raw = next(reader, None)
        if raw is None:
            break
        if legacy:
            frame = np.frombuffer(raw, np.uint8).reshape(height, width, 3)
        else:
            frame = YuvFrame.from_bytes(raw, width, height)
        times["pipe read"] += clock() - t
        t = clock()
        mask = reconstruct._read_mask(clip / "masks" / mask_name(n))
        if legacy:
            mask = cv2.threshold(mask, 127, 255, cv2.THRESH_BINARY)[1]
        times["mask PNG"] += clock() - t
        t = clock()
        if legacy:
            rgb, origin, crop = frame, (0, 0), mask
        else:
            bx, by, bw, bh = cv2.boundingRect(mask)
            pad = crop_margin_px(describe, bh)
            rgb, origin = frame.rgb(bx - pad, by - pad, bx + bw + pad, by + bh + pad)
            crop = mask[origin[1] : origin[1] + rgb.shape[0], origin[0] : origin[0] + rgb.shape[1]]
            crop = cv2.threshold(crop, 127, 255, cv2.THRESH_BINARY)[1]
        times["box crop to RGB"] += clock() - t
        t = clock()
        (x0, y0, bw, bh), area, contour = person_box(crop, describe, float(width * height))
        times["person box"] += clock() - t
        crop_rgb, crop_mask = rgb[y0 : y0 + bh, x0 : x0 + bw], crop[y0 : y0 + bh, x0 : x0 + bw]
        t = clock()
        markers = detect_markers(crop_rgb, crop_mask, describe.markers, area, offset=(x0, y0))
        times["markers"] += clock() - t
        t = clock()
        grey = cv2.bitwise_and(cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY), crop_mask)
        hog = hog_histograms(grey, describe.hog)
        times["HOG"] += clock() - t
        t = clock()
        contour_xy = sample_contour(contour, describe.contour_points)
        times["contour"] += clock() - t
        t = clock()
        skin_xy, skin_area = detect_skin_blobs(rgb, crop, skin, describe.skin, box=(x0, y0, bw, bh))
        times["skin blobs"] += clock() - t
        shift = np.array(origin, np.float32)
        frames.append(
            FrameFeatures(
                has_person=True,
                box=np.array([x0 + shift[0], y0 + shift[1], bw, bh], np.float32),
                marker_xy=markers.xy + shift,
                marker_class=markers.hue_class,
                marker_area=markers.area,
                hog=hog,
                contour_xy=contour_xy + shift,
                skin_xy=skin_xy + shift,
                skin_area=skin_area,
            )
        )
        n += 1
    features = FeatureSet.from_frames(frames, (width, height), 25.0)
    t = clock()
    x = model.descriptor.transform(features)
    times["descriptor (FC + HOG codebooks)"] += clock() - t
    t = clock()
    model.regressor.predict(x)
    times["kernel + regression"] += clock() - t
    return dict(times), n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, required=True)
    parser.add_argument("--rvm", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--legacy", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    report = {"clip": str(args.clip), "rvm": str(args.rvm), "load_avg_start": os.getloadavg()}
    times, n = stage_times(args.clip, args.rvm, args.legacy)
    print(f"per stage, one thread, {n} frames ({'legacy' if args.legacy else 'current'} path):")
    for name, seconds in times.items():
        print(f"  {name:34s} {1000 * seconds / n:7.2f} ms/frame")
    print(f"  {'sum':34s} {1000 * sum(times.values()) / n:7.2f} ms/frame")
    report["stages_ms_per_frame"] = {k: 1000 * v / n for k, v in times.items()}
    runs = []
    for _ in range(args.repeat):
        result = reconstruct.run(
            args.clip / "video.mp4",
            args.rvm,
            args.clip / "camera.json",
            args.out / "pose.bvh",
            masks=args.clip / "masks",
        )
        runs.append(
            {
                "fps": result.frames_per_second,
                "cpu_ms_per_frame": result.cpu_ms_per_frame,
                "seconds": result.seconds,
            }
        )
        print(
            f"reconstruct: {result.frames_per_second:.1f} frames/s, "
            f"{result.cpu_ms_per_frame:.1f} ms CPU per frame, {result.seconds}"
        )
    report["reconstruct"] = runs
    report["load_avg_end"] = os.getloadavg()
    print(f"load average at start {report['load_avg_start']}, end {report['load_avg_end']}")
    (args.out / "speed.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
