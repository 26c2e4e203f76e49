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


def part_capsules(prim: Tube | Ellipsoid, margin: float) -> list[tuple]:
    """(a, b, ra, rb) per capsule, cm: per segment a centre capsule plus two for wide sections."""
    if isinstance(prim, Ellipsoid):
        r = min(prim.radii[0], prim.radii[2]) - margin
        half = max(prim.radii[1] - r - margin, 0.0)
        up = prim.axes[1]
        return [(prim.center - up * half, prim.center + up * half, r, r)]
    out = []
    pts = prim.points.copy()
    width, depth = prim.width, prim.depth
    small = np.minimum(width, depth)
    if prim.clip_y is not None:
        # A flat sole: keep the capsules above it.
        small = np.minimum(small, pts[:, 1] - prim.clip_y)
    for i in range(len(pts) - 1):
        j = (i, i + 1)
        out.append((pts[i], pts[i + 1], small[i] - margin, small[i + 1] - margin))
        big = np.maximum(width[list(j)], depth[list(j)])
        ratio = small[list(j)] / big
        if ratio.min() < 0.8:
            # Circles of the end curvature at each end of the long axis.
            wide_axis = prim.e_width[i] if width[i] >= depth[i] else prim.e_depth[i]
            rho = small[list(j)] ** 2 / big
            off = big - rho
            for sgn in (1.0, -1.0):
                out.append(
                    (
                        pts[i] + sgn * off[0] * wide_axis,
                        pts[i + 1] + sgn * off[1] * wide_axis,
                        max(rho[0] - margin, 0.1),
                        max(rho[1] - margin, 0.1),
                    )
                )
    return out
