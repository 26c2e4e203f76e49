"""`composite` settings (defaults mirror configs/composite.toml).

A `--config` file may hold a `[composite]` table (with `[composite.look]`) and a top-level
`[body]` table (the body's proportions, as for synth: the occluder must be the same body).
"""

from dataclasses import dataclass, field
from pathlib import Path

from mirrorfit.body import BodyConfig
from mirrorfit.config import from_dict, read_toml
from mirrorfit.errors import ConfigError

PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow")
MESHES = ("auto", "render", "proxy")


def _check_rgb(where: str, rgb: tuple[float, float, float]) -> None:
    if any(not 0 <= c <= 1 for c in rgb):
        raise ConfigError(f"{where}: components must be within 0..1, got {list(rgb)}")


@dataclass
class LookConfig:
    """How the garment is drawn. A garment config's own `rgb` or `texture` wins over these."""

    tshirt_rgb: tuple[float, float, float] = (0.78, 0.16, 0.16)  # colour of a T-shirt
    dress_rgb: tuple[float, float, float] = (0.2, 0.32, 0.72)  # colour of a dress
    texture: str = ""  # image file over the garment's UVs (replaces the colour); "" = none
    light_dir_cam: tuple[float, float, float] = (-0.35, -0.5, -1.0)  # to the light: camera's
    # side, a little up and to the left (camera coordinates: x right, y down, z forward)
    ambient: float = 0.35  # light everywhere
    diffuse: float = 0.75  # Lambert term of the light
    inner: float = 0.7  # the garment's inside (seen through its openings) is this much darker

    def validate(self) -> None:
        _check_rgb("composite.look.tshirt_rgb", self.tshirt_rgb)
        _check_rgb("composite.look.dress_rgb", self.dress_rgb)
        if sum(c * c for c in self.light_dir_cam) <= 0:
            raise ConfigError("composite.look.light_dir_cam: must not be zero")
        if self.ambient < 0 or self.diffuse < 0 or not 0 <= self.inner <= 1:
            raise ConfigError("composite.look: ambient, diffuse >= 0 and inner within 0..1")


@dataclass
class CompositeConfig:
    samples: int = 4  # MSAA samples per pixel on the garment layer: 1 (off), 2, 4, 8
    mesh: str = "auto"  # render: the garment's smooth render mesh; proxy: the simulated mesh
    # (4x fewer triangles, no UVs); auto: proxy while its edges project shorter than
    # proxy_below_px and no texture is drawn (on llvmpipe MSAA cost follows the triangles)
    proxy_below_px: float = 6.0
    crf: int = 18  # H.264 constant rate factor (lower = better, bigger)
    preset: str = "ultrafast"  # x264 preset: the encoder shares 2 cores with everything else;
    # at crf 18 it beats superfast at crf 20 in PSNR for half the CPU, at twice the bytes
    encoder_threads: int = 0  # x264 threads (0: its default)
    near_m: float = 0.05  # clip planes of the garment render
    far_m: float = 200.0
    body_push_cm: float = 1.0  # the occluding body's depth is pushed back this far, so cloth a
    # few mm inside it (the solver allows that) still shows; a limb in front still hides it
    queue_frames: int = 4  # decoded frames read ahead, and frames queued for each encoder
    seed: int = 0  # nothing is random; kept for the record
    look: LookConfig = field(default_factory=LookConfig)
    body: BodyConfig = field(default_factory=BodyConfig)

    def validate(self) -> None:
        if self.samples not in (1, 2, 4, 8):
            raise ConfigError(f"composite.samples must be 1, 2, 4 or 8, got {self.samples}")
        if self.mesh not in MESHES:
            raise ConfigError(
                f"composite.mesh must be one of {', '.join(MESHES)}, got {self.mesh!r}"
            )
        if self.proxy_below_px < 0:
            raise ConfigError("composite.proxy_below_px must not be negative")
        if not 0 <= self.crf <= 51:
            raise ConfigError(f"composite.crf must be within 0..51, got {self.crf}")
        if self.preset not in PRESETS:
            raise ConfigError(
                f"composite.preset must be one of {', '.join(PRESETS)}, got {self.preset!r}"
            )
        if not 0 <= self.encoder_threads <= 64:
            raise ConfigError("composite.encoder_threads must be within 0..64")
        if not 0 < self.near_m < self.far_m:
            raise ConfigError("composite: need 0 < near_m < far_m")
        if not 0 <= self.body_push_cm <= 20:
            raise ConfigError("composite.body_push_cm must be within 0..20")
        if not 1 <= self.queue_frames <= 64:
            raise ConfigError("composite.queue_frames must be within 1..64")
        self.look.validate()
        self.body.validate()


def composite_config_data(path: str | Path) -> dict:
    """The composite settings of a TOML file: its [composite] table plus a top-level [body].

    A file with neither table is read as a bare composite table.
    """
    data = read_toml(path)
    if "composite" not in data and "body" not in data:
        return data
    merged = dict(data.get("composite", {}))
    if "body" in data:
        merged["body"] = {**merged.get("body", {}), **data["body"]}
    return merged


def load_composite_config(
    path: str | Path | None = None, overrides: dict | None = None
) -> CompositeConfig:
    """Defaults, then the file, then the (non-None) overrides; validated."""
    config = CompositeConfig()
    if path is not None:
        config = from_dict(CompositeConfig, composite_config_data(path), str(path), config)
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    if given:
        config = from_dict(CompositeConfig, given, "option", config)
    config.validate()
    return config
