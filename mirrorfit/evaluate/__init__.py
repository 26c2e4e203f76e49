"""Pose accuracy (paper section 5): angular errors per joint, MPJPE and PA-MPJPE."""

from mirrorfit.evaluate.compare import PoseComparison, compare_motions
from mirrorfit.evaluate.metrics import (
    POSITION_ROLES,
    geodesic_degrees,
    mpjpe,
    pa_mpjpe,
    similarity_align,
    wrap_degrees,
)

__all__ = [
    "POSITION_ROLES",
    "PoseComparison",
    "compare_motions",
    "geodesic_degrees",
    "mpjpe",
    "pa_mpjpe",
    "similarity_align",
    "wrap_degrees",
]
