"""Marker detection: the suit's coloured squares found by hue inside the person's mask."""

from mirrorfit.markers.detect import (
    MARKER_CLASSES,
    MarkerConfig,
    Markers,
    detect_markers,
    hue_class_lut,
)

__all__ = ["MARKER_CLASSES", "MarkerConfig", "Markers", "detect_markers", "hue_class_lut"]
