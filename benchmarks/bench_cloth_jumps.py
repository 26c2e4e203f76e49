"""Cloth through pose jumps: clips joined with cuts, per-frame jitter, other rigs.

    .venv/bin/python benchmarks/bench_cloth_jumps.py joined               # report clips, T-shirt
    .venv/bin/python benchmarks/bench_cloth_jumps.py joined --garment dress
    .venv/bin/python benchmarks/bench_cloth_jumps.py jitter --clips walk_happy_001
    .venv/bin/python benchmarks/bench_cloth_jumps.py rig --rig cc --clips walk_happy_001
    .venv/bin/python benchmarks/bench_cloth_jumps.py joined --split train --frames 120

Cases, each built from the clips of `--split` (../shared/mocap/splits.toml; `report` unless
tuning) or `--clips` (names like walk_happy_001):
- joined: the clips end to end, one motion, each join named as a cut (as `simulate --cuts`
  would name it; the detector finds what it finds besides). Measured in every frame from
  `--after` (1 s) after each cut; the frames just after the cuts are shown apart.
- jitter: each clip alone with independent Gaussian noise of `--deg` (3) degrees added to
  every rotation channel of every joint in every frame, as a per-frame regressor would give.
- rig: each clip retargeted onto a Character Creator (`--rig cc`) or Mixamo (`--rig mixamo`)
  rig with twist, share and finger bones (tests/rigs.py), then simulated as it is.

The garment runs through the stage's own path (mirrorfit.stages.simulate: cut detection and
the drape options of its config) and is measured with cloth/metrics.py's public drape_stats
(`measure` below is the one place that calls it). The bounds: in every measured frame at most
0.5 % of the garment's vertices more than 5 mm inside the body, >= 99 % of the frames with
every edge within 10 % strain and none beyond 25 %, no vertex farther than 30 cm from the body,
no NaN.
"""

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

MOCAP = ROOT.parent / "shared" / "mocap"
BOUNDS = {"penetrating": 0.005, "strain_ok": 0.99, "max_strain": 0.25, "far_m": 0.30}


def clip_names(args) -> list[str]:
    if args.clips:
        return [c if c.startswith("dataset-1_") else f"dataset-1_{c}" for c in args.clips]
    splits = tomllib.loads((MOCAP / "splits.toml").read_text())
    return [Path(n).stem for n in splits[args.split]]


def read_clip(name: str, frames: int):
    from mirrorfit.io.bvh import read_bvh

    motion = read_bvh(MOCAP / "bandai-namco-1" / f"{name}.bvh")
    return motion.slice(0, frames) if frames else motion


def join(motions: list, names: list[str]):
    """One motion of the clips end to end (synth's test of a shared skeleton); the joins."""
    from mirrorfit.skeleton.model import Motion
    from mirrorfit.stages.synth import check_same_skeleton

    first = motions[0]
    for motion, name in zip(motions[1:], names[1:], strict=True):
        check_same_skeleton(first.skeleton, motion.skeleton, name)
    joins = np.cumsum([m.n_frames for m in motions])[:-1]
    values = np.concatenate([m.values for m in motions])
    return Motion(first.skeleton, values, first.frame_time), [int(j) for j in joins]


def jittered(motion, degrees: float, seed: int):
    """Independent Gaussian noise of `degrees` on every rotation channel in every frame."""
    from mirrorfit.skeleton.model import ROTATION_CHANNELS, Motion

    names = [c for joint in motion.skeleton.channels for c in joint]
    cols = [i for i, c in enumerate(names) if c in ROTATION_CHANNELS]
    values = motion.values.copy()
    rng = np.random.default_rng(seed)
    values[:, cols] += rng.normal(0.0, degrees, (len(values), len(cols)))
    return Motion(motion.skeleton, values, motion.frame_time)


def simulate(motion, garment, config, named_cuts=(), group=None):
    """The stage's path without files: cuts found (and named), then the drape.

    group (start, stop): simulate only those frames, which begin at a cut. A re-drape leaves
    nothing of the past in the solver, so they come out bit for bit as in the whole run
    (same body, built from the whole motion's first frame; the cut's short lead-in first).
    """
    from mirrorfit.body import BodyConfig, build_body
    from mirrorfit.cloth.drape import drape
    from mirrorfit.cloth.garments import check_skeleton
    from mirrorfit.stages.simulate import motion_cuts

    hips = check_skeleton(garment, motion.skeleton)["hips"]
    cuts = motion_cuts(motion, hips, config, list(named_cuts), "<motion>")
    options = config.drape_options(motion.fps)
    if group is not None:
        start, stop = group
        assert start == 0 or start in cuts, "a group starts at a cut"
        body = build_body(
            motion.skeleton,
            BodyConfig(roles=dict(garment.roles)),
            reference_values=motion.values[0],
        )
        cuts = [c - start for c in cuts if start < c < stop]
        if start > 0:
            options["lead_in_frames"] = options["redrape_lead_in_frames"]
            options["settle_frames"] = options["redrape_settle_frames"]
        motion = motion.slice(start, stop)
        options["body"] = body
    t0 = time.perf_counter()

    def progress(done: int, total: int | None, label: str) -> None:
        if done % 500 == 0 or done == total:
            rate = done / max(time.perf_counter() - t0, 1e-9)
            print(f"  {done}/{total} frames simulated, {rate:.1f}/s", file=sys.stderr, flush=True)

    return drape(motion, garment, **options, cuts=cuts, progress=progress)


def measure(d, keep: np.ndarray):
    """cloth/metrics.py's verdict on the frames `keep` (bool per frame) of a drape."""
    from mirrorfit.cloth.metrics import drape_stats, skinned_body

    g = d.garment
    render = g.mesh.render
    positions = render.positions(d.proxy_positions[keep].astype(np.float64))
    # Against the skinned body mesh (`simulate --export-body`), by exact signed distance.
    body = skinned_body(d.body, d.frame_world_pos[keep], d.frame_world_rot[keep], g.unit_m)
    rest = render.positions(g.mesh.rest)
    return drape_stats(positions, render.faces, rest, body, d.body.faces)


def combine(paths: list[Path]) -> int:
    """The verdict over the groups of one joined run (their --json files)."""
    from types import SimpleNamespace

    rows = [json.loads(p.read_text())["rows"][0] for p in paths]

    def merged(parts: list[dict]):
        frames = sum(r["frames"] for r in parts)
        return SimpleNamespace(
            frames=frames,
            finite=all(r["finite"] for r in parts),
            max_strain=max(r["max_strain"] for r in parts),
            frames_strain_ok=sum(r["frames"] * r["frames_strain_ok"] for r in parts) / frames,
            worst_penetrating_fraction=max(r["worst_penetrating_fraction"] for r in parts),
            max_depth_m=max(r["max_depth_m"] for r in parts),
            max_distance_m=max(r["max_distance_m"] for r in parts),
        )

    stats = merged(rows)
    print(HEADER)
    print(line(f"joined ({len(rows)} groups), after cuts", stats))
    print(line("joined, < 1 s after cuts", merged([r["after_cuts"] for r in rows])))
    print(f"all: bounds {'hold' if verdict(stats) else 'FAIL'}")
    return 0 if verdict(stats) else 1


def verdict(stats) -> bool:
    return bool(
        stats.finite
        and stats.worst_penetrating_fraction <= BOUNDS["penetrating"]
        and stats.frames_strain_ok >= BOUNDS["strain_ok"]
        and stats.max_strain <= BOUNDS["max_strain"]
        and stats.max_distance_m <= BOUNDS["far_m"]
    )


def line(label: str, stats, extra: str = "") -> str:
    return (
        f"{label:34s} {stats.frames:6d} {stats.max_strain:7.3f} {stats.frames_strain_ok:6.3f} "
        f"{100 * stats.worst_penetrating_fraction:7.3f} {1000 * stats.max_depth_m:6.1f}m "
        f"{100 * stats.max_distance_m:5.1f}c {'no' if stats.finite else 'YES':>3s} "
        f"{'holds' if verdict(stats) else 'FAILS':>5s} {extra}"
    )


HEADER = (
    f"{'case':34s} {'frames':>6s} {'maxstr':>7s} {'ok10%':>6s} {'pen%max':>7s} {'depth':>7s} "
    f"{'far':>6s} nan bound"
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("case", choices=("joined", "jitter", "rig"))
    parser.add_argument("--garment", default="tshirt", help="tshirt, dress or a TOML file")
    parser.add_argument("--split", default="report", choices=("report", "train"))
    parser.add_argument("--clips", nargs="*", help="clip names instead of the split")
    parser.add_argument("--frames", type=int, default=0, help="at most this many frames a clip")
    parser.add_argument("--after", type=float, default=1.0, help="s after a cut left unmeasured")
    parser.add_argument("--deg", type=float, default=3.0, help="jitter: noise per channel")
    parser.add_argument("--seed", type=int, default=0, help="jitter: noise seed")
    parser.add_argument("--rig", default="cc", choices=("cc", "mixamo"))
    parser.add_argument("--config", default="{}", help="stage config overrides as JSON")
    parser.add_argument("--no-cuts", action="store_true", help="joined: name no cuts")
    parser.add_argument(
        "--group",
        default=None,
        help="joined: K/N simulates the K-th of N runs of whole clips (from a cut: bit for bit "
        "as in the whole run); --combine merges their --json files",
    )
    parser.add_argument("--combine", nargs="*", type=Path, help="joined: merge group JSON files")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)

    from mirrorfit.cloth.backend import init_taichi
    from mirrorfit.cloth.garments import load_garment
    from mirrorfit.config import from_dict
    from mirrorfit.stages.simulate import SimulateConfig

    config = from_dict(SimulateConfig, json.loads(args.config), "--config")
    config.validate()
    arch = init_taichi("cpu", None)
    garment = load_garment(args.garment)
    names = clip_names(args)
    print(f"{args.case}, garment {args.garment}, {len(names)} clips of {args.split}, arch {arch}")
    print(HEADER, flush=True)
    rows, ok = [], True
    t0 = time.perf_counter()
    if args.case == "joined" and args.combine:
        return combine(args.combine)
    if args.case == "joined":
        clips = [read_clip(n, args.frames) for n in names]
        motion, joins = join(clips, names)
        group, first = None, 0
        if args.group:
            k, n_groups = (int(x) for x in args.group.split("/"))
            bounds = np.r_[0, np.cumsum([c.n_frames for c in clips])]
            edges = np.linspace(0, len(clips), n_groups + 1).round().astype(int)
            group = (int(bounds[edges[k - 1]]), int(bounds[edges[k]]))
            first = group[0]
        d = simulate(motion, garment, config, [] if args.no_cuts else joins, group)
        n = len(d.proxy_positions)
        settling = np.zeros(n, bool)
        for c in sorted(
            set(j - first for j in joins if j >= first) | set(d.redrape_frames.tolist())
        ):
            settling[c : c + round(args.after * motion.fps)] = True
        stats = measure(d, ~settling)
        found = sorted(set((d.redrape_frames + first).tolist()))  # frames of the whole motion
        extra = (
            f"{len(joins)} joins, re-draped at {len(found)} frames, "
            f"{len(set(found) - set(joins))} of them within clips; "
            f"{d.timing.frames_per_second:.1f} frames/s"
        )
        print(line(f"joined, >= {args.after:g} s after cuts", stats, extra), flush=True)
        near = measure(d, settling)
        print(line(f"joined, < {args.after:g} s after cuts", near), flush=True)
        ok = verdict(stats)
        rows.append({"case": "joined", "joins": joins, "redrape_frames": found,
                     **stats.as_dict(), "after_cuts": near.as_dict()})  # fmt: skip
    else:
        for name in names:
            motion = read_clip(name, args.frames)
            if args.case == "jitter":
                motion = jittered(motion, args.deg, args.seed)
                label = f"{name.removeprefix('dataset-1_')} +{args.deg:g} deg"
            else:
                from rigs import retarget

                motion = retarget(motion, args.rig)
                label = f"{name.removeprefix('dataset-1_')} on {args.rig}"
            d = simulate(motion, garment, config)
            stats = measure(d, np.ones(len(d.proxy_positions), bool))
            extra = f"re-draped {len(d.redrape_frames)}; {d.timing.frames_per_second:.1f} frames/s"
            print(line(label, stats, extra), flush=True)
            ok &= verdict(stats)
            rows.append({"case": label, "redrape_frames": d.redrape_frames.tolist(),
                         **stats.as_dict()})  # fmt: skip
    print(
        f"all: bounds {'hold' if ok else 'FAIL'} ({time.perf_counter() - t0:.0f} s; penetration by "
        "cloth/metrics.drape_stats)"
    )
    if args.json:
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)},
                                         "rows": rows}, indent=1, default=str))  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
