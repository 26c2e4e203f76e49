"""`make bench`: every stage's benchmark on a small standard clip, into benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/run_all.py [--work out/bench] [--out benchmarks/RESULTS.md]
        [--only demo,synth,segment,markers,pose,cloth,composite,calibrate,calibrate_pose,rvm]
        [--note TEXT] [--report-only]

1. demo: the whole chain as `make demo` runs it (`make demo DEMO=WORK/demo`, 480x360, from
   scratch), each stage timed through this script's --time wrapper (the Makefile's TIME):
   frames/s per stage, wall and CPU seconds.
2. Each benchmarks/bench_*.py with quick settings (small sizes, few clips and frames; the
   commands are in RESULTS.md). The demo's clips are the standard clips of bench_markers;
   the scripts that need Bandai clips (segment, pose, composite, calibrate's person case,
   calibrate_pose) take them from ../shared/mocap and are left out without it.
Each script's figures go to WORK/NAME.json (or its stdout to WORK/NAME.log); RESULTS.md is
written from WORK with the machine's CPU, cores, memory, python and date (--report-only
rewrites it from what WORK holds).
"""

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
PY = sys.executable
BENCHES = (
    "demo",
    "synth",
    "segment",
    "markers",
    "pose",
    "cloth",
    "composite",
    "calibrate",
    "calibrate_pose",
    "rvm",
)
NEEDS_MOCAP = {"segment", "pose", "composite", "calibrate_pose"}
POSE_MODEL = "models/rvm_fc+hog_512.npz"
QUICK_POSE_SIZE = (320, 240)  # bench_pose's --size below


def time_command(log: Path, command: list[str]) -> int:
    """Run `command`; append its wall and CPU seconds (children included) to `log` (JSON lines)."""
    t0 = time.perf_counter()
    status = subprocess.call(command)
    wall = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    entry = {"argv": command, "wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime}
    entry["status"] = status
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as fh:
        fh.write(json.dumps(entry) + "\n")
    return status


def commands(work: Path) -> dict[str, list[list[str]]]:
    """Each benchmark's command lines (quick settings)."""
    bench = ROOT / "benchmarks"
    demo = work / "demo"
    pose_clip = sorted((work / "pose" / "cache" / "report").glob("*"))[:1]
    return {
        "demo": [
            ["make", "--no-print-directory", "demo-clean", "demo", f"DEMO={demo}"],
        ],
        "synth": [
            [PY, bench / "bench_synth.py", "--clip", demo / "motion" / "train_walk.bvh",
             "--frames", "0:150", "--size", "480x360"],
            [PY, bench / "bench_synth.py", "--clip", demo / "motion" / "train_walk.bvh",
             "--frames", "0:60", "--size", "1440x1080"],
        ],
        "segment": [
            [PY, bench / "bench_segment.py", "--cache", work / "segment", "--frames", "60",
             "--size", "480x360", "--parts", "take,paper,speed", "--json", work / "segment.json"],
        ],
        "markers": [
            [PY, bench / "bench_markers.py", demo / "test", "--skin-train", demo / "train",
             "--profile", "--json", work / "markers.json"],
        ],
        "pose": [
            [PY, bench / "bench_pose.py", "--cache", work / "pose" / "cache", "--out",
             work / "pose", "--size", "x".join(map(str, QUICK_POSE_SIZE)),
             "--max-train-clips", "12",
             "--max-report-clips", "4", "--rows", "512:fc+hog,512:silhouette",
             "--no-blazepose", "--hd-clips", "0", "--seed1-clips", "1", "--skin-clips", "2"],
        ],
        "cloth": [
            [PY, bench / "bench_cloth.py", "--frames", "100", "--json", work / "cloth.json"],
        ],
        "composite": [
            [PY, bench / "bench_composite.py", "--work", work / "composite", "--clips",
             "walk_happy_001,guide_happy_001", "--size", "1440x1080", "--frames", "0:60",
             "--json", work / "composite.json"],
        ],
        "calibrate": [
            [PY, bench / "bench_calibrate.py", "--out", work / "calibrate", "--size", "720x540",
             "--cases", "board,lens,person"],
        ],
        "calibrate_pose": [
            [PY, bench / "bench_calibrate_pose.py", "--rvm", work / "pose" / POSE_MODEL,
             "--out", work / "calibrate_pose", *pose_clip],
        ],
        "rvm": [
            [PY, bench / "bench_rvm.py", "--frames", "4000", "--basis", "500"],
        ],
    }  # fmt: skip


def run_bench(name: str, work: Path) -> dict:
    entry = {"name": name, "commands": [], "seconds": 0.0, "status": 0}
    if name in NEEDS_MOCAP and not MOCAP.is_dir():
        entry["skipped"] = f"needs {MOCAP}"
        return entry
    if name == "calibrate_pose" and not (work / "pose" / POSE_MODEL).exists():
        entry["skipped"] = "needs the pose benchmark's model (run pose first)"
        return entry
    if name == "calibrate_pose" and QUICK_POSE_SIZE < (720, 540):
        # Through a 320x240 camera the 9x6 board of 0.1 m squares is found in one frame only
        # (calibrate needs 5 views); the full run uses the 720x540 pose clips.
        entry["skipped"] = (
            "the quick pose clips are too small to see the board; full run:"
            " bench_calibrate_pose.py --rvm MODEL --out DIR CLIP... on 720x540 clips"
        )
        return entry
    log = work / f"{name}.log"
    with log.open("w") as out:
        for command in commands(work)[name]:
            command = [str(c) for c in command]
            entry["commands"].append(command)
            print("$ " + " ".join(command), flush=True)
            out.write("$ " + " ".join(command) + "\n")
            out.flush()
            t0 = time.perf_counter()
            status = subprocess.call(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
            entry["seconds"] += time.perf_counter() - t0
            if status != 0:
                entry["status"] = status
                print(f"  {name} failed (status {status}); see {log}", flush=True)
                break
    return entry


def machine() -> dict:
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    mem_kb = next(
        int(line.split()[1])
        for line in Path("/proc/meminfo").read_text().splitlines()
        if line.startswith("MemTotal")
    )
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gb": round(mem_kb / 2**20, 1),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "commit": commit,
    }


# ------------------------------------------------------------------------------ the report


def table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines + [""]


def read_json(path: Path):
    return json.loads(path.read_text()) if path.exists() else None


def stdout_json(log: Path, opener: str):
    """The JSON a script printed last (it starts on a line beginning with `opener`)."""
    if not log.exists():
        return None
    text = log.read_text()
    start = text.rfind("\n" + opener)
    if start < 0:
        return None
    try:
        return json.loads(text[start + 1 :])
    except json.JSONDecodeError:
        return None


def f(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


DEMO_FRAMES = {  # which clip's frame count each stage works through
    "synth": None,  # from its --out
    "train-seg": "train-seg",
    "segment": "test",
    "describe": None,  # from its --video
    "train-rvm": "train",
    "reconstruct": "test",
    "simulate": "test",
    "composite": "test",
    "evaluate": "test",
}


def demo_section(work: Path) -> list[str]:
    log = work / "demo" / "stages.jsonl"
    if not log.exists():
        return []
    demo = work / "demo"
    counts = {}
    for clip in ("train", "test"):
        meta = read_json(demo / clip / "meta.json")
        counts[clip] = meta["n_frames"] if meta else None
    counts["train-seg"] = 20
    rows = []
    for line in log.read_text().splitlines():
        entry = json.loads(line)
        argv = entry["argv"]
        stage = next((a for a in argv if a in DEMO_FRAMES or a == "motion"), None)
        if stage is None:  # not a mirrorfit stage (the README picture)
            name = next((Path(a).name for a in argv if a.endswith(".py")), Path(argv[0]).name)
            rows.append([name, "-", f(entry["wall_s"], 1), f(entry["cpu_s"], 1), "-"])
            continue
        if stage == "motion":
            rows.append([f"motion {argv[argv.index('motion') + 1]}", "-", f(entry["wall_s"], 1),
                         f(entry["cpu_s"], 1), "-"])  # fmt: skip
            continue
        which = DEMO_FRAMES.get(stage)
        if stage == "synth":
            which = "train" if argv[argv.index("--out") + 1].endswith("train") else "test"
        if stage == "describe":
            which = "train" if "/train/" in argv[argv.index("--video") + 1] else "test"
        frames = counts.get(which)
        fps = frames / entry["wall_s"] if frames else None
        label = f"{stage} ({which})" if stage in ("synth", "describe") else stage
        rows.append([label, frames, f(entry["wall_s"], 1), f(entry["cpu_s"], 1), f(fps, 1)])
    total = sum(json.loads(line)["wall_s"] for line in log.read_text().splitlines())
    lines = [
        "## The whole chain (`make demo`, 480x360)",
        "",
        f"Training clip {counts['train']} frames (walk + wave + babble), test clip "
        f"{counts['test']} frames (another wave); stages as the Makefile runs them, "
        f"{total:.0f} s in all (venv set-up not included). Wall seconds include each "
        "command's start-up (imports, Taichi and OpenGL initialisation); CPU seconds count "
        "all its threads and child processes (ffmpeg).",
        "",
    ]
    lines += table(["stage", "frames", "wall (s)", "CPU (s)", "frames/s (wall)"], rows)
    evaluation = read_json(demo / "evaluate.json")
    if evaluation:
        p = evaluation["predictions"][0]
        lines += [
            f"Reconstructed test pose vs truth: mean angular error "
            f"{p['mean_angular_error_deg']:.2f} deg, PA-MPJPE {p['pa_mpjpe_mm']:.1f} mm, "
            f"MPJPE {p['mpjpe_mm']:.1f} mm, root {p['root_error_mm']:.1f} mm.",
            "",
        ]
    return lines


def synth_section(work: Path) -> list[str]:
    log = work / "synth.log"
    if not log.exists():
        return []
    rows = []
    for line in log.read_text().splitlines():
        if line.startswith("[{"):
            for r in json.loads(line):
                rows.append([r["clip"], r["size"], r["frames"], r["wall_s"], r["frames_per_s"],
                             r["peak_mb"]])  # fmt: skip
    lines = ["## synth (`benchmarks/bench_synth.py`)", ""]
    lines += table(["clip", "size", "frames", "wall (s)", "frames/s", "peak MB"], rows)
    return lines


def segment_section(work: Path) -> list[str]:
    data = read_json(work / "segment.json")
    if not data:
        return []
    rows = []
    for key, value in data.items():
        if isinstance(value, dict) and "mean_iou" in value:
            rows.append([key, value.get("frames", "-"), f(value["mean_iou"], 4),
                         f(value.get("worst_iou"), 4)])  # fmt: skip
    lines = ["## segment (`benchmarks/bench_segment.py`, 480x360, 60 frames)", ""]
    lines += table(["case", "frames", "mean IoU", "worst frame IoU"], rows)
    speed = data.get("speed")
    if speed:
        lines += [
            f"Speed: {speed['frames_per_s']} frames/s for the whole command "
            f"({speed['solver_frames_per_s']} after start-up), {speed['cpu_s_per_frame']} CPU "
            f"s per frame, peak {speed['peak_mb']} MB.",
            "",
        ]
    return lines


def markers_section(work: Path) -> list[str]:
    data = read_json(work / "markers.json")
    if not data:
        return []
    a = data["all"]
    lines = ["## markers (`benchmarks/bench_markers.py`, the demo's 480x360 test clip)", ""]
    per_frame = [c.get("ms_per_frame_median") for c in data["clips"].values()]
    lines += table(
        ["detections", "precision", "recall", "class right", "describe ms/frame (median)"],
        [[a["detections"], f(a["precision"], 4), f(a["recall"], 4), f(a["class_right"], 4),
          f(per_frame[0] if per_frame else None)]],
    )  # fmt: skip
    for clip, s in (data.get("skin") or {}).items():
        lines += [
            f"Skin ({Path(clip).name}): pixel precision {s['pixel_precision']:.3f}, recall "
            f"{s['pixel_recall']:.3f}, blobs on skin {s['blobs_on_skin']:.3f}, regions found "
            f"{s['regions_found']:.3f}.",
            "",
        ]
    return lines


def pose_section(work: Path) -> list[str]:
    table_md = work / "pose" / "bench_pose.md"
    if not table_md.exists():
        return []
    body = table_md.read_text().strip().splitlines()
    lines = ["## pose (`benchmarks/bench_pose.py`, 320x240, 12 train and 4 report clips)", ""]
    lines += [line for line in body if line.startswith("|")] + [""]
    lines += [
        "(The script's own note, about the full run's load, does not apply to this quick "
        "run; S = 512 is the smallest basis it offers.)",
        "",
    ]
    return lines


def cloth_section(work: Path) -> list[str]:
    data = read_json(work / "cloth.json")
    if not data:
        return []
    rows = [
        [r["clip"], r["frames"], f(r["frames_per_second"], 1), f(r["compile_s"], 1),
         f(100 * r["max_strain"], 1), f(100 * r["worst_penetrating_fraction"], 2),
         f(100 * r["max_distance_m"], 1), "yes" if r["finite"] else "NO"]
        for r in data["rows"]
    ]  # fmt: skip
    lines = [f"## cloth (`benchmarks/bench_cloth.py`, {data['garment']}, 100 frames a clip, "
             f"{data['arch']})", ""]  # fmt: skip
    lines += table(
        ["clip", "frames", "frames/s", "first frame (s)", "largest strain %",
         "worst frame penetrating %", "farthest (cm)", "finite"],
        rows,
    )  # fmt: skip
    return lines


def composite_section(work: Path) -> list[str]:
    data = read_json(work / "composite.json")
    if not data:
        return []
    rows = []
    for clip, e in data.items():
        if not isinstance(e, dict) or "speed" not in e:
            continue
        s = e["speed"]
        rows.append([
            clip, s["frames"], "x".join(map(str, s["size"])), f(s["fps"], 1),
            f(e["load"][0], 1),
            f"{e.get('agreement_frames_inside', '-')}/{e.get('frames_with_garment', '-')}",
            f"{e.get('hand_interior_changed_px', '-')}/{e.get('hand_interior_px', '-')}",
        ])  # fmt: skip
    lines = ["## composite (`benchmarks/bench_composite.py`, 1440x1080, 60 frames)", ""]
    lines += table(
        ["clip", "frames", "size", "frames/s", "load average", "frames garment inside the "
         "dilated mask", "hand-in-front pixels changed (interior)"],
        rows,
    )  # fmt: skip
    return lines


def calibrate_section(work: Path) -> list[str]:
    data = stdout_json(work / "calibrate.log", "[")
    if not data:
        return []
    rows = [
        [r["case"], f(r["fx_pct"], 3), f(r["fy_pct"], 3), f(r["cx_pct"], 3), f(r["cy_pct"], 3),
         f"{r['k1']:+.4f} ({r['k1_true']:+.2f})", f(r["position_cm"], 3),
         f(r["rotation_deg"], 4), f(r["rms_px"], 3), r["n_views"], f(r["calibrate_s"], 1)]
        for r in data
    ]  # fmt: skip
    lines = ["## calibrate (`benchmarks/bench_calibrate.py`, 720x540)", ""]
    lines += table(
        ["case", "fx %", "fy %", "cx %", "cy %", "k1 (true)", "position (cm)",
         "rotation (deg)", "RMS (px)", "views", "calibrate (s)"],
        rows,
    )  # fmt: skip
    return lines


def calibrate_pose_section(work: Path) -> list[str]:
    data = stdout_json(work / "calibrate_pose.log", "[")
    if not data:
        return []
    rows = [
        [r["clip"], f(r["true"]["mean_angular_error_deg"], 3),
         f(r["recovered"]["mean_angular_error_deg"], 3), f(r["true"]["pa_mpjpe_mm"], 2),
         f(r["recovered"]["pa_mpjpe_mm"], 2), f(r["rms_px"], 3)]
        for r in data
    ]  # fmt: skip
    lines = ["## reconstruct through a calibrated camera (`benchmarks/bench_calibrate_pose.py`)"]
    lines += [""] + table(
        ["clip", "angular, true camera (deg)", "angular, calibrated", "PA-MPJPE true (mm)",
         "PA-MPJPE calibrated", "calibration RMS (px)"],
        rows,
    )  # fmt: skip
    return lines


def rvm_section(work: Path) -> list[str]:
    log = work / "rvm.log"
    if not log.exists():
        return []
    fits = [line for line in log.read_text().splitlines() if line.startswith("fit ")]
    return ["## RVM fit (`benchmarks/bench_rvm.py`, synthetic 4000 x 500)", "", *fits, ""]


SECTIONS = (
    demo_section,
    synth_section,
    segment_section,
    markers_section,
    pose_section,
    cloth_section,
    composite_section,
    calibrate_section,
    calibrate_pose_section,
    rvm_section,
)


def write_report(work: Path, out: Path, note: str) -> None:
    runs = read_json(work / "runs.json") or {}
    m = runs.get("machine") or machine()
    lines = [
        "# Benchmark results (`make bench`)",
        "",
        "Written by `benchmarks/run_all.py` from the quick settings below; the full runs "
        "of each script (larger clips, more of them) are what the README quotes.",
        "",
        f"- Machine: {m['cpu']}, {m['cores']} cores, {m['memory_gb']} GB memory; {m['platform']}",
        f"- Python {m['python']}; commit {m['commit']}",
        f"- Date: {runs.get('started', '-')} to {runs.get('finished', '-')} (UTC); load "
        f"average {runs.get('load_before', '-')} before, {runs.get('load_after', '-')} after",
    ]
    if note:
        lines.append(f"- Note: {note}")
    lines.append("")
    for section in SECTIONS:
        lines += section(work)
    lines += ["## Commands", ""]
    for name, entry in runs.get("benches", {}).items():
        if "skipped" in entry:
            lines.append(f"- {name}: not run ({entry['skipped']})")
            continue
        state = "ok" if entry["status"] == 0 else f"FAILED (status {entry['status']})"
        lines.append(f"- {name} ({state}, {entry['seconds']:.0f} s):")
        for command in entry["commands"]:
            shown = " ".join(command).replace(str(ROOT) + "/", "").replace(PY, "python")
            lines.append(f"  `{shown}`")
    out.write_text("\n".join(lines) + "\n")


def main() -> int:
    if len(sys.argv) > 3 and sys.argv[1] == "--time":
        rest = sys.argv[3:]
        return time_command(Path(sys.argv[2]), rest[1:] if rest[0] == "--" else rest)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "bench")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    parser.add_argument("--only", default=",".join(BENCHES))
    parser.add_argument("--note", default="", help="a line for the report (e.g. the load)")
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        wanted = args.only.split(",")
        unknown = set(wanted) - set(BENCHES)
        if unknown:
            parser.error(f"--only: unknown {', '.join(sorted(unknown))}")
        runs = read_json(work / "runs.json") or {"benches": {}}
        now = datetime.datetime.now(datetime.UTC)
        runs["started"] = now.strftime("%Y-%m-%d %H:%M")
        runs["load_before"] = round(os.getloadavg()[0], 1)
        runs["machine"] = machine()
        for name in BENCHES:
            if name in wanted:
                runs["benches"][name] = run_bench(name, work)
                (work / "runs.json").write_text(json.dumps(runs, indent=1) + "\n")
        runs["finished"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M")
        runs["load_after"] = round(os.getloadavg()[0], 1)
        (work / "runs.json").write_text(json.dumps(runs, indent=1) + "\n")
    write_report(work, args.out, args.note)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
