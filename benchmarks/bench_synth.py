"""Measure `mirrorfit synth` as a user runs it: the whole command, wall time and peak memory.

    .venv/bin/python benchmarks/bench_synth.py [--clip X.bvh] [--frames 0:300] [--size 1440x1080]
        [--repeat 1] [-- extra synth options]

Runs the command in a subprocess and samples the resident memory of its whole process tree
(python + ffmpeg) from /proc every 20 ms. Prints video frames per second (frames written /
wall time, start-up and body build included) and the peak MB. Without ../shared/mocap the
clip is a built-in walk written by `mirrorfit motion`.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
DEFAULT_CLIPS = ("dataset-1_dance-short_normal_001.bvh", "dataset-1_walk_not-confident_001.bvh")
PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(entry))
    return tree


def tree_rss_mb(pid: int) -> float:
    """Resident memory of `pid` and all its descendants, MB."""
    tree = _children()
    todo, total_kb = [pid], 0
    while todo:
        p = todo.pop()
        todo.extend(tree.get(p, []))
        try:
            with open(f"/proc/{p}/statm") as fh:
                total_kb += int(fh.read().split()[1]) * PAGE_KB
        except OSError:
            pass
    return total_kb / 1024.0


def run_measured(cmd: list[str]) -> tuple[float, float, int, str]:
    """(wall seconds, peak tree RSS MB, exit status, stderr)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, tree_rss_mb(proc.pid))
        time.sleep(0.02)
    wall = time.perf_counter() - start
    return wall, peak, proc.returncode, proc.stderr.read()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, default=None, help="BVH (default: Bandai clips)")
    parser.add_argument("--frames", default="0:300", help="source frames A:B")
    parser.add_argument("--size", default="1440x1080")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("extra", nargs="*", help="more synth options (after --)")
    args = parser.parse_args()
    exe = str(ROOT / ".venv" / "bin" / "mirrorfit")
    with tempfile.TemporaryDirectory(prefix="bench_synth.") as tmp:
        if args.clip is not None:
            clips = [args.clip]
        elif MOCAP.is_dir():
            clips = [MOCAP / name for name in DEFAULT_CLIPS if (MOCAP / name).exists()]
        else:
            walk = Path(tmp) / "walk.bvh"
            subprocess.run(
                [exe, "motion", "walk", "--frames", "300", "--out", str(walk)], check=True
            )
            clips = [walk]
        results = []
        for clip in clips:
            for _ in range(args.repeat):
                out = Path(tmp) / "clip"
                cmd = [exe, "synth", "--motion", str(clip), "--out", str(out), "--quiet"]
                cmd += ["--frames", args.frames, "--size", args.size, *args.extra]
                wall, peak, status, err = run_measured(cmd)
                if status != 0:
                    print(err, file=sys.stderr)
                    return status
                n_frames = json.loads((out / "meta.json").read_text())["n_frames"]
                row = {
                    "clip": clip.name,
                    "frames": n_frames,
                    "size": args.size,
                    "wall_s": round(wall, 2),
                    "frames_per_s": round(n_frames / wall, 2),
                    "peak_mb": round(peak, 1),
                }
                results.append(row)
                print(
                    f"{clip.name} [{args.frames}] -> {n_frames} frames at {args.size}: "
                    f"{wall:.1f} s, {n_frames / wall:.2f} frames/s, peak {peak:.0f} MB"
                )
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
