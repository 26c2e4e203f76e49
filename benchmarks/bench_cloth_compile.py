"""Kernel compile time of successive solvers in one process.

    .venv/bin/python benchmarks/bench_cloth_compile.py              # tshirt, dress, tshirt
    .venv/bin/python benchmarks/bench_cloth_compile.py --garments tshirt tshirt --no-body

Each drape runs a few frames of a built-in walk; its first simulated frame (where Taichi
compiles the solver's kernels, if it must) is timed apart from setup (body, garment, the body
field's bake) and from the later frames.
"""

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--garments", nargs="*", default=["tshirt", "dress", "tshirt"])
    parser.add_argument("--no-body", action="store_true", help="capsules only")
    parser.add_argument("--frames", type=int, default=4)
    args = parser.parse_args(argv)

    from mirrorfit.cloth.backend import init_taichi
    from mirrorfit.cloth.drape import drape
    from mirrorfit.cloth.garments import GarmentConfig, load_garment
    from mirrorfit.config import from_dict
    from mirrorfit.skeleton.procedural import generate

    init_taichi("cpu")
    motion = generate("walk", args.frames, 0)
    for name in args.garments:
        garment = load_garment(name)
        if args.no_body:
            garment = from_dict(GarmentConfig, {"solver": {"body_collider": False}}, "-", garment)
        t0 = time.perf_counter()
        d = drape(motion, garment, substeps=50, lead_in_frames=2, settle_frames=1)
        t = d.timing
        row = {
            "garment": name,
            "setup_s": round(t.setup_s, 2),
            "first_frame_s": round(t.first_frame_s, 2),
            "later_frames_per_s": round(t.frames_per_second, 1),
            "total_s": round(time.perf_counter() - t0, 2),
        }
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
