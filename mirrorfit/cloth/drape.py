"""Drape a garment over a body driven by a motion: build, lead in, settle, simulate every frame.

At a cut (a jump in the pose: two clips joined, a take with a gap, a regressor's flip) the
cloth cannot follow: a body that teleports drags it through itself. There the garment is
draped afresh, as at the start: the fitted rest shape placed on the new pose's hips, a short
hidden lead-in from the garment's bind pose to the new pose and a brief settling, so the frame
after the cut already shows a settled garment.

Arrays in, arrays out (no files). Taichi must be initialised first (cloth.backend.init_taichi).
"""

import time
from dataclasses import dataclass

import numpy as np

from mirrorfit.body import BodyConfig, BodyModel, build_body
from mirrorfit.cloth.body_field import bake_body_field
from mirrorfit.cloth.garments import Garment, GarmentConfig, build_garment, check_skeleton
from mirrorfit.cloth.track import (
    KeyPoses,
    key_world_poses,
    schedule,
    slerp,
    split_jitter,
    world_poses,
)
from mirrorfit.cloth.xpbd import XPBDSolver
from mirrorfit.progress import Progress, no_progress
from mirrorfit.skeleton.cuts import split_at
from mirrorfit.skeleton.model import Motion

_CHUNK = 32  # segments whose substep poses are computed together


@dataclass
class DrapeTiming:
    setup_s: float  # body, garment and solver construction
    first_frame_s: float  # the first simulated frame: Taichi compiles its kernels here
    simulate_s: float  # every later frame, substeps included
    frames_simulated: int  # lead-in and settling included, the first frame excluded
    substeps: int
    vertices: int  # simulated proxy vertices
    render_vertices: int
    # The process's CPU time over those frames: on a loaded machine wall time counts the waits
    # for a core too, CPU time (nearly) only the work.
    simulate_cpu_s: float = 0.0
    two_thread_frames: int = 0  # frames the solver stepped on two CPU threads (xpbd._run_frame)

    @property
    def frames_per_second(self) -> float:
        return self.frames_simulated / max(self.simulate_s, 1e-9)

    @property
    def frames_per_cpu_second(self) -> float:
        return self.frames_simulated / max(self.simulate_cpu_s, 1e-9)


@dataclass
class Drape:
    garment: Garment
    body: BodyModel
    proxy_positions: np.ndarray  # (F, V, 3) float32 metres, one per motion frame
    frame_world_pos: np.ndarray  # (F, J, 3) world units: the body at each output frame
    frame_world_rot: np.ndarray  # (F, J, 3, 3)
    frame_time: float
    guard_events: int
    timing: DrapeTiming
    redrape_frames: np.ndarray  # (C,) frames (after the cuts) where the garment was draped afresh

    def render_positions(self) -> np.ndarray:
        """(F, R, 3) float32 render-mesh positions in the pose's world units."""
        out = (
            self.garment.mesh.render.positions(self.proxy_positions.astype(np.float64))
            / self.garment.unit_m
        )
        return out.astype(np.float32)


def _start_state(garment: Garment, body: BodyModel, keys: KeyPoses, skeleton, hips: int):
    """The rest shape moved rigidly from the bind pose's hips to the first key's."""
    pos, rot = key_world_poses(skeleton, keys, np.array([0]))
    unit_m = garment.unit_m
    p0, r0 = pos[0, hips] * unit_m, rot[0, hips]
    pb, rb = garment.world_pos[hips] * unit_m, garment.world_rot[hips]
    return (garment.mesh.rest - pb) @ (r0 @ rb.T).T + p0


def drape(
    motion: Motion,
    garment_config: GarmentConfig,
    substeps: int = 8,
    lead_in_frames: int = 30,
    settle_frames: int = 15,
    settle_damping: float = 6.0,
    body: BodyModel | None = None,
    cuts=(),
    redrape_lead_in_frames: int | None = None,
    redrape_settle_frames: int | None = None,
    jitter_sigma_frames: float = 0.0,
    progress: Progress = no_progress,
) -> Drape:
    """Simulate the garment on the body over every frame of `motion` (at its frame rate).

    cuts: frames i (0 < i < F) where the pose jumps from frame i - 1; the garment is draped
    afresh there with a lead-in and settling of `redrape_*_frames` (default: the first's).
    jitter_sigma_frames: the cloth's inertia follows the hips' path smoothed by a Gaussian of
    this many frames; the faster rest carries it rigidly (track.split_jitter). 0: off.
    """
    t0 = time.perf_counter()
    skeleton = motion.skeleton
    roles = check_skeleton(garment_config, skeleton)
    if body is None:
        body_config = BodyConfig(roles=dict(garment_config.roles))
        body = build_body(skeleton, body_config, reference_values=motion.values[0])
    garment = build_garment(garment_config, body)
    hips = roles["hips"]
    pieces = split_at(motion, np.unique(np.asarray(cuts, dtype=np.int64)))
    redrape_lead_in = lead_in_frames if redrape_lead_in_frames is None else redrape_lead_in_frames
    redrape_settle = settle_frames if redrape_settle_frames is None else redrape_settle_frames
    schedules = [
        schedule(
            skeleton,
            motion.values[a:b],
            garment.local_rot,
            hips,
            lead_in_frames if a == 0 else redrape_lead_in,
            settle_frames if a == 0 else redrape_settle,
        )
        for a, b in pieces
    ]
    solver = XPBDSolver(
        garment.mesh,
        garment.capsules,
        skeleton.n_joints,
        garment_config.solver,
        max_substeps=substeps,
        damping_joint=hips,
        body_field=bake_body_field(body, garment.unit_m, garment_config.solver.body_grid)
        if garment_config.solver.body_collider
        else None,
    )
    setup_s = time.perf_counter() - t0

    dt = motion.frame_time
    total = sum(k.n_segments for k in schedules)
    clock = {"done": 0, "first_s": 0.0, "t_sim": time.perf_counter(), "cpu": time.process_time()}
    shown, frame_pos, frame_rot = [], [], []
    unit_m = garment.unit_m
    for keys in schedules:
        split = split_jitter(skeleton, keys, hips, jitter_sigma_frames)
        # Every piece starts as the first does: the rest shape on its first pose, at rest.
        solver.set_state(_start_state(garment, body, split.keys, skeleton, hips))
        x = _run_keys(solver, skeleton, split.keys, unit_m, dt, substeps, settle_damping,
                      clock, total, progress)  # fmt: skip
        which = np.flatnonzero(keys.shown) + 1
        if jitter_sigma_frames > 0:  # back onto the hips' own path, rigidly
            rot, pos = split.rot[which], split.pos[which] * unit_m
            x = [p @ r.T + t for p, r, t in zip(x, rot, pos, strict=True)]
        shown += x
        fpos, frot = key_world_poses(skeleton, keys, which)
        frame_pos.append(fpos)
        frame_rot.append(frot)
    simulate_s = time.perf_counter() - clock["t_sim"]
    simulate_cpu_s = time.process_time() - clock["cpu"]
    timing = DrapeTiming(
        setup_s=setup_s,
        first_frame_s=clock["first_s"],
        simulate_s=simulate_s,
        frames_simulated=total - 1,
        substeps=substeps,
        vertices=garment.mesh.n_vertices,
        render_vertices=garment.mesh.render.n_vertices,
        simulate_cpu_s=simulate_cpu_s,
        two_thread_frames=solver.frames_two_threads,
    )
    return Drape(
        garment=garment,
        body=body,
        proxy_positions=np.array(shown, np.float32),
        frame_world_pos=np.concatenate(frame_pos),
        frame_world_rot=np.concatenate(frame_rot),
        frame_time=dt,
        guard_events=solver.guard_count,
        timing=timing,
        redrape_frames=np.array([a for a, _ in pieces[1:]], dtype=np.int64),
    )


def _run_keys(
    solver: XPBDSolver,
    skeleton,
    keys: KeyPoses,
    unit_m: float,
    dt: float,
    substeps: int,
    settle_damping: float,
    clock: dict,
    total: int,
    progress: Progress,
) -> list[np.ndarray]:
    """Simulate every segment of `keys`; the positions at the shown ones."""
    shown = []
    n_seg = keys.n_segments
    n_joints = skeleton.n_joints
    w = np.linspace(0.0, 1.0, substeps + 1)
    for c0 in range(0, n_seg, _CHUNK):
        segs = np.arange(c0, min(c0 + _CHUNK, n_seg))
        q0, q1 = keys.quat[segs], keys.quat[segs + 1]
        q = slerp(q0[:, None], q1[:, None], w[None, :, None])  # (n, S+1, J, 4)
        t = (
            keys.trans[segs][:, None]
            + w[None, :, None, None] * (keys.trans[segs + 1] - keys.trans[segs])[:, None]
        )
        pos, rot = world_poses(skeleton, q.reshape(-1, n_joints, 4), t.reshape(-1, n_joints, 3))
        pos = pos.reshape(len(segs), substeps + 1, n_joints, 3) * unit_m
        rot = rot.reshape(len(segs), substeps + 1, n_joints, 3, 3)
        for k, seg in enumerate(segs):
            solver.set_pose_track(pos[k], rot[k])
            damping = settle_damping if keys.settling[seg] else None
            x = solver.simulate(dt, substeps, damping=damping)
            if clock["done"] == 0:  # Taichi compiled its kernels in this one
                clock["first_s"] = time.perf_counter() - clock["t_sim"]
                clock["t_sim"] = time.perf_counter()
                clock["cpu"] = time.process_time()
            clock["done"] += 1
            if keys.shown[seg]:
                shown.append(x)
            progress(clock["done"], total, "simulate")
    return shown
