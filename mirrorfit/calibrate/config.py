"""`calibrate` settings; configs/calibrate.toml holds the same defaults."""

from dataclasses import dataclass

from mirrorfit.errors import ConfigError

WORLD_UPS = ("+y", "-y", "+z", "-z", "+x", "-x")
WORLD_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclass
class CalibrateConfig:
    origin_frame: int = 0  # frame where the board lies on the floor at the world origin
    world_up: str = "+y"  # world axis pointing up, away from the floor (BVH: +y)
    world_unit: str = "cm"  # world length unit: m, cm or mm (BVH: cm)
    every: int = 1  # search every n-th frame for the board (the origin frame always)
    detect_width: int = 960  # frames are searched at most this wide; corners refined at full size
    max_edge_width_px: float = 3.5  # blurred view: black-to-white edge wider than this (10-90 %)
    min_contrast: float = 20.0  # 8-bit levels between the black and the white squares
    border_px: float = 3.0  # partial view: an inner corner nearer the frame's edge than this
    max_views: int = 40  # views used by the calibration, chosen spread over position and tilt
    min_views: int = 5  # fewer usable views is an error
    fix_k3: bool = True  # k3 = 0: not separable from k1, k2 at HD fields of view
    fix_tangential: bool = True  # p1 = p2 = 0: see docs; trades with the principal point
    outlier_factor: float = 3.0  # drop views whose RMS exceeds this times the median, refit

    def validate(self) -> None:
        if self.origin_frame < 0 or self.every < 1:
            raise ConfigError("calibrate: origin_frame must be >= 0 and every >= 1")
        if self.world_up not in WORLD_UPS:
            raise ConfigError(
                f"world_up must be one of {', '.join(WORLD_UPS)}, got {self.world_up!r}"
            )
        world_unit_m(self.world_unit)
        if self.detect_width < 160:
            raise ConfigError("calibrate.detect_width: must be at least 160 pixels")
        if self.max_edge_width_px <= 0 or self.min_contrast < 0 or self.border_px < 0:
            raise ConfigError("calibrate: max_edge_width_px > 0, min_contrast and border_px >= 0")
        if not 3 <= self.min_views <= self.max_views <= 500:
            raise ConfigError("calibrate: need 3 <= min_views <= max_views <= 500")
        if self.outlier_factor <= 1:
            raise ConfigError("calibrate.outlier_factor: must be above 1")


def world_unit_m(text: str) -> float:
    """Metres per world unit: 'm', 'cm', 'mm' or a positive number of metres."""
    if text in WORLD_UNITS:
        return WORLD_UNITS[text]
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not 0 < value < 1e6:
        raise ConfigError(f"world_unit must be m, cm, mm or metres per unit, got {text!r}")
    return value
