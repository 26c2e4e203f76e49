"""Cloth benchmark: speed and drape quality over motion clips.

    .venv/bin/python benchmarks/bench_cloth.py                  # walk, run, kick, dance; T-shirt
    .venv/bin/python benchmarks/bench_cloth.py --garment dress --split report
    .venv/bin/python benchmarks/bench_cloth.py --set robustness # every run/kick/punch/dance clip
    .venv/bin/python benchmarks/bench_cloth.py --clips PATH.bvh ... --json out.json
    .venv/bin/python benchmarks/bench_cloth.py --compare '{"body_collider": false}'

Per clip: simulated frames per second of wall time and of the process's CPU time (substeps
included; the first frame, where Taichi compiles, is timed apart; on a loaded machine the CPU
figure is the steadier), substeps, vertices, the largest edge strain |l / l_rest - 1| and
the share of frames whose largest strain is within 10 %, penetration (the worst frame's share of
garment vertices more than 5 mm inside the skinned body mesh, the one `simulate --export-body`
writes and synth renders, by exact signed distance; the frames with any, the deepest), the
farthest vertex from that mesh and NaN/Inf. `--split train|report` takes the clips of
../shared/mocap/splits.toml; `--compare JSON` simulates each clip a second time with those
solver overrides (e.g. the capsules-only solver) in the same process and prints the speed
ratio. Without ../shared/mocap/bandai-namco-1 the built-in walk, wave and babble motions stand
in.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
SPLITS = ROOT.parent / "shared" / "mocap" / "splits.toml"
SETS = {
    "default": ("walk_normal_001", "run_normal_001", "kick_normal_001", "dance-short_normal_001"),
    "robustness": ("run_", "kick_", "punch_", "dance"),
}


def clip_paths(which: str, mocap: Path) -> list[Path]:
    names = sorted(p for p in mocap.glob("*.bvh"))
    if which == "default":
        return [p for key in SETS["default"] for p in names if p.stem.endswith(key)]
    return [
        p for p in names if any(p.stem.split("dataset-1_")[-1].startswith(k) for k in SETS[which])
    ]


def motions(args):
    from mirrorfit.io.bvh import read_bvh

    if args.clips:
        for path in args.clips:
            yield Path(path).stem, read_bvh(path)
        return
    if args.split:
        import tomllib

        names = tomllib.loads(SPLITS.read_text())[args.split]
        for name in names:
            yield Path(name).stem.replace("dataset-1_", ""), read_bvh(MOCAP / name)
        return
    if MOCAP.is_dir() and any(MOCAP.glob("*.bvh")):
        for path in clip_paths(args.set, MOCAP):
            yield path.stem.replace("dataset-1_", ""), read_bvh(path)
        return
    from mirrorfit.skeleton.procedural import generate

    for kind in ("walk", "wave", "babble"):
        yield f"builtin-{kind}", generate(kind, 150, 0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--garment", default="tshirt", help="tshirt, dress or a TOML file")
    parser.add_argument("--set", choices=sorted(SETS), default="default")
    parser.add_argument("--clips", nargs="*", help="BVH files instead of a set")
    parser.add_argument("--split", choices=("train", "report"), help="the clips of splits.toml")
    parser.add_argument("--match", default="", help="only clips whose name contains this")
    parser.add_argument("--part", default="1/1", help="I/N: every Nth clip from the Ith (shards)")
    parser.add_argument(
        "--compare", default="", help="solver overrides (JSON) of a second run per clip: speed"
    )
    parser.add_argument("--substeps", type=int, default=None, help="default: the stage's")
    parser.add_argument("--frames", type=int, default=0, help="at most this many frames a clip")
    parser.add_argument("--fps", type=float, default=0.0, help="resample clips (0: keep)")
    parser.add_argument("--arch", default="cpu")
    parser.add_argument("--threads", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--solver", default="{}", help="solver overrides as JSON, e.g. '{\"strain_limit\": 0.05}'"
    )
    args = parser.parse_args(argv)

    from mirrorfit.cloth.backend import init_taichi
    from mirrorfit.cloth.drape import drape
    from mirrorfit.cloth.garments import GarmentConfig, load_garment
    from mirrorfit.cloth.metrics import drape_stats, skinned_body
    from mirrorfit.config import from_dict
    from mirrorfit.skeleton.resample import resample
    from mirrorfit.stages.simulate import SimulateConfig

    rows = []

    defaults = SimulateConfig()
    substeps = args.substeps or defaults.substeps
    t0 = time.perf_counter()
    arch = init_taichi(args.arch, args.threads or None)
    init_s = time.perf_counter() - t0
    garment = load_garment(args.garment)
    overrides = json.loads(args.solver)
    if overrides:
        garment = from_dict(GarmentConfig, {"solver": overrides}, "--solver", garment)
    other = None
    if args.compare:
        other = from_dict(GarmentConfig, {"solver": json.loads(args.compare)}, "--compare", garment)
    header = (
        f"{'clip':30s} {'frames':>6s} {'fps':>6s} {'cpufps':>6s} {'compile':>7s} "
        f"{'V':>5s} {'R':>6s} "
        f"{'maxstr':>6s} {'ok10%':>6s} {'pen%max':>7s} {'pen%med':>7s} {'penfr':>5s} "
        f"{'depth':>6s} {'far':>5s} nan" + (" fps-cmp ratio cpu-ratio" if other is not None else "")
    )
    print(f"garment {args.garment}, {substeps} substeps, arch {arch} (init {init_s:.2f} s)")
    print(header)
    options = {"substeps": substeps}
    part, parts = (int(n) for n in args.part.split("/"))
    for index, (name, motion) in enumerate(motions(args)):
        if (args.match and args.match not in name) or index % parts != part - 1:
            continue
        if args.fps:
            motion = resample(motion, args.fps)
        if args.frames:
            motion = motion.slice(0, args.frames)
        opts = {**defaults.drape_options(motion.fps), **options}
        d = drape(motion, garment, **opts)
        g = d.garment
        render = g.mesh.render
        positions = render.positions(d.proxy_positions.astype(float))
        rest = render.positions(g.mesh.rest)
        body = skinned_body(d.body, d.frame_world_pos, d.frame_world_rot, g.unit_m)
        t_stats = time.perf_counter()
        stats = drape_stats(positions, render.faces, rest, body, d.body.faces)
        stats_s = time.perf_counter() - t_stats
        t = d.timing
        cmp_fps = cmp_cpu_fps = None
        if other is not None:  # same clip, same process, the other solver
            cmp_t = drape(motion, other, body=d.body, **opts).timing
            cmp_fps, cmp_cpu_fps = cmp_t.frames_per_second, cmp_t.frames_per_cpu_second
        row = {
            "clip": name,
            "frames_per_second": t.frames_per_second,
            "compare_frames_per_second": cmp_fps,
            "frames_per_cpu_second": t.frames_per_cpu_second,
            "compare_frames_per_cpu_second": cmp_cpu_fps,
            "compile_s": t.first_frame_s,
            "setup_s": t.setup_s,
            "stats_s": stats_s,
            "substeps": t.substeps,
            "vertices": t.vertices,
            "render_vertices": t.render_vertices,
            "guard_events": d.guard_events,
            "two_thread_frames": t.two_thread_frames,
            **stats.as_dict(),
        }
        rows.append(row)
        print(
            f"{name:30s} {stats.frames:6d} {t.frames_per_second:6.1f} "
            f"{t.frames_per_cpu_second:6.1f} {t.first_frame_s:7.2f} "
            f"{t.vertices:5d} {t.render_vertices:6d} {stats.max_strain:6.3f} "
            f"{stats.frames_strain_ok:6.3f} {100 * stats.worst_penetrating_fraction:7.3f} "
            f"{100 * stats.median_penetrating_fraction:7.3f} "
            f"{stats.frames_with_penetration:5d} {1000 * stats.max_depth_m:5.1f}m "
            f"{100 * stats.max_distance_m:4.1f}c {'no' if stats.finite else 'YES'}"
            + (
                f" {cmp_fps:7.1f} {t.frames_per_second / cmp_fps:5.2f}"
                f" {t.frames_per_cpu_second / cmp_cpu_fps:9.2f}"
                if cmp_fps is not None
                else ""
            ),
            flush=True,
        )
    if rows:
        total_frames = sum(r["frames"] for r in rows)
        ratios = [
            r["frames_per_second"] / r["compare_frames_per_second"]
            for r in rows
            if r["compare_frames_per_second"]
        ]
        cpu_ratios = [
            r["frames_per_cpu_second"] / r["compare_frames_per_cpu_second"]
            for r in rows
            if r["compare_frames_per_cpu_second"]
        ]
        worst = {
            "strain": max(r["max_strain"] for r in rows),
            "ok": min(r["frames_strain_ok"] for r in rows),
            "pen": 100 * max(r["worst_penetrating_fraction"] for r in rows),
            "far": 100 * max(r["max_distance_m"] for r in rows),
            "fps": min(r["frames_per_second"] for r in rows),
            "cpu_fps": min(r["frames_per_cpu_second"] for r in rows),
        }
        pooled_ok = sum(r["frames"] * r["frames_strain_ok"] for r in rows) / max(total_frames, 1)
        clips_ok = sum(r["frames_strain_ok"] >= 0.99 for r in rows)
        print(
            f"all: {len(rows)} clips, {total_frames} frames; worst strain {worst['strain']:.3f}, "
            f"strain-ok frames {pooled_ok:.4f} of all, {worst['ok']:.3f} on the worst clip, "
            f"{clips_ok} clips at >= 0.99; "
            f"penetrating {worst['pen']:.3f}% (worst frame), farthest {worst['far']:.1f} cm, "
            f"finite {all(r['finite'] for r in rows)}, slowest {worst['fps']:.1f} frames/s "
            f"({worst['cpu_fps']:.1f} per CPU second)"
            + (
                f"; speed ratio to --compare {np.median(ratios):.3f} (median; "
                f"{np.median(cpu_ratios):.3f} in CPU time)"
                if ratios
                else ""
            )
        )
    if args.json:
        args.json.write_text(
            json.dumps({"garment": args.garment, "arch": arch, "rows": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
