"""Where a drape over-stretches: per frame, the body parts touched by over-stretched vertices.

    .venv/bin/python benchmarks/cloth_strain_sources.py CLIP.bvh [--garment tshirt] [--frames 200]

Prints the per-frame largest edge strain (percentiles), the share of frames within 10 %, and
for every over-stretched edge's vertices the set of body parts whose collision capsules they
touch (within the solver's margin plus 3 mm): "free" means no contact, so the stretch is
carried in from elsewhere (a ring or band pulled over a wider part of the body).
"""

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("clip", type=Path)
    parser.add_argument("--garment", default="tshirt")
    parser.add_argument("--frames", type=int, default=200, help="at most this many frames")
    parser.add_argument("--limit", type=float, default=0.10, help="strain counted as over")
    args = parser.parse_args(argv)

    from mirrorfit.cloth.backend import init_taichi
    from mirrorfit.cloth.capsules import capsule_distance
    from mirrorfit.cloth.drape import drape
    from mirrorfit.cloth.garments import collision_parts, load_garment
    from mirrorfit.cloth.mesh import unique_edges
    from mirrorfit.io.bvh import read_bvh
    from mirrorfit.stages.simulate import SimulateConfig

    init_taichi("cpu")
    motion = read_bvh(args.clip).slice(0, args.frames)
    config = load_garment(args.garment)
    d = drape(motion, config, **SimulateConfig().drape_options(motion.fps))
    mesh, capsules, unit_m = d.garment.mesh, d.garment.capsules, d.garment.unit_m
    part = collision_parts(d.body)
    edges = unique_edges(mesh.faces)
    rest_len = np.linalg.norm(mesh.rest[edges[:, 0]] - mesh.rest[edges[:, 1]], axis=1)
    a, b = capsules.world(d.frame_world_pos * unit_m, d.frame_world_rot)
    touch_within = config.solver.margin + 0.003
    sources: collections.Counter = collections.Counter()
    frame_max = []
    for f, x in enumerate(d.proxy_positions.astype(np.float64)):
        strain = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) / rest_len - 1.0
        frame_max.append(strain.max())
        over = np.unique(edges[strain > args.limit].ravel())
        if len(over):
            gap = capsule_distance(x[over], a[f], b[f], capsules.radius_a, capsules.radius_b)
            for row in gap < touch_within:
                sources[" + ".join(sorted(set(part[row]))) or "free"] += 1
    frame_max = np.array(frame_max)
    pct = np.percentile(frame_max, [50, 90, 99, 100])
    print(f"{args.clip.name} {args.garment}: {len(frame_max)} frames")
    print(
        "largest strain per frame, percentiles 50/90/99/100: " + " ".join(f"{p:.3f}" for p in pct)
    )
    print(f"frames within {args.limit:.0%}: {np.mean(frame_max <= args.limit):.3f}")
    total = sum(sources.values()) or 1
    print("over-stretched vertex-frames by the parts they touch:")
    for name, count in sources.most_common(12):
        print(f"  {count / total:6.1%}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
