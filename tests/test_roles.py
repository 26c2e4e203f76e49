"""Anatomical roles found by joint name across the rigs users bring."""

import numpy as np
import pytest

from mirrorfit.body import build_body
from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.model import Skeleton
from mirrorfit.skeleton.roles import find_roles, require_roles

ROT = ("Zrotation", "Xrotation", "Yrotation")
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition") + ROT


def _skeleton(joints: list[tuple[str, str | None, tuple[float, float, float]]]) -> Skeleton:
    """A skeleton from (name, parent name, offset in cm) rows, parents first."""
    names = [n for n, _, _ in joints]
    parents = [-1 if p is None else names.index(p) for _, p, _ in joints]
    channels = [ROOT_CHANNELS if p is None else ROT for _, p, _ in joints]
    leaves = {j for j in range(len(names)) if j not in parents}
    ends = {j: np.array([0.0, -5.0, 0.0]) for j in leaves}
    return Skeleton(names, parents, [o for _, _, o in joints], channels, ends)


def _character_creator() -> Skeleton:
    """An iClone Character Creator rig: twist, share and finger bones beside the limbs."""
    rows = [
        ("CC_Base_BoneRoot", None, (0, 0, 0)),
        ("CC_Base_Hip", "CC_Base_BoneRoot", (0, 95, 0)),
        ("CC_Base_Pelvis", "CC_Base_Hip", (0, 0, 0)),
        ("CC_Base_Waist", "CC_Base_Hip", (0, 8, 0)),
        ("CC_Base_Spine01", "CC_Base_Waist", (0, 10, 0)),
        ("CC_Base_Spine02", "CC_Base_Spine01", (0, 12, 0)),
        ("CC_Base_NeckTwist01", "CC_Base_Spine02", (0, 20, 0)),
        ("CC_Base_Head", "CC_Base_NeckTwist01", (0, 9, 0)),
        ("CC_Base_JawRoot", "CC_Base_Head", (0, 2, 4)),
    ]
    for s, x in (("L", 1), ("R", -1)):
        rows += [
            (f"CC_Base_{s}_Clavicle", "CC_Base_Spine02", (x * 3, 16, 0)),
            (f"CC_Base_{s}_Upperarm", f"CC_Base_{s}_Clavicle", (x * 15, 0, 0)),
            (f"CC_Base_{s}_UpperarmTwist01", f"CC_Base_{s}_Upperarm", (0, 0, 0)),
            (f"CC_Base_{s}_Forearm", f"CC_Base_{s}_Upperarm", (x * 28, 0, 0)),
            (f"CC_Base_{s}_ElbowShareBone", f"CC_Base_{s}_Forearm", (0, 0, 0)),
            (f"CC_Base_{s}_ForearmTwist01", f"CC_Base_{s}_Forearm", (x * 12, 0, 0)),
            (f"CC_Base_{s}_Hand", f"CC_Base_{s}_Forearm", (x * 25, 0, 0)),
            (f"CC_Base_{s}_Index1", f"CC_Base_{s}_Hand", (x * 9, 0, 1)),
            (f"CC_Base_{s}_Thumb1", f"CC_Base_{s}_Hand", (x * 2, 0, 3)),
            (f"CC_Base_{s}_Thigh", "CC_Base_Pelvis", (x * 9, -4, 0)),
            (f"CC_Base_{s}_ThighTwist01", f"CC_Base_{s}_Thigh", (0, 0, 0)),
            (f"CC_Base_{s}_Calf", f"CC_Base_{s}_Thigh", (0, -44, 0)),
            (f"CC_Base_{s}_KneeShareBone", f"CC_Base_{s}_Calf", (0, 0, 0)),
            (f"CC_Base_{s}_CalfTwist01", f"CC_Base_{s}_Calf", (0, -20, 0)),
            (f"CC_Base_{s}_Foot", f"CC_Base_{s}_Calf", (0, -42, 0)),
            (f"CC_Base_{s}_ToeBase", f"CC_Base_{s}_Foot", (0, -6, 12)),
        ]
    return _skeleton(rows)


def test_character_creator_rig_maps_limbs_not_twist_bones():
    skeleton = _character_creator()
    roles = {role: skeleton.names[j] for role, j in find_roles(skeleton).items()}
    assert roles["hips"] == "CC_Base_Hip"
    assert roles["spine"] == "CC_Base_Waist"
    assert roles["chest"] == "CC_Base_Spine02"
    assert roles["neck"] == "CC_Base_NeckTwist01"
    assert roles["head"] == "CC_Base_Head"
    for side in "LR":
        s = side.lower()
        assert roles[f"shoulder_{s}"] == f"CC_Base_{side}_Clavicle"
        assert roles[f"upper_arm_{s}"] == f"CC_Base_{side}_Upperarm"
        assert roles[f"forearm_{s}"] == f"CC_Base_{side}_Forearm"
        assert roles[f"hand_{s}"] == f"CC_Base_{side}_Hand"
        assert roles[f"thigh_{s}"] == f"CC_Base_{side}_Thigh"
        assert roles[f"shin_{s}"] == f"CC_Base_{side}_Calf"
        assert roles[f"foot_{s}"] == f"CC_Base_{side}_Foot"
        assert roles[f"toes_{s}"] == f"CC_Base_{side}_ToeBase"


def test_character_creator_rig_gets_a_body():
    body = build_body(_character_creator(), unit_cm=1.0)
    assert len(body.vertices) > 1000
    height = np.ptp(body.vertices[:, 1])
    assert 150 < height < 200  # the rig above stands about 1.75 m tall


def test_mixamo_and_bandai_names_still_map():
    mixamo = _skeleton(
        [
            ("mixamorig:Hips", None, (0, 95, 0)),
            ("mixamorig:Spine", "mixamorig:Hips", (0, 10, 0)),
            ("mixamorig:LeftUpLeg", "mixamorig:Hips", (9, -4, 0)),
            ("mixamorig:LeftLeg", "mixamorig:LeftUpLeg", (0, -44, 0)),
            ("mixamorig:RightArm", "mixamorig:Spine", (-15, 30, 0)),
            ("mixamorig:RightForeArm", "mixamorig:RightArm", (-28, 0, 0)),
        ]
    )
    roles = {role: mixamo.names[j] for role, j in find_roles(mixamo).items()}
    assert roles["hips"] == "mixamorig:Hips"
    assert roles["thigh_l"] == "mixamorig:LeftUpLeg"
    assert roles["shin_l"] == "mixamorig:LeftLeg"
    assert roles["forearm_r"] == "mixamorig:RightForeArm"

    bandai = _skeleton(
        [
            ("joint_Root", None, (0, 0, 0)),
            ("Hips", "joint_Root", (0, 95, 0)),
            ("UpperLeg_L", "Hips", (9, -4, 0)),
            ("LowerArm_R", "Hips", (-28, 40, 0)),
        ]
    )
    roles = {role: bandai.names[j] for role, j in find_roles(bandai).items()}
    assert roles["hips"] == "Hips"
    assert roles["thigh_l"] == "UpperLeg_L"
    assert roles["forearm_r"] == "LowerArm_R"


def test_missing_roles_are_named():
    bare = _skeleton(
        [("CC_Base_BoneRoot", None, (0, 0, 0)), ("Tail", "CC_Base_BoneRoot", (1, 0, 0))]
    )
    with pytest.raises(ConfigError, match="needs joints the skeleton lacks: hips"):
        require_roles(find_roles(bare), ("hips",), "synth")
