"""Drape a garment over a body driven by a motion: build, lead in, settle, simulate every frame.

Arrays in, arrays out (no files). Taichi must be initialised first (cloth.backend.init_taichi).
"""

import time
from dataclasses import dataclass

import numpy as np

from mirrorfit.body import BodyModel, build_body
from mirrorfit.cloth.body_field import bake_body_field
from mirrorfit.cloth.garments import Garment, GarmentConfig, build_garment, check_skeleton
from mirrorfit.cloth.track import KeyPoses, key_world_poses, schedule, slerp, world_poses
from mirrorfit.cloth.xpbd import XPBDSolver
from mirrorfit.progress import Progress, no_progress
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

    @property
    def frames_per_second(self) -> float:
        return self.frames_simulated / max(self.simulate_s, 1e-9)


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
    progress: Progress = no_progress,
) -> Drape:
    """Simulate the garment on the body over every frame of `motion` (at its frame rate)."""
    t0 = time.perf_counter()
    skeleton = motion.skeleton
    roles = check_skeleton(garment_config, skeleton)
    if body is None:
        body = build_body(skeleton, reference_values=motion.values[0])
    garment = build_garment(garment_config, body)
    hips = roles["hips"]
    keys = schedule(skeleton, motion.values, garment.local_rot, hips, lead_in_frames, settle_frames)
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
    solver.set_state(_start_state(garment, body, keys, skeleton, hips))
    setup_s = time.perf_counter() - t0

    dt = motion.frame_time
    n_seg = keys.n_segments
    shown = []
    first_s = 0.0
    t_sim = time.perf_counter()
    w = np.linspace(0.0, 1.0, substeps + 1)
    for c0 in range(0, n_seg, _CHUNK):
        segs = np.arange(c0, min(c0 + _CHUNK, n_seg))
        q0, q1 = keys.quat[segs], keys.quat[segs + 1]
        q = slerp(q0[:, None], q1[:, None], w[None, :, None])  # (n, S+1, J, 4)
        t = (
            keys.trans[segs][:, None]
            + w[None, :, None, None] * (keys.trans[segs + 1] - keys.trans[segs])[:, None]
        )
        n_joints = skeleton.n_joints
        pos, rot = world_poses(skeleton, q.reshape(-1, n_joints, 4), t.reshape(-1, n_joints, 3))
        pos = pos.reshape(len(segs), substeps + 1, n_joints, 3) * garment.unit_m
        rot = rot.reshape(len(segs), substeps + 1, n_joints, 3, 3)
        for k, seg in enumerate(segs):
            solver.set_pose_track(pos[k], rot[k])
            damping = settle_damping if keys.settling[seg] else None
            x = solver.simulate(dt, substeps, damping=damping)
            if seg == 0:
                first_s = time.perf_counter() - t_sim
                t_sim = time.perf_counter()
            if keys.shown[seg]:
                shown.append(x)
            progress(int(seg) + 1, n_seg, "simulate")
    simulate_s = time.perf_counter() - t_sim
    frame_keys = np.flatnonzero(keys.shown) + 1
    fpos, frot = key_world_poses(skeleton, keys, frame_keys)
    timing = DrapeTiming(
        setup_s=setup_s,
        first_frame_s=first_s,
        simulate_s=simulate_s,
        frames_simulated=n_seg - 1,
        substeps=substeps,
        vertices=garment.mesh.n_vertices,
        render_vertices=garment.mesh.render.n_vertices,
    )
    return Drape(
        garment=garment,
        body=body,
        proxy_positions=np.array(shown, np.float32),
        frame_world_pos=fpos,
        frame_world_rot=frot,
        frame_time=dt,
        guard_events=solver.guard_count,
        timing=timing,
    )
