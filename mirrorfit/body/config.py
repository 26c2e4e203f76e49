"""Body proportions and mesh settings (defaults mirror configs/body.toml)."""

from dataclasses import dataclass, field, fields

from mirrorfit.errors import ConfigError


@dataclass
class Girth:
    """A segment's cross-section profile, in cm for a 175 cm body.

    `at` are stations as fractions of the segment (0 = its first joint, 1 = the next one);
    `width` and `depth` are the ellipse's half-extents there: depth along the segment's depth
    axis (front-back for the trunk and limbs, vertical for the feet), width across it.
    """

    at: tuple[float, ...] = (0.0, 1.0)
    width: tuple[float, ...] = (5.0, 5.0)
    depth: tuple[float, ...] = (5.0, 5.0)

    def check(self, where: str) -> None:
        n = len(self.at)
        if n < 2 or len(self.width) != n or len(self.depth) != n:
            raise ConfigError(f"{where}: at, width and depth need the same length (>= 2)")
        if any(b <= a for a, b in zip(self.at, self.at[1:], strict=False)):
            raise ConfigError(f"{where}.at: stations must increase")
        if min(self.width) <= 0 or min(self.depth) <= 0:
            raise ConfigError(f"{where}: width and depth must be positive (cm)")


def _g(at, width, depth):
    return field(default_factory=lambda: Girth(tuple(at), tuple(width), tuple(depth)))


@dataclass
class BodyConfig:
    """Proportions are cm for a 175 cm body and scale with the skeleton's size."""

    # Overall girth factor on top of the size scaling.
    scale: float = 1.0
    # Marching-cubes voxel edge (cm, at the reference size).
    voxel_cm: float = 1.25
    # Smooth-union radii (cm): neck-trunk, head-neck, shoulder-trunk, hip-trunk, within a limb.
    blend_neck_cm: float = 4.0
    blend_head_cm: float = 3.0
    blend_shoulder_cm: float = 5.0
    blend_hip_cm: float = 5.0
    blend_joint_cm: float = 2.0
    # Below this depth under the shoulder joint the arm meets the trunk without a fillet (cm).
    armpit_cm: float = 5.0
    # Smallest gap kept between the two legs (cm), so they separate cleanly when skinned.
    leg_gap_cm: float = 1.5
    # Taubin smoothing passes over the extracted surface.
    smooth_iterations: int = 15
    # Bind pose: arms lowered from horizontal, legs spread from vertical, foot pitch (degrees).
    arm_down_deg: float = 35.0
    leg_spread_deg: float = 3.0
    # As-rigid-as-possible passes that relax each suit chart to true surface lengths.
    uv_iterations: int = 8
    # Joint blend zone half-width as a fraction of the shorter bone at the joint.
    weight_blend: float = 0.3
    # Surface distance (cm) over which weight seams relax (screened Poisson smoothing).
    weight_smooth_cm: float = 5.0
    # Trunk: stations are fractions of hips -> neck (negative: below the hips joint);
    # `forward` shifts the section centre ahead of the spine (cm).
    torso: Girth = _g(
        (-0.17, -0.04, 0.12, 0.3, 0.5, 0.7, 0.85, 0.94, 1.0),
        (12.0, 16.5, 15.5, 13.8, 14.5, 15.8, 15.2, 11.0, 6.5),
        (8.5, 10.5, 10.0, 9.5, 10.0, 11.0, 10.5, 8.0, 6.0),
    )
    torso_forward: tuple[float, ...] = (0.5, -0.5, 0.5, 1.5, 2.0, 2.5, 1.5, 0.5, -0.5)
    neck: Girth = _g((0.0, 1.0), (5.6, 5.0), (5.8, 5.4))
    # Head ellipsoid half-axes (cm): width, height, depth; centre below the top of the head.
    head_size: tuple[float, float, float] = (7.6, 11.5, 9.6)
    # Head top above the head joint when the skeleton has no head end site (cm).
    head_top_cm: float = 21.0
    head_forward_cm: float = 1.5
    shoulder: Girth = _g((0.0, 1.0), (5.0, 5.6), (5.5, 5.8))
    upper_arm: Girth = _g((0.0, 0.45, 1.0), (5.0, 4.5, 3.8), (5.2, 4.7, 4.0))
    forearm: Girth = _g((0.0, 0.3, 1.0), (3.7, 3.9, 2.4), (4.0, 4.3, 3.2))
    # Mitten: width is its thickness, depth the palm width.
    hand: Girth = _g((0.0, 0.4, 0.8, 1.0), (2.4, 1.9, 1.6, 1.2), (3.2, 4.5, 4.2, 3.0))
    # Hand length when the skeleton has no hand end site (cm).
    hand_length_cm: float = 18.5
    thigh: Girth = _g((0.0, 0.3, 1.0), (8.5, 7.6, 5.2), (8.5, 7.8, 5.6))
    shin: Girth = _g((0.0, 0.3, 1.0), (5.2, 5.6, 3.3), (5.4, 6.0, 3.5))
    # Foot sole tube from heel (0) to toe tip (1): width and half-height (depth axis is vertical).
    foot: Girth = _g((0.0, 0.3, 0.72, 1.0), (3.0, 3.7, 4.7, 3.3), (3.3, 3.4, 2.2, 1.3))
    ankle_height_cm: float = 8.0
    heel_back_cm: float = 5.5
    toes_length_cm: float = 5.5
    foot_pitch_deg: float = 22.0
    skin_rgb: tuple[float, float, float] = (0.78, 0.56, 0.45)
    # role -> joint name, passed to find_roles.
    roles: dict[str, str] = field(default_factory=dict)

    def validate(self) -> None:
        positive = (
            "scale",
            "voxel_cm",
            "hand_length_cm",
            "ankle_height_cm",
            "head_top_cm",
            "toes_length_cm",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"body.{name}: must be positive, got {getattr(self, name)}")
        if self.voxel_cm < 0.3 or self.voxel_cm > 5:
            raise ConfigError(f"body.voxel_cm: {self.voxel_cm} is outside 0.3..5 cm")
        for name in (
            "blend_neck_cm",
            "blend_head_cm",
            "blend_shoulder_cm",
            "blend_hip_cm",
            "blend_joint_cm",
            "armpit_cm",
            "leg_gap_cm",
            "heel_back_cm",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"body.{name}: must not be negative")
        if self.smooth_iterations < 0:
            raise ConfigError("body.smooth_iterations: must not be negative")
        if not 0 < self.weight_blend <= 0.5:
            raise ConfigError("body.weight_blend: must be in (0, 0.5]")
        if not -10 <= self.arm_down_deg <= 80:
            raise ConfigError("body.arm_down_deg: must be within -10..80 degrees")
        if not 0 <= self.leg_spread_deg <= 20:
            raise ConfigError("body.leg_spread_deg: must be within 0..20 degrees")
        if not 0 <= self.foot_pitch_deg <= 60:
            raise ConfigError("body.foot_pitch_deg: must be within 0..60 degrees")
        if min(self.head_size) <= 0:
            raise ConfigError("body.head_size: half-axes must be positive")
        if len(self.torso_forward) != len(self.torso.at):
            raise ConfigError("body.torso_forward: needs one value per torso station")
        if any(not 0 <= c <= 1 for c in self.skin_rgb):
            raise ConfigError("body.skin_rgb: components must be within 0..1")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Girth):
                value.check(f"body.{f.name}")
