"""Reconstruct settings validated inside the train split (never the report split).

Trains one model on the train-split clips outside the validation fold (styles in
--val-styles, motions in --val-motions), with the skin clips for the skin classifier, then
reconstructs each validation clip from its cached features (skin blobs from the video) under
each `--variant` of reconstruct's config (`table.key=value,...`, e.g. limbs.enabled=true)
and prints frame-weighted mean angular error (deg) and PA-MPJPE (mm) per variant.

    PYTHONPATH=$PWD python benchmarks/val_reconstruct.py --clips /work/data/pose720/train \\
        --skin-clips /work/data/pose720/skin --features-name features_cur.npz \\
        --val-styles old,sad --out /work/data/pose3/val_a \\
        --variant "" --variant limbs.enabled=true
"""

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mirrorfit.config import from_dict, load_config  # noqa: E402
from mirrorfit.io.bvh import read_bvh  # noqa: E402
from mirrorfit.reconstruct.config import ReconstructConfig  # noqa: E402
from mirrorfit.rvm.config import TrainRVMConfig  # noqa: E402
from mirrorfit.stages import evaluate as evaluate_stage  # noqa: E402
from mirrorfit.stages import reconstruct as reconstruct_stage  # noqa: E402
from mirrorfit.stages import train_rvm  # noqa: E402


def parse_value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def variant_config(text: str) -> ReconstructConfig:
    tables: dict = {}
    for item in filter(None, text.split(",")):
        key, value = item.split("=")
        *path, name = key.split(".")
        table = tables
        for part in path:
            table = table.setdefault(part, {})
        table[name] = parse_value(value)
    config = from_dict(ReconstructConfig, tables, "variant")
    config.validate()
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=Path, required=True)
    parser.add_argument("--skin-clips", type=Path, required=True)
    parser.add_argument("--features-name", default="features.npz")
    parser.add_argument("--val-styles", default="old,sad")
    parser.add_argument("--val-motions", default="")
    parser.add_argument("--descriptor", default="fc+hog")
    parser.add_argument("--basis", type=int, default=1500)
    parser.add_argument("--train-config", type=Path, default=None)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--variant", action="append", default=[])
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    styles = set(filter(None, args.val_styles.split(",")))
    motions = set(filter(None, args.val_motions.split(",")))
    folders = sorted(p.parent for p in args.clips.glob(f"*/{args.features_name}"))

    def held_out(folder: Path) -> bool:
        return folder.name.split("_")[2] in styles or folder.name.split("_")[1] in motions

    val = [f for f in folders if held_out(f)]
    train = [f for f in folders if not held_out(f)]
    skin_folders = sorted(p.parent for p in args.skin_clips.glob(f"*/{args.features_name}"))
    skin = [f for f in skin_folders if not held_out(f)]
    model = args.out / f"rvm_{args.descriptor}_{args.basis}.npz"
    print(f"{len(train)} training clips (+{len(skin)} skin clips), {len(val)} validation clips")
    if not model.exists():
        clips = [train_rvm.Clip(f / args.features_name, f / "pose.bvh", f / "camera.json")
                 for f in train]  # fmt: skip
        clips += [
            train_rvm.Clip(f / args.features_name, f / "pose.bvh", f / "camera.json",
                           f / "video.mp4", f / "skin")
            for f in skin
        ]  # fmt: skip
        overrides = {"descriptor": {"kind": args.descriptor}, "regressor": {"n_basis": args.basis}}
        config = load_config(TrainRVMConfig, args.train_config, overrides, "train_rvm")
        t0 = time.perf_counter()
        result = train_rvm.run(clips, model, config)
        print(f"trained {model}: {result.n_relevant} relevant, {time.perf_counter() - t0:.0f} s")
    report = {}
    for index, text in enumerate(args.variant or [""]):
        config = variant_config(text)
        preds = args.out / f"variant{index}"
        preds.mkdir(exist_ok=True)
        frames = angular = pa = 0.0
        for folder in val:
            pred = preds / f"{folder.name}.bvh"
            reconstruct_stage.run(
                folder / "video.mp4", model, folder / "camera.json", pred,
                features=folder / args.features_name, config=config,
            )  # fmt: skip
            c = evaluate_stage.run([pred], folder / "pose.bvh").comparisons[0]
            n = read_bvh(pred).n_frames
            frames += n
            angular += c.mean_angular_deg * n
            pa += c.mean_pa_mpjpe_mm * n
        report[text] = {"frames": frames, "angular": angular / frames, "pa": pa / frames}
        print(f"{text or '(defaults)':50s} {angular / frames:6.2f} deg  PA {pa / frames:5.1f} mm",
              flush=True)  # fmt: skip
    (args.out / "val.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
