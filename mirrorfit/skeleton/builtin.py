"""The built-in 20-joint skeleton (centimetres, Y up, facing +Z, T-pose at zero rotation).

Twenty rotating joints give the paper's 123-value pose vector (2 + 1 + 20 x 6).
"""

import numpy as np

from mirrorfit.skeleton.model import Skeleton

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")

# name, parent, offset (cm). The subject's left is +X.
_JOINTS = [
    ("Hips", None, (0.0, 95.0, 0.0)),
    ("Spine", "Hips", (0.0, 9.0, -1.0)),
    ("Spine1", "Spine", (0.0, 12.0, 0.0)),
    ("Chest", "Spine1", (0.0, 14.0, 0.5)),
    ("Neck", "Chest", (0.0, 16.0, 0.0)),
    ("Head", "Neck", (0.0, 9.0, 1.5)),
    ("LeftShoulder", "Chest", (3.0, 11.0, 0.0)),
    ("LeftArm", "LeftShoulder", (14.5, 1.0, -1.0)),
    ("LeftForeArm", "LeftArm", (28.0, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (25.0, 0.0, 0.0)),
    ("RightShoulder", "Chest", (-3.0, 11.0, 0.0)),
    ("RightArm", "RightShoulder", (-14.5, 1.0, -1.0)),
    ("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
    ("LeftUpLeg", "Hips", (9.0, -4.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -42.0, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -41.0, -1.0)),
    ("RightUpLeg", "Hips", (-9.0, -4.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -42.0, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -41.0, -1.0)),
]
_END_SITES = {
    "Head": (0.0, 18.0, 0.0),
    "LeftHand": (18.0, 0.0, 0.0),
    "RightHand": (-18.0, 0.0, 0.0),
    "LeftFoot": (0.0, -7.0, 16.0),
    "RightFoot": (0.0, -7.0, 16.0),
}


def builtin_skeleton() -> Skeleton:
    names = [name for name, _, _ in _JOINTS]
    parents = [-1 if p is None else names.index(p) for _, p, _ in _JOINTS]
    offsets = np.array([o for _, _, o in _JOINTS])
    channels = [ROOT_CHANNELS if p is None else JOINT_CHANNELS for _, p, _ in _JOINTS]
    end_sites = {names.index(n): np.array(o) for n, o in _END_SITES.items()}
    return Skeleton(names, parents, offsets, channels, end_sites)
