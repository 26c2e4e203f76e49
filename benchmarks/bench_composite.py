"""Benchmark `composite` on report-split Bandai clips: agreement, occlusion and speed.

For each clip: `synth` (1440x1080 by default) -> `simulate --garment tshirt` on synth's
ground-truth pose.bvh -> `composite --pose pose.bvh`, then three checks:

1. Agreement: the garment's rendered pixels (coverage >= 1/2, after the body's occlusion, as
   composite blends them) lie inside the true mask dilated by 5 % of the person's height (the
   mask's vertical extent in that frame). A frame passes when every garment pixel does.
2. Occlusion: pixels where a hand is in front of the T-shirt: the garment rendered with only
   the hands as occluder (no depth push) loses them, and the truth mask holds the person
   there. Composite's layer must leave them to the input video (coverage 0), which is also
   checked on the written video (output equal to input there, within compression noise).
3. Speed: frames/s of the whole stage (decode, render, blend, encode), with the time per part
   and the CPU seconds per frame (own process and the ffmpeg processes). The machine may be
   shared: the load average is printed beside the figures.

    python benchmarks/bench_composite.py --work out/bench_composite [--clips a,b] [--json F]

Clips are cached in --work (synth and simulate run only when their files are missing).
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mirrorfit.body import PARTS, build_body, guess_unit_cm, skinning_matrices  # noqa: E402
from mirrorfit.composite.config import CompositeConfig  # noqa: E402
from mirrorfit.io.bvh import read_bvh  # noqa: E402
from mirrorfit.io.camera import read_camera  # noqa: E402
from mirrorfit.io.cloth import read_cloth  # noqa: E402
from mirrorfit.io.masks import mask_name, read_mask  # noqa: E402
from mirrorfit.io.video import read_frames  # noqa: E402
from mirrorfit.render.context import create_context  # noqa: E402
from mirrorfit.render.garment_renderer import GarmentRenderer  # noqa: E402
from mirrorfit.skeleton.kinematics import forward_kinematics  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
DEFAULT_CLIPS = (
    "guide_happy_001",
    "punch_normal_002",
    "call_normal_002",
    "byebye_proud_001",
    "walk_happy_001",
)
HAND_FRONT_MIN_PX = 30  # a frame counts as "a hand in front of the T-shirt" from this many pixels
CHANGED = 40  # 8-bit levels beyond compression noise (input and output are both H.264)


def prepare(clip: str, work: Path, size: tuple[int, int], frames: str) -> Path:
    """synth and simulate the clip into work/clip (skipped when the files are there)."""
    from mirrorfit.stages import simulate, synth
    from mirrorfit.synth.config import SynthConfig

    folder = work / clip
    if not (folder / "video.mp4").is_file():
        config = SynthConfig(size=size, frames=frames)
        synth.run(MOCAP / f"dataset-1_{clip}.bvh", folder, config)
    if not (folder / "cloth.npz").is_file():
        simulate.run(folder / "pose.bvh", "tshirt", folder / "cloth.npz")
    return folder


class HandsOnly:
    """The body's hand triangles only, for a depth pass that finds where hands are in front."""

    def __init__(self, body):
        hands = np.isin(body.vertex_part, [PARTS.index("hand_l"), PARTS.index("hand_r")])
        self.faces = body.faces[hands[body.faces].all(axis=1)]
        self.vertices, self.skin_joints = body.vertices, body.skin_joints
        self.skin_weights, self.n_influences = body.skin_weights, body.n_influences


def layer_alpha(renderer: GarmentRenderer, positions, mats, size) -> np.ndarray:
    alpha = np.zeros((size[1], size[0]), np.uint8)
    result = renderer.render(positions, mats)
    if result is not None:
        (x, y, w, h), rgba = result
        alpha[y : y + h, x : x + w] = rgba[..., 3]
    return alpha


def check_clip(folder: Path, composite_out: Path, config: CompositeConfig) -> dict:
    """Agreement and occlusion per frame (renders the layers again, reads both videos)."""
    camera = read_camera(folder / "camera.json")
    cloth = read_cloth(folder / "cloth.npz")
    motion = read_bvh(folder / "pose.bvh")
    unit_cm = guess_unit_cm(motion.skeleton)
    body = build_body(motion.skeleton, config.body, motion.values[0], unit_cm)
    per_m = 1.0 / camera.world_unit_m
    ctx = create_context()
    common = dict(
        samples=config.samples, near=config.near_m * per_m, far=config.far_m * per_m, ctx=ctx
    )
    faces, uvs = cloth["faces"], cloth["uvs"]
    shown = GarmentRenderer(
        camera, faces, uvs, body=body, body_push=config.body_push_cm / 100 * per_m, **common
    )
    free = GarmentRenderer(camera, faces, uvs, **common)
    hands = GarmentRenderer(camera, faces, uvs, body=HandsOnly(body), **common)
    size = camera.image_size
    pos, rot = forward_kinematics(motion.skeleton, motion.values)
    mats = skinning_matrices(body, pos, rot)
    rows = []
    frames = zip(read_frames(folder / "video.mp4"), read_frames(composite_out), strict=True)
    for index, (source, result) in enumerate(frames):
        mask = read_mask(folder / "masks" / mask_name(index)) > 0
        ys = np.flatnonzero(mask.any(axis=1))
        height = int(ys[-1] - ys[0] + 1) if len(ys) else 0
        radius = max(1, round(0.05 * height))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        allowed = cv2.dilate(mask.astype(np.uint8), disc) > 0
        a_shown = layer_alpha(shown, cloth["positions"][index], mats[index], size)
        a_free = layer_alpha(free, cloth["positions"][index], None, size)
        a_hands = layer_alpha(hands, cloth["positions"][index], mats[index], size)
        garment = a_shown >= 128
        hand_front = (a_free >= 128) & (a_hands < 128) & mask
        # The hand's anti-aliased edge pixels are partly garment by design: count apart.
        interior = cv2.erode(hand_front.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        diff = np.abs(result.astype(np.int16) - source.astype(np.int16)).max(axis=-1)
        rows.append(
            {
                "frame": index,
                "person_height_px": height,
                "garment_px": int(garment.sum()),
                "outside_px": int((garment & ~allowed).sum()),
                "hand_front_px": int(hand_front.sum()),
                "hand_front_covered_px": int((a_shown[hand_front] > 0).sum()),
                "hand_front_majority_px": int((a_shown[hand_front] >= 128).sum()),
                "hand_front_changed_px": int((diff[hand_front] > CHANGED).sum()),
                "hand_interior_px": int(interior.sum()),
                "hand_interior_covered_px": int((a_shown[interior] > 0).sum()),
                "hand_interior_changed_px": int((diff[interior] > CHANGED).sum()),
                "garment_changed_share": float((diff[garment] > CHANGED).mean())
                if garment.any()
                else 0.0,
            }
        )
    for renderer in (shown, free, hands):
        renderer.release()
    ctx.release()
    return summarise(rows)


def summarise(rows: list[dict]) -> dict:
    with_garment = [r for r in rows if r["garment_px"] > 0]
    inside = [r for r in with_garment if r["outside_px"] == 0]
    hand_frames = [r for r in rows if r["hand_front_px"] >= HAND_FRONT_MIN_PX]
    hand_px = sum(r["hand_front_px"] for r in hand_frames)
    return {
        "frames": len(rows),
        "frames_with_garment": len(with_garment),
        "agreement_frames_inside": len(inside),
        "agreement_share": len(inside) / max(len(with_garment), 1),
        "worst_outside_px": max((r["outside_px"] for r in rows), default=0),
        "garment_px": sum(r["garment_px"] for r in with_garment),
        "outside_px": sum(r["outside_px"] for r in with_garment),
        "worst_outside_share": max(
            (r["outside_px"] / r["garment_px"] for r in with_garment), default=0.0
        ),
        "hand_front_frames": len(hand_frames),
        "hand_front_px": hand_px,
        "hand_front_covered_px": sum(r["hand_front_covered_px"] for r in hand_frames),
        "hand_front_majority_px": sum(r["hand_front_majority_px"] for r in hand_frames),
        "hand_front_changed_px": sum(r["hand_front_changed_px"] for r in hand_frames),
        "hand_interior_px": sum(r["hand_interior_px"] for r in hand_frames),
        "hand_interior_covered_px": sum(r["hand_interior_covered_px"] for r in hand_frames),
        "hand_interior_changed_px": sum(r["hand_interior_changed_px"] for r in hand_frames),
        "garment_changed_share": float(
            np.mean([r["garment_changed_share"] for r in with_garment]) if with_garment else 0
        ),
        "per_frame": rows,
    }


def time_composite(folder: Path, out: Path, config: CompositeConfig) -> dict:
    from mirrorfit.stages import composite

    report = composite.run(
        folder / "video.mp4",
        folder / "cloth.npz",
        folder / "camera.json",
        out,
        pose=folder / "pose.bvh",
        config=config,
    )
    s = report.seconds
    n = report.n_frames
    return {
        "frames": n,
        "size": list(report.size),
        "fps": report.frames_per_second,
        "fps_with_setup": n / s["total"],
        "ms_per_frame": {k: 1000 * s[k] / n for k in ("render", "blend", "decode_wait")}
        | {"encode_wait": 1000 * (s["encode_wait"] + s["encode_tail"]) / n},
        "cpu_ms_per_frame": {
            "main_thread": 1000 * s["main_thread_cpu"] / n,
            "mirrorfit": 1000 * s["cpu_self"] / n,
            "ffmpeg": 1000 * s["cpu_ffmpeg"] / n,
        },
        # On an idle 2-core machine: the main thread is one serial chain, and all the work
        # together shares two cores; the slower of the two bounds the rate.
        "idle_2core_fps_bound": min(
            n / max(s["main_thread_cpu"], 1e-9), 2 * n / max(s["cpu_self"] + s["cpu_ffmpeg"], 1e-9)
        ),
        "mesh": report.mesh,
        "setup_s": s["setup"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "bench_composite")
    parser.add_argument("--clips", default=",".join(DEFAULT_CLIPS))
    parser.add_argument("--size", default="1440x1080")
    parser.add_argument("--frames", default="0:120", help="source frames of each BVH")
    parser.add_argument("--samples", type=int, default=CompositeConfig().samples)
    parser.add_argument("--preset", default=CompositeConfig().preset)
    parser.add_argument("--mesh", default=CompositeConfig().mesh)
    parser.add_argument("--speed-only", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.lower().split("x"))
    config = CompositeConfig(samples=args.samples, preset=args.preset, mesh=args.mesh)
    config.validate()
    results = {"load_before": os.getloadavg(), "cpus": os.cpu_count()}
    results["config"] = {"samples": config.samples, "preset": config.preset, "mesh": config.mesh}
    for clip in args.clips.split(","):
        folder = prepare(clip, args.work, size, args.frames)
        out = folder / "composite.mp4"
        t0 = time.perf_counter()
        entry = {"speed": time_composite(folder, out, config), "load": os.getloadavg()}
        if not args.speed_only:
            entry |= check_clip(folder, out, config)
        entry["bench_s"] = time.perf_counter() - t0
        results[clip] = entry
        speed = entry["speed"]
        line = f"{clip}: {speed['frames']} frames {speed['fps']:.1f} frames/s"
        line += f" (load {entry['load'][0]:.1f}); ms/frame {speed['ms_per_frame']}"
        line += f" cpu ms/frame {speed['cpu_ms_per_frame']}"
        line += (
            f" (idle 2-core bound {speed['idle_2core_fps_bound']:.1f} frames/s, {speed['mesh']})"
        )
        if not args.speed_only:
            line += (
                f"; agreement {entry['agreement_frames_inside']}/{entry['frames_with_garment']}"
                f" frames (worst {entry['worst_outside_px']} px outside);"
                f" hand in front in {entry['hand_front_frames']} frames,"
                f" {entry['hand_front_px']} px, garment on {entry['hand_front_covered_px']}"
                f" ({entry['hand_front_majority_px']} at >= 1/2 coverage),"
                f" output changed on {entry['hand_front_changed_px']}; away from the hand's"
                f" 1-px edge {entry['hand_interior_px']} px, garment on"
                f" {entry['hand_interior_covered_px']}, output changed on"
                f" {entry['hand_interior_changed_px']}"
            )
        print(line, flush=True)
    results["load_after"] = os.getloadavg()
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
