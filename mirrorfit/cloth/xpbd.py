"""XPBD cloth solver in Taichi: small steps, one kernel per physical step.

Per substep: colliders and attachment targets from the substep's interpolated pose, predict
(gravity, damping), distance constraints (stretch, bending) by coloured Gauss-Seidel, attachments,
long-range tethers, capsule collisions with friction, then the body mesh's own surface (with a
BodyField: its bind-pose signed-distance grid, each cloth vertex mapped back through the skin
weights of its body point, found once a frame), a strain limit both ways (stretch and
compression), a second (tolerant) pass of both collisions and a strain guard after it, then
velocities with a clamp and a NaN guard. No
kernel adds floats atomically, so a run is the same bit for bit every time. On a CPU one kernel
(`_frame`) runs every substep of a frame, the same steps as @ti.func bodies in the same order:
launching some 14 kernels a substep cost more than the physics (4x slower), and a task of
Taichi's thread pool costs 10-25 us to dispatch. The garment is split in two halves
(`cpu_parts`), each stepped by a worker thread of its own; the two meet at spin barriers, and
the constraints joining the halves are worker 0's after both halves' own. One thread stepping
both halves in turn computes the same bits, so the solver falls back to one thread per frame
where two do not pay (a busy machine: XPBDSolver._run_frame). Elsewhere each step is its own
kernel and the coloured sweeps run colour by colour in parallel.

`ti.init` is the caller's business (mirrorfit.cloth.backend.init_taichi).
"""

import math
import time
import weakref

import numpy as np
import taichi as ti

from mirrorfit.cloth.body_field import BodyField
from mirrorfit.cloth.capsules import Capsules
from mirrorfit.cloth.mesh import GarmentMesh
from mirrorfit.cloth.params import SolverParams

MAX_CANDIDATES = 8  # capsules tested per vertex and substep (the nearest, gathered per frame)
GATHER_SAMPLES = 4  # the frame's capsule paths are sampled at this many intervals for the gather
_MAX_COORD = 1e4  # metres: beyond this a vertex is treated like a NaN
_MAX_BODY_PUSH = 0.002  # m a substep the body mesh moves a vertex at most
_CHART_ITERATIONS = 2  # fixed-point steps of the inverse skinning that finds a vertex's weights
_CHARTS = 2  # body points a cloth vertex collides with: its own part's and a limb's near it


MAX_PARTS = 2  # threads the CPU frame kernel splits the garment between
_LISTS = ("vertices", "stretch", "limit", "bend", "attach", "tether")
_PART_STRIDE = 512  # Taichi's CPU loops of at most this many items run on one thread
_TALLY = 128  # counts a substep's parts add up (strain-limit and guard passes, recollisions)
_LINE = 32  # i32 a field keeps between two hot ints (see _Engine.sync)
_COUNT, _STALLED, _LIMIT_AT = _LINE, 2 * _LINE, 2 * _LINE + 1  # (places in it)
# A worker that spins this often at one barrier (milliseconds, where a part's step takes some
# tens of microseconds) gives up: its partner is not running (a busy machine).
SPIN_LIMIT = 1 << 18


def _is_cpu() -> bool:
    return ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64)


@ti.func
def _finite3(p):
    # Bit test of the exponent, immune to fast-math assumptions about NaN.
    ok = True
    for c in ti.static(range(3)):
        bits = ti.bit_cast(p[c], ti.u32)
        if (bits & ti.u32(0x7F800000)) == ti.u32(0x7F800000) or ti.abs(p[c]) > _MAX_COORD:
            ok = False
    return ok


# The engine's runtime sizes (`size`) and constants (`real`): read by the kernels, so that
# one compiled engine serves any garment, body and parameters that fit its fields.
(
    _VERTICES, _CAPSULES, _ATTACH, _TETHER, _STRETCH, _LIMIT, _BEND, _CONTACT, _INFLUENCES,
    _DAMPING_JOINT, _LIMB_CHART, _GRID,
) = range(12)  # fmt: skip
_PARTS = _GRID + 3  # (after the grid's three extents) parts of the frame kernel's tables
_N_SIZES = _PARTS + 1
_BODY_DEPTH, _CONTACT_KEEP, _SPACING, _INV_SPACING, _ORIGIN = range(5)
_N_REALS = _ORIGIN + 3
# Least capacities: every shipped garment and body fits one engine, so that a process (and
# Taichi's offline cache across processes) compiles the kernels once.
_FLOORS = {
    "vertices": 4096,
    "stretch": 16384,
    "bend": 16384,
    "limit": 4096,
    "attach": 256,
    "tether": 4096,
    "capsules": 32,
    "contact": 128,
    "rows": 64,
    "joints": 128,
    "influences": 128,
    "bind": 16384,
    "grid": 1 << 21,  # nodes of the body's signed-distance grid (flat)
}


def _capacity(kind: str, n: int) -> int:
    return max(_FLOORS[kind], 1 << max(int(n) - 1, 0).bit_length())


@ti.func
def _coulomb(p, start, carried, n, limit):
    # Coulomb friction: of the vertex's slide along the surface (normal n) since `start`,
    # relative to the surface's own motion `carried`, up to `limit` is undone.
    rel = (p - start) - carried
    tangent = rel - rel.dot(n) * n
    slide = tangent.norm()
    out = p
    if slide > 1e-12:
        if slide <= limit:
            out = p - tangent
        else:
            out = p - tangent * (limit / slide)
    return out


def _put(field, array, dtype=np.float32) -> None:
    """Upload `array` into the leading corner of `field` (zeros elsewhere)."""
    array = np.asarray(array, dtype)
    if array.size == 0:
        return
    full = np.zeros(field.shape + array.shape[len(field.shape) :], dtype)
    full[tuple(slice(0, n) for n in array.shape)] = array
    field.from_numpy(full)


_ENGINES: list["_Engine"] = []


def _acquire_engine(need: dict, has_body: bool, owner: "XPBDSolver") -> "_Engine":
    """A free engine of this process whose fields hold `need`, or a new one."""
    program = id(ti.lang.impl.get_runtime().prog)  # (a ti.init drops every field)
    _ENGINES[:] = [e for e in _ENGINES if e.program == program]
    for e in _ENGINES:
        if e.has_body == has_body and e.owner() is None and e.fits(need):
            e.owner = weakref.ref(owner)
            return e
    e = _Engine({k: _capacity(k, n) for k, n in need.items()}, has_body, program)
    e.owner = weakref.ref(owner)
    _ENGINES.append(e)
    return e


@ti.data_oriented
class _Engine:
    """The solver's fields, at capacities, and its kernels (compiled once per engine).

    Sizes and constants that differ between garments, bodies and parameters are fields the
    kernels read (`size`, `real`), never Python values baked into them; only `has_body` is.
    """

    def __init__(self, cap: dict, has_body: bool, program: int):
        self.cap = cap
        self.has_body = has_body
        self.program = program
        self.owner = lambda: None

        def vec(n):
            return ti.Vector.field(3, ti.f32, n)

        def scalar(n, dtype=ti.f32):
            return ti.field(dtype, n)

        self.size = scalar(_N_SIZES, ti.i32)
        self.real = scalar(_N_REALS)
        v = cap["vertices"]
        self.x, self.x_prev, self.v, self.rest = vec(v), vec(v), vec(v), vec(v)
        self.inv_mass = scalar(v)
        self.limit_w = scalar(v)  # inverse mass in the strain-limit sweeps (less in contact)
        e = cap["stretch"]
        self.stretch_pair = ti.Vector.field(2, ti.i32, e)
        self.stretch_rest, self.stretch_lambda = scalar(e), scalar(e)
        self.stretch_max = scalar(e)  # strain limit: rest * (1 + limit)
        self.stretch_guard = scalar(e)  # and the guard after it: rest * (1 + guard)
        # The same limit on compression: rest * (1 - limit); the guard's is 0 (none).
        self.stretch_min, self.stretch_guard_min = scalar(e), scalar(e)
        self.bend_pair = ti.Vector.field(2, ti.i32, cap["bend"])
        self.bend_rest, self.bend_lambda = scalar(cap["bend"]), scalar(cap["bend"])
        self.limit_pair = ti.Vector.field(2, ti.i32, cap["limit"])
        self.limit_length, self.limit_lambda = scalar(cap["limit"]), scalar(cap["limit"])
        a = cap["attach"]
        self.att_vertex, self.att_joint = scalar(a, ti.i32), scalar(a, ti.i32)
        self.att_offset, self.att_target, self.att_lambda = vec(a), vec(a), scalar(a)
        t = cap["tether"]
        self.teth_vertex, self.teth_anchor = scalar(t, ti.i32), scalar(t, ti.i32)
        self.teth_length = scalar(t)
        k = cap["capsules"]
        self.cap_joint = scalar(k, ti.i32)
        self.cap_la, self.cap_lb = vec(k), vec(k)
        self.cap_ra, self.cap_rb = scalar(k), scalar(k)
        self.cap_a, self.cap_b, self.cap_a_prev, self.cap_b_prev = vec(k), vec(k), vec(k), vec(k)
        self.cap_travel = scalar(k)
        # The capsule at GATHER_SAMPLES + 1 instants of the frame (the first: where it starts),
        # and how far it strays from the nearest of them in between.
        self.cap_sa = ti.Vector.field(3, ti.f32, (k, GATHER_SAMPLES + 1))
        self.cap_sb = ti.Vector.field(3, ti.f32, (k, GATHER_SAMPLES + 1))
        self.cap_stray = scalar(k)
        # Its ends' displacement over the frame, and how far they stray from moving uniformly.
        self.cap_move_a, self.cap_move_b, self.cap_wobble = vec(k), vec(k), scalar(k)
        self.cap_ra_now, self.cap_rb_now = scalar(k), scalar(k)  # after soft contact
        # Soft contact: per capsule its pair entries (CSR), the other capsule, whether it is the
        # pair's first member (the closest points are computed in the pair's order), and whether
        # the two can touch within the current frame.
        c = cap["contact"]
        self.con_start = scalar(k + 1, ti.i32)
        self.con_other, self.con_first = scalar(c, ti.i32), scalar(c, ti.i32)
        self.con_active = scalar(c, ti.i32)
        self.con_member = scalar(c, ti.i32)
        self.cand = ti.field(ti.i32, (v, MAX_CANDIDATES))
        self.cand_gap = ti.field(ti.f32, (v, MAX_CANDIDATES))
        self.n_cand = scalar(v, ti.i32)
        # pose[s, j]: joint j at substep boundary s of the current frame, [R | p] as 3x4.
        self.pose = ti.Matrix.field(3, 4, ti.f32, (cap["rows"], cap["joints"]))
        self.guard_events = ti.field(ti.i32, ())
        # The frame kernel's parts (see _frame): per list (_LISTS) the order its entries are
        # visited in and, per row, where part 0's, part 1's and the boundary's entries start
        # (and where they end); the spin barrier's count and stall flag; per substep the
        # counts (of edges outside the limit, vertices recollided) the parts add up; the
        # state at the frame's start (redone on one thread after a stall).
        self.vert_ord, self.stretch_ord = scalar(v, ti.i32), scalar(e, ti.i32)
        self.limit_ord, self.bend_ord = scalar(cap["limit"], ti.i32), scalar(cap["bend"], ti.i32)
        self.att_ord, self.teth_ord = scalar(a, ti.i32), scalar(t, ti.i32)
        self.ranges = ti.field(ti.i32, (len(_LISTS), MAX_PARTS + 2))
        # (The barrier's two ints each on a cache line of its own: a worker spinning on one
        # would otherwise take the line from the other at every spin.)
        self.sync = ti.field(ti.i32, 3 * _LINE)
        self.tally = ti.field(ti.i32, cap["rows"] * _TALLY)
        self.x_start, self.v_start = vec(v), vec(v)
        self.guard_start = ti.field(ti.i32, ())
        # The skinned-mesh collider (mirrorfit.cloth.body_field); stubs without it.
        n_infl = cap["influences"] if has_body else 1
        shape = cap["grid"] if has_body else 8
        n_bind = cap["bind"] if has_body else 1
        vb = v if has_body else 1
        self.bf_sdf = ti.field(ti.f32, shape)
        self.bf_near = ti.field(ti.i32, shape)
        self.bf_skin_j = ti.Vector.field(4, ti.i32, n_bind)
        self.bf_skin_w = ti.Vector.field(4, ti.f32, n_bind)
        # Per influence: the joint it follows, its transform relative to that joint at the
        # frame's two ends (lerped between), and its world-from-bind transform now and one
        # substep ago. Per joint its bind pose (metres).
        self.infl_joint = ti.field(ti.i32, n_infl)
        self.infl_rel0 = ti.Matrix.field(3, 4, ti.f32, n_infl)
        self.infl_rel1 = ti.Matrix.field(3, 4, ti.f32, n_infl)
        self.infl_now = ti.Matrix.field(3, 4, ti.f32, n_infl)
        self.infl_prev = ti.Matrix.field(3, 4, ti.f32, n_infl)
        self.bind_rot = ti.Matrix.field(3, 3, ti.f32, cap["joints"])
        self.bind_pos = ti.Vector.field(3, ti.f32, cap["joints"])
        self.joint_parent = ti.field(ti.i32, cap["joints"])  # (-1: a root)
        # Per cloth vertex its charts (_CHARTS: its own body part's, and a part that can press
        # against it, e.g. a forearm swept against the torso): the skin weights of its body
        # point, whether the body is near enough to matter this frame, and the blended
        # transform now and one substep ago.
        cv = (_CHARTS, vb)
        self.ch_j = ti.Vector.field(4, ti.i32, cv)
        self.ch_w = ti.Vector.field(4, ti.f32, cv)
        self.ch_on = ti.field(ti.i32, cv)
        self.ch_top = ti.field(ti.i32, vb)  # its own chart's dominant influence (-1: none yet)
        self.bm = ti.Matrix.field(3, 4, ti.f32, cv)
        self.bm_prev = ti.Matrix.field(3, 4, ti.f32, cv)
        self.bm_inv = ti.Matrix.field(3, 3, ti.f32, cv)
        # After a substep's first body pass: each vertex's clearance (the field there), its
        # place, and how fast the field can change with its world position (see _body_push_f).
        self.bc_clear, self.bc_x, self.bc_lip = ti.field(ti.f32, vb), vec(vb), ti.field(ti.f32, vb)
        self.bc_free = ti.field(ti.i32, vb)  # clear of its own part (a limb's chart may act)

    def fits(self, need: dict) -> bool:
        return all(self.cap[k] >= n for k, n in need.items())

    # ----------------------------------------------------------------- kernels

    @ti.kernel
    def _place_colliders(self, s: ti.i32):
        self._place_colliders_f(s)

    @ti.func
    def _place_colliders_f(self, s):
        for k in range(self.size[_CAPSULES]):
            j = self.cap_joint[k]
            m0, m1 = self.pose[s - 1, j], self.pose[s, j]
            r0 = ti.Matrix([[m0[r, c] for c in range(3)] for r in range(3)])
            r1 = ti.Matrix([[m1[r, c] for c in range(3)] for r in range(3)])
            p0 = ti.Vector([m0[0, 3], m0[1, 3], m0[2, 3]])
            p1 = ti.Vector([m1[0, 3], m1[1, 3], m1[2, 3]])
            self.cap_a_prev[k] = p0 + r0 @ self.cap_la[k]
            self.cap_b_prev[k] = p0 + r0 @ self.cap_lb[k]
            self.cap_a[k] = p1 + r1 @ self.cap_la[k]
            self.cap_b[k] = p1 + r1 @ self.cap_lb[k]
        for k in range(self.size[_CAPSULES]):
            self._soften(k)
        for a in range(self.size[_ATTACH]):
            m = self.pose[s, self.att_joint[a]]
            rot = ti.Matrix([[m[r, c] for c in range(3)] for r in range(3)])
            self.att_target[a] = ti.Vector([m[0, 3], m[1, 3], m[2, 3]]) + rot @ self.att_offset[a]

    @ti.kernel
    def _predict(self, s: ti.i32, h: ti.f32, gx: ti.f32, gy: ti.f32, gz: ti.f32, decay: ti.f32):
        self._predict_f(0, self.size[_VERTICES], s, h, gx, gy, gz, decay)

    @ti.func
    def _predict_f(self, lo, hi, s, h, gx, gy, gz, decay):
        # (Loops over lo..hi of an order field: the vertices or constraints of one part.)
        g = ti.Vector([gx, gy, gz])
        carried = ti.Vector([0.0, 0.0, 0.0])
        dj = self.size[_DAMPING_JOINT]
        if dj >= 0:
            m0, m1 = self.pose[s - 1, dj], self.pose[s, dj]
            carried = ti.Vector([m1[0, 3] - m0[0, 3], m1[1, 3] - m0[1, 3], m1[2, 3] - m0[2, 3]]) / h
        for o in range(lo, hi):
            i = self.vert_ord[o]
            self.x_prev[i] = self.x[i]
            if self.inv_mass[i] > 0.0:
                self.v[i] = carried + (self.v[i] - carried) * decay + g * h
                self.x[i] = self.x[i] + self.v[i] * h

    @ti.kernel
    def _solve_distance(
        self,
        pairs: ti.template(),
        rest: ti.template(),
        lam: ti.template(),
        order: ti.template(),
        lo: ti.i32,
        hi: ti.i32,
        alpha: ti.f32,
        first: ti.i32,
        weights: ti.template(),
        unilateral: ti.template(),
        relax: ti.f32,
    ):
        self._solve_distance_f(
            pairs, rest, lam, order, lo, hi, alpha, first, weights, unilateral, relax
        )

    @ti.func
    def _solve_distance_f(
        self,
        pairs: ti.template(),
        rest: ti.template(),
        lam: ti.template(),
        order: ti.template(),
        lo,
        hi,
        alpha,
        first,
        weights: ti.template(),
        unilateral: ti.template(),
        relax,
        count: ti.template() = False,
    ):
        applied = 0  # constraints projected (counted on one thread only)
        for o in range(lo, hi):
            c = order[o]
            i, j = pairs[c][0], pairs[c][1]
            wi, wj = weights[i], weights[j]
            w = wi + wj
            d = self.x[i] - self.x[j]
            length = d.norm()
            if w > 0.0 and length > 1e-9 and (not unilateral or length > rest[c]):
                l0 = 0.0 if first else lam[c]
                dl = (rest[c] - length - alpha * l0) / (w + alpha) * relax
                lam[c] = l0 + dl
                n = d / length
                self.x[i] = self.x[i] + wi * dl * n
                self.x[j] = self.x[j] - wj * dl * n
                if ti.static(count):
                    applied += 1
        return applied

    @ti.kernel
    def _solve_attachments(self, alpha: ti.f32, first: ti.i32):
        self._solve_attachments_f(0, self.size[_ATTACH], alpha, first)

    @ti.func
    def _solve_attachments_f(self, lo, hi, alpha, first):
        for o in range(lo, hi):
            a = self.att_ord[o]
            i = self.att_vertex[a]
            w = self.inv_mass[i]
            if w == 0.0:
                self.x[i] = self.att_target[a]
            else:
                d = self.x[i] - self.att_target[a]
                length = d.norm()
                if length > 1e-9:
                    l0 = 0.0 if first else self.att_lambda[a]
                    dl = (-length - alpha * l0) / (w + alpha)
                    self.att_lambda[a] = l0 + dl
                    self.x[i] = self.x[i] + w * dl * d / length

    @ti.kernel
    def _solve_tethers(self):
        self._solve_tethers_f(0, self.size[_TETHER])

    @ti.func
    def _solve_tethers_f(self, lo, hi):
        for o in range(lo, hi):
            t = self.teth_ord[o]
            i = self.teth_vertex[t]
            anchor = self.x[self.teth_anchor[t]]
            d = self.x[i] - anchor
            length = d.norm()
            if length > self.teth_length[t]:
                self.x[i] = anchor + d * (self.teth_length[t] / length)

    @ti.kernel
    def _frame(
        self,
        threads: ti.i32,
        zero: ti.i32,
        spin_limit: ti.i32,
        substeps: ti.i32,
        h: ti.f32,
        gx: ti.f32,
        gy: ti.f32,
        gz: ti.f32,
        decay: ti.f32,
        stretch_alpha: ti.f32,
        bend_alpha: ti.f32,
        attach_alpha: ti.f32,
        iterations: ti.i32,
        margin: ti.f32,
        friction: ti.f32,
        passes: ti.i32,
        pinch_depth: ti.f32,
        limit_on: ti.i32,
        limit_passes: ti.i32,
        limit_relax: ti.f32,
        contact_weight: ti.f32,
        recollide: ti.i32,
        recollide_margin: ti.f32,
        guard_on: ti.i32,
        max_speed: ti.f32,
        body_margin: ti.f32,
        body_recollide_margin: ti.f32,
    ):
        # Every substep of a frame in one launch (launching some 14 kernels a substep cost
        # more than the physics), the same steps in the same order as the per-step kernels.
        # The garment is split in parts (the `ranges` of the order fields): `threads` workers
        # each take their share of the parts and step them, meeting at a spin barrier before
        # each step that reads another part's vertices; the constraints that join two parts
        # (the boundary) are worker 0's, after both parts' own. One worker taking every part
        # does the same arithmetic in the same order (zero: 0, so that no atomic read below
        # folds away).
        self.sync[_COUNT] = 0
        self.sync[_STALLED] = 0
        self.sync[_LIMIT_AT] = spin_limit
        self.guard_start[None] = self.guard_events[None]
        ti.loop_config(serialize=True)
        for t in range((substeps + 1) * _TALLY):
            self.tally[t] = 0
        ti.loop_config(serialize=True)
        for i in range(self.size[_VERTICES]):
            self.x_start[i], self.v_start[i] = self.x[i], self.v[i]
        # Loops of up to _PART_STRIDE items run on one thread: one worker per stride.
        for w in range(threads * _PART_STRIDE):
            if w % _PART_STRIDE == 0:
                worker = w // _PART_STRIDE
                n_parts = self.size[_PARTS]
                self._frame_parts_f(
                    worker * n_parts // threads, (worker + 1) * n_parts // threads, threads, zero,
                    substeps, h, gx, gy, gz, decay, stretch_alpha, bend_alpha, attach_alpha,
                    iterations, margin, friction, passes, pinch_depth, limit_on, limit_passes,
                    limit_relax, contact_weight, recollide, recollide_margin, guard_on, max_speed,
                    body_margin, body_recollide_margin,
                )  # fmt: skip

    @ti.func
    def _barrier(self, k, threads, zero):
        # The k-th meeting of the workers: every write before it is seen by all after it
        # (sequentially consistent atomics). Waited too long (a worker not running: fewer
        # threads than parts' workers), it gives up and marks the frame stalled; every later
        # barrier then passes, and the caller redoes the frame on one thread.
        k += 1
        ti.atomic_add(self.sync[_COUNT], 1)
        spins = 0
        while ti.atomic_add(self.sync[_COUNT], zero) < threads * k:
            spins += 1
            if spins % 4096 == 0 and ti.atomic_or(self.sync[_STALLED], zero) != 0:
                break
            if spins > self.sync[_LIMIT_AT]:
                ti.atomic_or(self.sync[_STALLED], 1)
                break
        return k

    @ti.func
    def _tally(self, slot, zero):
        return ti.atomic_add(self.tally[slot], zero)

    @ti.func
    def _constraints_f(self, c0, c1, first, stretch_alpha, bend_alpha, attach_alpha):
        # The constraints of columns c0..c1-1 of `ranges` (parts' own, or MAX_PARTS: the
        # boundary's): stretch, unilateral limits, bending, attachments, tethers.
        for col in range(c0, c1):
            self._solve_distance_f(
                self.stretch_pair, self.stretch_rest, self.stretch_lambda, self.stretch_ord,
                self.ranges[1, col], self.ranges[1, col + 1], stretch_alpha, first,
                self.inv_mass, False, 1.0,
            )  # fmt: skip
            self._solve_distance_f(
                self.limit_pair, self.limit_length, self.limit_lambda, self.limit_ord,
                self.ranges[2, col], self.ranges[2, col + 1], 0.0, first, self.inv_mass,
                True, 1.0,
            )  # fmt: skip
            self._solve_distance_f(
                self.bend_pair, self.bend_rest, self.bend_lambda, self.bend_ord,
                self.ranges[3, col], self.ranges[3, col + 1], bend_alpha, first,
                self.inv_mass, False, 1.0,
            )  # fmt: skip
            self._solve_attachments_f(
                self.ranges[4, col], self.ranges[4, col + 1], attach_alpha, first
            )
            self._solve_tethers_f(self.ranges[5, col], self.ranges[5, col + 1])

    @ti.func
    def _clamp_parts_f(
        self, qa, qb, k, slot, threads, zero, shortest: ti.template(), longest: ti.template(),
        weights: ti.template(), relax,
    ):  # fmt: skip
        # One strain-limit sweep: the parts' own edges, then (worker 0) the boundary's. Returns
        # the barrier count and how many edges were outside the limit (all parts).
        outside = 0
        for q in range(qa, qb):
            outside += self._clamp_edges_f(
                self.ranges[1, q], self.ranges[1, q + 1], shortest, longest, weights, relax
            )
        ti.atomic_add(self.tally[slot], outside)
        k = self._barrier(k, threads, zero)
        if qa == 0:
            outside = self._clamp_edges_f(
                self.ranges[1, MAX_PARTS], self.ranges[1, MAX_PARTS + 1], shortest, longest,
                weights, relax,
            )  # fmt: skip
            ti.atomic_add(self.tally[slot], outside)
        k = self._barrier(k, threads, zero)
        return k, self._tally(slot, zero)

    @ti.func
    def _limit_parts_f(
        self, qa, qb, k, use, s, threads, zero, shortest: ti.template(), longest: ti.template(),
        weights: ti.template(), relax, passes,
    ):  # fmt: skip
        # Up to `passes` sweeps bringing edges back within shortest..longest; within: 1 if one
        # found none outside (it changed nothing, nor would the passes after it).
        within = 0
        for _ in range(passes):
            k, outside = self._clamp_parts_f(
                qa, qb, k, s * _TALLY + use, threads, zero, shortest, longest, weights, relax
            )
            use += 1
            if outside == 0:
                within = 1
                break
        return k, use, within

    @ti.func
    def _frame_parts_f(
        self, qa, qb, threads, zero, substeps, h, gx, gy, gz, decay, stretch_alpha, bend_alpha,
        attach_alpha, iterations, margin, friction, passes, pinch_depth, limit_on, limit_passes,
        limit_relax, contact_weight, recollide, recollide_margin, guard_on, max_speed,
        body_margin, body_recollide_margin,
    ):  # fmt: skip
        # One worker's frame: parts qa..qb-1 (their vertices: v0..v1 of vert_ord).
        v0, v1 = self.ranges[0, qa], self.ranges[0, qb]
        k = 0  # barriers passed
        for s in range(1, substeps + 1):
            use = 0  # tally slots used this substep
            if qa == 0:
                self._place_colliders_f(s)
            if ti.static(self.has_body):
                if qb == self.size[_PARTS]:
                    self._place_influences_f(s, substeps)
            k = self._barrier(k, threads, zero)
            if ti.static(self.has_body):
                self._place_body_f(v0, v1, s, substeps)
            self._predict_f(v0, v1, s, h, gx, gy, gz, decay)
            for it in range(iterations):
                first = 0
                if it == 0:
                    first = 1
                self._constraints_f(qa, qb, first, stretch_alpha, bend_alpha, attach_alpha)
                k = self._barrier(k, threads, zero)
                if qa == 0:
                    self._constraints_f(
                        MAX_PARTS, MAX_PARTS + 1, first, stretch_alpha, bend_alpha, attach_alpha
                    )
                k = self._barrier(k, threads, zero)
            self._collide_f(v0, v1, margin, friction, passes, pinch_depth, contact_weight, True)
            if ti.static(self.has_body):
                self._body_collide_f(v0, v1, body_margin, friction, False)
            if limit_on:
                within = 0
                k, use, within = self._limit_parts_f(
                    qa, qb, k, use, s, threads, zero, self.stretch_min, self.stretch_max,
                    self.limit_w, limit_relax, limit_passes,
                )  # fmt: skip
                recollided = 1
                if recollide:
                    moved = self._collide_f(
                        v0, v1, recollide_margin, 0.0, passes, pinch_depth, 1.0, False, True
                    )
                    if ti.static(self.has_body):
                        moved += self._body_collide_f(v0, v1, body_recollide_margin, 0.0, True)
                    slot = s * _TALLY + use
                    use += 1
                    ti.atomic_add(self.tally[slot], moved)
                    k = self._barrier(k, threads, zero)
                    recollided = self._tally(slot, zero)
                # Every edge within the limit and none moved since: none beyond the guard.
                if guard_on and (within == 0 or recollided > 0):  # nor tear an edge doing so
                    k, use, within = self._limit_parts_f(
                        qa, qb, k, use, s, threads, zero, self.stretch_guard_min,
                        self.stretch_guard, self.inv_mass, 1.0, limit_passes,
                    )  # fmt: skip
            self._finish_f(v0, v1, h, max_speed)
            # The next substep moves the colliders: none may still be read (a barrier came
            # after the last collisions when the limit sweeps or the recollision ran).
            if not (limit_on and (limit_passes > 0 or recollide)):
                k = self._barrier(k, threads, zero)

    @ti.kernel
    def _clamp_edges(
        self, lo: ti.i32, hi: ti.i32, shortest: ti.template(), longest: ti.template(),
        weights: ti.template(), relax: ti.f32,
    ):  # fmt: skip
        self._clamp_edges_f(lo, hi, shortest, longest, weights, relax)

    @ti.func
    def _clamp_edges_f(
        self, lo, hi, shortest: ti.template(), longest: ti.template(), weights: ti.template(), relax
    ):
        # Edges longer than `longest` or shorter than `shortest` projected onto that length
        # (a strain limit both ways: cloth that may not shorten folds instead of crumpling).
        outside = 0
        for o in range(lo, hi):
            c = self.stretch_ord[o]
            i, j = self.stretch_pair[c][0], self.stretch_pair[c][1]
            wi, wj = weights[i], weights[j]
            w = wi + wj
            d = self.x[i] - self.x[j]
            length = d.norm()
            target = length
            r = relax  # over-relaxed for stretch; compression plain (over-relaxing it both
            if length > longest[c]:  # ways makes neighbouring edges overshoot in turn)
                target = longest[c]
            elif length < shortest[c]:
                target = shortest[c]
                r = 1.0
            if w > 0.0 and length > 1e-9 and target != length:
                dl = (target - length) / w * r
                n = d / length
                self.x[i] = self.x[i] + wi * dl * n
                self.x[j] = self.x[j] - wj * dl * n
                outside += 1
        return outside

    @ti.func
    def _nearest_on(self, k, p, prev: ti.template()):
        a, b = self.cap_a[k], self.cap_b[k]
        if ti.static(prev):
            a, b = self.cap_a_prev[k], self.cap_b_prev[k]
        axis = b - a
        t = ti.math.clamp((p - a).dot(axis) / ti.max(axis.dot(axis), 1e-12), 0.0, 1.0)
        return a + t * axis, t

    @ti.func
    def _radius_at(self, k, t):
        return self.cap_ra_now[k] + t * (self.cap_rb_now[k] - self.cap_ra_now[k])

    @ti.func
    def _base_radius_at(self, k, t):
        return self.cap_ra[k] + t * (self.cap_rb[k] - self.cap_ra[k])

    @ti.func
    def _segment_params(self, p0, p1, q0, q1):
        # The closest points of two segments, as mirrorfit.cloth.capsules.segment_params.
        dp, dq, r = p1 - p0, q1 - q0, p0 - q0
        a, e = dp.dot(dp), dq.dot(dq)
        b, c, f = dp.dot(dq), dp.dot(r), dq.dot(r)
        a_safe, e_safe = ti.max(a, 1e-12), ti.max(e, 1e-12)
        den = a * e - b * b
        s = (0.5 * b - c) / a_safe  # near-parallel axes: the point facing the other's middle
        if den > 1e-4 * a * e:
            s = (b * f - c * e) / ti.max(den, 1e-12)
        s = ti.math.clamp(s, 0.0, 1.0)
        t = ti.math.clamp((b * s + f) / e_safe, 0.0, 1.0)
        s = ti.math.clamp((b * t - c) / a_safe, 0.0, 1.0)
        t = ti.math.clamp((b * s + f) / e_safe, 0.0, 1.0)
        return s, t

    @ti.func
    def _soften(self, k):
        # Soft contact (mirrorfit.cloth.capsules): capsule k yields its share of the overlap
        # with every capsule of another body part pressing into it.
        give_a, give_b = 0.0, 0.0
        for e in range(self.con_start[k], self.con_start[k + 1]):
            if self.con_active[e]:
                i, j = k, self.con_other[e]
                if not self.con_first[e]:
                    i = self.con_other[e]
                    j = k
                s, t = self._segment_params(
                    self.cap_a[i], self.cap_b[i], self.cap_a[j], self.cap_b[j]
                )
                near_i = self.cap_a[i] + s * (self.cap_b[i] - self.cap_a[i])
                near_j = self.cap_a[j] + t * (self.cap_b[j] - self.cap_a[j])
                r_i, r_j = self._base_radius_at(i, s), self._base_radius_at(j, t)
                overlap = ti.max(r_i + r_j - (near_i - near_j).norm(), 0.0) / ti.max(
                    r_i + r_j, 1e-12
                )
                u, r = t, r_j
                if self.con_first[e]:
                    u, r = s, r_i
                share = overlap * r / ((1.0 - u) ** 2 + u**2)
                give_a = ti.max(give_a, share * (1.0 - u))
                give_b = ti.max(give_b, share * u)
        keep = self.real[_CONTACT_KEEP]
        self.cap_ra_now[k] = ti.max(self.cap_ra[k] - give_a, keep * self.cap_ra[k])
        self.cap_rb_now[k] = ti.max(self.cap_rb[k] - give_b, keep * self.cap_rb[k])

    @ti.kernel
    def _gather_candidates(self, substeps: ti.i32, dt: ti.f32, margin: ti.f32):
        # How far each capsule's ends travel during the frame (substep rows 0..S).
        for k in range(self.size[_CAPSULES]):
            j = self.cap_joint[k]
            # Where it is at the sample instants; then, over every substep, how far it strays
            # from the nearest sample and from moving uniformly (every point of a moved segment
            # moves at most as its ends do).
            for q in range(GATHER_SAMPLES + 1):
                self.cap_sa[k, q], self.cap_sb[k, q] = self._capsule_at(
                    q * substeps // GATHER_SAMPLES, j, k
                )
            a0, b0 = self.cap_sa[k, 0], self.cap_sb[k, 0]
            move_a = self.cap_sa[k, GATHER_SAMPLES] - a0
            move_b = self.cap_sb[k, GATHER_SAMPLES] - b0
            travel, stray, wobble = 0.0, 0.0, 0.0
            for s in range(substeps + 1):
                a, b = self._capsule_at(s, j, k)
                travel = ti.max(travel, ti.max((a - a0).norm(), (b - b0).norm()))
                q = (s * GATHER_SAMPLES * 2 + substeps) // (2 * substeps)
                stray = ti.max(
                    stray, ti.max((a - self.cap_sa[k, q]).norm(), (b - self.cap_sb[k, q]).norm())
                )
                f = s / substeps
                wobble = ti.max(
                    wobble, ti.max((a - a0 - f * move_a).norm(), (b - b0 - f * move_b).norm())
                )
            self.cap_travel[k] = travel
            self.cap_stray[k] = stray
            self.cap_move_a[k], self.cap_move_b[k], self.cap_wobble[k] = move_a, move_b, wobble
        # Contact pairs that may touch this frame (every point of a capsule moves at most its
        # travel); the rest cannot overlap and are skipped in every substep.
        for e in range(self.size[_CONTACT]):
            k, o = self.con_member[e], self.con_other[e]
            ka, kb = self.cap_sa[k, 0], self.cap_sb[k, 0]  # where the two start the frame
            oa, ob = self.cap_sa[o, 0], self.cap_sb[o, 0]
            s, t = self._segment_params(ka, kb, oa, ob)
            gap = (ka + s * (kb - ka) - oa - t * (ob - oa)).norm()
            reach = ti.max(self.cap_ra[k], self.cap_rb[k]) + ti.max(self.cap_ra[o], self.cap_rb[o])
            self.con_active[e] = int(gap - self.cap_travel[k] - self.cap_travel[o] < reach)
        # Per vertex the capsules that come nearest it within the frame: a limb that sweeps
        # across the cloth (an arm swung back past the hip) may start far from it. The vertex
        # is taken along its velocity.
        for i in range(self.size[_VERTICES]):
            reach = margin + 0.02 + (self.v[i].norm() / (2 * GATHER_SAMPLES) + 1.0) * dt
            count = 0
            for k in range(self.size[_CAPSULES]):
                # Out of reach however it moves relative to the vertex? (A body running with
                # its cloth moves far in the world but little relative to it.)
                a, b = self.cap_sa[k, 0], self.cap_sb[k, 0]
                axis = b - a
                p = self.x[i]
                t = ti.math.clamp((p - a).dot(axis) / ti.max(axis.dot(axis), 1e-12), 0.0, 1.0)
                gap = (p - (a + t * axis)).norm() - self._base_radius_at(k, t)
                own = self.v[i] * dt
                gap -= self.cap_wobble[k] + ti.max(
                    (self.cap_move_a[k] - own).norm(), (self.cap_move_b[k] - own).norm()
                )
                if gap < reach:
                    gap = 1e9
                    for q in range(GATHER_SAMPLES + 1):
                        p = self.x[i] + self.v[i] * (dt * q / GATHER_SAMPLES)
                        a, b = self.cap_sa[k, q], self.cap_sb[k, q]
                        axis = b - a
                        t = ti.math.clamp(
                            (p - a).dot(axis) / ti.max(axis.dot(axis), 1e-12), 0.0, 1.0
                        )
                        gap = ti.min(gap, (p - (a + t * axis)).norm() - self._base_radius_at(k, t))
                    gap -= self.cap_stray[k]
                if gap < reach:
                    # Insert by gap, keeping the MAX_CANDIDATES nearest.
                    slot = ti.min(count, MAX_CANDIDATES - 1)
                    if count < MAX_CANDIDATES or gap < self.cand_gap[i, slot]:
                        while slot > 0 and self.cand_gap[i, slot - 1] > gap:
                            self.cand[i, slot] = self.cand[i, slot - 1]
                            self.cand_gap[i, slot] = self.cand_gap[i, slot - 1]
                            slot -= 1
                        self.cand[i, slot] = k
                        self.cand_gap[i, slot] = gap
                        count = ti.min(count + 1, MAX_CANDIDATES)
            self.n_cand[i] = count

    @ti.func
    def _capsule_at(self, s, j, k):
        m = self.pose[s, j]
        rot = ti.Matrix([[m[r, c] for c in range(3)] for r in range(3)])
        pos = ti.Vector([m[0, 3], m[1, 3], m[2, 3]])
        return pos + rot @ self.cap_la[k], pos + rot @ self.cap_lb[k]

    @ti.kernel
    def _collide(
        self,
        margin: ti.f32,
        friction: ti.f32,
        passes: ti.i32,
        pinch_depth: ti.f32,
        contact_weight: ti.f32,
        mark: ti.template(),
    ):
        self._collide_f(
            0, self.size[_VERTICES], margin, friction, passes, pinch_depth, contact_weight, mark
        )

    @ti.func
    def _collide_f(
        self,
        lo,
        hi,
        margin,
        friction,
        passes,
        pinch_depth,
        contact_weight,
        mark: ti.template(),
        count: ti.template() = False,
    ):
        touched = 0  # vertices found inside a capsule (counted on one thread only)
        for o in range(lo, hi):
            i = self.vert_ord[o]
            if self.inv_mass[i] > 0.0:
                p = self.x[i]
                pushed = 0.0
                hit_k, hit_t = -1, 0.0
                hit_n = ti.Vector([0.0, 0.0, 0.0])
                for pass_index in range(passes):
                    # Every capsule the vertex is inside (within the margin): the deepest, and
                    # the depth-weighted sum of their normals (the union's way out).
                    best, best_k, best_t = 0.0, -1, 0.0
                    best_c = ti.Vector([0.0, 0.0, 0.0])
                    n_sum = ti.Vector([0.0, 0.0, 0.0])
                    depth_sum = 0.0
                    second = 0.0
                    inside = 0
                    for m in range(self.n_cand[i]):
                        k = self.cand[i, m]
                        c, t = self._nearest_on(k, p, False)
                        r = self._radius_at(k, t)
                        rel = p - c
                        dist = rel.norm() - r - margin
                        if dist < 0.0:
                            inside += 1
                            n_sum += rel / ti.max(rel.norm(), 1e-9) * (-dist)
                            depth_sum += -dist
                            if dist < best:
                                second = best
                                best, best_k, best_t, best_c = dist, k, t, c
                            elif dist < second:
                                second = dist
                    if inside == 0:
                        break
                    if ti.static(count) and pass_index == 0:
                        touched += 1
                    rel = p - best_c
                    n = rel / ti.max(rel.norm(), 1e-9)
                    if rel.norm() < 1e-9:
                        n = ti.Vector([0.0, 1.0, 0.0])
                    r = self._radius_at(best_k, best_t)
                    if inside == 1:
                        if pass_index == 0:
                            # Came from outside the capsule's previous place but now beyond
                            # its axis: a fast limb overtook the vertex. Back out its own side.
                            c_prev, t_prev = self._nearest_on(best_k, self.x_prev[i], True)
                            side = self.x_prev[i] - c_prev
                            r_prev = self._radius_at(best_k, t_prev)
                            if side.norm() >= r_prev and side.dot(n) < 0.0:
                                n = side / side.norm()
                        p = best_c + n * (r + margin)
                    else:
                        # The deepest capsule whose way out opposes the deepest one's: the
                        # vertex is squeezed between two body parts (an arm against the side),
                        # not just inside two overlapping capsules of one limb.
                        opposed = 0.0
                        for m in range(self.n_cand[i]):
                            k = self.cand[i, m]
                            c, t = self._nearest_on(k, p, False)
                            rel_k = p - c
                            r_k = self._radius_at(k, t)
                            dist_k = rel_k.norm() - r_k - margin
                            if dist_k < opposed and rel_k.dot(n) < -0.3 * rel_k.norm():
                                opposed = dist_k
                        if opposed < 0.0:
                            second = opposed
                        way = n_sum / ti.max(n_sum.norm(), 1e-9)
                        if n_sum.norm() < 1e-9:
                            way = n
                        if opposed < 0.0 or n_sum.norm() < 0.7 * depth_sum:
                            # Squeezed between capsules that overlap (an armpit): no way out
                            # keeps the cloth whole. Onto the interface (as deep in one as in
                            # the other), then out along the summed normals until at most
                            # pinch_depth deep.
                            shift = 0.5 * (second - best)
                            p = p + n * shift
                            depth = -0.5 * (best + second) - margin - pinch_depth
                            if depth > 0.0:
                                p = p + way * (depth / ti.max(ti.abs(way.dot(n)), 0.3))
                            pushed += shift + ti.max(depth, 0.0)
                            hit_k, hit_t, hit_n = -1, 0.0, way
                            continue  # again: it may still be deep in a third capsule
                        # Normals that agree (capsules of one limb): out along their sum.
                        p = p + way * (-best / ti.max(way.dot(n), 0.3))
                        n = way
                    pushed += -best
                    hit_k, hit_t, hit_n = best_k, best_t, n
                if hit_k >= 0 and friction > 0.0:
                    k = hit_k
                    moved = (self.cap_a[k] + hit_t * (self.cap_b[k] - self.cap_a[k])) - (
                        self.cap_a_prev[k] + hit_t * (self.cap_b_prev[k] - self.cap_a_prev[k])
                    )
                    p = _coulomb(p, self.x_prev[i], moved, hit_n, friction * pushed)
                if ti.static(mark):  # the strain limit moves placed vertices less
                    self.limit_w[i] = self.inv_mass[i] * (contact_weight if pushed > 0.0 else 1.0)
                self.x[i] = p
        return touched

    # ----------------------------------------------------------------- the body's surface

    @ti.func
    def _infl_at(self, i, s, steps):
        # World from bind of influence i at substep boundary s: its joint's, times the
        # influence's own turn about it (lerped over the frame).
        j = self.infl_joint[i]
        m = self.pose[s, j]
        rot = ti.Matrix([[m[r, c] for c in range(3)] for r in range(3)])
        pos = ti.Vector([m[0, 3], m[1, 3], m[2, 3]])
        a = rot @ self.bind_rot[j].transpose()
        t = pos - a @ self.bind_pos[j]
        f = s / steps
        rel = (1.0 - f) * self.infl_rel0[i] + f * self.infl_rel1[i]
        lin = ti.Matrix([[rel[r, c] for c in range(3)] for r in range(3)])
        off = ti.Vector([rel[0, 3], rel[1, 3], rel[2, 3]])
        al = a @ lin
        at = a @ off + t
        return ti.Matrix([[al[r, 0], al[r, 1], al[r, 2], at[r]] for r in range(3)])

    @ti.func
    def _blend(self, ids, ws, mats: ti.template()):
        m = ti.Matrix.zero(ti.f32, 3, 4)
        for k in ti.static(range(4)):
            m += ws[k] * mats[ids[k]]
        return m

    @ti.func
    def _to_bind(self, m, p):
        lin = ti.Matrix([[m[r, c] for c in range(3)] for r in range(3)])
        inv = lin.inverse()
        return inv @ (p - ti.Vector([m[0, 3], m[1, 3], m[2, 3]])), inv

    @ti.func
    def _apply(self, m, q):
        return ti.Vector(
            [m[r, 0] * q[0] + m[r, 1] * q[1] + m[r, 2] * q[2] + m[r, 3] for r in range(3)]
        )

    @ti.func
    def _node(self, q):
        # The grid node (flat index) nearest bind-pose point q, and whether q lies on the grid.
        on = 1
        idx = ti.Vector([0, 0, 0])
        for c in ti.static(range(3)):
            f = (q[c] - self.real[_ORIGIN + c]) * self.real[_INV_SPACING]
            if f < 0.0 or f > self.size[_GRID + c] - 1.0:
                on = 0
            idx[c] = ti.min(ti.max(int(f + 0.5), 0), self.size[_GRID + c] - 1)
        flat = (idx[0] * self.size[_GRID + 1] + idx[1]) * self.size[_GRID + 2] + idx[2]
        return flat, on

    @ti.func
    def _sdf(self, q, grad: ti.template()):
        # Trilinear signed distance at bind-pose point q and, if `grad`, its gradient (1e3 off
        # the grid). (Products by the inverse spacing: a division costs as much as the rest.)
        d = 1e3
        g = ti.Vector([0.0, 0.0, 0.0])
        f = ti.Vector([0.0, 0.0, 0.0])
        on = 1
        for c in ti.static(range(3)):
            f[c] = (q[c] - self.real[_ORIGIN + c]) * self.real[_INV_SPACING]
            if f[c] < 0.0 or f[c] >= self.size[_GRID + c] - 1.0:
                on = 0
        if on:
            i, j, k = int(f[0]), int(f[1]), int(f[2])
            tx, ty, tz = f[0] - i, f[1] - j, f[2] - k
            # The grid is flat, x-major (the engine's field outlives one body's extents).
            dz = 1
            dy = self.size[_GRID + 2]
            dx = self.size[_GRID + 1] * dy
            o = i * dx + j * dy + k
            c000, c100 = self.bf_sdf[o], self.bf_sdf[o + dx]
            c010, c110 = self.bf_sdf[o + dy], self.bf_sdf[o + dx + dy]
            c001, c101 = self.bf_sdf[o + dz], self.bf_sdf[o + dx + dz]
            c011, c111 = self.bf_sdf[o + dy + dz], self.bf_sdf[o + dx + dy + dz]
            x00 = c000 + tx * (c100 - c000)
            x10 = c010 + tx * (c110 - c010)
            x01 = c001 + tx * (c101 - c001)
            x11 = c011 + tx * (c111 - c011)
            y0 = x00 + ty * (x10 - x00)
            y1 = x01 + ty * (x11 - x01)
            d = y0 + tz * (y1 - y0)
            if ti.static(grad):
                h_inv = self.real[_INV_SPACING]
                dx0 = (c100 - c000) + ty * ((c110 - c010) - (c100 - c000))
                dx1 = (c101 - c001) + ty * ((c111 - c011) - (c101 - c001))
                g[0] = (dx0 + tz * (dx1 - dx0)) * h_inv
                g[1] = (x10 - x00 + tz * ((x11 - x01) - (x10 - x00))) * h_inv
                g[2] = (y1 - y0) * h_inv
        return d, g

    @ti.kernel
    def _chart(self, substeps: ti.i32, dt: ti.f32, margin: ti.f32):
        # Per frame: each cloth vertex's body point, by inverse skinning from the nearest
        # capsule's joint: map into the bind pose, take the nearest bind vertex's weights,
        # blend, map again. The chart holds when the weights found there agree on the
        # dominant influence; the body is near when within reach of the frame's motion.
        for i in range(self.size[_INFLUENCES]):
            self.infl_now[i] = self._infl_at(i, 0, substeps)
            self.infl_prev[i] = self._infl_at(i, substeps, substeps)  # (the frame's end)
        for v in range(self.size[_VERTICES]):
            p = self.x[v]
            # Start from the nearest capsule's joint.
            best_k, best = 0, 1e9
            for k in range(self.size[_CAPSULES]):
                gap = self._gap_at_start(k, p)
                if gap < best:
                    best, best_k = gap, k
            # The second chart starts from the nearest capsule of a part that can press
            # against that one (its soft-contact partners: the arms for the torso, the torso
            # for an arm): a limb swept into cloth that lies on another part.
            other_k, other = -1, 1e9
            n_partners = self.con_start[best_k + 1] - self.con_start[best_k]
            if not self.size[_LIMB_CHART]:
                n_partners = 0
            for e in range(self.con_start[best_k], self.con_start[best_k] + n_partners):
                k = self.con_other[e]
                gap = self._gap_at_start(k, p) - self.cap_travel[k]  # (as near as it comes)
                if gap < other:
                    other, other_k = gap, k
            reach = margin + 0.02 + self.v[v].norm() * dt
            ids, ws, top, on = self._find_chart(p, self.cap_joint[best_k], reach)
            self.ch_j[0, v], self.ch_w[0, v], self.ch_on[0, v] = ids, ws, on
            self.ch_top[v] = top
            self.ch_on[1, v] = 0
            if other_k >= 0 and other < reach:
                ids, ws, top2, on2 = self._find_chart(p, self.cap_joint[other_k], reach)
                # Not one chart twice, nor a neighbouring part's (an upper arm's for the torso:
                # their skinned meshes overlap at the armpit, where the cloth lies on both).
                if (
                    top >= 0
                    and top2 >= 0
                    and not self._joints_near(self.infl_joint[top], self.infl_joint[top2])
                ):
                    self.ch_j[1, v], self.ch_w[1, v], self.ch_on[1, v] = ids, ws, on2

    @ti.func
    def _joints_near(self, a, b):
        # At most two bones apart in the skeleton (siblings included).
        pa, pb = self.joint_parent[a], self.joint_parent[b]
        near = a == b or pa == b or pb == a or (pa >= 0 and pa == pb)
        if pa >= 0 and self.joint_parent[pa] == b:
            near = True
        if pb >= 0 and self.joint_parent[pb] == a:
            near = True
        return near

    @ti.func
    def _gap_at_start(self, k, p):
        a, b = self.cap_sa[k, 0], self.cap_sb[k, 0]
        axis = b - a
        t = ti.math.clamp((p - a).dot(axis) / ti.max(axis.dot(axis), 1e-12), 0.0, 1.0)
        return (p - (a + t * axis)).norm() - self._base_radius_at(k, t)

    @ti.func
    def _find_chart(self, p, start, reach):
        # Inverse skinning from joint `start`'s transform: the weights, the dominant influence
        # (-1: off the grid) and whether the chart holds and the body is within `reach` (plus
        # the body point's own travel over the frame).
        m = self.infl_now[start]
        q, _inv0 = self._to_bind(m, p)
        ids = ti.Vector([0, 0, 0, 0])
        ws = ti.Vector([0.0, 0.0, 0.0, 0.0])
        on = 1
        for _step in range(_CHART_ITERATIONS + 1):
            node, inside = self._node(q)
            on = inside
            near = self.bf_near[node]
            ids, ws = self.bf_skin_j[near], self.bf_skin_w[near]
            m = self._blend(ids, ws, self.infl_now)
            q, _inv = self._to_bind(m, p)
        node, inside = self._node(q)
        again = self.bf_near[node]
        top, top_again = 0, 0
        for k in ti.static(range(1, 4)):
            if ws[k] > ws[top]:
                top = k
            if self.bf_skin_w[again][k] > self.bf_skin_w[again][top_again]:
                top_again = k
        agree = int(ids[top] == self.bf_skin_j[again][top_again])
        d, _grad = self._sdf(q, False)
        travel = (self._apply(self._blend(ids, ws, self.infl_prev), q) - p).norm()
        top_id = ids[top] if on and inside else -1
        return ids, ws, top_id, int(on and inside and agree and d < reach + travel)

    @ti.kernel
    def _place_body(self, s: ti.i32, steps: ti.i32):
        self._place_influences_f(s, steps)
        self._place_body_f(0, self.size[_VERTICES], s, steps)

    @ti.func
    def _place_influences_f(self, s, steps):
        for i in range(self.size[_INFLUENCES]):
            self.infl_prev[i] = self._infl_at(i, s - 1, steps)
            self.infl_now[i] = self._infl_at(i, s, steps)

    @ti.func
    def _place_body_f(self, lo, hi, s, steps):
        for o in range(lo, hi):
            v = self.vert_ord[o]
            for c in ti.static(range(_CHARTS)):
                if self.ch_on[c, v]:
                    ids, ws = self.ch_j[c, v], self.ch_w[c, v]
                    m = self._blend(ids, ws, self.infl_now)
                    if s == 1:
                        self.bm_prev[c, v] = self._blend(ids, ws, self.infl_prev)
                    else:
                        self.bm_prev[c, v] = self.bm[c, v]
                    self.bm[c, v] = m
                    _origin, inv = self._to_bind(m, ti.Vector([0.0, 0.0, 0.0]))
                    self.bm_inv[c, v] = inv

    @ti.kernel
    def _body_collide(self, margin: ti.f32, friction: ti.f32, again: ti.template()):
        self._body_collide_f(0, self.size[_VERTICES], margin, friction, again)

    @ti.func
    def _body_collide_f(self, lo, hi, margin, friction, again: ti.template()):
        # Out of the skinned body mesh to `margin` from it, along its (mapped) gradient, with
        # Coulomb friction against the body point's own motion. Returns the vertices moved.
        # The first pass of a substep notes each vertex's clearance and place; the pass `again`
        # after the strain limit skips the vertices that cannot have come within its margin
        # since (the bind-space field changes by at most its bound times the distance moved).
        # (A vertex with a second chart is checked again always.)
        moved_count = 0
        for o in range(lo, hi):
            v = self.vert_ord[o]
            if self.inv_mass[v] > 0.0:
                if self.ch_on[0, v]:
                    p = self.x[v]
                    check = True
                    if ti.static(again):
                        check = (
                            self.bc_clear[v] - (p - self.bc_x[v]).norm() * self.bc_lip[v] <= margin
                        )
                    if check:
                        moved_count += self._body_push_f(0, v, p, margin, friction, again)
                if ti.static(not again):
                    # Clear of its own part: a limb may push it (squeezed between the two, the
                    # soft capsules have it).
                    self.bc_free[v] = int(not self.ch_on[0, v] or self.bc_clear[v] > margin + 0.002)
                if self.ch_on[1, v] and self.bc_free[v]:
                    moved_count += self._body_push_f(1, v, self.x[v], margin, friction, True)
                    if ti.static(not again):
                        self.bc_clear[v] = -1e3
        return moved_count

    @ti.func
    def _body_push_f(self, c, v, p, margin, friction, again: ti.template()):
        # Chart c of vertex v (at p) out of the body; unless `again`, its clearance noted.
        m, inv = self.bm[c, v], self.bm_inv[c, v]
        origin = ti.Vector([m[0, 3], m[1, 3], m[2, 3]])
        q = inv @ (p - origin)
        d, _g = self._sdf(q, False)
        moved = 0
        # Deeper than body_depth: squeezed where limbs press together (skinned parts overlap
        # there) or a chart that lost track; the soft capsules have it.
        if d < margin and d > -self.real[_BODY_DEPTH]:
            d, g = self._sdf(q, True)
            n = inv.transpose() @ g
            length = n.norm()
            if length > 1e-6:
                n = n / length
                # A Newton step, at most _MAX_BODY_PUSH a substep: eased out, not flung.
                push = ti.min((margin - d) / ti.max(length, 0.3), _MAX_BODY_PUSH)
                p = p + n * push
                if friction > 0.0:
                    surface = self._apply(m, q) - self._apply(self.bm_prev[c, v], q)
                    p = _coulomb(p, self.x_prev[v], surface, n, friction * push)
                self.x[v] = p
                moved = 1
                if ti.static(not again):
                    d, _g = self._sdf(inv @ (p - origin), False)  # where it ended up
        if ti.static(not again):
            self.bc_clear[v] = d
            self.bc_x[v] = p
            # |grad| of the trilinear field <= sqrt(3); the map to bind space by |inv|_F.
            self.bc_lip[v] = 1.7320508 * ti.sqrt((inv * inv).sum())
        return moved

    @ti.kernel
    def _finish(self, h: ti.f32, max_speed: ti.f32):
        self._finish_f(0, self.size[_VERTICES], h, max_speed)

    @ti.func
    def _finish_f(self, lo, hi, h, max_speed):
        for o in range(lo, hi):
            i = self.vert_ord[o]
            p = self.x[i]
            if not _finite3(p):
                # Undo the substep; the rest shape stands in if the start was bad already.
                self.x[i] = self.x_prev[i] if _finite3(self.x_prev[i]) else self.rest[i]
                self.v[i] = ti.Vector([0.0, 0.0, 0.0])
                self.guard_events[None] += 1
            else:
                vel = (p - self.x_prev[i]) / h
                speed = vel.norm()
                if speed > max_speed:
                    vel = vel * (max_speed / speed)
                self.v[i] = vel


_BACKOFF_MAX = 256  # frames
# Frames to run on one thread before two are tried again, and the next such wait (all the
# solvers of a process: see XPBDSolver._run_frame).
_THREADS_WAIT = {"left": 0, "backoff": 1}


def _ema(average: float | None, value: float, weight: float = 0.2) -> float:
    return value if average is None else (1 - weight) * average + weight * value


def partition_tables(mesh: GarmentMesh, parts: int) -> dict:
    """Per list of _LISTS the order its entries are visited in and where each part starts.

    parts 2: the garment's vertices halved at the median of the lateral axis (x or z of the
    rest shape, whichever cuts fewer edges); a constraint is a part's own when every vertex it
    reads lies in that part, else the boundary's. Each list keeps its (colour) order within a
    part and within the boundary. parts 1: every list in its own order, all part 0's.
    """
    n = mesh.n_vertices
    labels = np.zeros(n, np.int64)
    stretch = np.asarray(mesh.stretch).reshape(-1, 2)
    if parts == 2:
        cuts = []
        for axis in (0, 2):
            side = (mesh.rest[:, axis] > np.median(mesh.rest[:, axis])).astype(np.int64)
            cuts.append((int(np.sum(side[stretch[:, 0]] != side[stretch[:, 1]])), axis, side))
        labels = min(cuts, key=lambda c: c[:2])[2]
    elif parts != 1:
        raise ValueError(f"parts must be 1 or {MAX_PARTS}, got {parts}")

    def table(owners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # owners (N, k): the vertices each entry reads; part q's own, then the boundary.
        lab = labels[owners] if owners.size else np.zeros((0, 1), np.int64)
        groups = [np.flatnonzero(np.all(lab == q, axis=1)) for q in range(MAX_PARTS)]
        groups.append(np.flatnonzero(~np.all(lab == lab[:, :1], axis=1)))
        starts = np.cumsum([0] + [len(g) for g in groups])
        return np.concatenate(groups), starts

    vert = np.argsort(labels, kind="stable")
    vert_starts = np.concatenate([[0], np.cumsum(np.bincount(labels, minlength=MAX_PARTS))])
    return {
        "vertices": (vert, np.append(vert_starts, n)),
        "stretch": table(stretch),
        "limit": table(np.asarray(mesh.limit).reshape(-1, 2)),
        "bend": table(np.asarray(mesh.bend).reshape(-1, 2)),
        "attach": table(np.asarray(mesh.attach_vertex).reshape(-1, 1)),
        "tether": table(np.stack([mesh.tether_vertex, mesh.tether_anchor], 1).reshape(-1, 2)),
    }


class XPBDSolver:
    """Upload a garment and its capsules once; per frame, `set_pose_track` then `simulate`.

    Everything is in metres and seconds. Joint poses are world positions and rotations of the
    skeleton's joints (the ones that carry capsules and attachments). The fields and kernels
    live in an engine shared by the solvers of a process one after another: a second solver
    (another garment, body or parameters) compiles nothing. Two solvers alive at once take
    two engines.
    """

    def __init__(
        self,
        mesh: GarmentMesh,
        capsules: Capsules,
        n_joints: int,
        params: SolverParams,
        max_substeps: int = 32,
        serial: bool | None = None,
        damping_joint: int | None = None,
        body_field: BodyField | None = None,
        adaptive_threads: bool = True,
    ):
        params.validate()
        self.params = params
        self.mesh = mesh
        self.n_vertices = mesh.n_vertices
        self.n_joints = n_joints
        self.max_substeps = max_substeps
        self.serial = _is_cpu() if serial is None else serial
        self.stretch_colours = [int(c) for c in mesh.stretch_colours]
        self.bend_colours = [int(c) for c in mesh.bend_colours]
        self.limit_colours = [int(c) for c in mesh.limit_colours]
        field = body_field if params.body_collider else None
        self.has_body = field is not None
        # Soft contact: per capsule its pair entries (CSR), the other capsule, whether it is the
        # pair's first member (the closest points are computed in the pair's order).
        pairs = np.asarray(capsules.contact_pairs, np.int64).reshape(-1, 2)
        if capsules.contact_yield <= 0:
            pairs = pairs[:0]
        member = np.concatenate([pairs[:, 0], pairs[:, 1]])
        other = np.concatenate([pairs[:, 1], pairs[:, 0]])
        first = np.concatenate([np.ones(len(pairs)), np.zeros(len(pairs))])
        order = np.argsort(member, kind="stable")
        k = capsules.n
        need = {
            "vertices": self.n_vertices,
            "stretch": len(mesh.stretch),
            "bend": len(mesh.bend),
            "limit": len(mesh.limit),
            "attach": len(mesh.attach_vertex),
            "tether": len(mesh.tether_vertex),
            "capsules": k,
            "contact": len(order),
            "rows": max_substeps + 1,
            "joints": n_joints,
        }
        if field is not None:
            need |= {
                "influences": field.n_influences,
                "bind": len(field.skin_joints),
                "grid": field.sdf.size,
            }
        self._engine = e = _acquire_engine(need, self.has_body, self)
        # Damping acts on velocities relative to this joint's (a body's hips: air moving with the
        # wearer), or on world velocities when None.
        sizes = np.zeros(_N_SIZES, np.int32)
        sizes[[_VERTICES, _CAPSULES, _ATTACH, _TETHER, _STRETCH, _LIMIT, _BEND, _CONTACT]] = [
            need[n]
            for n in ("vertices", "capsules", "attach", "tether", "stretch", "limit", "bend")
        ] + [len(order)]
        sizes[_DAMPING_JOINT] = -1 if damping_joint is None else int(damping_joint)
        sizes[_LIMB_CHART] = int(params.body_limb_chart)
        # The CPU frame kernel's parts (results depend on them, not on the threads running them).
        self.parts = params.cpu_parts if self.serial else 1
        sizes[_PARTS] = self.parts
        cfg_threads = ti.lang.impl.current_cfg().cpu_max_num_threads
        self.threads = self.parts if cfg_threads >= self.parts else 1  # (1: the parts in turn)
        self.adaptive_threads = adaptive_threads  # (False: always self.threads; for tests)
        self.stalls = 0  # frames redone on one thread: the workers did not run at once
        self.frames_two_threads = 0
        self._frames = 0
        self._one_thread_s: float | None = None  # wall time of a frame on one thread (average)
        reals = np.zeros(_N_REALS, np.float32)
        reals[_BODY_DEPTH] = params.body_depth
        reals[_CONTACT_KEEP] = 1.0 - float(capsules.contact_yield)
        if field is not None:
            sizes[_INFLUENCES] = field.n_influences
            sizes[_GRID : _GRID + 3] = field.sdf.shape
            reals[_SPACING] = field.spacing
            reals[_INV_SPACING] = 1.0 / field.spacing
            reals[_ORIGIN : _ORIGIN + 3] = field.origin
        e.size.from_numpy(sizes)
        e.real.from_numpy(reals)

        _put(e.inv_mass, mesh.inv_mass)
        _put(e.limit_w, mesh.inv_mass)
        _put(e.rest, mesh.rest)
        _put(e.stretch_pair, mesh.stretch, np.int32)
        _put(e.stretch_rest, mesh.stretch_rest)
        _put(e.stretch_max, mesh.stretch_rest * (1.0 + params.strain_limit))
        _put(e.stretch_guard, mesh.stretch_rest * (1.0 + params.strain_guard))
        squeeze = params.compression_limit if params.compression_limit > 0 else 1.0  # 0: off
        _put(e.stretch_min, mesh.stretch_rest * (1.0 - squeeze))
        e.stretch_guard_min.fill(0.0)  # (the guard keeps edges from tearing: not compression)
        _put(e.bend_pair, mesh.bend, np.int32)
        _put(e.bend_rest, mesh.bend_rest)
        _put(e.limit_pair, mesh.limit, np.int32)
        _put(e.limit_length, mesh.limit_length)
        _put(e.att_vertex, mesh.attach_vertex, np.int32)
        _put(e.att_joint, mesh.attach_joint, np.int32)
        _put(e.att_offset, mesh.attach_offset)
        _put(e.teth_vertex, mesh.tether_vertex, np.int32)
        _put(e.teth_anchor, mesh.tether_anchor, np.int32)
        _put(e.teth_length, mesh.tether_length)
        _put(e.cap_joint, capsules.joint, np.int32)
        _put(e.cap_la, capsules.local_a)
        _put(e.cap_lb, capsules.local_b)
        _put(e.cap_ra, capsules.radius_a)
        _put(e.cap_rb, capsules.radius_b)
        _put(e.cap_ra_now, capsules.radius_a)
        _put(e.cap_rb_now, capsules.radius_b)
        _put(e.con_start, np.searchsorted(member[order], np.arange(k + 1)), np.int32)
        _put(e.con_other, other[order], np.int32)
        _put(e.con_member, member[order], np.int32)
        _put(e.con_first, first[order], np.int32)
        tables = partition_tables(mesh, self.parts)
        for name, order_field in zip(
            _LISTS,
            (e.vert_ord, e.stretch_ord, e.limit_ord, e.bend_ord, e.att_ord, e.teth_ord),
            strict=True,
        ):
            _put(order_field, tables[name][0], np.int32)
        _put(e.ranges, np.array([tables[name][1] for name in _LISTS]), np.int32)
        e.guard_events[None] = 0
        e.ch_top.fill(-1)
        self._field = field
        if field is not None:
            self._load_body(field)
        self._pose_buffer = np.zeros(e.pose.shape + (3, 4), np.float32)
        self._pose_substeps = 0
        self.set_state(mesh.rest)

    def _load_body(self, field: BodyField) -> None:
        e = self._engine
        _put(e.bf_sdf, field.sdf.ravel())
        _put(e.bf_near, field.nearest.ravel(), np.int32)
        _put(e.bf_skin_j, field.skin_joints, np.int32)
        _put(e.bf_skin_w, field.skin_weights)
        body = field.body
        _put(e.infl_joint, np.asarray(body.influence_joint), np.int32)
        _put(e.bind_rot, body.bind_world_rot)
        _put(e.bind_pos, body.bind_world_pos * field.unit_m)
        _put(e.joint_parent, np.asarray(body.skeleton.parents), np.int32)
        self._joint_of = np.asarray(body.influence_joint)

    def set_state(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Place the garment (V, 3) with the given velocities (zero by default)."""
        e = self._engine
        x = np.asarray(positions, np.float32).reshape(self.n_vertices, 3)
        vel = np.zeros_like(x) if velocities is None else np.asarray(velocities, np.float32)
        e.x.from_numpy(x)
        e.x_prev.from_numpy(x)
        e.v.from_numpy(vel.reshape(self.n_vertices, 3))

    def positions(self) -> np.ndarray:
        e = self._engine
        return e.x.to_numpy()[: self.n_vertices]

    def velocities(self) -> np.ndarray:
        e = self._engine
        return e.v.to_numpy()[: self.n_vertices]

    def set_pose_track(self, world_pos: np.ndarray, world_rot: np.ndarray) -> None:
        """Joint poses at the frame's substep boundaries: (S + 1, J, 3) and (S + 1, J, 3, 3).

        Row 0 is the pose at the start of the frame, row S the pose at its end.
        """
        e = self._engine
        steps = world_pos.shape[0] - 1
        if steps < 1 or steps > self.max_substeps:
            raise ValueError(
                f"a pose track needs 2 to {self.max_substeps + 1} rows, got {steps + 1}"
            )
        self._pose_buffer[: steps + 1, : self.n_joints, :, :3] = world_rot
        self._pose_buffer[: steps + 1, : self.n_joints, :, 3] = world_pos
        e.pose.from_numpy(self._pose_buffer)
        self._pose_substeps = steps
        if self.has_body:
            self._upload_influences(world_pos[[0, steps]], world_rot[[0, steps]])

    def simulate(self, dt: float, substeps: int, damping: float | None = None) -> np.ndarray:
        """Advance one frame of `dt` seconds in `substeps` steps; return positions (V, 3) float32.

        The pose track set last must have `substeps + 1` rows. `damping` overrides the
        parameter's (e.g. a heavier one while settling).
        """
        e = self._engine
        if substeps != self._pose_substeps:
            raise ValueError(f"the pose track has {self._pose_substeps} substeps, not {substeps}")
        p = self.params
        h = dt / substeps
        e._gather_candidates(substeps, dt, p.margin)
        if self.has_body:
            e._chart(substeps, dt, p.body_margin)
        decay = math.exp(-(p.damping if damping is None else damping) * h)
        stretch_alpha = p.stretch_compliance / (h * h)
        bend_alpha = p.bend_compliance / (h * h)
        attach_alpha = p.attach_compliance / (h * h)
        gx, gy, gz = (float(g) for g in p.gravity)
        if self.serial:
            limit_on = p.strain_limit > 0
            args = (
                substeps, h, gx, gy, gz, decay, stretch_alpha, bend_alpha, attach_alpha,
                p.iterations, p.margin, p.friction, p.collision_passes, p.pinch_depth,
                int(limit_on), p.strain_limit_passes, p.strain_limit_relaxation,
                p.strain_limit_contact_weight, int(limit_on and p.recollide),
                p.recollide_margin, int(limit_on and p.recollide and p.strain_guard > 0),
                p.max_speed, p.body_margin, p.body_margin - p.body_tolerance,
            )  # fmt: skip
            self._run_frame(args)
            return self.positions()
        for s in range(1, substeps + 1):
            e._place_colliders(s)
            if self.has_body:
                e._place_body(s, substeps)
            e._predict(s, h, gx, gy, gz, decay)
            for it in range(p.iterations):
                first = 1 if it == 0 else 0
                self._sweep(
                    e.stretch_pair, e.stretch_rest, e.stretch_lambda,
                    self.stretch_colours, stretch_alpha, first, e.inv_mass,
                )  # fmt: skip
                self._sweep(
                    e.limit_pair, e.limit_length, e.limit_lambda,
                    self.limit_colours, 0.0, first, e.inv_mass, True,
                )  # fmt: skip
                self._sweep(
                    e.bend_pair, e.bend_rest, e.bend_lambda,
                    self.bend_colours, bend_alpha, first, e.inv_mass,
                )  # fmt: skip
                e._solve_attachments(attach_alpha, first)
                e._solve_tethers()
            e._collide(
                p.margin, p.friction, p.collision_passes, p.pinch_depth,
                p.strain_limit_contact_weight, True,
            )  # fmt: skip
            if self.has_body:
                e._body_collide(p.body_margin, p.friction, False)
            if p.strain_limit > 0:
                for _ in range(p.strain_limit_passes):
                    self._clamp_sweep(
                        e.stretch_min, e.stretch_max, e.limit_w, p.strain_limit_relaxation
                    )
                if p.recollide:  # the limit may not undo contacts (beyond the tolerance)
                    e._collide(
                        p.recollide_margin, 0.0, p.collision_passes, p.pinch_depth, 1.0, False
                    )
                    if self.has_body:
                        e._body_collide(p.body_margin - p.body_tolerance, 0.0, True)
                    if p.strain_guard > 0:  # nor tear an edge doing so
                        for _ in range(p.strain_limit_passes):
                            self._clamp_sweep(e.stretch_guard_min, e.stretch_guard, e.inv_mass, 1.0)
            e._finish(h, p.max_speed)
        return self.positions()

    def _run_frame(self, args: tuple) -> None:
        """One frame of the frame kernel, on two threads when they pay.

        The parts give the same result on one thread as on two (the same arithmetic in the same
        order), so the thread count is a matter of speed only. Two threads meet at 4 + 2 x
        (strain-limit and guard sweeps) barriers a substep: on a busy machine one waits there
        for the other to be scheduled. A frame
        where a worker waited in vain (it gave up, the frame is redone on one thread) or that
        took longer than one thread takes sends the next frames to one thread, for twice as
        many frames each time in a row (at most _BACKOFF_MAX), before two are tried again. The
        count carries over to the process's next solver (the machine stays as busy).
        """
        e = self._engine
        wait = _THREADS_WAIT
        self._frames += 1
        one = self.threads > 1 and self.adaptive_threads and (wait["left"] > 0 or self._frames <= 2)
        if self.threads == 1 or one:
            # (The first two frames on one thread: Taichi compiles in the first; the second
            # gives the time to beat.)
            wait["left"] -= int(one and self._frames > 2)
            t = time.perf_counter()
            e._frame(1, 0, SPIN_LIMIT, *args)
            if self._frames > 1:
                self._one_thread_s = _ema(self._one_thread_s, time.perf_counter() - t)
            return
        t = time.perf_counter()
        e._frame(self.threads, 0, SPIN_LIMIT, *args)
        took = time.perf_counter() - t
        stalled = bool(e.sync[_STALLED])
        if stalled:  # the state of the frame's start, and again on one thread
            self.stalls += 1
            e.x.copy_from(e.x_start)
            e.v.copy_from(e.v_start)
            e.guard_events[None] = e.guard_start[None]
            e._frame(1, 0, SPIN_LIMIT, *args)
        slow = self._one_thread_s is not None and took > 1.1 * self._one_thread_s
        if self.adaptive_threads and (stalled or slow):
            wait["left"] = wait["backoff"]
            wait["backoff"] = min(2 * wait["backoff"], _BACKOFF_MAX)
        else:
            wait["backoff"] = 1
        self.frames_two_threads += int(not stalled)

    def _sweep(
        self,
        pairs,
        rest,
        lam,
        colours: list[int],
        alpha: float,
        first: int,
        weights,
        unilateral=False,
        relax: float = 1.0,
    ) -> None:
        e = self._engine
        order = {id(e.stretch_pair): e.stretch_ord, id(e.limit_pair): e.limit_ord}.get(
            id(pairs), e.bend_ord
        )
        for lo, hi in zip(colours[:-1], colours[1:], strict=False):
            e._solve_distance(
                pairs, rest, lam, order, lo, hi, alpha, first, weights, unilateral, relax
            )

    def _clamp_sweep(self, shortest, longest, weights, relax: float) -> None:
        e = self._engine
        colours = self.stretch_colours
        for lo, hi in zip(colours[:-1], colours[1:], strict=False):
            e._clamp_edges(lo, hi, shortest, longest, weights, relax)

    @property
    def guard_count(self) -> int:
        """How many vertex updates the NaN guard has undone so far."""
        e = self._engine
        return int(e.guard_events[None])

    def _upload_influences(self, world_pos: np.ndarray, world_rot: np.ndarray) -> None:
        """Each influence relative to its joint at the frame's first and last pose."""
        e = self._engine
        field = self._field
        mats = field.influence_matrices(world_pos, world_rot)  # (2, I, 3, 4)
        body = field.body
        j = self._joint_of
        a = world_rot[:, j] @ np.transpose(body.bind_world_rot[j], (0, 2, 1))[None]
        t = world_pos[:, j] - np.einsum("nkab,kb->nka", a, body.bind_world_pos[j] * field.unit_m)
        a_t = np.transpose(a, (0, 1, 3, 2))
        rel = np.empty_like(mats)
        rel[..., :3] = a_t @ mats[..., :3]
        rel[..., 3] = np.einsum("nkab,nkb->nka", a_t, mats[..., 3] - t)
        _put(e.infl_rel0, rel[0])
        _put(e.infl_rel1, rel[1])
