"""Find anatomical roles (hips, thigh_l, hand_r, ...) among a skeleton's joints by name.

Works for the built-in skeleton, Bandai Namco (`UpperArm_L`), CMU/Mixamo (`LeftForeArm`),
iClone Character Creator (`CC_Base_L_Upperarm`) and ASF-style (`lhumerus`) names; a config
can override any role with a joint name. Twist, share and finger bones match no role.
"""

import re

from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.model import Skeleton

SIDED_ROLES = ("shoulder", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toes")
CENTRAL_ROLES = ("hips", "spine", "chest", "neck", "head")
ROLES = CENTRAL_ROLES + tuple(f"{r}_{s}" for r in SIDED_ROLES for s in "lr")

# Rig-wide name prefixes that carry no anatomy (Character Creator's `CC_Base_`).
_RIG_PREFIX = re.compile(r"^cc_base_")

# Base names (side and separators removed, lower case) -> role.
_BASE_NAMES = {
    "hips": "hips",
    "hip": "hips",
    "pelvis": "hips",
    "root": "hips",
    "chest": "chest",
    "spine": "spine",
    "spine1": "spine",
    "spine2": "spine",
    "spine3": "spine",
    "spine01": "spine",
    "spine02": "spine",
    "waist": "spine",
    "lowerback": "spine",
    "upperback": "spine",
    "thorax": "chest",
    "neck": "neck",
    "neck1": "neck",
    "lowerneck": "neck",
    "necktwist01": "neck",  # Character Creator has no plain neck bone
    "head": "head",
    "shoulder": "shoulder",
    "clavicle": "shoulder",
    "collar": "shoulder",
    "upperarm": "upper_arm",
    "arm": "upper_arm",
    "humerus": "upper_arm",
    "lowerarm": "forearm",
    "forearm": "forearm",
    "radius": "forearm",
    "elbow": "forearm",
    "hand": "hand",
    "wrist": "hand",
    "upperleg": "thigh",
    "upleg": "thigh",
    "thigh": "thigh",
    "femur": "thigh",
    "lowerleg": "shin",
    "leg": "shin",
    "shin": "shin",
    "calf": "shin",
    "tibia": "shin",
    "knee": "shin",
    "foot": "foot",
    "ankle": "foot",
    "toes": "toes",
    "toe": "toes",
    "toebase": "toes",
}


def _split_side(name: str) -> tuple[str, str]:
    """(base, side) with side in {'l', 'r', ''}."""
    raw = name.split(":")[-1]
    lower = _RIG_PREFIX.sub("", raw.lower())
    for side, word in (("l", "left"), ("r", "right")):
        if word in lower:
            return re.sub(r"[^a-z0-9]", "", lower.replace(word, "")), side
    m = re.match(r"^(.*?)[_.\s-]([lr])$", lower) or re.match(r"^([lr])[_.\s-](.*)$", lower)
    if m:
        parts = m.groups()
        side, base = (parts[1], parts[0]) if len(parts[1]) == 1 else (parts[0], parts[1])
        return re.sub(r"[^a-z0-9]", "", base), side
    compact = re.sub(r"[^a-z0-9]", "", lower)
    if len(compact) > 1 and compact[0] in "lr" and compact[1:] in _BASE_NAMES:
        return compact[1:], compact[0]
    return compact, ""


def find_roles(skeleton: Skeleton, overrides: dict[str, str] | None = None) -> dict[str, int]:
    """Map each role found to a joint index. `spine` maps to the lowest spine joint.

    The chest is the joint the shoulders (or, lacking them, the arms) branch from.
    """
    found: dict[str, int] = {}
    for j, name in enumerate(skeleton.names):
        base, side = _split_side(name)
        role = _BASE_NAMES.get(base)
        if role is None:
            continue
        if role in SIDED_ROLES:
            if not side:
                continue
            role = f"{role}_{side}"
        elif side:
            continue
        if role == "hips" and "hips" in found:
            continue  # e.g. a `joint_Root` above `Hips`: keep the first, overridden below
        found.setdefault(role, j)
    # Prefer a joint literally called hips/pelvis over a generic root; the topmost one, since
    # Character Creator's `CC_Base_Pelvis` is a sibling of the spine under `CC_Base_Hip`.
    for j, name in enumerate(skeleton.names):
        if _split_side(name) in (("hips", ""), ("hip", ""), ("pelvis", "")):
            found["hips"] = j
            break
    for arm in ("shoulder_l", "upper_arm_l", "shoulder_r", "upper_arm_r"):
        if arm in found and skeleton.parents[found[arm]] >= 0:
            found["chest"] = int(skeleton.parents[found[arm]])
            break
    # The arm chain may hang from a clavicle the names did not reveal.
    for s in "lr":
        arm = found.get(f"upper_arm_{s}")
        if arm is not None and f"shoulder_{s}" not in found:
            parent = int(skeleton.parents[arm])
            if parent >= 0 and parent != found.get("chest") and parent != found.get("neck"):
                found[f"shoulder_{s}"] = parent
    for role, joint_name in (overrides or {}).items():
        if role not in ROLES:
            raise ConfigError(f"roles: unknown role {role!r} (known: {', '.join(ROLES)})")
        try:
            found[role] = skeleton.index(joint_name)
        except KeyError:
            raise ConfigError(f"roles.{role}: the skeleton has no joint {joint_name!r}") from None
    return found


def require_roles(found: dict[str, int], needed: tuple[str, ...], what: str) -> None:
    """Raise a ConfigError naming the roles `what` needs that the skeleton lacks."""
    missing = [r for r in needed if r not in found]
    if missing:
        raise ConfigError(f"{what} needs joints the skeleton lacks: {', '.join(missing)}")
