"""Tapered capsules as collision body: numpy geometry shared by the solvers' checks and metrics.

The distance is measured from the axis point nearest to p (projection clamped to the segment),
with the radius interpolated at that point: exact for straight capsules and close for the
gentle tapers of limbs. The Taichi kernels use the same formula.

Soft contact: where capsules of two body parts press into each other (an arm against the side,
the thighs together) rigid capsules would overlap by centimetres, and cloth caught between them
could be outside neither. Like flesh, both yield: each capsule of a contact pair gives way by its
share of the overlap (by radius), taken off the radius at its two ends in proportion to where
along it the contact lies, down to (1 - contact_yield) of its radius. The solvers and the
metrics all pose the body through `Capsules.radii`.
"""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Capsules:
    """K capsules carried by joints: endpoints in joint frames, radii at each end (metres)."""

    joint: np.ndarray  # (K,) int
    local_a: np.ndarray  # (K, 3)
    local_b: np.ndarray  # (K, 3)
    radius_a: np.ndarray  # (K,)
    radius_b: np.ndarray  # (K,)
    # (P, 2) capsules of two body parts that yield where they press into each other, and the
    # largest fraction of its radius a capsule gives way.
    contact_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    contact_yield: float = 0.0

    @property
    def n(self) -> int:
        return len(self.joint)

    def world(self, world_pos: np.ndarray, world_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Endpoints (..., K, 3) for joint positions (..., J, 3) and rotations (..., J, 3, 3)."""
        rot = world_rot[..., self.joint, :, :]
        pos = world_pos[..., self.joint, :]
        a = pos + np.einsum("...kab,kb->...ka", rot, self.local_a)
        b = pos + np.einsum("...kab,kb->...ka", rot, self.local_b)
        return a, b

    def scaled(self, factor: float) -> "Capsules":
        return Capsules(
            self.joint.copy(),
            self.local_a * factor,
            self.local_b * factor,
            self.radius_a * factor,
            self.radius_b * factor,
            self.contact_pairs.copy(),
            self.contact_yield,
        )

    def radii(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End radii (..., K) of the capsules posed at ends a, b (..., K, 3), after soft contact."""
        shape = a.shape[:-1]
        ra = np.broadcast_to(self.radius_a, shape).astype(np.float64)
        rb = np.broadcast_to(self.radius_b, shape).astype(np.float64)
        if not len(self.contact_pairs) or self.contact_yield <= 0:
            return ra, rb
        i, j = self.contact_pairs[:, 0], self.contact_pairs[:, 1]
        gives = contact_give(
            a[..., i, :], b[..., i, :], a[..., j, :], b[..., j, :],
            self.radius_a[i], self.radius_b[i], self.radius_a[j], self.radius_b[j],
        )  # fmt: skip
        give_a, give_b = np.zeros(shape), np.zeros(shape)
        # A capsule in several pairs gives the most any of them asks (scatter-max on the
        # capsule axis, moved to the front).
        for member, (ga, gb) in zip((i, j), gives, strict=True):
            np.maximum.at(np.moveaxis(give_a, -1, 0), member, np.moveaxis(ga, -1, 0))
            np.maximum.at(np.moveaxis(give_b, -1, 0), member, np.moveaxis(gb, -1, 0))
        keep = 1.0 - self.contact_yield
        return np.maximum(ra - give_a, keep * ra), np.maximum(rb - give_b, keep * rb)


def segment_params(p0, p1, q0, q1) -> tuple[np.ndarray, np.ndarray]:
    """Parameters (s on p0-p1, t on q0-q1) of the closest points of two segments (..., 3)."""
    dp, dq, r = p1 - p0, q1 - q0, p0 - q0
    a, e = (dp * dp).sum(-1), (dq * dq).sum(-1)
    b, c, f = (dp * dq).sum(-1), (dp * r).sum(-1), (dq * r).sum(-1)
    a_safe, e_safe = np.maximum(a, 1e-12), np.maximum(e, 1e-12)
    den = a * e - b * b
    # Near-parallel axes (within ~0.6 degrees) have no well-defined closest pair: start from
    # the point facing the other's middle, so float32 and float64 agree.
    s = np.where(
        den > 1e-4 * a * e,
        (b * f - c * e) / np.maximum(den, 1e-12),
        (0.5 * b - c) / a_safe,
    )
    s = np.clip(s, 0.0, 1.0)
    t = np.clip((b * s + f) / e_safe, 0.0, 1.0)
    s = np.clip((b * t - c) / a_safe, 0.0, 1.0)
    t = np.clip((b * s + f) / e_safe, 0.0, 1.0)
    return s, t


def contact_give(a_i, b_i, a_j, b_j, ra_i, rb_i, ra_j, rb_j):
    """How far each capsule of pairs (i, j) yields at its two ends: ((ga_i, gb_i), (ga_j, gb_j)).

    Each member's share of the overlap is by its radius at the contact; it comes off the end
    radii as the least change that lowers the radius there by that share.
    """
    s, t = segment_params(a_i, b_i, a_j, b_j)
    gap = np.linalg.norm(
        a_i + s[..., None] * (b_i - a_i) - a_j - t[..., None] * (b_j - a_j), axis=-1
    )
    r_i, r_j = ra_i + s * (rb_i - ra_i), ra_j + t * (rb_j - ra_j)
    overlap = np.maximum(r_i + r_j - gap, 0.0) / np.maximum(r_i + r_j, 1e-12)
    out = []
    for u, r in ((s, r_i), (t, r_j)):
        share = overlap * r / ((1.0 - u) ** 2 + u**2)
        out.append((share * (1.0 - u), share * u))
    return tuple(out)


def capsule_distance(
    points: np.ndarray, a: np.ndarray, b: np.ndarray, radius_a: np.ndarray, radius_b: np.ndarray
) -> np.ndarray:
    """Signed distance (N, K) of points (N, 3) to each capsule (a, b (K, 3)); negative inside."""
    axis = b - a
    length2 = np.maximum(np.einsum("kc,kc->k", axis, axis), 1e-12)
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("nkc,kc->nk", rel, axis) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * axis[None]
    radius = radius_a[None] + t * (radius_b - radius_a)[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=-1) - radius


def body_distance(
    points: np.ndarray, a: np.ndarray, b: np.ndarray, radius_a: np.ndarray, radius_b: np.ndarray
) -> np.ndarray:
    """Signed distance (N,) to the union of the capsules."""
    return capsule_distance(points, a, b, radius_a, radius_b).min(axis=1)
