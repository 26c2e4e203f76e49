"""The canonical bind pose: Y up, facing +Z, left +X, arms lowered, legs down, feet forward."""

from dataclasses import dataclass

import numpy as np

from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.kinematics import forward_kinematics, set_rotations
from mirrorfit.skeleton.model import POSITION_CHANNELS, Skeleton
from mirrorfit.skeleton.roles import find_roles, require_roles

NEEDED_ROLES = (
    "hips",
    "chest",
    "head",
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
# Hips -> head joint plus thigh and shin of the built-in skeleton (a 175 cm body), in cm.
REFERENCE_MEASURE_CM = 143.2
REFERENCE_STATURE_CM = 175.0


def default_reference(skeleton: Skeleton) -> np.ndarray:
    """Channel values with zero rotations and every position channel at the joint's offset."""
    values = np.zeros(skeleton.n_channels)
    starts = skeleton.channel_start()
    for j, names in enumerate(skeleton.channels):
        for i, name in enumerate(names):
            if name in POSITION_CHANNELS:
                values[starts[j] + i] = skeleton.offsets[j][POSITION_CHANNELS.index(name)]
    return values


def path_between(skeleton: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints from `top` down to `bottom` inclusive ([] if `bottom` is not below `top`)."""
    chain = [bottom]
    while chain[-1] != top:
        parent = int(skeleton.parents[chain[-1]])
        if parent < 0:
            return []
        chain.append(parent)
    return chain[::-1]


def body_measure(skeleton: Skeleton, roles: dict[str, int]) -> float:
    """Hips -> head bone lengths plus the longer leg (thigh + shin), skeleton units."""
    lengths = np.linalg.norm(skeleton.offsets, axis=1)
    spine = path_between(skeleton, roles["hips"], roles["head"])
    legs = [
        lengths[roles[f"shin_{s}"]] + lengths[roles[f"foot_{s}"]]
        for s in "lr"
        if f"shin_{s}" in roles and f"foot_{s}" in roles
    ]
    return float(sum(lengths[j] for j in spine[1:]) + (max(legs) if legs else 0.0))


def guess_unit_cm(skeleton: Skeleton) -> float:
    """Centimetres per skeleton unit: 1.0 when the stature looks like cm, 100 for metres, 0.1 mm."""
    roles = find_roles(skeleton)
    if all(r in roles for r in ("hips", "head", "shin_l", "foot_l")):
        stature = body_measure(skeleton, roles) * REFERENCE_STATURE_CM / REFERENCE_MEASURE_CM
    else:
        pos, _ = forward_kinematics(skeleton, default_reference(skeleton)[None])
        stature = float(np.ptp(pos[0], axis=0).max())
    if 0.5 <= stature <= 3.0:
        return 100.0
    if 500 <= stature <= 3000:
        return 0.1
    return 1.0


def min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        # Half turn about any axis perpendicular to a.
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    angle = np.arctan2(s, c)
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def frame_rotation(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """The rotation taking an (up, left) pair to (+Y, +X)."""
    u = up / np.linalg.norm(up)
    lft = left - (left @ u) * u
    norm = np.linalg.norm(lft)
    if norm < 1e-9:
        return min_rotation(u, np.array([0.0, 1.0, 0.0]))
    lft /= norm
    current = np.stack([lft, u, np.cross(lft, u)], axis=1)  # columns: left, up, forward
    return current.T


def leaf_direction(skeleton: Skeleton, joint: int) -> np.ndarray:
    """A joint's own bone axis in its local frame: End Site, mean child offset, or own offset."""
    site = skeleton.end_sites.get(joint)
    if site is not None and np.linalg.norm(site) > 1e-6:
        return site / np.linalg.norm(site)
    kids = skeleton.children(joint)
    if kids:
        mean = skeleton.offsets[kids].mean(axis=0)
        if np.linalg.norm(mean) > 1e-6:
            return mean / np.linalg.norm(mean)
    own = skeleton.offsets[joint]
    if np.linalg.norm(own) > 1e-9:
        return own / np.linalg.norm(own)
    return np.array([0.0, 1.0, 0.0])


@dataclass
class BindPose:
    values: np.ndarray  # (n_channels,)
    world_pos: np.ndarray  # (J, 3)
    world_rot: np.ndarray  # (J, 3, 3)


def _targets(roles: dict[str, int], config) -> dict[int, tuple[str, np.ndarray]]:
    """Canonical bone directions per role joint."""
    down = np.radians(config.arm_down_deg)
    spread = np.radians(config.leg_spread_deg)
    pitch = np.radians(config.foot_pitch_deg)
    out: dict[int, tuple[str, np.ndarray]] = {}
    for s, sign in (("l", 1.0), ("r", -1.0)):
        arm = np.array([sign * np.cos(down), -np.sin(down), 0.0])
        leg = np.array([sign * np.sin(spread), -np.cos(spread), 0.0])
        for role, direction in (
            ("shoulder", np.array([sign, 0.0, 0.0])),
            ("upper_arm", arm),
            ("forearm", arm),
            ("hand", arm),
            ("thigh", leg),
            ("shin", leg),
            ("foot", np.array([0.0, -np.sin(pitch), np.cos(pitch)])),
            ("toes", np.array([0.0, 0.0, 1.0])),
        ):
            if f"{role}_{s}" in roles:
                out[roles[f"{role}_{s}"]] = (f"{role}_{s}", direction)
    return out


# For each sided role, the role whose joint the bone points at.
_NEXT = {
    "shoulder": "upper_arm",
    "upper_arm": "forearm",
    "forearm": "hand",
    "thigh": "shin",
    "shin": "foot",
    "foot": "toes",
}


def canonical_bind(
    skeleton: Skeleton, roles: dict[str, int], reference: np.ndarray, config, unit_cm: float
) -> BindPose:
    """Rotate every bone of the reference frame minimally onto its canonical direction."""
    require_roles(roles, NEEDED_ROLES, "the body")
    ref_pos, ref_rot = forward_kinematics(skeleton, reference[None])
    ref_pos, ref_rot = ref_pos[0], ref_rot[0]
    n = skeleton.n_joints
    hips, chest, head = roles["hips"], roles["chest"], roles["head"]
    neck = roles.get("neck", head)
    if not path_between(skeleton, hips, chest) or not path_between(skeleton, chest, head):
        raise ConfigError("the body needs the chest between the hips and the head")
    spine_path = path_between(skeleton, hips, chest)
    neck_path = path_between(skeleton, chest, head)
    ancestors = set(path_between(skeleton, 0, hips)[:-1]) if hips else set()
    targets = _targets(roles, config)
    up = np.array([0.0, 1.0, 0.0])

    # Parents first: each joint starts from its reference rotation relative to its (already
    # canonical) parent, then swings minimally onto its canonical direction, which keeps the
    # reference's twist of every bone relative to its parent.
    world = np.empty((n, 3, 3))
    for j in range(n):
        parent = int(skeleton.parents[j])
        keep = world[parent] @ ref_rot[parent].T @ ref_rot[j] if parent >= 0 else ref_rot[j]
        change = keep @ ref_rot[j].T

        def toward(a: int, b: int, change=change) -> np.ndarray:
            return change @ (ref_pos[b] - ref_pos[a])

        if j in ancestors:
            world[j] = np.eye(3)
        elif j == hips:
            left = toward(roles["thigh_r"], roles["thigh_l"])
            world[j] = frame_rotation(toward(j, chest), left) @ keep
        elif j == chest:
            sl = roles.get("shoulder_l", roles["upper_arm_l"])
            sr = roles.get("shoulder_r", roles["upper_arm_r"])
            world[j] = frame_rotation(toward(j, neck), toward(sr, sl)) @ keep
        elif j in spine_path[1:] or j in neck_path[1:]:
            path = spine_path if j in spine_path else neck_path
            if j == head:
                axis = keep @ leaf_direction(skeleton, j)
            else:
                axis = toward(j, path[path.index(j) + 1])
            world[j] = min_rotation(axis, up) @ keep
        elif j in targets:
            role, direction = targets[j]
            base, side = role.rsplit("_", 1)
            nxt = roles.get(f"{_NEXT.get(base, '')}_{side}")
            if nxt is not None and path_between(skeleton, j, nxt):
                axis = toward(j, nxt)
            else:
                axis = keep @ leaf_direction(skeleton, j)
            if np.linalg.norm(axis) < 1e-9:
                world[j] = keep
            else:
                world[j] = min_rotation(axis, direction) @ keep
        else:
            world[j] = keep
    local = np.empty_like(world)
    for j in range(n):
        parent = int(skeleton.parents[j])
        local[j] = world[j] if parent < 0 else world[parent].T @ world[j]
    values = set_rotations(skeleton, reference[None], local[None])[0]
    pos, rot = forward_kinematics(skeleton, values[None])
    # Stand the soles on y = 0 with the hips above the origin.
    ankle = config.ankle_height_cm * body_scale(skeleton, roles, config, unit_cm) / unit_cm
    sole = min(pos[0, roles["foot_l"], 1], pos[0, roles["foot_r"], 1]) - ankle
    shift = np.array([-pos[0, hips, 0], -sole, -pos[0, hips, 2]])
    values = _translate(skeleton, values, rot[0], hips, shift)
    pos, rot = forward_kinematics(skeleton, values[None])
    return BindPose(values, pos[0], rot[0])


def _translate(
    skeleton: Skeleton, values: np.ndarray, world_rot: np.ndarray, joint: int, shift: np.ndarray
) -> np.ndarray:
    """Move `joint` (and all below it) by a world shift via the nearest position channels."""
    starts = skeleton.channel_start()
    j = joint
    while j >= 0:
        names = skeleton.channels[j]
        cols = {c: starts[j] + i for i, c in enumerate(names) if c in POSITION_CHANNELS}
        if len(cols) == 3:
            parent = int(skeleton.parents[j])
            local_shift = world_rot[parent].T @ shift if parent >= 0 else shift
            out = values.copy()
            for axis, name in enumerate(POSITION_CHANNELS):
                out[cols[name]] += local_shift[axis]
            return out
        j = int(skeleton.parents[j])
    return values


def body_scale(skeleton: Skeleton, roles: dict[str, int], config, unit_cm: float) -> float:
    """Size of this body relative to the 175 cm reference (girths scale with it)."""
    return body_measure(skeleton, roles) * unit_cm / REFERENCE_MEASURE_CM
