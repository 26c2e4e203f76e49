"""Check that pose.bvh agrees with the picture on many clips (one per Bandai Namco motion kind).

    .venv/bin/python benchmarks/check_synth_truth.py [--size 480x360] [--frames 0:150]

For each clip it runs `synth` in-process, reads back pose.bvh, camera.json and masks/, and
reports the share of frames in which the head, hand and foot joints project inside the mask.
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.camera import read_camera
from mirrorfit.io.masks import read_masks
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig, parse_size

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai-namco-1"
JOINTS = ("head", "hand_l", "hand_r", "foot_l", "foot_r")


def joint_hit_rates(clip_dir: Path) -> dict[str, float]:
    pose = read_bvh(clip_dir / "pose.bvh")
    camera = read_camera(clip_dir / "camera.json")
    masks = read_masks(clip_dir / "masks")
    roles = find_roles(pose.skeleton)
    world, _ = forward_kinematics(pose.skeleton, pose.values)
    width, height = camera.image_size
    rates = {}
    for role in JOINTS:
        pixels, _ = camera.project(world[:, roles[role]])
        cols, rows = np.rint(pixels[:, 0]).astype(int), np.rint(pixels[:, 1]).astype(int)
        inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        hits = [inside[i] and masks[i][rows[i], cols[i]] == 255 for i in range(pose.n_frames)]
        rates[role] = float(np.mean(hits))
    return rates


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="480x360")
    parser.add_argument("--frames", default="0:150")
    parser.add_argument("--root", default="center")
    args = parser.parse_args()
    if not MOCAP.is_dir():
        print("../shared/mocap/bandai-namco-1 is absent", file=sys.stderr)
        return 1
    clips = sorted({p.name.rsplit("_", 2)[0]: p for p in sorted(MOCAP.glob("*.bvh"))}.values())
    worst = 1.0
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            out = Path(tmp) / clip.stem
            config = SynthConfig(size=parse_size(args.size), frames=args.frames, root=args.root)
            stage.run(clip, out, config)
            rates = joint_hit_rates(out)
            worst = min(worst, *rates.values())
            cells = " ".join(f"{k}={v:.3f}" for k, v in rates.items())
            print(f"{clip.name:45s} {cells}", flush=True)
    print(f"worst joint-in-mask rate over all clips: {worst:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
