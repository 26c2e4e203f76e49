"""`synth` settings: one dataclass per table, defaults equal to configs/{synth,suit,camera}.toml.

A `--config` file may hold a `[synth]` table (with `[synth.scene]`, `[synth.light]`, ...) and
top-level `[suit]`, `[camera]` and `[body]` tables; command-line options override both.
"""

import re
from dataclasses import dataclass, field
from pathlib import Path

from mirrorfit.body import BodyConfig
from mirrorfit.config import from_dict, read_toml
from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.cuts import CutConfig

BACKGROUNDS = ("dynamic", "static", "plain")
ROOT_MODES = ("center", "keep")
PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow")


def _check_range(where: str, pair: tuple[float, float], lo: float, hi: float) -> None:
    if not (lo <= pair[0] <= pair[1] <= hi):
        raise ConfigError(f"{where}: expected {lo} <= low <= high <= {hi}, got {list(pair)}")


@dataclass
class SuitConfig:
    """The marker suit (SPEC 3): squares on a regular grid, colours at random on a ground."""

    square_cm: float = 4.0  # marker square edge
    gap_cm: float = 3.0  # ground between neighbouring squares
    ground_hue_deg: float = 90.0  # yellowish green
    marker_hues_deg: tuple[float, float, float] = (180.0, 270.0, 0.0)  # cyan, purple, red
    saturation: float = 0.8  # HSV saturation of all four suit colours
    value: float = 0.9  # HSV value (brightness) of all four suit colours
    max_filter_cm: float = 1.5  # widest anti-aliasing filter on a square's edge (grazing views)

    @property
    def pitch_cm(self) -> float:
        return self.square_cm + self.gap_cm

    def validate(self) -> None:
        if not (self.square_cm > 0 and self.gap_cm > 0):
            raise ConfigError("suit: square_cm and gap_cm must be positive")
        if not (0 < self.saturation <= 1 and 0 < self.value <= 1):
            raise ConfigError("suit: saturation and value must be within (0, 1]")
        if self.max_filter_cm <= 0:
            raise ConfigError("suit.max_filter_cm: must be positive")


@dataclass
class CameraConfig:
    """The synthetic camera: a pinhole in front of the subject. root = center: level and still
    at the subject's middle height, the subject framed in each frame (synth/framing.py);
    root = keep: fitted to the whole motion."""

    hfov_deg: float = 50.0  # horizontal field of view
    height_m: float = 1.1  # root = keep: camera centre above the floor (y = 0)
    # root = center: the subject's height in the image stays within [min_fill, fill] in every
    # frame (it is moved along the camera's axis, see synth/framing.py); root = keep: the whole
    # motion's vertical extent covers at most `fill` of the image.
    fill: float = 0.82
    min_fill: float = 0.63
    width_fill: float = 0.9  # root = keep: the horizontal extent covers at most this share
    margin_m: float = 0.03  # allowance around the body's surface
    azimuth_jitter_deg: float = 10.0  # random turn of the camera about the subject
    near_m: float = 0.05
    far_m: float = 200.0

    def validate(self) -> None:
        if not 5 <= self.hfov_deg <= 150:
            raise ConfigError(f"camera.hfov_deg: {self.hfov_deg} is outside 5..150")
        if not (0 < self.fill <= 1 and 0 < self.width_fill <= 1):
            raise ConfigError("camera: fill and width_fill must be within (0, 1]")
        if not 0 < self.min_fill < self.fill:
            raise ConfigError("camera: need 0 < min_fill < fill")
        if self.margin_m < 0 or self.azimuth_jitter_deg < 0:
            raise ConfigError("camera: margin_m and azimuth_jitter_deg must not be negative")
        if not 0 < self.near_m < self.far_m:
            raise ConfigError("camera: need 0 < near_m < far_m")


@dataclass
class SceneConfig:
    """The backdrop: textured room (dynamic, static) or flat colour (plain), moving objects."""

    plain_rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)
    detail: float = 0.25  # contrast of the fine grain on the textured scene
    n_objects: int = 7  # moving objects (dynamic only)
    suit_coloured: float = 0.5  # share of the objects painted in suit colours
    object_size: tuple[float, float] = (0.04, 0.14)  # half-size range, share of image height
    object_speed: tuple[float, float] = (0.03, 0.2)  # image widths per second
    flicker: float = 0.04  # global light flicker amplitude (relative gain, dynamic only)

    def validate(self) -> None:
        if any(not 0 <= c <= 1 for c in self.plain_rgb):
            raise ConfigError("synth.scene.plain_rgb: components must be within 0..1")
        if not 0 <= self.n_objects <= 16:
            raise ConfigError("synth.scene.n_objects: must be within 0..16")
        if not 0 <= self.suit_coloured <= 1:
            raise ConfigError("synth.scene.suit_coloured: must be within 0..1")
        _check_range("synth.scene.object_size", self.object_size, 0.0, 1.0)
        _check_range("synth.scene.object_speed", self.object_speed, 0.0, 10.0)
        if not 0 <= self.flicker < 0.5 or not 0 <= self.detail <= 1:
            raise ConfigError("synth.scene: flicker must be within 0..0.5 and detail 0..1")


@dataclass
class LightConfig:
    """Lambert light: a per-clip direction from the camera's side, changing slowly."""

    azimuth_deg: float = 60.0  # the light's azimuth is within this of the camera's
    elevation_deg: tuple[float, float] = (10.0, 55.0)
    intensity: tuple[float, float] = (0.6, 0.85)
    ambient: tuple[float, float] = (0.25, 0.4)
    drift_deg: float = 15.0  # amplitude of the slow swing of the direction
    drift_intensity: float = 0.12  # amplitude of the slow relative change of intensity
    period_s: tuple[float, float] = (6.0, 16.0)  # range of the swings' periods

    def validate(self) -> None:
        _check_range("synth.light.elevation_deg", self.elevation_deg, -90.0, 90.0)
        _check_range("synth.light.intensity", self.intensity, 0.0, 4.0)
        _check_range("synth.light.ambient", self.ambient, 0.0, 4.0)
        _check_range("synth.light.period_s", self.period_s, 1e-3, 1e6)
        if not 0 <= self.drift_intensity < 1 or self.drift_deg < 0 or self.azimuth_deg < 0:
            raise ConfigError("synth.light: drift and azimuth amplitudes must not be negative")


@dataclass
class SynthConfig:
    fps: float = 25.0  # the motion is resampled to this video frame rate
    size: tuple[int, int] = (1440, 1080)  # width, height (the paper's camera)
    frames: str = ":"  # source frames A:B of each BVH (Python slice of its frames, B excluded)
    background: str = "dynamic"  # dynamic | static | plain
    root: str = "center"  # center: horizontal drift removed; keep: camera fits the whole path
    seed: int = 0
    # MSAA samples per pixel on the body (1 = off; on llvmpipe 4 costs ~40% of the frame rate).
    samples: int = 1
    noise: float = 2.0  # sensor noise standard deviation, 8-bit levels
    crf: int = 20  # H.264 constant rate factor
    preset: str = "veryfast"  # x264 preset
    root_smoothing_s: float = 1.0  # Gaussian sigma of the drift that --root center removes
    mask_threads: int = 2  # threads encoding mask PNGs beside the renderer
    split_cuts: bool = True  # split each motion where it jumps (skeleton/cuts.py) and re-centre
    cuts: CutConfig = field(default_factory=CutConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    light: LightConfig = field(default_factory=LightConfig)
    suit: SuitConfig = field(default_factory=SuitConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    body: BodyConfig = field(default_factory=BodyConfig)

    def validate(self) -> None:
        if not 0 < self.fps <= 240:
            raise ConfigError(f"fps must be within (0, 240], got {self.fps}")
        width, height = self.size
        if not (16 <= width <= 8192 and 16 <= height <= 8192) or width % 2 or height % 2:
            raise ConfigError(f"size must be even and within 16..8192 pixels, got {width}x{height}")
        parse_frames(self.frames)
        if self.background not in BACKGROUNDS:
            raise ConfigError(
                f"background must be one of {', '.join(BACKGROUNDS)}, got {self.background!r}"
            )
        if self.root not in ROOT_MODES:
            raise ConfigError(f"root must be one of {', '.join(ROOT_MODES)}, got {self.root!r}")
        if self.samples not in (1, 2, 4, 8):
            raise ConfigError(f"samples must be 1, 2, 4 or 8, got {self.samples}")
        if not 0 <= self.noise <= 50:
            raise ConfigError(f"noise must be within 0..50, got {self.noise}")
        if not 0 <= self.crf <= 51:
            raise ConfigError(f"crf must be within 0..51, got {self.crf}")
        if self.preset not in PRESETS:
            raise ConfigError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        if self.root_smoothing_s <= 0:
            raise ConfigError("root_smoothing_s must be positive")
        if not 1 <= self.mask_threads <= 16:
            raise ConfigError("mask_threads must be within 1..16")
        for table in (self.cuts, self.scene, self.light, self.suit, self.camera, self.body):
            table.validate()


_FRAMES = re.compile(r"^\s*(\d*)\s*:\s*(\d*)\s*$")


def parse_frames(text: str) -> tuple[int, int | None]:
    """'A:B' -> (A, B); either may be left out (':' is every frame). B is excluded."""
    m = _FRAMES.match(text or ":")
    if not m:
        raise ConfigError(f"frames must look like A:B (e.g. 0:300, 100:, :50), got {text!r}")
    start = int(m.group(1)) if m.group(1) else 0
    stop = int(m.group(2)) if m.group(2) else None
    if stop is not None and stop <= start:
        raise ConfigError(f"frames {text!r}: the end must be after the start")
    return start, stop


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H)."""
    m = re.match(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$", text)
    if not m:
        raise ConfigError(f"size must look like WIDTHxHEIGHT (e.g. 1440x1080), got {text!r}")
    return int(m.group(1)), int(m.group(2))


NESTED_TABLES = ("suit", "camera", "body")


def synth_config_data(path: str | Path) -> dict:
    """The synth settings of a TOML file: its [synth] table plus top-level [suit], [camera], [body].

    A file with none of these tables is read as a bare synth table.
    """
    data = read_toml(path)
    if not any(key in data for key in ("synth", *NESTED_TABLES)):
        return data
    merged = dict(data.get("synth", {}))
    for key in NESTED_TABLES:
        if key in data:
            merged[key] = {**merged.get(key, {}), **data[key]}
    return merged


def load_synth_config(path: str | Path | None = None, overrides: dict | None = None) -> SynthConfig:
    """Defaults, then the file, then the (non-None) overrides; validated."""
    config = SynthConfig()
    if path is not None:
        config = from_dict(SynthConfig, synth_config_data(path), str(path), config)
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    if given:
        config = from_dict(SynthConfig, given, "option", config)
    config.validate()
    return config
