"""`reconstruct` settings; defaults equal to configs/reconstruct.toml (a test keeps them equal)."""

from dataclasses import dataclass, field

from mirrorfit.errors import ConfigError


@dataclass
class RigidConfig:
    """The rigid correction (paper 3.2): head, hands and feet moved onto their skin blobs."""

    enabled: bool = True
    gate: float = 0.15  # a blob farther than this share of the box height from a part is not it
    huber: float = 0.02  # residuals beyond this share of the box height count less (robust fit)
    min_matches: int = 1  # parts matched to blobs before a frame is moved at all
    min_area: float = 0.0  # blobs smaller than this share of the box area are ignored
    # Where each part's skin centre sits (measured on synth training clips' skin masks):
    head_cm: float = 8.5  # the head's skin centre above the Head joint (skull base)
    hand_cm: float = 8.0  # the hand's skin centre beyond the wrist
    foot_drop_cm: float = 3.4  # the foot's skin centre below the ankle-toes midpoint
    iterations: int = 10  # reweighting passes of the robust fit

    def validate(self) -> None:
        if not 0 < self.gate <= 1:
            raise ConfigError(f"reconstruct.rigid.gate must be within (0, 1], got {self.gate}")
        if not 0 < self.huber <= 1:
            raise ConfigError(f"reconstruct.rigid.huber must be within (0, 1], got {self.huber}")
        if self.min_matches < 1 or self.iterations < 1:
            raise ConfigError("reconstruct.rigid.min_matches and iterations must be >= 1")
        if min(self.min_area, self.head_cm, self.hand_cm, self.foot_drop_cm) < 0:
            raise ConfigError(
                "reconstruct.rigid: min_area, head_cm, hand_cm and foot_drop_cm must be >= 0"
            )


@dataclass
class LimbConfig:
    """Limb swing after the rigid correction: arms and legs onto their hand and foot blobs."""

    # Validated inside the train split (fc+hog, S = 1500; docs/bench_pose.md): PA-MPJPE
    # 58.9 -> 53.7 mm with styles old+sad held out, 112.3 -> 106.3 mm with giant+musical and
    # six motions held out; the angle error unchanged (6.05 -> 6.06, 11.23 -> 11.18 deg).
    enabled: bool = True
    # A blob farther than this share of the box height from a part is not it (0.35 with the
    # elbow swing and smoothing: fold A 52.4 -> 51.5 mm, fold B 103.9 -> 101.1 against 0.25).
    gate: float = 0.35
    max_swing_deg: float = 90.0  # larger swings are left out (a wrong blob is likelier)
    share: float = 0.5  # the part of each swing applied (1: onto the ray; validation: 1 worse)
    legs: bool = True  # feet swing the legs too (else only hands swing the arms)
    # "swing": the limb turns about its shoulder (hip), its bend kept; "reach": two-bone IK,
    # the hand (foot) moved `share` of the way to its ray's nearest point, the elbow (knee)
    # bent to reach it and the limb swung onto it.
    method: str = "swing"
    # After the swing, the forearm (shin) swings about the elbow (knee) by this share of
    # the rest of the way onto the ray (0: the bend as regressed), and the corrected limbs'
    # joint rotations are smoothed over time (Gaussian sigma in seconds; 0: none). Validated
    # (docs/bench_pose.md, session 13), at gate 0.25: fc+hog PA-MPJPE 53.7 -> 52.4 mm (fold
    # A) and 106.3 -> 103.9 mm (fold B), the silhouette 60.0 -> 59.2 and 105.7 -> 104.2.
    elbow_share: float = 0.5
    # A hand (foot) the one-to-one matching left without a blob shares its nearest blob
    # within the gate (two hands together, a hand at the face make one blob).
    shared_blobs: bool = False
    smooth_s: float = 0.04

    def validate(self) -> None:
        if self.method not in ("swing", "reach"):
            raise ConfigError(
                f"reconstruct.limbs.method must be 'swing' or 'reach', got {self.method!r}"
            )
        if not 0 < self.share <= 1:
            raise ConfigError(f"reconstruct.limbs.share must be within (0, 1], got {self.share}")
        if not 0 <= self.smooth_s <= 2:
            raise ConfigError(
                f"reconstruct.limbs.smooth_s must be within [0, 2], got {self.smooth_s}"
            )
        if not 0 <= self.elbow_share <= 1:
            raise ConfigError(
                f"reconstruct.limbs.elbow_share must be within [0, 1], got {self.elbow_share}"
            )
        if not 0 < self.gate <= 1:
            raise ConfigError(f"reconstruct.limbs.gate must be within (0, 1], got {self.gate}")
        if not 0 < self.max_swing_deg <= 180:
            raise ConfigError("reconstruct.limbs.max_swing_deg must be within (0, 180]")


@dataclass
class TemporalConfig:
    """The temporal prior: regressed pose vectors smoothed over neighbouring frames."""

    smooth_s: float = 0.12  # Gaussian sigma in seconds over the valid frames; 0: none
    root: bool = True  # the root's image position and depth are smoothed too

    def validate(self) -> None:
        if not 0 <= self.smooth_s <= 2:
            raise ConfigError(
                f"reconstruct.temporal.smooth_s must be within [0, 2] s, got {self.smooth_s}"
            )


@dataclass
class ReconstructConfig:
    chunk_frames: int = 32  # frames regressed together (in a thread beside the features)
    workers: int = 2  # threads computing per-frame features and skin blobs
    read_ahead: int = 8  # decoded frames and masks queued ahead of the workers
    decode_ahead: int = 16  # frames ffmpeg may decode ahead (start-up overlaps it)
    rigid: RigidConfig = field(default_factory=RigidConfig)
    limbs: LimbConfig = field(default_factory=LimbConfig)
    temporal: TemporalConfig = field(default_factory=TemporalConfig)
    seed: int = 0  # nothing is random; kept for the record

    def validate(self) -> None:
        if self.chunk_frames < 1:
            raise ConfigError("reconstruct.chunk_frames must be >= 1")
        if not 1 <= self.workers <= 64:
            raise ConfigError(f"reconstruct.workers must be within 1..64, got {self.workers}")
        if self.read_ahead < 1:
            raise ConfigError("reconstruct.read_ahead must be >= 1")
        if self.decode_ahead < 0:
            raise ConfigError("reconstruct.decode_ahead must be >= 0")
        self.rigid.validate()
        self.limbs.validate()
        self.temporal.validate()
