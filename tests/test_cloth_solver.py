"""The XPBD kernels against the numpy reference, and the behaviour a user relies on."""

import dataclasses

import numpy as np
import pytest

from mirrorfit.cloth.backend import init_taichi
from mirrorfit.cloth.capsules import Capsules, body_distance
from mirrorfit.cloth.garments import preset
from mirrorfit.cloth.mesh import (
    bending_pairs,
    build_garment_mesh,
    colour_constraints,
    edge_strain,
    unique_edges,
)
from mirrorfit.cloth.params import SolverParams
from mirrorfit.cloth.reference import ReferenceSolver

DT = 1.0 / 30.0


@pytest.fixture(scope="module", autouse=True)
def taichi_cpu():
    init_taichi("cpu")


def grid(nu: int, nv: int, size: float = 0.5, height: float = 0.3):
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    rest = np.stack([(u - 0.5) * size, np.full_like(u, height), (v - 0.5) * size], -1)
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
        idx[:-1, 1:].ravel(),
    )
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    uv = np.stack([u, v], -1).reshape(-1, 2)
    return rest.reshape(-1, 3), faces, uv[faces]


def sheet(n: int = 10, pin: bool = True, held: bool = True):
    """A sheet held at two corners by joint 0 (or loose), above a horizontal tapered capsule."""
    rest, faces, face_uvs = grid(n, n)
    corners = np.array([0, n - 1]) if held else np.zeros(0, int)
    mesh = build_garment_mesh(
        rest,
        faces,
        face_uvs,
        corners,
        np.zeros(len(corners), int),
        rest[corners],
        pin_attachments=pin,
    )
    capsules = Capsules(
        np.array([0]), np.array([[-0.4, 0.1, 0.05]]), np.array([[0.4, 0.1, 0.0]]),
        np.array([0.08]), np.array([0.06]),
    )  # fmt: skip
    return mesh, capsules


def tube(n_around: int = 16, n_along: int = 12, radius: float = 0.07, length: float = 0.4):
    """An open cylinder along X around a capsule of radius 0.05, held at one end ring."""
    ang, s = np.meshgrid(
        np.linspace(0, 2 * np.pi, n_around, endpoint=False),
        np.linspace(0, 1, n_along),
        indexing="ij",
    )
    rest = np.stack(
        [s * length - length / 2, radius * np.cos(ang), radius * np.sin(ang)], -1
    ).reshape(-1, 3)
    idx = np.arange(n_around * n_along).reshape(n_around, n_along)
    nxt = np.roll(idx, -1, axis=0)
    a, b, c, d = idx[:, :-1].ravel(), nxt[:, :-1].ravel(), nxt[:, 1:].ravel(), idx[:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    face_uvs = np.stack([ang / (2 * np.pi), s], -1).reshape(-1, 2)[faces]
    wraps = face_uvs[..., 0].max(1) - face_uvs[..., 0].min(1) > 0.5
    face_uvs[..., 0] += wraps[:, None] & (face_uvs[..., 0] < 0.5)  # the seam: u runs on to 1
    ring = idx[:, 0]
    mesh = build_garment_mesh(rest, faces, face_uvs, ring, np.zeros(len(ring), int), rest[ring])
    capsules = Capsules(
        np.array([0]),
        np.array([[-0.3, 0, 0]]),
        np.array([[0.3, 0, 0]]),
        np.array([0.05]),
        np.array([0.05]),
    )
    return mesh, capsules


def still_track(substeps: int, shift=(0.0, 0.0, 0.0), start=(0.0, 0.0, 0.0)):
    frac = np.linspace(0, 1, substeps + 1)[:, None]
    pos = (np.asarray(start) + frac * np.asarray(shift))[:, None, :]
    rot = np.tile(np.eye(3), (substeps + 1, 1, 1, 1))
    return pos, rot


def solver(mesh, capsules, params=None, n_joints=1, **kw):
    from mirrorfit.cloth.xpbd import XPBDSolver

    return XPBDSolver(mesh, capsules, n_joints, params or SolverParams(), max_substeps=8, **kw)


def run(sim, frames: int, substeps: int = 4, velocity=(0.0, 0.0, 0.0)):
    velocity = np.asarray(velocity)
    out = []
    for f in range(frames):
        pos, rot = still_track(substeps, velocity * DT, velocity * DT * f)
        sim.set_pose_track(pos, rot)
        out.append(sim.simulate(DT, substeps))
    return np.array(out)


def test_topology_of_a_grid():
    rest, faces, _ = grid(4, 5)
    edges = unique_edges(faces)
    assert len(edges) == 3 * 5 + 4 * 4 + 3 * 4  # along u, along v, diagonals
    assert len(bending_pairs(faces)) == len(edges) - 2 * (3 + 4)  # interior edges only
    order, offsets = colour_constraints(edges, len(rest))
    coloured = edges[order]
    for lo, hi in zip(offsets[:-1], offsets[1:], strict=False):
        members = coloured[lo:hi].ravel()
        assert len(np.unique(members)) == len(members), "a colour shares a vertex"


def test_render_mesh_is_a_finer_copy_with_seams():
    mesh, _ = tube()
    render = mesh.render
    assert render.n_vertices > 3 * mesh.n_vertices
    assert len(render.faces) == 4 * len(mesh.faces)
    pts = render.positions(mesh.rest)
    # Midpoints of a circle's chords lie inside it, never outside; corners lie on it.
    radius = np.linalg.norm(pts[:, 1:], axis=1)
    assert radius.max() <= 0.07 + 1e-9 and radius.min() > 0.06
    # The UV seam of the tube duplicates points with different UVs.
    keys = np.round(pts, 9)
    _, counts = np.unique(keys, axis=0, return_counts=True)
    assert counts.max() == 2


def test_tethers_never_bind_at_rest():
    mesh, _ = sheet()
    d = np.linalg.norm(mesh.rest[mesh.tether_vertex] - mesh.rest[mesh.tether_anchor], axis=1)
    assert np.all(d <= mesh.tether_length)
    assert len(mesh.tether_vertex) == mesh.n_vertices - 2


def pinching_capsules() -> Capsules:
    """Two capsules that overlap along their length, like an arm against the torso."""
    return Capsules(
        np.array([0, 0]),
        np.array([[-0.4, 0.1, -0.05], [-0.4, 0.12, 0.06]]),
        np.array([[0.4, 0.1, -0.05], [0.4, 0.12, 0.06]]),
        np.array([0.07, 0.05]),
        np.array([0.06, 0.05]),
    )


def pressed_capsules() -> Capsules:
    """A limb across a thicker one, 2 cm into it (an arm against the side): soft contact."""
    return Capsules(
        np.array([0, 0]),
        np.array([[-0.4, 0.1, 0.0], [-0.1, 0.19, -0.3]]),
        np.array([[0.4, 0.1, 0.0], [0.1, 0.19, 0.3]]),
        np.array([0.07, 0.04]),
        np.array([0.07, 0.04]),
        contact_pairs=np.array([[0, 1]]),
        contact_yield=0.5,
    )


def test_capsules_pressed_together_yield_by_their_share():
    caps = pressed_capsules()
    a, b = caps.world(np.zeros((1, 3)), np.eye(3)[None])
    ra, rb = caps.radii(a, b)
    # They now touch instead of overlapping: 9 cm between the axes, 11 cm of radii before;
    # the thicker gives more.
    assert np.allclose(ra, [0.07 - 0.02 * 7 / 11, 0.04 - 0.02 * 4 / 11]) and np.allclose(ra, rb)
    assert np.isclose(ra.sum(), 0.09)
    stiff = dataclasses.replace(caps, contact_yield=0.05)
    ra, rb = stiff.radii(a, b)
    assert np.allclose(ra, 0.95 * caps.radius_a)  # no more than the yield
    rigid = dataclasses.replace(caps, contact_pairs=np.zeros((0, 2), int))
    assert np.array_equal(rigid.radii(a, b)[0], caps.radius_a)


@pytest.mark.parametrize(
    "pin,pinch,relative,overrides",
    [
        (True, False, False, {}),
        (False, False, True, {}),
        (True, True, False, {}),
        (True, "soft", False, {}),
        (False, False, False, {"strain_limit_contact_weight": 0.25}),
    ],
)
def test_kernels_match_the_numpy_reference(pin, pinch, relative, overrides):
    mesh, capsules = sheet(pin=pin)
    if pinch:
        capsules = pressed_capsules() if pinch == "soft" else pinching_capsules()
    # (The reference sweeps every constraint in one order: the kernels' one-part order.)
    params = SolverParams(
        iterations=2, bend_compliance=1e-3, attach_compliance=1e-5, damping=4.0, cpu_parts=1,
        **overrides,
    )  # fmt: skip
    joint = 0 if relative else None
    sim = solver(mesh, capsules, params, damping_joint=joint)
    ref = ReferenceSolver(mesh, capsules, params, damping_joint=joint)
    for f in range(12):
        pos, rot = still_track(4, (0.0, 0.03, 0.01), (0.0, 0.03 * f, 0.01 * f))
        sim.set_pose_track(pos, rot)
        ref.set_pose_track(pos, rot)
        got, want = sim.simulate(DT, 4), ref.simulate(DT, 4)
    assert np.abs(want - mesh.rest).max() > 0.1  # it moved, and hit the capsule
    assert np.abs(got - want).max() < 1e-4


def _ten_frames(sim, scene: str) -> np.ndarray:
    """Ten frames of a still pose, or of a finger swept through the cloth."""
    out = []
    for f in range(10):
        pos, rot = finger_track(f, 4) if scene == "finger" else still_track(4)
        sim.set_pose_track(pos, rot)
        out.append(sim.simulate(DT, 4))
    return np.array(out)


@pytest.mark.parametrize("scene", ["sheet", "contact weight", "finger"])
def test_colour_parallel_sweeps_equal_the_in_order_sweep_bit_for_bit(scene):
    # The finger scene is one where the strain guard acts (see below).
    mesh, capsules = curtain_and_finger() if scene == "finger" else sheet(12)
    params = SolverParams(
        strain_limit_contact_weight=0.25 if scene == "contact weight" else 1.0, cpu_parts=1
    )
    frames = []
    for serial in (True, False):
        frames.append(_ten_frames(solver(mesh, capsules, params, serial=serial), scene))
    assert np.array_equal(frames[0], frames[1])


@pytest.mark.parametrize("scene", ["sheet", "finger"])
def test_two_threads_step_the_garment_as_one_thread_does_bit_for_bit(scene):
    # The garment in two parts (and the boundary between them after both): the thread count
    # is a matter of speed, never of the result.
    import taichi as ti

    if ti.lang.impl.current_cfg().cpu_max_num_threads < 2:
        pytest.skip("Taichi runs one CPU thread here")
    mesh, capsules = curtain_and_finger() if scene == "finger" else sheet(12)
    frames = []
    for threads in (1, 2):
        sim = solver(mesh, capsules, SolverParams(cpu_parts=2), adaptive_threads=False)
        sim.threads = threads
        frames.append(_ten_frames(sim, scene))
        if threads == 2:
            assert sim.frames_two_threads + sim.stalls == 10
    assert np.array_equal(frames[0], frames[1])


def test_a_frame_whose_threads_gave_up_on_each_other_is_redone_the_same(monkeypatch):
    # A worker that waits too long at a barrier (its partner not scheduled) gives up; the
    # frame, run on regardless, is thrown away and done again on one thread.
    import taichi as ti

    import mirrorfit.cloth.xpbd as xpbd

    if ti.lang.impl.current_cfg().cpu_max_num_threads < 2:
        pytest.skip("Taichi runs one CPU thread here")
    mesh, capsules = sheet(12)
    frames = []
    for threads in (1, 2):
        sim = solver(mesh, capsules, SolverParams(cpu_parts=2), adaptive_threads=False)
        sim.threads = threads
        if threads == 2:
            monkeypatch.setattr(xpbd, "SPIN_LIMIT", 0)  # any wait at all gives up
        frames.append(np.array(run(sim, 6)))
    assert sim.stalls > 0
    assert np.array_equal(frames[0], frames[1])


def test_the_parts_split_the_garment_and_their_own_constraints_stay_inside():
    from mirrorfit.cloth.xpbd import MAX_PARTS, partition_tables

    mesh, _ = sheet(12)
    tables = partition_tables(mesh, 2)
    order, starts = tables["vertices"]
    assert sorted(order) == list(range(mesh.n_vertices))
    part = np.empty(mesh.n_vertices, int)
    for q in range(MAX_PARTS):
        part[order[starts[q] : starts[q + 1]]] = q
    assert abs(np.sum(part == 0) - np.sum(part == 1)) <= 1  # halves
    for name, pairs in (("stretch", mesh.stretch), ("bend", mesh.bend), ("limit", mesh.limit)):
        order, starts = tables[name]
        assert sorted(order) == list(range(len(pairs)))  # each constraint once
        for q in range(MAX_PARTS):
            own = pairs[order[starts[q] : starts[q + 1]]]
            assert np.all(part[own] == q)
        boundary = pairs[order[starts[MAX_PARTS] : starts[MAX_PARTS + 1]]]
        assert np.all(part[boundary[:, 0]] != part[boundary[:, 1]])
        assert len(boundary) <= 0.2 * len(pairs)
    assert tables["stretch"][1][MAX_PARTS + 1] > tables["stretch"][1][MAX_PARTS]  # a boundary
    one = partition_tables(mesh, 1)["stretch"]
    assert np.array_equal(one[0], np.arange(len(mesh.stretch)))  # one part: the old order


def curtain_and_finger():
    """A hanging curtain (2 cm edges, held along its top) and a finger-thin capsule under it."""
    flat, faces, face_uvs = grid(11, 11, size=0.2)
    rest = np.stack([flat[:, 0], flat[:, 2], np.zeros(len(flat))], 1)
    top = np.flatnonzero(np.isclose(rest[:, 1], rest[:, 1].max()))
    mesh = build_garment_mesh(
        rest, faces, face_uvs, top, np.zeros(len(top), int), rest[top], pin_attachments=True
    )
    finger = Capsules(
        np.array([0]), np.array([[0.01, 0.0, -0.1]]), np.array([[0.01, 0.0, 0.1]]),
        np.array([0.013]), np.array([0.013]),
    )  # fmt: skip
    return mesh, finger


def finger_track(frame: int, substeps: int = 8, speed: float = 2.0):
    """The finger swept up at `speed` m/s, from 14 cm under the curtain's middle."""
    return still_track(substeps, (0.0, speed * DT, 0.0), (0.0, -0.14 + speed * DT * frame, 0.0))


def test_a_finger_swept_through_the_hem_does_not_tear_it():
    # The finger passes between two hem vertices: the collisions alone push the two apart
    # around it, and the strain limit pulls them back in. The guard keeps the edge whole.
    mesh, finger = curtain_and_finger()
    guard = preset("dress").solver.strain_guard
    worst = {}
    for g in (0.0, guard):
        # Stretch only: the compression limit alone keeps this hem from tearing (and lets one
        # vertex dip 5 mm into the finger), which would hide what the guard does.
        params = dataclasses.replace(preset("dress").solver, strain_guard=g, compression_limit=0.0)
        sim = solver(mesh, finger, params)
        strain, deep = [], []
        for f in range(6):
            pos, rot = finger_track(f)
            sim.set_pose_track(pos, rot)
            x = sim.simulate(DT, 8)
            strain.append(edge_strain(x, mesh.stretch, mesh.stretch_rest).max())
            a, b = finger.world(pos[-1], rot[-1])
            deep.append((body_distance(x, a, b, finger.radius_a, finger.radius_b) < -0.005).sum())
        worst[g] = max(strain), max(deep)
    assert worst[0.0][0] > 0.10  # without the guard the hem tears
    assert worst[guard][0] <= guard + 0.005 and worst[guard][1] == 0


def test_the_guard_in_the_kernels_matches_the_numpy_reference():
    mesh, finger = curtain_and_finger()
    params = dataclasses.replace(preset("dress").solver, cpu_parts=1)  # (the reference's order)
    sim = solver(mesh, finger, params)
    ref = ReferenceSolver(mesh, finger, params)
    unguarded = ReferenceSolver(
        mesh, finger, dataclasses.replace(params, strain_guard=0.0, compression_limit=0.0)
    )
    for f in range(3):
        pos, rot = finger_track(f)
        for s in (sim, ref, unguarded):
            s.set_pose_track(pos, rot)
        got, want, off = sim.simulate(DT, 8), ref.simulate(DT, 8), unguarded.simulate(DT, 8)
        assert np.abs(got - want).max() < 1e-5
        # The guard acted: the reference without it tears.
        assert edge_strain(off, mesh.stretch, mesh.stretch_rest).max() > 0.10
        assert edge_strain(want, mesh.stretch, mesh.stretch_rest).max() < params.strain_guard + 1e-3


def test_same_inputs_same_result_bit_for_bit():
    mesh, capsules = sheet(12)
    assert np.array_equal(run(solver(mesh, capsules), 8), run(solver(mesh, capsules), 8))


def test_a_solver_after_another_reuses_its_kernels_and_keeps_nothing_of_it():
    # A second solver in one process (another garment, other parameters) takes the first's
    # compiled engine once the first is gone, and runs as it would on a fresh one.
    import time

    mesh, capsules = sheet(12)
    cloth, limb = tube()
    first = solver(mesh, capsules, SolverParams(friction=0.9, compression_limit=0.0))
    run(first, 4, velocity=(0.3, 0.0, 0.0))
    fresh = solver(cloth, limb)  # the first still alive: an engine of its own
    want = run(fresh, 6, velocity=(0.0, 0.2, 0.0))
    engine = first._engine
    del first
    t0 = time.perf_counter()
    again = solver(cloth, limb)
    got = run(again, 6, velocity=(0.0, 0.2, 0.0))
    assert again._engine is engine and time.perf_counter() - t0 < 2.0  # (compiling takes 5+ s)
    assert np.array_equal(got, want)


def test_draped_sheet_rests_on_the_capsule_without_stretching():
    mesh, capsules = sheet(12)
    frames = run(solver(mesh, capsules, SolverParams(iterations=2)), 40, substeps=8)
    a, b = capsules.world(np.zeros((1, 3)), np.eye(3)[None])
    dist = body_distance(frames[-1], a, b, capsules.radius_a, capsules.radius_b)
    assert dist.min() > 0.0  # outside the capsule by its margin
    assert frames[-1][:, 1].min() < 0.0  # and draped down past it
    assert edge_strain(frames[-1], mesh.stretch, mesh.stretch_rest).max() < 0.1


@pytest.mark.parametrize("garment", ["tshirt", "dress"])
def test_fast_capsule_pushes_a_sleeve_instead_of_tunnelling(garment):
    mesh, capsules = tube()
    params = dataclasses.replace(preset(garment).solver, gravity=(0.0, 0.0, 0.0))
    sim = solver(mesh, capsules, params)
    # Sideways up to 4 m/s within two frames (60 m/s^2), then on at 13 cm a frame: 2.2 cm a
    # substep against a 2 cm gap. (From rest to 4 m/s in one substep no cloth keeps both
    # bounds: it tears or the capsule passes into it.)
    substeps, ramp = 6, 2 * DT
    for f in range(10):
        t = (f + np.linspace(0.0, 1.0, substeps + 1)) * DT
        pos = np.zeros((substeps + 1, 1, 3))
        pos[:, 0, 2] = np.where(t < ramp, 2.0 * t * t / ramp, 4.0 * (t - ramp / 2))
        rot = np.tile(np.eye(3), (substeps + 1, 1, 1, 1))
        sim.set_pose_track(pos, rot)
        x = sim.simulate(DT, substeps)
        a, b = capsules.world(pos[-1], rot[-1])
        dist = body_distance(x, a, b, capsules.radius_a, capsules.radius_b)
        assert (dist < -0.005).mean() <= 0.005
        assert edge_strain(x, mesh.stretch, mesh.stretch_rest).max() <= 0.10
    assert x[:, 2].mean() > 1.0  # carried along


def test_a_limb_swept_in_from_afar_is_not_missed_among_nearer_capsules():
    # The whole body runs at 3.6 m/s with the cloth; a forearm swings down onto it from 17 cm
    # away within the frame, while more capsules than a vertex tests lie 4 cm under it.
    n = 8
    rest, faces, face_uvs = grid(n, n, size=0.2)
    mesh = build_garment_mesh(rest, faces, face_uvs, [], [], np.zeros((0, 3)))
    # The bed: nine broad capsules side by side, their tops 4 cm under the sheet.
    dz = np.linspace(-0.01, 0.01, 9)
    bed_a = np.stack([np.full(9, -0.3), np.full(9, 0.3 - 0.04 - 0.5), dz], 1)
    bed_b = bed_a + (0.6, 0.0, 0.0)
    capsules = Capsules(
        np.array([0] * 9 + [1]),
        np.r_[bed_a, [[-0.2, 0.0, 0.0]]],
        np.r_[bed_b, [[0.2, 0.0, 0.0]]],
        np.r_[np.full(9, 0.5), [0.03]],
        np.r_[np.full(9, 0.5), [0.03]],
    )
    params = SolverParams(gravity=(0.0, 0.0, 0.0), damping=0.0, strain_limit=0.0)
    sim = solver(mesh, capsules, params, n_joints=2)
    run_velocity = np.array([3.6, 0.0, 0.0])
    sim.set_state(mesh.rest, np.tile(run_velocity, (mesh.n_vertices, 1)))
    substeps = 8
    frac = np.linspace(0, 1, substeps + 1)[:, None]
    body = frac * run_velocity * DT
    arm = body + np.array([0.0, 0.5, 0.0]) - frac * np.array([0.0, 0.195, 0.0])
    pos = np.stack([body, arm], 1)
    rot = np.tile(np.eye(3), (substeps + 1, 2, 1, 1))
    sim.set_pose_track(pos, rot)
    x = sim.simulate(DT, substeps)
    a, b = capsules.world(pos[-1], rot[-1])
    dist = body_distance(x, a, b, capsules.radius_a, capsules.radius_b)
    assert dist.min() > -0.005  # the forearm (2.5 cm past the sheet) pushed it down


def test_friction_drags_cloth_lying_on_a_moving_limb():
    mesh, capsules = sheet(10, held=False)
    carried = {}
    for friction in (0.0, 0.8):
        sim = solver(mesh, capsules, SolverParams(friction=friction))
        run(sim, 20)  # drape it over the capsule
        frames = run(sim, 10, velocity=(0.5, 0.0, 0.0))  # the capsule slides along its axis
        carried[friction] = frames[-1][:, 0].mean() - frames[0][:, 0].mean()
    assert carried[0.8] > 0.05
    assert abs(carried[0.0]) < 0.5 * carried[0.8]


def test_nan_guard_and_velocity_clamp():
    mesh, capsules = sheet(8)
    sim = solver(mesh, capsules, SolverParams(max_speed=5.0))
    x = mesh.rest.copy()
    x[10] = np.nan
    v = np.zeros_like(x)
    v[20] = (0.0, 300.0, 0.0)
    sim.set_state(x, v)
    out = run(sim, 3)
    assert np.isfinite(out).all()
    assert sim.guard_count > 0
    assert np.linalg.norm(sim.velocities(), axis=1).max() <= 5.0 + 1e-3


def test_compression_is_limited_like_stretch():
    # A very soft sheet squeezed to 75 % of its size, away from the body: its own constraints
    # barely push back, the strain limit brings every edge back to at least (1 - limit) of
    # its rest length, as it does for stretch. Without the limit the sheet stays crumpled.
    mesh, capsules = sheet(8, held=False)
    centre = mesh.rest.mean(axis=0)
    squeezed = centre + (mesh.rest - centre) * np.array([0.75, 1.0, 0.75])
    soft = dict(gravity=(0.0, 0.0, 0.0), stretch_compliance=1e3, bend_compliance=1e3)
    shortest = {}
    for limit in (0.0, 0.06):
        sim = solver(mesh, capsules, SolverParams(compression_limit=limit, **soft))
        sim.set_state(squeezed)
        x = run(sim, 1)[-1]
        shortest[limit] = -edge_strain(x, mesh.stretch, mesh.stretch_rest).min()
    assert shortest[0.0] > 0.15
    assert shortest[0.06] <= 0.06 + 0.02
