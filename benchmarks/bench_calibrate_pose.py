"""Reconstruct through a calibrated camera and through the true one: do the scores agree?

    .venv/bin/python benchmarks/bench_calibrate_pose.py --rvm rvm.npz --out DIR CLIP...

CLIP is a `synth` person clip folder (video.mp4, camera.json, pose.bvh, and features.npz or
masks/). For each clip: a 9x6 board with 0.1 m squares is rendered through the clip's own
camera (`synth_board.run(camera=...)`), `mirrorfit calibrate` recovers the camera from that
board clip alone, and `mirrorfit reconstruct` runs twice, through the true and through the
recovered camera.json; `mirrorfit evaluate` scores both BVHs against the clip's pose.bvh.
The issue's bar: mean angular error and PA-MPJPE within 2 % of each other. Where the clip
holds a cloth.npz (`mirrorfit simulate --pose pose.bvh`), `mirrorfit composite` also runs
through both cameras, and the garment's pixels (those the composite changes by more than 24
levels from the input) are compared: their overlap (IoU) and the share of pixels that differ.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from mirrorfit.io.camera import read_camera  # noqa: E402
from mirrorfit.io.video import read_frames  # noqa: E402
from mirrorfit.stages import synth_board  # noqa: E402
from mirrorfit.synth.board import parse_board  # noqa: E402
from mirrorfit.synth.config import load_synth_config  # noqa: E402


def mirrorfit(*args, quiet: bool = False) -> None:
    print("  $ mirrorfit " + " ".join(map(str, args)), flush=True)
    command = [sys.executable, "-c", "from cli.main import main; main()", *map(str, args)]
    subprocess.run(
        command, cwd=ROOT, check=True, env={"PYTHONPATH": str(ROOT), "PATH": ""},
        stdout=subprocess.DEVNULL if quiet else None,
    )  # fmt: skip


def scores(pred: Path, truth: Path, out: Path) -> dict:
    mirrorfit("evaluate", "--pred", pred, "--truth", truth, "--json", out, quiet=True)
    first = json.loads(out.read_text())["predictions"][0]
    return {k: first[k] for k in ("mean_angular_error_deg", "pa_mpjpe_mm", "root_error_mm")}


def run_clip(clip: Path, rvm: Path, out: Path, features_name: str) -> dict:
    folder = out / clip.name
    truth_camera = read_camera(clip / "camera.json")
    config = load_synth_config(None, {"size": truth_camera.image_size})
    synth_board.run(parse_board("9x6"), 0.1, folder / "board", config, camera=truth_camera)
    recovered = folder / "recovered.json"
    mirrorfit("calibrate", "--video", folder / "board" / "video.mp4", "--board", "9x6",
              "--square", "0.1", "--out", recovered, "--quiet")  # fmt: skip
    features = clip / features_name
    source = ["--features", features] if features.exists() else ["--masks", clip / "masks"]
    result = {"clip": clip.name}
    for name, camera in (("true", clip / "camera.json"), ("recovered", recovered)):
        pose = folder / f"{name}.bvh"
        mirrorfit("reconstruct", "--video", clip / "video.mp4", "--rvm", rvm, "--camera", camera,
                  *source, "--out", pose, "--quiet")  # fmt: skip
        result[name] = scores(pose, clip / "pose.bvh", folder / f"{name}_scores.json")
    result["rms_px"] = read_camera(recovered).extra.get("rms_px")
    if (clip / "cloth.npz").exists():
        result["garment"] = garment_agreement(clip, recovered, folder)
    return result


def garment_agreement(clip: Path, recovered: Path, folder: Path) -> dict:
    """Composite through the true and the recovered camera; compare the garment's pixels."""
    videos = {}
    for name, camera in (("true", clip / "camera.json"), ("recovered", recovered)):
        videos[name] = folder / f"composite_{name}.mp4"
        mirrorfit("composite", "--video", clip / "video.mp4", "--cloth", clip / "cloth.npz",
                  "--camera", camera, "--pose", clip / "pose.bvh", "--out", videos[name],
                  "--quiet")  # fmt: skip
    inter = union = differ = total = 0
    frames = zip(
        read_frames(clip / "video.mp4"), *(read_frames(v) for v in videos.values()), strict=True
    )
    for source, true, got in frames:
        on_true = np.abs(true.astype(np.int16) - source).max(axis=-1) > 24
        on_got = np.abs(got.astype(np.int16) - source).max(axis=-1) > 24
        inter += np.count_nonzero(on_true & on_got)
        union += np.count_nonzero(on_true | on_got)
        differ += np.count_nonzero(np.abs(true.astype(np.int16) - got).max(axis=-1) > 24)
        total += on_true.size
    return {"garment_iou": inter / max(union, 1), "pixels_differing": differ / total}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="+", type=Path)
    parser.add_argument("--rvm", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--features-name", default="features.npz")
    args = parser.parse_args()
    rows = [run_clip(c, args.rvm, args.out, args.features_name) for c in args.clips]
    print()
    for row in rows:
        true, got = row["true"], row["recovered"]
        angle = got["mean_angular_error_deg"] / true["mean_angular_error_deg"] - 1
        pa = got["pa_mpjpe_mm"] / true["pa_mpjpe_mm"] - 1
        print(
            f"{row['clip']}: angular {true['mean_angular_error_deg']:.3f} (true camera) vs"
            f" {got['mean_angular_error_deg']:.3f} deg (calibrated) {100 * angle:+.2f} %;"
            f" PA-MPJPE {true['pa_mpjpe_mm']:.2f} vs {got['pa_mpjpe_mm']:.2f} mm"
            f" {100 * pa:+.2f} %; root {true['root_error_mm']:.1f} vs"
            f" {got['root_error_mm']:.1f} mm; calibration RMS {row['rms_px']:.3f} px"
        )
        if "garment" in row:
            g = row["garment"]
            print(
                f"  composite: garment pixels IoU {g['garment_iou']:.4f} between the two"
                f" cameras; {100 * g['pixels_differing']:.3f} % of the image differs"
            )
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
