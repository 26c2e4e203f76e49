"""A numpy reference of the XPBD substep, step for step as the Taichi kernels do it.

Slow-ish and float64; it exists so tests can hold the kernels to the same physics. Coloured
constraints are projected one colour at a time, vectorised within a colour (no vertex is shared
there, so this equals the kernels' in-order sweep).
"""

import math

import numpy as np

from mirrorfit.cloth.capsules import Capsules
from mirrorfit.cloth.mesh import GarmentMesh
from mirrorfit.cloth.params import SolverParams


class ReferenceSolver:
    def __init__(
        self,
        mesh: GarmentMesh,
        capsules: Capsules,
        params: SolverParams,
        damping_joint: int | None = None,
    ):
        self.mesh, self.capsules, self.params = mesh, capsules, params
        self.damping_joint = damping_joint
        self.x = mesh.rest.astype(np.float64).copy()
        self.v = np.zeros_like(self.x)
        self.track_pos = self.track_rot = None

    def set_state(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        self.x = np.asarray(positions, np.float64).copy()
        self.v = (
            np.zeros_like(self.x) if velocities is None else np.asarray(velocities, float).copy()
        )

    def set_pose_track(self, world_pos: np.ndarray, world_rot: np.ndarray) -> None:
        self.track_pos, self.track_rot = np.asarray(world_pos, float), np.asarray(world_rot, float)

    def simulate(self, dt: float, substeps: int, damping: float | None = None) -> np.ndarray:
        p = self.params
        h = dt / substeps
        decay = math.exp(-(p.damping if damping is None else damping) * h)
        m = self.mesh
        for s in range(1, substeps + 1):
            a_prev, b_prev = self.capsules.world(self.track_pos[s - 1], self.track_rot[s - 1])
            a, b = self.capsules.world(self.track_pos[s], self.track_rot[s])
            self.radius_now = self.capsules.radii(a, b)
            rot = self.track_rot[s][m.attach_joint]
            target = self.track_pos[s][m.attach_joint] + np.einsum(
                "aij,aj->ai", rot, m.attach_offset
            )
            x_prev = self.x.copy()
            free = m.inv_mass > 0
            carried = np.zeros(3)
            if self.damping_joint is not None:
                j = self.damping_joint
                carried = (self.track_pos[s, j] - self.track_pos[s - 1, j]) / h
            self.v[free] = carried + (self.v[free] - carried) * decay + np.asarray(p.gravity) * h
            self.x[free] += self.v[free] * h
            for it in range(p.iterations):
                if it == 0:
                    lam_s = np.zeros(len(m.stretch))
                    lam_b = np.zeros(len(m.bend))
                    lam_l = np.zeros(len(m.limit))
                    lam_a = np.zeros(len(m.attach_vertex))
                self._sweep(
                    m.stretch, m.stretch_rest, m.stretch_colours, lam_s, p.stretch_compliance / h**2
                )
                self._sweep(m.limit, m.limit_length, m.limit_colours, lam_l, 0.0, unilateral=True)
                self._sweep(m.bend, m.bend_rest, m.bend_colours, lam_b, p.bend_compliance / h**2)
                self._attach(target, lam_a, p.attach_compliance / h**2)
                self._tethers()
            placed = self._collide(x_prev, a, b, a_prev, b_prev)
            if p.strain_limit > 0:
                limit_w = m.inv_mass * np.where(placed, p.strain_limit_contact_weight, 1.0)
                squeeze = p.compression_limit if p.compression_limit > 0 else 1.0  # 0: off
                shortest = m.stretch_rest * (1.0 - squeeze)
                for _ in range(p.strain_limit_passes):
                    self._clamp(
                        shortest, m.stretch_rest * (1.0 + p.strain_limit),
                        p.strain_limit_relaxation, limit_w,
                    )  # fmt: skip
                if p.recollide:
                    self._collide(
                        x_prev, a, b, a_prev, b_prev, friction=0.0, margin=p.recollide_margin
                    )
                    for _ in range(p.strain_limit_passes if p.strain_guard > 0 else 0):
                        self._clamp(
                            np.zeros(len(m.stretch)),
                            m.stretch_rest * (1.0 + p.strain_guard), 1.0, m.inv_mass,
                        )  # fmt: skip
            finite = np.all(np.isfinite(self.x) & (np.abs(self.x) <= 1e4), axis=1)
            prev_ok = np.all(np.isfinite(x_prev) & (np.abs(x_prev) <= 1e4), axis=1)
            self.x[~finite] = np.where(prev_ok[:, None], x_prev, m.rest)[~finite]
            vel = (self.x - x_prev) / h
            vel[~finite] = 0.0
            speed = np.linalg.norm(vel, axis=1)
            fast = speed > p.max_speed
            vel[fast] *= (p.max_speed / speed[fast])[:, None]
            self.v = vel
        return self.x.copy()

    def _sweep(
        self, pairs, rest, colours, lam, alpha, unilateral=False, relax=1.0, weights=None
    ) -> None:
        w = self.mesh.inv_mass if weights is None else weights
        for lo, hi in zip(colours[:-1], colours[1:], strict=False):
            i, j = pairs[lo:hi, 0], pairs[lo:hi, 1]
            d = self.x[i] - self.x[j]
            length = np.linalg.norm(d, axis=1)
            ok = (w[i] + w[j] > 0) & (length > 1e-9)
            if unilateral:
                ok &= length > rest[lo:hi]
            dl = relax * np.where(
                ok, (rest[lo:hi] - length - alpha * lam[lo:hi]) / (w[i] + w[j] + alpha), 0.0
            )
            lam[lo:hi] += dl
            n = d / np.maximum(length, 1e-9)[:, None]
            self.x[i] += (w[i] * dl)[:, None] * n
            self.x[j] -= (w[j] * dl)[:, None] * n

    def _clamp(self, shortest, longest, relax, w) -> None:
        """Edges back within shortest..longest (a strain limit both ways), colour by colour."""
        m = self.mesh
        for lo, hi in zip(m.stretch_colours[:-1], m.stretch_colours[1:], strict=False):
            i, j = m.stretch[lo:hi, 0], m.stretch[lo:hi, 1]
            d = self.x[i] - self.x[j]
            length = np.linalg.norm(d, axis=1)
            target = np.clip(length, shortest[lo:hi], longest[lo:hi])
            ok = (w[i] + w[j] > 0) & (length > 1e-9) & (target != length)
            r = np.where(length > longest[lo:hi], relax, 1.0)  # compression not over-relaxed
            dl = r * np.where(ok, (target - length) / np.maximum(w[i] + w[j], 1e-30), 0.0)
            n = d / np.maximum(length, 1e-9)[:, None]
            self.x[i] += (w[i] * dl)[:, None] * n
            self.x[j] -= (w[j] * dl)[:, None] * n

    def _attach(self, target, lam, alpha) -> None:
        m = self.mesh
        idx = m.attach_vertex
        w = m.inv_mass[idx]
        pinned = w == 0
        self.x[idx[pinned]] = target[pinned]
        d = self.x[idx] - target
        length = np.linalg.norm(d, axis=1)
        ok = ~pinned & (length > 1e-9)
        dl = np.where(ok, (-length - alpha * lam) / (w + alpha), 0.0)
        lam += dl
        self.x[idx] += (w * dl / np.maximum(length, 1e-9))[:, None] * d

    def _tethers(self) -> None:
        m = self.mesh
        anchor = self.x[m.tether_anchor]
        d = self.x[m.tether_vertex] - anchor
        length = np.linalg.norm(d, axis=1)
        over = length > m.tether_length
        scale = np.where(over, m.tether_length / np.maximum(length, 1e-12), 1.0)
        self.x[m.tether_vertex] = np.where(
            over[:, None], anchor + d * scale[:, None], self.x[m.tether_vertex]
        )

    def _collide(self, x_prev, a, b, a_prev, b_prev, friction=None, margin=None) -> np.ndarray:
        """Push the free vertices out; return which ones it moved (V,) bool."""
        p = self.params
        friction = p.friction if friction is None else friction
        margin = p.margin if margin is None else margin
        ra, rb = self.radius_now  # this substep's, after soft contact
        free = np.flatnonzero(self.mesh.inv_mass > 0)
        pos = self.x[free]
        prev = x_prev[free]
        pushed = np.zeros(len(free))
        hit_k = np.full(len(free), -1)
        hit_t = np.zeros(len(free))
        hit_n = np.zeros((len(free), 3))
        active = np.ones(len(free), bool)
        axis = b - a
        axis_prev = b_prev - a_prev
        for pass_index in range(p.collision_passes):
            rel = pos[:, None, :] - a[None]
            t = np.clip(
                np.einsum("nkc,kc->nk", rel, axis) / np.maximum((axis**2).sum(1), 1e-12), 0, 1
            )
            nearest = a[None] + t[..., None] * axis[None]
            radius = ra[None] + t * (rb - ra)[None]
            offset = pos[:, None, :] - nearest
            norm_all = np.linalg.norm(offset, axis=-1)
            dist = norm_all - radius - margin
            inside = dist < 0
            k = np.argmin(np.where(inside, dist, np.inf), axis=1)
            rows = np.arange(len(free))
            best = np.where(inside.any(1), dist[rows, k], 0.0)
            active &= inside.any(1)
            if not active.any():
                break
            sel = np.flatnonzero(active)
            ks, ts = k[sel], t[sel, k[sel]]
            best_c = nearest[sel, ks]
            rel_c = pos[sel] - best_c
            norm = np.linalg.norm(rel_c, axis=1)
            n = rel_c / np.maximum(norm, 1e-9)[:, None]
            n[norm < 1e-9] = (0.0, 1.0, 0.0)
            r = radius[sel, ks]
            count = inside[sel].sum(1)
            weights = np.where(inside[sel], -dist[sel], 0.0)
            n_sum = np.einsum("nk,nkc->nc", weights / np.maximum(norm_all[sel], 1e-9), offset[sel])
            single = count == 1
            if pass_index == 0:
                tp = np.clip(
                    np.einsum("nc,nc->n", prev[sel] - a_prev[ks], axis_prev[ks])
                    / np.maximum((axis_prev[ks] ** 2).sum(1), 1e-12),
                    0,
                    1,
                )
                side = prev[sel] - (a_prev[ks] + tp[:, None] * axis_prev[ks])
                r_prev = ra[ks] + tp * (rb[ks] - ra[ks])
                side_norm = np.linalg.norm(side, axis=1)
                flip = single & (side_norm >= r_prev) & (np.einsum("nc,nc->n", side, n) < 0)
                n[flip] = side[flip] / side_norm[flip, None]
            sum_norm = np.linalg.norm(n_sum, axis=1)
            way = np.where(
                (sum_norm < 1e-9)[:, None], n, n_sum / np.maximum(sum_norm, 1e-9)[:, None]
            )
            # The deepest capsule whose way out opposes the deepest one's (two body parts).
            facing = np.einsum("nkc,nc->nk", offset[sel], n) < -0.3 * norm_all[sel]
            opposed = np.where(inside[sel] & facing, dist[sel], 0.0).min(axis=1)
            squeezed = ~single & ((sum_norm < 0.7 * weights.sum(1)) | (opposed < 0))
            agree = ~single & ~squeezed
            # The second deepest capsule (for the interface between two).
            ranked = np.sort(np.where(inside[sel], dist[sel], 0.0), axis=1)
            second = ranked[:, 1] if ranked.shape[1] > 1 else np.zeros(len(sel))
            second = np.where(opposed < 0, opposed, second)
            shift = 0.5 * (second - best[sel])
            depth = -0.5 * (best[sel] + second) - margin - p.pinch_depth
            way_dot = np.einsum("nc,nc->n", way, n)
            new = pos[sel].copy()
            new[single] = (best_c + n * (r + margin)[:, None])[single]
            new[agree] = (pos[sel] + way * (-best[sel] / np.maximum(way_dot, 0.3))[:, None])[agree]
            sq = pos[sel] + n * shift[:, None]
            sq += way * (np.maximum(depth, 0.0) / np.maximum(np.abs(way_dot), 0.3))[:, None]
            new[squeezed] = sq[squeezed]
            pos[sel] = new
            pushed[sel] += np.where(squeezed, shift + np.maximum(depth, 0.0), -best[sel])
            n = np.where(agree[:, None], way, n)
            keep = ~squeezed
            hit_k[sel[keep]], hit_t[sel[keep]], hit_n[sel[keep]] = ks[keep], ts[keep], n[keep]
            hit_k[sel[squeezed]] = -1
        hit = np.flatnonzero(hit_k >= 0)
        if len(hit) and friction > 0:
            k, t, n = hit_k[hit], hit_t[hit, None], hit_n[hit]
            moved = (a[k] + t * (b[k] - a[k])) - (a_prev[k] + t * (b_prev[k] - a_prev[k]))
            rel = (pos[hit] - prev[hit]) - moved
            tangent = rel - np.einsum("nc,nc->n", rel, n)[:, None] * n
            slide = np.linalg.norm(tangent, axis=1)
            limit = friction * pushed[hit]
            scale = np.where(slide <= limit, 1.0, limit / np.maximum(slide, 1e-12))
            scale[slide <= 1e-12] = 0.0
            pos[hit] -= tangent * scale[:, None]
        self.x[free] = pos
        placed = np.zeros(len(self.x), bool)
        placed[free] = pushed > 0
        return placed
