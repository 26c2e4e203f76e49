"""Joint hierarchies, forward kinematics, resampling and pose vectors."""

from mirrorfit.skeleton.kinematics import (
    end_site_positions,
    forward_kinematics,
    local_rotations,
    local_translations,
    set_rotations,
)
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.pose_vector import PoseEncoder
from mirrorfit.skeleton.resample import resample

__all__ = [
    "Motion",
    "PoseEncoder",
    "Skeleton",
    "end_site_positions",
    "forward_kinematics",
    "local_rotations",
    "local_translations",
    "resample",
    "set_rotations",
]
