"""Measure `mirrorfit calibrate` against rendered board clips whose camera is known.

    .venv/bin/python benchmarks/bench_calibrate.py [--out DIR] [--size 1440x1080]
        [--clip X.bvh] [--cases board,lens,person,person-lens]

Cases (each: render with `synth`, calibrate with the CLI, compare with the true camera.json):
  board        `synth --calibration-board 9x6 --square 0.03` (camera placed over the floor board)
  lens         the same with `--distortion -0.12,0.05`
  person       the camera a `synth` person clip of a report-split Bandai clip is filmed with
               (its fitted camera, ~3.5 m from the subject), calibrated from a 9x6 board with
               0.1 m squares filmed through it; then that clip's joints are projected through
               the recovered and the true camera (the pose issue's equivalence until
               `reconstruct` exists)
  person-lens  the same with the person clip rendered through `--distortion -0.12,0.05`

Prints per case: fx, fy, cx, cy (recovered vs true, %), k1, k2, camera position (cm) and
rotation (deg) errors, RMS reprojection error, views used, wall seconds, and for the person
cases the joint projection gap in pixels (mean / max over joints in view).
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mirrorfit.io.bvh import read_bvh  # noqa: E402
from mirrorfit.io.camera import Camera, read_camera  # noqa: E402
from mirrorfit.skeleton.kinematics import forward_kinematics  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
DEFAULT_CLIP = "dataset-1_walk_happy_001.bvh"  # in splits.toml's report list
LENS = "-0.12,0.05"


def mirrorfit(*args) -> float:
    command = [sys.executable, "-c", "from cli.main import main; main()", *map(str, args)]
    print("  $ mirrorfit " + " ".join(map(str, args)), flush=True)
    t0 = time.perf_counter()
    subprocess.run(command, cwd=ROOT, check=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    return time.perf_counter() - t0


def compare(truth: Camera, got: Camera) -> dict:
    turn = got.R @ truth.R.T
    pct = lambda a, b: 100.0 * (a - b) / b  # noqa: E731
    return {
        "fx_pct": pct(got.K[0, 0], truth.K[0, 0]),
        "fy_pct": pct(got.K[1, 1], truth.K[1, 1]),
        "cx_pct": pct(got.K[0, 2], truth.K[0, 2]),
        "cy_pct": pct(got.K[1, 2], truth.K[1, 2]),
        "k1": float(got.dist[0]),
        "k1_true": float(truth.dist[0]),
        "k2": float(got.dist[1]),
        "k2_true": float(truth.dist[1]),
        "position_cm": float(np.linalg.norm(got.center - truth.center) * got.world_unit_m * 100),
        "rotation_deg": float(np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))),
        "rms_px": float(got.extra["rms_px"]),
        "n_views": int(got.extra["n_views"]),
    }


def person_camera(clip: Path, size: str, distortion: str | None):
    """The camera and the rendered motion of a synth person clip (planned, not rendered)."""
    from mirrorfit.stages.synth import plan_clip, select_frames
    from mirrorfit.synth.config import load_synth_config, parse_distortion, parse_size

    overrides = {"size": parse_size(size)}
    if distortion:
        overrides["distortion"] = parse_distortion(distortion)
    config = load_synth_config(None, overrides)
    motion, _, _ = select_frames(read_bvh(clip), config.frames, str(clip))
    planned = plan_clip(motion, config)
    return planned.camera, planned.motion, config


def joint_gap(truth: Camera, got: Camera, motion) -> dict:
    pos, _ = forward_kinematics(motion.skeleton, motion.values)
    a, za = truth.project(pos)
    b, _ = got.project(pos)
    w, h = truth.image_size
    seen = (za > 0) & np.all((a >= 0) & (a <= np.array([w - 1, h - 1])), axis=-1)
    gap = np.linalg.norm(a - b, axis=-1)[seen]
    return {
        "joint_gap_mean_px": float(gap.mean()),
        "joint_gap_max_px": float(gap.max()),
        "joints_in_view": f"{int(seen.sum())}/{seen.size}",
    }


def run_case(name: str, out: Path, size: str, clip: Path | None) -> dict:
    folder = out / name
    print(f"[{name}]", flush=True)
    result: dict = {"case": name}
    if name in ("board", "lens"):
        extra = ["--distortion", LENS] if name == "lens" else []
        result["render_s"] = mirrorfit(
            "synth", "--calibration-board", "9x6", "--square", "0.03", "--size", size,
            "--out", folder, "--quiet", *extra,
        )  # fmt: skip
        square = "0.03"
        truth_path = folder / "camera.json"
        motion = None
    else:
        from mirrorfit.stages import synth_board
        from mirrorfit.synth.board import parse_board

        camera, motion, config = person_camera(clip, size, LENS if name == "person-lens" else None)
        t0 = time.perf_counter()
        synth_board.run(parse_board("9x6"), 0.1, folder, config, camera=camera)
        result["render_s"] = time.perf_counter() - t0
        print(
            f"  board clip (9x6, 0.1 m squares) through the camera of a synth clip of {clip.name}"
        )
        square = "0.1"
        truth_path = folder / "camera.json"
    recovered = folder / "recovered.json"
    result["calibrate_s"] = mirrorfit(
        "calibrate", "--video", folder / "video.mp4", "--board", "9x6", "--square", square,
        "--out", recovered, "--quiet",
    )  # fmt: skip
    truth, got = read_camera(truth_path), read_camera(recovered)
    result.update(compare(truth, got))
    if motion is not None:
        result.update(joint_gap(truth, got, motion))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="keep the clips here")
    parser.add_argument("--size", default="1440x1080")
    parser.add_argument("--clip", default=DEFAULT_CLIP, help="Bandai clip for the person cases")
    parser.add_argument("--cases", default="board,lens,person,person-lens")
    args = parser.parse_args()
    clip = MOCAP / args.clip
    cases = args.cases.split(",")
    if not clip.exists():
        cases = [c for c in cases if not c.startswith("person")]
        print(f"(no {clip}: person cases skipped)")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        results = [run_case(name, out, args.size, clip) for name in cases]
    print()
    for r in results:
        line = (
            f"{r['case']:12s} fx {r['fx_pct']:+.3f}% fy {r['fy_pct']:+.3f}% cx {r['cx_pct']:+.3f}%"
            f" cy {r['cy_pct']:+.3f}% | k1 {r['k1']:+.4f} ({r['k1_true']:+.2f})"
            f" k2 {r['k2']:+.4f} ({r['k2_true']:+.2f}) | position {r['position_cm']:.3f} cm"
            f" rotation {r['rotation_deg']:.4f} deg | RMS {r['rms_px']:.3f} px,"
            f" {r['n_views']} views | calibrate {r['calibrate_s']:.1f} s"
        )
        if "joint_gap_max_px" in r:
            line += (
                f" | joints {r['joint_gap_mean_px']:.3f} / {r['joint_gap_max_px']:.3f} px"
                f" ({r['joints_in_view']} in view)"
            )
        print(line)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
