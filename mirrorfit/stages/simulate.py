"""`simulate`: drape a garment over the body driven by a BVH; write cloth.npz (+ OBJ, PC2, body).

Where the pose jumps (a cut found by skeleton/cuts.py, as synth finds them, or one the user
names) the garment is draped afresh on the new pose; cloth.npz lists those frames.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.cloth.params import ARCHES
from mirrorfit.config import to_dict
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.cloth import write_cloth, write_obj_sequence, write_pc2
from mirrorfit.progress import Progress, no_progress
from mirrorfit.skeleton.cuts import CutConfig, find_cuts, split_at
from mirrorfit.skeleton.model import Motion


# Lower bounds than synth's, but a step must stand out from its neighbours: a join of clips
# does, a fast motion and a regressor's jitter do not (tuned on the train split's joins).
def simulate_cuts() -> CutConfig:
    return CutConfig(
        max_speed_m_s=2.0, max_turn_deg_s=300.0, max_pose_speed_m_s=3.0, min_ratio=20.0
    )


@dataclass
class RedrapeConfig:
    """Where the garment is draped afresh, and how."""

    detect: bool = True  # find cuts where the pose jumps (the bounds in [cuts]); else only --cuts
    lead_in_s: float = 0.5  # hidden blend from the garment's bind pose to the frame after a cut
    settle_s: float = 0.25  # then hold that frame while the cloth comes to rest
    # Gaussian sigma (s) of the hips' path the cloth's inertia follows; the faster rest (a
    # regressor's frame-to-frame jitter) carries the garment rigidly (cloth/track.split_jitter).
    smooth_hips_s: float = 0.05

    def validate(self) -> None:
        if self.lead_in_s <= 0 or self.settle_s < 0:
            raise ConfigError("redrape.lead_in_s must be positive and settle_s not negative")
        if not 0 <= self.smooth_hips_s <= 1:
            raise ConfigError(f"redrape.smooth_hips_s must be in 0..1, got {self.smooth_hips_s}")


@dataclass
class SimulateConfig:
    substeps: int = 50  # solver steps per frame (small steps keep the cloth from stretching)
    fps: float = 0.0  # frame rate to simulate and write (0: the BVH's own)
    lead_in_s: float = 1.0  # blend from the garment's bind pose to the first frame
    settle_s: float = 0.5  # then hold the first frame while the cloth comes to rest
    settle_damping: float = 6.0  # 1/s, velocity damping during lead-in and settling
    arch: str = "auto"  # auto, cpu, cuda or vulkan
    cpu_threads: int = 0  # Taichi's CPU threads (0: its default)
    seed: int = 0  # nothing is random; kept for the record
    # A frame step beyond one of these bounds, and abrupt (skeleton/cuts.py), is a cut.
    cuts: CutConfig = field(default_factory=simulate_cuts)
    redrape: RedrapeConfig = field(default_factory=RedrapeConfig)

    def validate(self) -> None:
        self.cuts.validate()
        self.redrape.validate()
        if not 1 <= self.substeps <= 128:
            raise ConfigError(f"simulate.substeps must be within 1..128, got {self.substeps}")
        if self.fps < 0 or self.fps > 240:
            raise ConfigError(f"simulate.fps must be within 0..240, got {self.fps}")
        if self.lead_in_s <= 0 or self.settle_s < 0:
            raise ConfigError("simulate.lead_in_s must be positive and settle_s not negative")
        if self.settle_damping < 0:
            raise ConfigError("simulate.settle_damping must not be negative")
        if self.arch not in ARCHES:
            raise ConfigError(f"simulate.arch: unknown {self.arch!r} (known: {', '.join(ARCHES)})")
        if self.cpu_threads < 0:
            raise ConfigError("simulate.cpu_threads must not be negative")

    def drape_options(self, fps: float) -> dict:
        """Keyword arguments of mirrorfit.cloth.drape.drape for a motion at `fps`."""
        return dict(
            substeps=self.substeps,
            lead_in_frames=max(1, round(self.lead_in_s * fps)),
            settle_frames=round(self.settle_s * fps),
            settle_damping=self.settle_damping,
            redrape_lead_in_frames=max(1, round(self.redrape.lead_in_s * fps)),
            redrape_settle_frames=round(self.redrape.settle_s * fps),
            jitter_sigma_frames=self.redrape.smooth_hips_s * fps,
        )


@dataclass
class SimulateReport:
    out: Path
    frames: int
    vertices: int  # simulated proxy
    render_vertices: int
    substeps: int
    arch: str
    compile_s: float  # the first frame, where Taichi compiles its kernels
    simulate_s: float  # every later frame
    frames_per_second: float  # simulated frames per second, compile excluded
    guard_events: int
    redrape_frames: list[int]  # output frames where the garment was draped afresh
    cut_frames: list[int]  # the same cuts as frames of the BVH
    named_cuts: int  # how many of them the user named (--cuts)


def parse_cuts(text: str | None) -> list[int]:
    """`120,245` -> [120, 245] (frames of the BVH; each starts a new piece)."""
    if text is None or not text.strip():
        return []
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ConfigError(f"--cuts: expected frame numbers like 120,245, got {text!r}") from None


def motion_cuts(
    motion: Motion, hips: int, config: SimulateConfig, named: Sequence[int], source
) -> list[int]:
    """The frames i (0 < i < F) where the garment is draped afresh: the named ones and, with
    redrape.detect, every step from i - 1 to i faster than a body moves."""
    bad = [c for c in named if not 0 < c < motion.n_frames]
    if bad:
        raise InputError(
            source, f"--cuts {bad[0]} is not a frame after the first (1..{motion.n_frames - 1})"
        )
    found = find_cuts(motion, hips, config=config.cuts) if config.redrape.detect else []
    return sorted({int(c) for c in named} | {int(c) for c in found})


def resample_pieces(motion: Motion, cuts: list[int], fps: float) -> tuple[Motion, list[int]]:
    """The motion at `fps`, each piece between cuts resampled alone (no blend across a jump);
    the cuts as frames of the result."""
    from mirrorfit.skeleton.resample import resample

    parts, starts, done = [], [], 0
    for a, b in split_at(motion, np.asarray(cuts, dtype=np.int64)):
        part = resample(motion.slice(a, b), fps)
        parts.append(part.values)
        starts.append(done)
        done += part.n_frames
    return Motion(motion.skeleton, np.concatenate(parts), 1.0 / fps), starts[1:]


def run(
    pose: str | Path,
    garment: str | Path,
    out: str | Path,
    config: SimulateConfig | None = None,
    export_obj: str | Path | None = None,
    export_pc2: str | Path | None = None,
    export_body: str | Path | None = None,
    progress: Progress = no_progress,
    cuts: Sequence[int] = (),
) -> SimulateReport:
    """Simulate `garment` (tshirt, dress or a TOML file) on the motion in the BVH `pose`.

    cuts: frames of the BVH where the pose jumps, besides those found (config.redrape).
    """
    from mirrorfit.cloth.backend import init_taichi
    from mirrorfit.cloth.drape import drape
    from mirrorfit.cloth.garments import check_skeleton, load_garment

    config = config or SimulateConfig()
    config.validate()
    garment_config = load_garment(garment)
    garment_config.validate()
    motion = read_bvh(pose)
    if motion.n_frames < 1:
        raise InputError(pose, "the motion has no frames")
    try:
        roles = check_skeleton(garment_config, motion.skeleton)
    except ConfigError as exc:
        raise InputError(pose, str(exc)) from None
    source_cuts = motion_cuts(motion, roles["hips"], config, cuts, pose)
    frame_cuts = source_cuts
    if config.fps and abs(config.fps - motion.fps) > 1e-6:
        motion, frame_cuts = resample_pieces(motion, source_cuts, config.fps)
    arch = init_taichi(config.arch, config.cpu_threads or None)
    fps = motion.fps
    try:
        result = drape(
            motion,
            garment_config,
            **config.drape_options(fps),
            cuts=frame_cuts,
            progress=progress,
        )
    except ConfigError as exc:
        # The body's own needs (feet, hands, head) or a garment that cannot be cut.
        raise InputError(pose, str(exc)) from None

    mesh = result.garment.mesh
    unit_m = result.garment.unit_m
    positions = result.render_positions()
    record = {
        "mirrorfit_version": __version__,
        "pose": str(pose),
        "simulate": to_dict(config),
        "garment": to_dict(garment_config),
        "arch": arch,
        "redrape_frames": [int(c) for c in result.redrape_frames],
        "cut_source_frames": source_cuts,
    }
    extra = {
        "redrape_frames": result.redrape_frames.astype(np.int64),
        "proxy_faces": mesh.faces,
        "proxy_rest_vertices": (mesh.rest / unit_m).astype(np.float32),
        "proxy_positions": (result.proxy_positions / unit_m).astype(np.float32),
        "world_unit_m": np.array(unit_m),
    }
    rest = mesh.render.positions(mesh.rest) / unit_m
    write_cloth(
        out, rest, mesh.render.faces, mesh.render.uvs, positions, result.frame_time, record, extra
    )
    if export_obj is not None:
        write_obj_sequence(export_obj, positions, mesh.render.faces, mesh.render.uvs, "garment")
    if export_pc2 is not None:
        write_pc2(export_pc2, positions, result.frame_time)
    if export_body is not None:
        from mirrorfit.body import skin_vertices

        body = result.body
        skinned = skin_vertices(body, result.frame_world_pos, result.frame_world_rot)
        write_obj_sequence(export_body, skinned, body.faces, None, "body")
    t = result.timing
    return SimulateReport(
        out=Path(out),
        frames=len(positions),
        vertices=t.vertices,
        render_vertices=t.render_vertices,
        substeps=t.substeps,
        arch=arch,
        compile_s=t.first_frame_s,
        simulate_s=t.simulate_s,
        frames_per_second=t.frames_per_second,
        guard_events=result.guard_events,
        redrape_frames=[int(c) for c in result.redrape_frames],
        cut_frames=source_cuts,
        named_cuts=len(set(cuts)),
    )
