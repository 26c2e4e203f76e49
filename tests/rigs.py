"""Test rigs: a motion retargeted onto an iClone Character Creator (`CC_Base_*`) or a Mixamo
(`mixamorig:*`) hierarchy, with their twist, share, finger and end bones.

Each joint of the target that plays a role (skeleton/roles.py) takes the world rotation of the
source's joint of that role; every other joint (a twist or share bone, a finger, a spine joint
the source lacks) turns with its parent, sitting a share of the way along its parent's bone.
The body moves as the source's does (a source joint without a counterpart, a second spine
joint, bends with its parent); the names and the hierarchy change. The
root carries the hips' world transform; every other joint has three rotation channels.
"""

import numpy as np

from mirrorfit.skeleton.kinematics import forward_kinematics, set_rotations
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.roles import find_roles

ROT = ("Zrotation", "Xrotation", "Yrotation")
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition") + ROT

# Rows (name, parent, source role or None, where): `where` places a joint without a source
# counterpart: (child, share) = that share of the way to the sibling-to-be `child`, or
# (None, share) = a share of the parent's own bone beyond the parent (a leaf).
Row = tuple[str, str | None, str | None, tuple[str | None, float]]


def _cc_rows() -> list[Row]:
    p = "CC_Base_"
    rows: list[Row] = [
        (f"{p}BoneRoot", None, None, (None, 0.0)),
        (f"{p}Hip", f"{p}BoneRoot", "hips", (None, 0.0)),
        (f"{p}Pelvis", f"{p}Hip", None, (None, 0.0)),
        (f"{p}Waist", f"{p}Hip", "spine", (None, 0.0)),
        (f"{p}Spine01", f"{p}Waist", None, (f"{p}Spine02", 0.5)),
        (f"{p}Spine02", f"{p}Spine01", "chest", (None, 0.0)),
        (f"{p}NeckTwist01", f"{p}Spine02", "neck", (None, 0.0)),
        (f"{p}NeckTwist02", f"{p}NeckTwist01", None, (f"{p}Head", 0.5)),
        (f"{p}Head", f"{p}NeckTwist02", "head", (None, 0.0)),
        (f"{p}FacialBone", f"{p}Head", None, (None, 0.3)),
        (f"{p}JawRoot", f"{p}FacialBone", None, (None, 0.2)),
    ]
    for side, s in (("L", "l"), ("R", "r")):
        q = f"{p}{side}_"
        rows += [
            (f"{q}Clavicle", f"{p}Spine02", f"shoulder_{s}", (None, 0.0)),
            (f"{q}Upperarm", f"{q}Clavicle", f"upper_arm_{s}", (None, 0.0)),
            (f"{q}UpperarmTwist01", f"{q}Upperarm", None, (f"{q}Forearm", 0.0)),
            (f"{q}UpperarmTwist02", f"{q}Upperarm", None, (f"{q}Forearm", 0.5)),
            (f"{q}Forearm", f"{q}Upperarm", f"forearm_{s}", (None, 0.0)),
            (f"{q}ElbowShareBone", f"{q}Forearm", None, (f"{q}Hand", 0.0)),
            (f"{q}ForearmTwist01", f"{q}Forearm", None, (f"{q}Hand", 0.5)),
            (f"{q}ForearmTwist02", f"{q}Forearm", None, (f"{q}Hand", 0.9)),
            (f"{q}Hand", f"{q}Forearm", f"hand_{s}", (None, 0.0)),
        ]
        for finger in ("Thumb", "Index", "Mid", "Ring", "Pinky"):
            rows += [
                (f"{q}{finger}1", f"{q}Hand", None, (None, 0.35)),
                (f"{q}{finger}2", f"{q}{finger}1", None, (None, 0.6)),
                (f"{q}{finger}3", f"{q}{finger}2", None, (None, 0.8)),
            ]
        rows += [
            (f"{q}Thigh", f"{p}Pelvis", f"thigh_{s}", (None, 0.0)),
            (f"{q}ThighTwist01", f"{q}Thigh", None, (f"{q}Calf", 0.0)),
            (f"{q}ThighTwist02", f"{q}Thigh", None, (f"{q}Calf", 0.5)),
            (f"{q}Calf", f"{q}Thigh", f"shin_{s}", (None, 0.0)),
            (f"{q}KneeShareBone", f"{q}Calf", None, (f"{q}Foot", 0.0)),
            (f"{q}CalfTwist01", f"{q}Calf", None, (f"{q}Foot", 0.5)),
            (f"{q}Foot", f"{q}Calf", f"foot_{s}", (None, 0.0)),
            (f"{q}ToeBase", f"{q}Foot", f"toes_{s}", (None, 0.7)),
            (f"{q}ToeBaseShareBone", f"{q}ToeBase", None, (None, 0.3)),
        ]
    return rows


def _mixamo_rows() -> list[Row]:
    p = "mixamorig:"
    rows: list[Row] = [
        (f"{p}Hips", None, "hips", (None, 0.0)),
        (f"{p}Spine", f"{p}Hips", "spine", (None, 0.0)),
        (f"{p}Spine1", f"{p}Spine", None, (f"{p}Spine2", 0.5)),
        (f"{p}Spine2", f"{p}Spine1", "chest", (None, 0.0)),
        (f"{p}Neck", f"{p}Spine2", "neck", (None, 0.0)),
        (f"{p}Head", f"{p}Neck", "head", (None, 0.0)),
        (f"{p}HeadTop_End", f"{p}Head", None, (None, 1.0)),
    ]
    for side, s in (("Left", "l"), ("Right", "r")):
        q = f"{p}{side}"
        rows += [
            (f"{q}Shoulder", f"{p}Spine2", f"shoulder_{s}", (None, 0.0)),
            (f"{q}Arm", f"{q}Shoulder", f"upper_arm_{s}", (None, 0.0)),
            (f"{q}ForeArm", f"{q}Arm", f"forearm_{s}", (None, 0.0)),
            (f"{q}Hand", f"{q}ForeArm", f"hand_{s}", (None, 0.0)),
        ]
        for finger in ("Thumb", "Index", "Middle", "Ring", "Pinky"):
            rows += [
                (f"{q}Hand{finger}1", f"{q}Hand", None, (None, 0.35)),
                (f"{q}Hand{finger}2", f"{q}Hand{finger}1", None, (None, 0.6)),
                (f"{q}Hand{finger}3", f"{q}Hand{finger}2", None, (None, 0.8)),
            ]
        rows += [
            (f"{q}UpLeg", f"{p}Hips", f"thigh_{s}", (None, 0.0)),
            (f"{q}Leg", f"{q}UpLeg", f"shin_{s}", (None, 0.0)),
            (f"{q}Foot", f"{q}Leg", f"foot_{s}", (None, 0.0)),
            (f"{q}ToeBase", f"{q}Foot", f"toes_{s}", (None, 0.7)),
            (f"{q}Toe_End", f"{q}ToeBase", None, (None, 0.5)),
        ]
    return rows


RIGS = {"cc": _cc_rows, "mixamo": _mixamo_rows}


def retarget(motion: Motion, rig: str) -> Motion:
    """`motion` on the rig `rig` ("cc" or "mixamo"), frame for frame."""
    rows = RIGS[rig]()
    src = motion.skeleton
    roles = find_roles(src)
    src_pos, src_rot = forward_kinematics(src, motion.values)
    n_frames = len(src_pos)
    names = [r[0] for r in rows]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in rows]
    world_pos = np.zeros((n_frames, len(rows), 3))
    world_rot = np.tile(np.eye(3), (n_frames, len(rows), 1, 1))
    sourced = {}
    for j, (_, _, role, _) in enumerate(rows):
        if role is not None and role in roles:
            sourced[j] = roles[role]
            world_pos[:, j] = src_pos[:, roles[role]]
            world_rot[:, j] = src_rot[:, roles[role]]
    # A bone's own direction: towards its first sourced child, or the source's End Site.
    ends = {i: src_pos[0, i] + src_rot[0, i] @ off for i, off in src.end_sites.items()}

    def bone_end(j: int) -> np.ndarray:
        for c in range(len(rows)):
            if parents[c] == j and c in sourced:
                return world_pos[0, c]
        i = sourced.get(j)
        if i is not None and i in ends:
            return ends[i]
        kids = (
            [int(k) for k in np.flatnonzero(np.asarray(src.parents) == i)] if i is not None else []
        )
        if kids:
            return src_pos[0, kids[0]]
        return world_pos[0, j] + (world_pos[0, j] - world_pos[0, parents[j]]) * 0.5

    offsets = np.zeros((len(rows), 3))
    for j, (_, _, _, (toward, share)) in enumerate(rows):
        parent = parents[j]
        if parent < 0:
            continue
        if j not in sourced:
            if toward is not None and names.index(toward) in sourced:
                target = world_pos[0, names.index(toward)]
                start = world_pos[0, parent]
            else:  # a leaf beyond the parent, along the parent's bone
                start = world_pos[0, parent]
                target = start + share * (bone_end(parent) - start)
                share = 1.0
            # Turns with its parent: the same world rotation, placed along the way.
            world_rot[:, j] = world_rot[:, parent]
            local = np.einsum("ba,b->a", world_rot[0, parent], share * (target - start))
            world_pos[:, j] = world_pos[:, parent] + np.einsum(
                "fab,b->fa", world_rot[:, parent], local
            )
        rel = world_pos[0, j] - world_pos[0, parent]
        offsets[j] = world_rot[0, parent].T @ rel
    # Character Creator exports carry the hips' transform on CC_Base_Hip below a still root.
    moving = {names.index("CC_Base_Hip")} if rig == "cc" else set()
    channels = [ROOT_CHANNELS if p < 0 or j in moving else ROT for j, p in enumerate(parents)]
    end_sites = {
        j: 0.3 * (offsets[j] if np.linalg.norm(offsets[j]) > 0 else np.array([0.0, 1.0, 0.0]))
        for j in range(len(rows))
        if j not in parents
    }
    skeleton = Skeleton(names, parents, offsets, channels, end_sites)
    local_rot = np.empty_like(world_rot)
    for j, parent in enumerate(parents):
        local_rot[:, j] = (
            world_rot[:, j]
            if parent < 0
            else np.einsum("fba,fbc->fac", world_rot[:, parent], world_rot[:, j])
        )
    values = set_rotations(skeleton, np.zeros((n_frames, skeleton.n_channels)), local_rot)
    starts = skeleton.channel_start()
    for j, chans in enumerate(channels):
        if chans is ROOT_CHANNELS:
            parent = parents[j]
            local = (
                world_pos[:, j]
                if parent < 0
                else np.einsum(
                    "fba,fb->fa", world_rot[:, parent], world_pos[:, j] - world_pos[:, parent]
                )
            )
            values[:, starts[j] : starts[j] + 3] = local
    return Motion(skeleton, values, motion.frame_time)


def write_fixtures(folder) -> None:
    """The stored test BVHs (tests/data/): a short built-in walk on each rig."""
    from pathlib import Path

    from mirrorfit.io.bvh import write_bvh
    from mirrorfit.skeleton.procedural import generate

    for rig, name in FIXTURES.items():
        write_bvh(Path(folder) / name, retarget(generate(*FIXTURE_MOTION), rig))


FIXTURES = {"cc": "cc_base_walk.bvh", "mixamo": "mixamo_walk.bvh"}
FIXTURE_MOTION = ("walk", 16, 0)  # procedural.generate(kind, frames, seed)

if __name__ == "__main__":  # python tests/rigs.py: rewrite tests/data/*.bvh
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    write_fixtures(__import__("pathlib").Path(__file__).resolve().parent / "data")
