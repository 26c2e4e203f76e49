"""The subject's height in the image over every frame of a joined training clip, without
rendering it all.

    PYTHONPATH=. python benchmarks/check_training_clip.py [--all | --joined X.bvh | BVH ...]
        [--size 720x540] [--sample 24] [--root center]

Plans the clip exactly as `synth` does (same joins, cuts, framing and camera; mirrorfit's
plan_clip), skins every body vertex in every frame (chunked, vectorised), projects them
through the fitted camera and reports min / median / max of the per-frame height share
(vertical extent of the projection / image height), and how many frames fall outside 60-85 %.
Then it renders `--sample` frames spread over the clip (the synth renderer, masks from the
same render) and compares the masks' vertical extents with the projected figure, so the
check measures what is drawn.

--all joins bandai-namco-1's 174 clips in file order as separate motions; --joined writes
them first into one BVH (173 joins, found as cuts) and renders that.
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mirrorfit.body import skinning_matrices
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.render import SuitRenderer
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion
from mirrorfit.stages import synth as stage
from mirrorfit.synth.config import SynthConfig, parse_size

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai-namco-1"
LOW, HIGH = 0.60, 0.85


def projected_shares(clip, chunk: int = 32) -> np.ndarray:
    """(F,) vertical extent of all skinned vertices' projection / image height."""
    body, camera, motion = clip.body, clip.camera, clip.motion
    verts = np.asarray(body.vertices, dtype=np.float32)
    joints, weights = body.skin_joints, np.asarray(body.skin_weights, dtype=np.float32)
    P = (camera.K @ np.concatenate([camera.R, camera.t.reshape(3, 1)], axis=1)).astype(np.float32)
    shares = np.empty(motion.n_frames)
    for start in range(0, motion.n_frames, chunk):
        pos, rot = forward_kinematics(motion.skeleton, motion.values[start : start + chunk])
        mats = skinning_matrices(body, pos, rot).astype(np.float32)[:, :, :3, :]
        world = np.zeros((len(mats), len(verts), 3), dtype=np.float32)
        for k in range(joints.shape[1]):
            m = mats[:, joints[:, k]]
            world += weights[None, :, k, None] * (
                np.einsum("fvab,vb->fva", m[..., :3], verts) + m[..., 3]
            )
        image = world @ P[:, :3].T + P[:, 3]
        v = image[..., 1] / image[..., 2]
        shares[start : start + len(mats)] = (v.max(axis=1) - v.min(axis=1)) / camera.image_size[1]
    return shares


def rendered_shares(clip, config: SynthConfig, frames: np.ndarray) -> np.ndarray:
    """(n,) vertical extent of the rendered mask / image height, frames rendered alone."""
    per_m = 100.0 / clip.unit_cm
    out = np.empty(len(frames))
    with SuitRenderer(
        clip.body,
        clip.camera,
        clip.pattern,
        clip.backdrop,
        config.body.skin_rgb,
        samples=config.samples,
        near=config.camera.near_m * per_m,
        far=config.camera.far_m * per_m,
    ) as renderer:
        pos, rot = forward_kinematics(clip.motion.skeleton, clip.motion.values[frames])
        mats = skinning_matrices(clip.body, pos, rot)
        for i, f in enumerate(frames):
            rgba = renderer.render_rgba(mats[i], stage.frame_look(clip, config, int(f)))
            rows = np.flatnonzero(renderer.mask_from_coverage(rgba).any(axis=1))
            out[i] = (rows[-1] - rows[0] + 1) / config.size[1] if len(rows) else 0.0
    return out


def summary(shares: np.ndarray) -> dict:
    return {
        "frames": int(len(shares)),
        "min": round(float(shares.min()), 4),
        "median": round(float(np.median(shares)), 4),
        "max": round(float(shares.max()), 4),
        "below_60": int((shares < LOW).sum()),
        "above_85": int((shares > HIGH).sum()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bvh", nargs="*", type=Path)
    parser.add_argument("--all", action="store_true", help="bandai-namco-1's 174 clips")
    parser.add_argument("--joined", action="store_true", help="with --all: as one BVH")
    parser.add_argument("--size", default="720x540")
    parser.add_argument("--root", default="center")
    parser.add_argument("--sample", type=int, default=24, help="frames to render and compare")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    paths = sorted(MOCAP.glob("*.bvh")) if args.all else args.bvh
    if not paths:
        parser.error("give BVH files or --all")
    config = SynthConfig(size=parse_size(args.size), root=args.root, seed=args.seed)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="check_training_clip.") as tmp:
        if args.joined:
            motions = [read_bvh(p) for p in paths]
            values = np.concatenate([m.values for m in motions])
            joined = Path(tmp) / "joined.bvh"
            write_bvh(joined, Motion(motions[0].skeleton, values, motions[0].frame_time))
            paths = [joined]
        clip = stage.plan_clip(stage.read_pieces(paths, config), config)
    t_plan = time.perf_counter() - t0
    shares = projected_shares(clip)
    t_project = time.perf_counter() - t0 - t_plan
    report = {
        "motions": len(paths),
        "segments": len(clip.segments),
        "size": args.size,
        "plan_s": round(t_plan, 1),
        "project_s": round(t_project, 1),
        "projected": summary(shares),
    }
    if args.sample:
        # The sample: evenly spread frames plus the extremes of the projected figure.
        spread = np.linspace(0, clip.motion.n_frames - 1, max(args.sample - 2, 1)).astype(int)
        frames = np.unique(np.concatenate([spread, [shares.argmin(), shares.argmax()]]))
        drawn = rendered_shares(clip, config, frames)
        gap = drawn - shares[frames]
        report["rendered_sample"] = summary(drawn)
        report["rendered_minus_projected_px"] = {
            "max_abs": round(float(np.abs(gap).max() * config.size[1]), 2),
            "mean": round(float(gap.mean() * config.size[1]), 2),
        }
    print(json.dumps(report, indent=1))
    inside = report["projected"]["below_60"] == 0 and report["projected"]["above_85"] == 0
    return 0 if inside else 1


if __name__ == "__main__":
    sys.exit(main())
