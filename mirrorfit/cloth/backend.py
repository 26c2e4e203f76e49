"""Start Taichi once per process on the requested backend (called by the stage, never on import)."""

import contextlib
import io

import taichi as ti

from mirrorfit.cloth.params import ARCHES
from mirrorfit.errors import ConfigError

_started: dict[str, str] = {}


def init_taichi(arch: str = "auto", cpu_threads: int | None = None) -> str:
    """Initialise Taichi and return the backend in use ('cpu', 'cuda' or 'vulkan').

    'auto' takes CUDA, then Vulkan, then the CPU. A second call keeps the first backend: Taichi
    cannot switch within a process without dropping every field.
    """
    if arch not in ARCHES:
        raise ConfigError(f"unknown arch {arch!r} (known: {', '.join(ARCHES)})")
    if _started:
        return _started["arch"]
    # IEEE float math: without it LLVM may fuse the same formula differently in the serial
    # and the per-step kernels, and the two paths part by an ulp.
    options = dict(default_fp=ti.f32, log_level=ti.ERROR, random_seed=0, fast_math=False)
    if cpu_threads:
        options["cpu_max_num_threads"] = cpu_threads
    wanted = {
        "auto": [ti.cuda, ti.vulkan, ti.cpu],
        "cpu": [ti.cpu],
        "cuda": [ti.cuda],
        "vulkan": [ti.vulkan],
    }
    for candidate in wanted[arch]:
        with contextlib.redirect_stdout(io.StringIO()):  # "[Taichi] Starting on arch=..."
            ti.init(arch=candidate, **options)
        got = ti.lang.impl.current_cfg().arch
        name = "cpu" if got in (ti.x64, ti.arm64) else got.name
        if name == "cpu" and candidate is not ti.cpu:
            continue  # Taichi fell back quietly: try the next
        _started["arch"] = name
        return name
    raise ConfigError(f"the {arch} backend is not available on this machine")
