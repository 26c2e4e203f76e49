"""Where the body parts go: tubes and the head ellipsoid placed on the bind-pose skeleton (cm)."""

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from mirrorfit.body.bind import path_between
from mirrorfit.body.config import BodyConfig, Girth
from mirrorfit.body.shapes import Ellipsoid, Tube, smooth_min
from mirrorfit.skeleton.model import Skeleton

PARTS = (
    "torso",
    "neck",
    "head",
    "shoulder_l",
    "shoulder_r",
    "upper_arm_l",
    "upper_arm_r",
    "forearm_l",
    "forearm_r",
    "hand_l",
    "hand_r",
    "thigh_l",
    "thigh_r",
    "shin_l",
    "shin_r",
    "foot_l",
    "foot_r",
)
SKIN_PARTS = ("head", "hand_l", "hand_r", "foot_l", "foot_r")
LIMBS = {
    "neckhead": ("neck", "head"),
    "arm_l": ("shoulder_l", "upper_arm_l", "forearm_l", "hand_l"),
    "arm_r": ("shoulder_r", "upper_arm_r", "forearm_r", "hand_r"),
    "leg_l": ("thigh_l", "shin_l", "foot_l"),
    "leg_r": ("thigh_r", "shin_r", "foot_r"),
}
UP = np.array([0.0, 1.0, 0.0])
FRONT = np.array([0.0, 0.0, 1.0])
# Built-in skeleton's half-spans (cm): hip joints and shoulder (upper arm) joints.
REF_HIP_HALF = 9.0
REF_ARM_HALF = 17.57


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(np.linalg.norm(v), 1e-12)


@dataclass
class Layout:
    prims: dict[str, Tube | Ellipsoid]
    scale: float  # girth scale (size relative to 175 cm, times config.scale)
    joints_cm: np.ndarray  # (J, 3) bind joint positions
    arm_y: dict[str, float]  # shoulder (upper arm) joint height per side
    hip_x: dict[str, float]  # hip (thigh) joint x per side
    hand_tip: dict[str, np.ndarray]
    toe_tip: dict[str, np.ndarray]
    head_top: np.ndarray
    config: BodyConfig

    def limb_blend(self, limb: str, x, y) -> np.ndarray | float:
        """Fillet size (cm) between trunk and limb, localised so armpits and crotch stay sharp."""
        c, s = self.config, self.scale
        if limb == "neckhead":
            return c.blend_neck_cm * s
        side = limb[-1]
        if limb.startswith("arm"):
            top = self.arm_y[side] - c.armpit_cm * s
            ramp = np.clip((y - (top - 4.0 * s)) / (4.0 * s), 0.0, 1.0)
            return c.blend_shoulder_cm * s * ramp * ramp * (3 - 2 * ramp)
        sign = 1.0 if side == "l" else -1.0
        ramp = np.clip((sign * (x - self.hip_x[side]) + 2.0 * s) / (5.0 * s), 0.0, 1.0)
        return c.blend_hip_cm * s * ramp * ramp * (3 - 2 * ramp)

    def combine(self, fields: dict[str, np.ndarray], x, y) -> dict[str, np.ndarray]:
        """Group fields ('trunk', limbs) and the whole body ('total') from per-part fields."""
        c, s = self.config, self.scale
        k_joint = c.blend_joint_cm * s
        out = {"trunk": fields["torso"]}
        for limb, parts in LIMBS.items():
            f = fields[parts[0]]
            for part in parts[1:]:
                k = c.blend_head_cm * s if part == "head" else k_joint
                f = smooth_min(f, fields[part], k)
            out[limb] = f
        total = out["trunk"]
        for limb in LIMBS:
            total = smooth_min(total, out[limb], self.limb_blend(limb, x, y))
        out["total"] = total
        return out


def smooth_tube(part, points, width, depth, depth_dir, spacing: float, clip_y=None) -> Tube:
    """A tube through the stations with a smooth (monotone cubic) profile, sampled finely."""
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    n = max(int(np.ceil(chord[-1] / spacing)), 1) + 1
    t = np.linspace(0.0, chord[-1], n)
    t = np.unique(np.concatenate([t, chord]))
    fit = PchipInterpolator(chord, np.column_stack([points, width, depth]), axis=0)(t)
    tube = Tube(part, fit[:, :3], fit[:, 3], fit[:, 4], depth_dir, clip_y)
    tube.stations = np.searchsorted(t, chord)
    return tube


def _stations(girth: Girth, scale: float):
    return np.array(girth.at), np.array(girth.width) * scale, np.array(girth.depth) * scale


def _along(a: np.ndarray, b: np.ndarray, at: np.ndarray) -> np.ndarray:
    return a[None] + at[:, None] * (b - a)[None]


def _site_cm(skeleton: Skeleton, joint: int, unit_cm: float) -> float:
    site = skeleton.end_sites.get(joint)
    return 0.0 if site is None else float(np.linalg.norm(site)) * unit_cm


def build_layout(
    skeleton: Skeleton,
    roles: dict[str, int],
    joints_cm: np.ndarray,
    size: float,
    unit_cm: float,
    cfg: BodyConfig,
) -> Layout:
    s = size * cfg.scale
    P = joints_cm
    hips, chest, head = roles["hips"], roles["chest"], roles["head"]
    neck = roles.get("neck")
    prims: dict[str, Tube | Ellipsoid] = {}
    fine = 2.5 * s  # profile sampling along the tubes (cm)

    # Trunk: along hips -> neck (or head), widths following the skeleton's hip and shoulder span.
    top = neck if neck is not None else head
    spine = [P[j] for j in path_between(skeleton, hips, top)]
    spine_len = sum(np.linalg.norm(b - a) for a, b in zip(spine, spine[1:], strict=False))
    hip_half = 0.5 * abs(P[roles["thigh_l"], 0] - P[roles["thigh_r"], 0])
    arm_half = 0.5 * abs(P[roles["upper_arm_l"], 0] - P[roles["upper_arm_r"], 0])
    hip_f = np.clip(hip_half / (REF_HIP_HALF * size), 0.8, 1.2)
    arm_f = np.clip(arm_half / (REF_ARM_HALF * size), 0.8, 1.2)
    at, width, depth = _stations(cfg.torso, s)
    lateral = np.interp(at, [0.2, 0.62], [hip_f, arm_f])
    centres = np.array([_spine_point(spine, spine_len, a) for a in at])
    centres = centres + np.array(cfg.torso_forward)[:, None] * s * FRONT
    prims["torso"] = smooth_tube("torso", centres, width * lateral, depth, FRONT, fine)

    # Head: ellipsoid under the head top (the End Site when it is long enough to be one).
    site_cm = _site_cm(skeleton, head, unit_cm)
    head_top = P[head] + UP * (site_cm if site_cm > 5.0 * size else cfg.head_top_cm * s)
    hw, hh, hd = np.array(cfg.head_size) * s
    centre = head_top - UP * hh + FRONT * cfg.head_forward_cm * s
    prims["head"] = Ellipsoid("head", centre, np.eye(3), np.array([hw, hh, hd]))

    # Neck: from the neck joint (or the trunk top) into the head.
    at, width, depth = _stations(cfg.neck, s)
    base = P[neck] if neck is not None else centres[-1]
    tip = P[head] + UP * 0.3 * hh
    prims["neck"] = smooth_tube("neck", _along(base, tip, at), width, depth, FRONT, fine)

    hand_tip, toe_tip, arm_y, hip_x = {}, {}, {}, {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        arm, fore, hand = (roles[f"{r}_{side}"] for r in ("upper_arm", "forearm", "hand"))
        clav = roles.get(f"shoulder_{side}")
        start = P[clav] if clav is not None else np.array([P[chest, 0], P[arm, 1], P[arm, 2]])
        at, width, depth = _stations(cfg.shoulder, s)
        name = f"shoulder_{side}"
        prims[name] = smooth_tube(name, _along(start, P[arm], at), width, depth, UP, fine)
        arm_y[side] = float(P[arm, 1])
        for part, a, b in (("upper_arm", arm, fore), ("forearm", fore, hand)):
            at, width, depth = _stations(getattr(cfg, part), s)
            name = f"{part}_{side}"
            prims[name] = smooth_tube(name, _along(P[a], P[b], at), width, depth, FRONT, fine)
        direction = _unit(P[hand] - P[fore])
        site_cm = _site_cm(skeleton, hand, unit_cm)
        length = site_cm if site_cm > 5.0 * size else cfg.hand_length_cm * s
        tip = P[hand] + direction * length
        hand_tip[side] = tip
        at, width, depth = _stations(cfg.hand, s)
        prims[f"hand_{side}"] = smooth_tube(
            f"hand_{side}", _along(P[hand], tip, at), width, depth, FRONT, fine
        )

        thigh, shin, foot = (roles[f"{r}_{side}"] for r in ("thigh", "shin", "foot"))
        hip_x[side] = float(P[thigh, 0])
        gap = 0.5 * cfg.leg_gap_cm * s
        for part, a, b in (("thigh", thigh, shin), ("shin", shin, foot)):
            at, width, depth = _stations(getattr(cfg, part), s)
            pts = _along(P[a], P[b], at)
            width = np.minimum(width, np.maximum(sign * pts[:, 0] - gap, 0.3 * width))
            prims[f"{part}_{side}"] = smooth_tube(f"{part}_{side}", pts, width, depth, FRONT, fine)
        ankle = P[foot]
        toes = roles.get(f"toes_{side}")
        forward = np.array([0.0, 0.0, 1.0])
        if toes is not None:
            ball = P[toes]
        else:
            ball = ankle + forward * 0.55 * 26.0 * s
        toe = np.array([ball[0], 0.0, ball[2] + cfg.toes_length_cm * s])
        toe_tip[side] = toe
        heel = np.array([ankle[0], 0.0, ankle[2] - cfg.heel_back_cm * s])
        at, width, depth = _stations(cfg.foot, s)
        pts = _along(heel, toe, at)
        pts[:, 1] = depth
        prims[f"foot_{side}"] = smooth_tube(f"foot_{side}", pts, width, depth, UP, fine, 0.0)
    return Layout(prims, s, P, arm_y, hip_x, hand_tip, toe_tip, head_top, cfg)


def _spine_point(spine: list[np.ndarray], length: float, at: float) -> np.ndarray:
    """A point at fraction `at` of the spine polyline; below 0 it continues straight down."""
    if at <= 0:
        return spine[0] + UP * at * length
    target = at * length
    for a, b in zip(spine, spine[1:], strict=False):
        seg = np.linalg.norm(b - a)
        if target <= seg or b is spine[-1]:
            return a + (b - a) * min(target / max(seg, 1e-9), 1.0)
        target -= seg
    return spine[-1]
