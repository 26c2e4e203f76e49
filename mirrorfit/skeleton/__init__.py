"""Joint hierarchies, forward kinematics, resampling and pose vectors."""

from mirrorfit.skeleton.kinematics import (
    end_site_positions,
    forward_kinematics,
    local_rotations,
    local_translations,
    set_rotations,
)
from mirrorfit.skeleton.model import Motion, Skeleton

__all__ = [
    "Motion",
    "Skeleton",
    "end_site_positions",
    "forward_kinematics",
    "local_rotations",
    "local_translations",
    "set_rotations",
]
