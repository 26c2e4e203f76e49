"""reconstruct's pose step (`_poses`: temporal prior, decoding, rigid correction, limb
corrections) validated fast inside the train split, for one or more fold models at once.

Each validation clip's regressed pose vectors and features (skin blobs detected in its video
once) are cached under --cache; each `--variant` (reconstruct config keys, `table.key=value,
...`, as benchmarks/val_reconstruct.py) then runs only `_poses` and the evaluation, so a
variant costs seconds. The fold models come from val_reconstruct.py (which trains them);
the same variants run for every `--model`, so a correction that helps one descriptor is
measured on the others too. Prints frame-weighted mean angular error (deg) and PA-MPJPE (mm).

    PYTHONPATH=$PWD python benchmarks/val_poses.py --clips /work/data/pose720/train \\
        --features-name features_cur.npz --val-styles old,sad \\
        --model fc+hog=/work/data/pose3/val_a/rvm_fc+hog_1500.npz \\
        --model silhouette=/work/data/pose4/val_a_sil/rvm_silhouette_1500.npz \\
        --cache /work/data/pose4/cache_a --variant "" --variant limbs.enabled=false
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.val_reconstruct import variant_config  # noqa: E402
from mirrorfit.evaluate.compare import compare_motions  # noqa: E402
from mirrorfit.io.bvh import read_bvh  # noqa: E402
from mirrorfit.io.camera import read_camera  # noqa: E402
from mirrorfit.io.features import read_features, write_features  # noqa: E402
from mirrorfit.io.rvm_model import load_pose_model  # noqa: E402
from mirrorfit.reconstruct.config import ReconstructConfig  # noqa: E402
from mirrorfit.stages import reconstruct as rs  # noqa: E402


def cached_track(folder: Path, features_name: str, model, cache: Path):
    """The clip's features (with skin blobs) and regressed pose vectors, computed once."""
    feats_path, vec_path = cache / f"{folder.name}.npz", cache / f"{folder.name}.vectors.npy"
    if not vec_path.exists():
        features = read_features(folder / features_name)
        if model.skin is not None and features.skin_offsets is None:
            stream = rs._VideoStream(folder / "video.mp4")
            features = rs._skin_from_video(stream, features, model, ReconstructConfig())
            stream.close()
        vectors = np.asarray(model.predict_vectors(features), dtype=np.float64)
        write_features(feats_path, features)
        np.save(vec_path, vectors)
    features = read_features(feats_path)
    vectors = np.load(vec_path)
    track = rs._Track()
    track.extend((features, vectors))
    return track, features


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=Path, required=True)
    parser.add_argument("--features-name", default="features.npz")
    parser.add_argument("--val-styles", default="old,sad")
    parser.add_argument("--val-motions", default="")
    parser.add_argument("--model", action="append", required=True, help="label=path")
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--per-joint", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    styles = set(filter(None, args.val_styles.split(",")))
    motions = set(filter(None, args.val_motions.split(",")))
    folders = sorted(p.parent for p in args.clips.glob(f"*/{args.features_name}"))
    val = [f for f in folders if f.name.split("_")[2] in styles or f.name.split("_")[1] in motions]
    truths = {f: read_bvh(f / "pose.bvh") for f in val}
    cameras = {f: read_camera(f / "camera.json") for f in val}
    report: dict = {}
    for spec in args.model:
        label, path = spec.split("=", 1)
        model = load_pose_model(path)
        cache = args.cache / label
        cache.mkdir(parents=True, exist_ok=True)
        tracks = {f: cached_track(f, args.features_name, model, cache) for f in val}
        for text in args.variant or [""]:
            config = variant_config(text)
            frames = angular = pa = 0.0
            joint_err: dict[str, float] = {}
            t0 = time.perf_counter()
            n_posed = 0
            for folder in val:
                track, features = tracks[folder]
                fps = features.fps
                motion, *_ = rs._poses(
                    track, model, cameras[folder], 1.0 / fps, config, folder / "video.mp4"
                )
                n_posed += motion.n_frames
                c = compare_motions(truths[folder], motion)
                n = motion.n_frames
                frames += n
                angular += c.mean_angular_deg * n
                pa += c.mean_pa_mpjpe_mm * n
                for name, err, reg in zip(c.joints, c.euler_deg, c.regressed, strict=True):
                    if reg:
                        joint_err[name] = joint_err.get(name, 0.0) + err * n
                for name, err in zip(c.position_labels, c.pa_mpjpe_mm, strict=True):
                    joint_err["pa:" + name] = joint_err.get("pa:" + name, 0.0) + err * n
            ms = 1000.0 * (time.perf_counter() - t0) / max(n_posed, 1)
            key = f"{label}|{text}"
            report[key] = {"frames": frames, "angular": angular / frames, "pa": pa / frames}
            print(
                f"{label:10s} {text or '(defaults)':60s} {angular / frames:6.3f} deg  "
                f"PA {pa / frames:6.2f} mm  ({ms:.2f} ms/frame incl. eval)",
                flush=True,
            )
            if args.per_joint:
                print("   " + " ".join(f"{k}:{v / frames:.1f}" for k, v in joint_err.items()))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
