"""Tapered capsules as collision body: numpy geometry shared by the solvers' checks and metrics.

The distance is measured from the axis point nearest to p (projection clamped to the segment),
with the radius interpolated at that point: exact for straight capsules and close for the
gentle tapers of limbs. The Taichi kernels use the same formula.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class Capsules:
    """K capsules carried by joints: endpoints in joint frames, radii at each end (metres)."""

    joint: np.ndarray  # (K,) int
    local_a: np.ndarray  # (K, 3)
    local_b: np.ndarray  # (K, 3)
    radius_a: np.ndarray  # (K,)
    radius_b: np.ndarray  # (K,)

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
        )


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
