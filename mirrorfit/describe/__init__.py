"""Raw per-frame features for the pose regressor: markers, box, HOG, contour, skin blobs."""

from mirrorfit.describe.config import DescribeConfig, PersonConfig
from mirrorfit.describe.frame import frame_features, iter_frame_features, person_box
from mirrorfit.describe.hog import HogConfig, hog_histograms
from mirrorfit.describe.skin import (
    SkinClassifier,
    SkinConfig,
    detect_skin_blobs,
    sample_skin_pixels,
)

__all__ = [
    "DescribeConfig",
    "HogConfig",
    "PersonConfig",
    "SkinClassifier",
    "SkinConfig",
    "detect_skin_blobs",
    "frame_features",
    "hog_histograms",
    "iter_frame_features",
    "person_box",
    "sample_skin_pixels",
]
