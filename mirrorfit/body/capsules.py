"""Collision capsules: tapered capsules inscribed in each part's sections, riding on joints."""

from dataclasses import dataclass

import numpy as np

from mirrorfit.body.shapes import Ellipsoid, Tube


@dataclass
class CapsuleSet:
    """Tapered capsules in joint-local coordinates (world units)."""

    joint: np.ndarray  # (K,) joint whose transform moves each capsule
    local_a: np.ndarray  # (K, 3)
    local_b: np.ndarray  # (K, 3)
    radius_a: np.ndarray  # (K,)
    radius_b: np.ndarray  # (K,)
    part: np.ndarray | None = None  # (K,) index into PARTS

    def __len__(self) -> int:
        return len(self.joint)

    def world(self, world_pos: np.ndarray, world_rot: np.ndarray):
        """End points (F, K, 3) for joint transforms (F, J, 3) and (F, J, 3, 3)."""
        rot = world_rot[:, self.joint]
        pos = world_pos[:, self.joint]
        a = pos + np.einsum("fkab,kb->fka", rot, self.local_a)
        b = pos + np.einsum("fkab,kb->fka", rot, self.local_b)
        return a, b


def capsule_distance(points: np.ndarray, a, b, ra, rb) -> np.ndarray:
    """(N, K) signed distance from points to each tapered capsule (approximate: lerped radius)."""
    ab = b - a
    length2 = np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-12)
    t = np.clip(np.einsum("nkd,kd->nk", points[:, None, :] - a[None], ab) / length2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1) - (ra + (rb - ra) * t)


def _ellipsoid_capsule(prim: Ellipsoid, margin: float) -> tuple:
    """The longest capsule along the ellipsoid's second axis that stays inside it."""
    radius = min(prim.radii[0], prim.radii[2]) * 0.92 - margin
    up = prim.axes[1]
    angles = np.linspace(0, np.pi / 2, 16)
    lo, hi = 0.0, prim.radii[1]
    for _ in range(30):
        half = 0.5 * (lo + hi)
        # Capsule surface points in the (side, up) plane: cylinder top edge and the cap.
        side = np.concatenate([[radius], radius * np.cos(angles)])
        height = np.concatenate([[half], half + (radius + margin) * np.sin(angles)])
        worst = max(
            ((side / prim.radii[a]) ** 2 + (height / prim.radii[1]) ** 2).max() for a in (0, 2)
        )
        lo, hi = (half, hi) if worst < 1.0 else (lo, half)
    return (prim.center - up * lo, prim.center + up * lo, radius, radius)


def _under(profile: np.ndarray, i: int, j: int, margin: float) -> tuple[float, float]:
    """End radii of the straight radius line from sample i to j kept `margin` under the profile."""
    frac = np.linspace(0.0, 1.0, j - i + 1)
    line = profile[i] + (profile[j] - profile[i]) * frac
    drop = max(float((line - profile[i : j + 1]).max()), 0.0) + margin
    return profile[i] - drop, profile[j] - drop


def part_capsules(prim: Tube | Ellipsoid, margin: float) -> list[tuple]:
    """(a, b, ra, rb) per capsule, cm: between key stations a centre capsule plus two for wide
    sections, each radius line kept under the smooth profile between its stations."""
    if isinstance(prim, Ellipsoid):
        return [_ellipsoid_capsule(prim, margin)]
    out = []
    pts = prim.points
    small = np.minimum(prim.width, prim.depth)
    big = np.maximum(prim.width, prim.depth)
    if prim.clip_y is not None:
        small = np.minimum(small, pts[:, 1] - prim.clip_y)  # stay above a flat sole
    keys = prim.stations if prim.stations is not None else np.arange(len(pts))
    for i, j in zip(keys[:-1], keys[1:], strict=True):
        span = np.arange(i, j + 1)
        ra, rb = _under(small, i, j, margin)
        out.append((pts[i], pts[j], max(ra, 0.1), max(rb, 0.1)))
        if (small[span] / big[span]).min() < 0.8:
            # Circles of the end curvature at both ends of the long axis.
            k = min(i, len(prim.e_width) - 1)
            wide = prim.e_width[k] if prim.width[i] >= prim.depth[i] else prim.e_depth[k]
            rho = small**2 / big
            off = big - rho
            sa, sb = _under(rho, i, j, margin)
            if min(sa, sb) < 0.5:
                continue  # too thin to matter (hand and toe tips)
            for sgn in (1.0, -1.0):
                a = pts[i] + sgn * off[i] * wide
                b = pts[j] + sgn * off[j] * wide
                out.append((a, b, max(sa, 0.1), max(sb, 0.1)))
    return out
