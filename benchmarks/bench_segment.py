"""Benchmark `train-seg` + `segment` on synth clips of `report` motions, against OpenCV.

    /work/main/.venv/bin/python benchmarks/bench_segment.py [--cache DIR] [--frames 120]
        [--size 1440x1080] [--parts take,paper,room,ablation,speed,memory]

Renders (once, cached in DIR) clips with `synth` (dynamic background) from two motions of the
`report` split in ../shared/mocap/splits.toml and reports, as a user runs the commands:
  take      train on frames 0:20 of clip A, segment clip B (another motion, same --seed: the
            same room, suit and moving objects);
  paper     train on frames 0:20 of clip A, segment all of clip A (the paper's protocol);
  room      the model of room 1 on clip B rendered with another --seed (another room);
  ablation  `take` with each of the five terms off, without post-processing, and the
            coarse-to-fine bands against one full-resolution solve on the first frames;
  speed     frames/s of the whole `segment` command (decode, solve, PNG writing) and its
            CPU seconds per frame, with the per-part solver-thread CPU milliseconds it
            reports (--timings); with --baseline DIR, the same for another checkout,
            interleaved, and the ratio (the machine may be loaded: compare in one run);
  memory    peak memory of `segment` over 300 and 3000 frames of a looped video.
Each figure: mean and worst IoU, the share of misclassified pixels (mean and worst frame),
and OpenCV's MOG2 and KNN background subtractors on the same clip as references (raw, and
with the same largest-component clean-up). The machine may be shared: fps are as measured.
"""

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_synth import run_measured  # noqa: E402

from mirrorfit.io.video import VideoWriter, read_frames  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
SPLITS = ROOT.parent / "shared" / "mocap" / "splits.toml"
MOTION_A = "dataset-1_bow_happy_001.bvh"  # report split
MOTION_B = "dataset-1_guide_proud_001.bvh"  # report split
ROOM_1, ROOM_2 = 11, 12  # seeds not used while tuning (tuning used 1 and 2, train motions)
MIRRORFIT = [sys.executable, "-c", "import sys; sys.argv[0] = 'mirrorfit'; "
             "from cli.main import main; main()"]  # fmt: skip
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def mirrorfit(*args, measure: bool = False, tree: Path = ROOT):
    cmd = [*MIRRORFIT, *map(str, args)]
    if measure:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall, peak, status, err = run_measured_env(cmd, tree)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if status != 0:
            sys.exit(f"failed: {' '.join(cmd)}\n{err}")
        return wall, peak, cpu, err
    env = {**ENV, "PYTHONPATH": str(tree)}
    result = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{result.stderr}")
    return result.stderr


def run_measured_env(cmd, tree: Path = ROOT):
    old, cwd = os.environ.get("PYTHONPATH"), os.getcwd()
    os.environ["PYTHONPATH"] = str(tree)
    os.chdir(tree)  # python -c puts the working directory first on sys.path
    try:
        return run_measured(cmd)
    finally:
        os.chdir(cwd)
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


def render(cache: Path, motion: str, seed: int, size: str, frames: int) -> Path:
    out = cache / f"{Path(motion).stem}_s{seed}_{size}_{frames}"
    if not (out / "meta.json").exists():
        mirrorfit("synth", "--motion", MOCAP / motion, "--out", out, "--size", size,
                  "--seed", seed, "--frames", f"0:{frames}", "--quiet")  # fmt: skip
    return out


def train(cache: Path, clip: Path, tag: str = "", tree: Path = ROOT) -> Path:
    model = cache / f"model_{clip.name}{tag}.npz"
    if not model.exists():
        masks = cache / f"drawn_{clip.name}"
        masks.mkdir(exist_ok=True)
        for i in range(20):  # what a user draws: 20 successive masks
            shutil.copy(clip / "masks" / f"{i:06d}.png", masks)
        mirrorfit("train-seg", "--video", clip / "video.mp4", "--masks", masks, "--out", model,
                  "--quiet", tree=tree)  # fmt: skip
    return model


def scores(pred_masks, clip: Path, start: int = 0) -> dict:
    ious, wrong = [], []
    for i, pred in enumerate(pred_masks, start):
        truth = cv2.imread(str(clip / "masks" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        union = (pred | truth).sum()
        ious.append((pred & truth).sum() / union if union else 1.0)
        wrong.append((pred ^ truth).mean())
    ious, wrong = np.array(ious), np.array(wrong)
    return {
        "frames": len(ious),
        "mean_iou": round(float(ious.mean()), 4),
        "worst_iou": round(float(ious.min()), 4),
        "worst_frame": int(start + ious.argmin()),
        "frames_below_0.90": int((ious < 0.9).sum()),
        "misclassified_pct": round(100 * float(wrong.mean()), 3),
        "worst_misclassified_pct": round(100 * float(wrong.max()), 3),
    }


def read_pred(folder: Path, start: int, stop: int):
    for i in range(start, stop):
        yield cv2.imread(str(folder / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127


def n_frames(clip: Path) -> int:
    return json.loads((clip / "meta.json").read_text())["n_frames"]


def segment(cache, clip, model, config: dict | None = None, frames: str | None = None, tag=""):
    out = cache / "pred" / f"{clip.name}_{model.stem}{tag}"
    shutil.rmtree(out, ignore_errors=True)
    args = ["segment", "--video", clip / "video.mp4", "--model", model, "--out", out, "--quiet"]
    if config:
        cfg = cache / "pred" / f"{clip.name}{tag}.toml"
        cfg.write_text(
            "[segment]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in config.items())
        )
        args += ["--config", cfg]
    if frames:
        args += ["--frames", frames]
    mirrorfit(*args)
    start, stop = (int(v) for v in frames.split(":")) if frames else (0, n_frames(clip))
    return scores(read_pred(out, start, stop), clip, start)


def largest(mask: np.ndarray) -> np.ndarray:
    count, comp, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return mask
    return comp == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def opencv_reference(clip: Path, kind: str, clean: bool) -> dict:
    """MOG2 / KNN with OpenCV's defaults over the clip from its first frame (shadows = 0)."""
    sub = (
        cv2.createBackgroundSubtractorMOG2()
        if kind == "MOG2"
        else cv2.createBackgroundSubtractorKNN()
    )

    def masks():
        for frame in read_frames(clip / "video.mp4"):
            fg = sub.apply(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)) == 255
            yield largest(fg) if clean else fg

    return scores(masks(), clip)


def row(name: str, s: dict) -> str:
    return (f"| {name} | {s['frames']} | {s['mean_iou']:.4f} | {s['worst_iou']:.4f} | "
            f"{s['frames_below_0.90']} | {s['misclassified_pct']:.3f} | "
            f"{s['worst_misclassified_pct']:.3f} |")  # fmt: skip


HEADER = ("| run | frames | mean IoU | worst IoU | frames < 0.90 | misclassified % | "
          "worst misclassified % |\n|---|---|---|---|---|---|---|")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("/work/data/seg/bench"))
    parser.add_argument("--frames", type=int, default=120, help="frames per rendered clip")
    parser.add_argument("--size", default="1440x1080")
    parser.add_argument("--parts", default="take,paper,room,ablation,speed,memory")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument(
        "--baseline", type=Path, default=None,
        help="speed: also time this checkout of mirrorfit (e.g. a `git worktree` of an older "
        "commit), interleaved with this tree's runs, and give the ratio",
    )  # fmt: skip
    parser.add_argument("--speed-repeat", type=int, default=2, help="speed: runs per tree")
    parser.add_argument(
        "--only", default=None, help="ablation: run only the variants whose names contain this"
    )
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    report = set(tomllib.loads(SPLITS.read_text())["report"])
    assert MOTION_A in report and MOTION_B in report
    cache = args.cache
    (cache / "pred").mkdir(parents=True, exist_ok=True)
    results: dict = {}
    clip_a = render(cache, MOTION_A, ROOM_1, args.size, args.frames)
    clip_b = render(cache, MOTION_B, ROOM_1, args.size, args.frames)
    model = train(cache, clip_a)
    print(f"clips: A = {clip_a.name}, B = {clip_b.name}; model from frames 0:20 of A\n")
    if "take" in parts:
        print("## Another take in the same room (train A 0:20, segment B)\n" + HEADER)
        s = results["take"] = segment(cache, clip_b, model)
        print(row("mirrorfit segment", s))
        for kind in ("MOG2", "KNN"):
            for clean in (False, True):
                name = f"{kind}{' + largest component' if clean else ''}"
                results[f"take_{name}"] = r = opencv_reference(clip_b, kind, clean)
                print(row(name, r))
        print()
    if "paper" in parts:
        print("## The paper's protocol (train A 0:20, segment all of A)\n" + HEADER)
        results["paper"] = s = segment(cache, clip_a, model)
        print(row("mirrorfit segment", s))
        results["paper_after_training_frames"] = s = segment(
            cache, clip_a, model, frames=f"20:{n_frames(clip_a)}", tag="_after20"
        )
        print(row("the same, frames 20: only", s) + "\n")
    if "room" in parts:
        clip_c = render(cache, MOTION_B, ROOM_2, args.size, args.frames)
        print(f"## Another room (model of room {ROOM_1} on B rendered with seed {ROOM_2})\n"
              + HEADER)  # fmt: skip
        results["room"] = s = segment(cache, clip_c, model)
        print(row("mirrorfit segment, model of room 1", s))
        model_c = train(cache, clip_c)
        results["room_own_model"] = s = segment(cache, clip_c, model_c, tag="_own")
        print(row("for comparison: trained on 0:20 of this clip", s))
        for kind in ("MOG2", "KNN"):
            results[f"room_{kind}"] = r = opencv_reference(clip_c, kind, True)
            print(row(f"{kind} + largest component", r))
        print()
    if "ablation" in parts:
        print("## Ablations (another take: train A 0:20, segment B)\n" + HEADER)
        from mirrorfit.segment.config import SegmentConfig

        defaults = SegmentConfig()
        variants = {"default": {}}
        for term in "CNGMT":  # each term switched from its default
            on = defaults.uses(term)
            variants[f"{'without' if on else 'with'} {term}"] = {f"use_{term.lower()}": not on}
        variants["without post-processing"] = {"largest_component": False,
                                               "fill_holes_max_area": 0.0}  # fmt: skip
        variants["without the prior"] = {"use_prior": False}
        variants["without the shape prior"] = {"shape_weight": 0.0}
        variants["without the room's background image"] = {"background_weight": 0.0}
        variants["coarse solve over the whole frame"] = {"search_margin_px": 0}
        variants["without the edge snap"] = {"edge_snap_px": 0}
        variants["no full-resolution cut (edge snap only)"] = {"band_px": [3, 0]}
        variants["without the thin parts cut"] = {"thin_part_px": 0}
        variants["history without post-processing"] = {"clean_history": False}
        variants["shape prior's inside bonus"] = {"shape_inside_weight": 1.0}
        variants["8-connected graph"] = {"connectivity": 8}
        for name, cfg in variants.items():
            if args.only and args.only not in name:
                continue
            results[f"ablation {name}"] = s = segment(cache, clip_b, model, cfg, tag="_abl")
            print(row(name, s))
        few = "0:8"
        solves = {
            "bands 1/8 -> 1/2 -> 1/1 (default)": {},
            "bands 1/4 -> 1/1": {"scales": [4, 1], "band_px": [5]},
            "one full-resolution solve": {"scales": [1], "band_px": []},
        }
        for name, cfg in solves.items():
            if args.only and args.only not in name:
                continue
            t = time.perf_counter()
            s = segment(cache, clip_b, model, cfg, frames=few, tag="_solve")
            s["seconds"] = round(time.perf_counter() - t, 1)
            results[f"solve {name}"] = s
            print(row(f"{name}, frames {few} ({s['seconds']} s)", s))
        print()
    if "speed" in parts:
        print("## Speed: the whole `segment` command on B")
        trees = [("this tree", ROOT, model)]
        if args.baseline:  # its own model: an older checkout may not read this one's
            base = args.baseline.resolve()
            trees.append(("baseline", base, train(cache, clip_a, "_baseline", tree=base)))
        frames = n_frames(clip_b)
        runs: dict = {name: [] for name, _, _ in trees}
        for _ in range(args.speed_repeat):
            for name, tree, tree_model in trees:  # interleaved: both see the same load
                out = cache / "pred" / "speed"
                shutil.rmtree(out, ignore_errors=True)
                wall, peak, cpu, err = mirrorfit(
                    "segment", "--video", clip_b / "video.mp4", "--model", tree_model,
                    "--out", out, "--quiet", "--timings", measure=True, tree=tree,
                )  # fmt: skip
                timings = json.loads(err.strip().splitlines()[-1])
                runs[name].append({
                    "wall_s": wall, "frames_per_s": frames / wall,
                    "cpu_ms_per_frame": 1000 * cpu / frames, "peak_mb": peak,
                    "solver_frames_per_s": timings["frames_per_second"],
                    "ms_per_frame": timings["ms"], "load_average": os.getloadavg()[0],
                })  # fmt: skip
        for name, _, _ in trees:
            rs = runs[name]

            def mean(key, rs=rs):
                return sum(r[key] for r in rs) / len(rs)

            parts_ms = {
                k: round(sum(r["ms_per_frame"][k] for r in rs) / len(rs), 2)
                for k in rs[0]["ms_per_frame"]
                if k != "nodes"
            }
            results[f"speed {name}"] = {
                "frames": frames, "runs": len(rs), "wall_s": round(mean("wall_s"), 2),
                "frames_per_s": round(mean("frames_per_s"), 2),
                "best_frames_per_s": round(max(r["frames_per_s"] for r in rs), 2),
                "solver_frames_per_s": round(mean("solver_frames_per_s"), 2),
                "cpu_ms_per_frame": round(mean("cpu_ms_per_frame"), 1),
                "peak_mb": round(mean("peak_mb")), "ms_per_frame": parts_ms,
                "load_average": round(mean("load_average"), 1),
            }  # fmt: skip
            r = results[f"speed {name}"]
            print(f"{name}: {frames} frames {args.size}, {r['runs']} runs: {r['wall_s']:.1f} s "
                  f"wall = {r['frames_per_s']:.2f} frames/s (best {r['best_frames_per_s']:.2f}; "
                  f"{r['solver_frames_per_s']:.2f} after start-up), {r['cpu_ms_per_frame']:.1f} "
                  f"ms CPU per frame (all threads + ffmpeg), peak {r['peak_mb']} MB; load "
                  f"average {r['load_average']} on {os.cpu_count()} cores")  # fmt: skip
            print("  per part (solver-thread CPU ms/frame; *_wait: wall):", json.dumps(parts_ms))
            # CPU per frame by where it runs: the solver's thread (decode's 1/8 image and
            # the PNG writing are on other threads), those other threads of the process,
            # and the rest (ffmpeg's decoding, the frame count, the interpreter's start).
            solver, process = parts_ms["solver_thread_cpu"], parts_ms["process_cpu"]
            r["cpu_ms_by_place"] = where = {
                "solver thread": solver,
                "decoder + writer threads": round(process - solver, 1),
                "ffmpeg + start-up": round(r["cpu_ms_per_frame"] - process, 1),
            }
            print("  CPU ms/frame by place:", json.dumps(where))
        if args.baseline:
            a, b = results["speed this tree"], results["speed baseline"]
            ratio = {
                "wall": round(a["wall_s"] / b["wall_s"], 3),
                "cpu": round(a["cpu_ms_per_frame"] / b["cpu_ms_per_frame"], 3),
            }
            results["speed ratio this/baseline"] = ratio
            print(f"this tree / baseline: wall x{ratio['wall']}, CPU per frame x{ratio['cpu']}")
        print()
    if "memory" in parts:
        print("## Memory: peak RSS of `segment` over 300 and 3000 frames (looped video)")
        small = cache / "loop_480x360"
        small.mkdir(exist_ok=True)
        looped = small / "loop3000.mp4"
        if not looped.exists():
            frames = [cv2.resize(f, (480, 360), interpolation=cv2.INTER_AREA)
                      for f in read_frames(clip_b / "video.mp4")]  # fmt: skip
            with VideoWriter(looped, 25, (480, 360)) as writer:
                for i in range(3000):
                    k = i % (2 * len(frames) - 2)  # forwards then backwards: no jump
                    writer.write(frames[k if k < len(frames) else 2 * len(frames) - 2 - k])
            masks = small / "masks"
            masks.mkdir(exist_ok=True)
            for i in range(20):
                m = cv2.imread(str(clip_b / "masks" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
                m = cv2.resize(m, (480, 360), interpolation=cv2.INTER_AREA)
                cv2.imwrite(str(masks / f"{i:06d}.png"), np.where(m > 127, 255, 0).astype(np.uint8))
        small_model = small / "seg.npz"
        if not small_model.exists():
            mirrorfit("train-seg", "--video", looped, "--masks", small / "masks", "--frames",
                      "0:20", "--out", small_model, "--quiet")  # fmt: skip
        for count in (300, 3000):
            out = small / f"pred{count}"
            shutil.rmtree(out, ignore_errors=True)
            wall, peak, cpu, _ = mirrorfit(
                "segment", "--video", looped, "--model", small_model, "--out", out,
                "--frames", f"0:{count}", "--quiet", measure=True,
            )  # fmt: skip
            results[f"memory_{count}"] = {"peak_mb": round(peak, 1), "wall_s": round(wall, 1)}
            print(f"{count} frames 480x360: peak {peak:.0f} MB (python + ffmpeg), {wall:.1f} s")
            shutil.rmtree(out, ignore_errors=True)
        print()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
