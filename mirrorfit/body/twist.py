"""Virtual twist and bend-helper influences that keep linear blend skinning from collapsing.

Blending two bones that differ by a twist t about the limb shrinks the section to cos(t / 2)^2
(the candy wrapper: a 150 deg forearm twist keeps 7% of the wrist). So each limb segment
(upper arm, forearm, shin) carries a few virtual influences at fractions s = k / n along
its bone. Each is the segment joint's transform turned about the bone axis by

    phi(s) = s * twist(child about the segment) - (1 - s) * twist(segment about its parent),

the twist parts of swing-twist decompositions relative to the bind pose. At s = 0 the influence
differs from the parent by a swing only, at s = 1 from the child (hand, foot) by a swing only,
so neighbouring influences differ by a third of the twist and every blend keeps its section.

Elbows and knees get a helper influence turned half-way through the bend (no twist) at the
joint: a deep bend then blends over two half-angle steps rather than one.

A segment's weight goes to its influences, so the forearm and shin joints themselves end up
with no skin weight: map influences to joints with BodyModel.influence_joint.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mirrorfit.skeleton.model import Skeleton

# Intervals per segment: influences sit at s = 0, 1/3, 2/3, 1 (the real joint where phi == 0).
TWIST_STEPS = 3
# (segment role, the role its bone points at, whether that child's twist runs up the segment).
# The thigh keeps its twist (its flesh turns with the femur; undoing the hip's twist up there
# shears the crotch, where both legs and the pelvis meet, more than it saves).
# The twist ramps between the fractions (lead, 1 - tail) of the bone: the shoulder fillet
# stays untwisted (it blends with the chest) and the wrist and ankle blend zones see one twist
# influence, which leaves room in the 4 influences per vertex; a longer ramp shears less.
SEGMENTS = (
    ("upper_arm", "forearm", False, 0.3, 0.0),
    ("forearm", "hand", True, 0.0, 0.1),
    ("shin", "foot", True, 0.0, 0.1),
)
# (upper bone, lower bone, the role the lower bone points at): elbows and knees.
HELPERS = (("upper_arm", "forearm", "hand"), ("thigh", "shin", "foot"))
# cos(swing / 2) below which a twist is ill-defined (swing near 180 deg): it fades out there.
SINGULAR_COS = (0.03, 0.12)
# A fraction of a twist cannot follow the twist continuously through a half turn (the two
# branches t and t - 360 deg disagree): within this of 180 deg each fraction slides to the
# nearest whole multiple, so the skin stays continuous in time. The price, unavoidable without
# a jump: at a half turn two neighbouring influences are 180 deg apart and the section between
# them pinches, for the few frames that twist that far (12 of 1901 in the Bandai dance).
WRAP_WINDOW = np.radians(30.0)


@dataclass
class TwistRig:
    """Extra influences after the skeleton's J joints (influence index J + i is row i)."""

    joint: np.ndarray  # (n,) segment joint (twist) or the joint below the bend, its pivot
    parent: np.ndarray  # (n,) joint the segment twists against (-1: none)
    child: np.ndarray  # (n,) joint whose twist runs up the segment (-1: none)
    axis: np.ndarray  # (n, 3) segment bone axis in the joint's local frame
    coef_in: np.ndarray  # (n,) multiplies the segment's twist about its parent, -(1 - s)
    coef_out: np.ndarray  # (n,) multiplies the child's twist about the segment, s
    helper: np.ndarray  # (n,) bool: half-bend helper instead of a twist influence
    segments: list  # (joint, end joint, lead, tail, [(influence, s), ...]) for the weights
    helpers: list  # (parent, joint, influence) for the weights

    def __len__(self) -> int:
        return len(self.joint)


def _empty_rig() -> TwistRig:
    z = np.zeros(0, dtype=np.int32)
    return TwistRig(z, z, z, np.zeros((0, 3)), np.zeros(0), np.zeros(0), z.astype(bool), [], [])


def build_rig(
    skeleton: Skeleton, roles: dict[str, int], bind_pos: np.ndarray, bind_rot: np.ndarray
) -> TwistRig:
    """The twist and helper influences for the limbs that the roles name."""
    rows, segments, helpers = [], [], []
    n_joints = skeleton.n_joints

    def add(joint, parent, child, axis, c_in, c_out, helper=False) -> int:
        rows.append((joint, parent, child, axis, c_in, c_out, helper))
        return n_joints + len(rows) - 1

    def bone_axis(joint, end):
        """The bone from joint to end in the joint's local frame (None if there is none)."""
        if joint is None or end is None:
            return None
        bone = bind_pos[end] - bind_pos[joint]
        length = np.linalg.norm(bone)
        return bind_rot[joint].T @ (bone / length) if length > 1e-9 else None

    for side in "lr":
        for role, end_role, twist_out, lead, tail in SEGMENTS:
            joint, end = roles.get(f"{role}_{side}"), roles.get(f"{end_role}_{side}")
            axis = bone_axis(joint, end)
            if axis is None:
                continue
            parent = int(skeleton.parents[joint])
            child = end if twist_out else -1
            nodes = []
            for k in range(TWIST_STEPS + 1):
                s = k / TWIST_STEPS
                c_in = -(1.0 - s) if parent >= 0 else 0.0
                c_out = s if twist_out else 0.0
                if c_in == 0.0 and c_out == 0.0:
                    nodes.append((joint, s))  # the joint itself
                else:
                    nodes.append((add(joint, parent, child, axis, c_in, c_out), s))
            segments.append((joint, end, lead, tail, nodes))
        for upper, lower, end_role in HELPERS:
            parent, joint = roles.get(f"{upper}_{side}"), roles.get(f"{lower}_{side}")
            axis = bone_axis(joint, roles.get(f"{end_role}_{side}"))
            if axis is not None and parent is not None and skeleton.parents[joint] == parent:
                helpers.append((parent, joint, add(joint, parent, -1, axis, 0.0, 0.0, True)))
    if not rows:
        return _empty_rig()
    col = list(zip(*rows, strict=True))
    return TwistRig(
        joint=np.array(col[0], dtype=np.int32),
        parent=np.array(col[1], dtype=np.int32),
        child=np.array(col[2], dtype=np.int32),
        axis=np.array(col[3], dtype=np.float64),
        coef_in=np.array(col[4], dtype=np.float64),
        coef_out=np.array(col[5], dtype=np.float64),
        helper=np.array(col[6], dtype=bool),
        segments=segments,
        helpers=helpers,
    )


def twist_angle(rel: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(...,) twist (radians, in (-pi, pi]) of rotations rel (..., 3, 3) = swing @ twist about
    the unit axes (..., 3), faded to 0 where the swing nears a half turn (no defined twist)."""
    shape = rel.shape[:-2]
    quat = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_quat().reshape(*shape, 4)
    along = np.einsum("...i,...i->...", quat[..., :3], axis)
    angle = 2.0 * np.arctan2(along, quat[..., 3])
    angle = (angle + np.pi) % (2 * np.pi) - np.pi
    lo, hi = SINGULAR_COS
    fade = np.clip((np.hypot(along, quat[..., 3]) - lo) / (hi - lo), 0.0, 1.0)
    return angle * fade * fade * (3.0 - 2.0 * fade)


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by angle (...) about unit axes (..., 3) (Rodrigues)."""
    k = np.zeros((*axis.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _fraction(coef: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """coef * angle, continuous across angle = +-180 deg (see WRAP_WINDOW)."""
    t = np.clip((np.abs(angle) - (np.pi - WRAP_WINDOW)) / WRAP_WINDOW, 0.0, 1.0)
    slide = t * t * (3.0 - 2.0 * t)
    return (coef + (np.round(coef) - coef) * slide) * angle


def rig_matrices(
    rig: TwistRig,
    world_pos: np.ndarray,
    world_rot: np.ndarray,
    bind_pos: np.ndarray,
    bind_rot: np.ndarray,
) -> np.ndarray:
    """(F, n, 4, 4) skinning matrices (world from bind) of the rig's influences."""
    n_frames = len(world_pos)
    out = np.zeros((n_frames, len(rig), 4, 4))
    out[..., 3, 3] = 1.0
    if not len(rig):
        return out
    j, p, c = rig.joint, rig.parent, rig.child
    wj, bj = world_rot[:, j], bind_rot[j]  # (F, n, 3, 3), (n, 3, 3)
    bt = np.swapaxes
    # The segment's twist about its parent, in the segment's bind frame: B_j^T B_p W_p^T W_j.
    wp = world_rot[:, np.maximum(p, 0)]
    own = bt(bj, -1, -2)[None] @ bind_rot[np.maximum(p, 0)][None] @ bt(wp, -1, -2) @ wj
    axis = np.broadcast_to(rig.axis, (n_frames, *rig.axis.shape))
    twist_in = np.where(p >= 0, twist_angle(own, axis), 0.0)
    # The child's twist about the segment: W_j^T W_c B_c^T B_j.
    wc = world_rot[:, np.maximum(c, 0)]
    moved = bt(wj, -1, -2) @ wc @ bt(bind_rot[np.maximum(c, 0)], -1, -2)[None] @ bj[None]
    twist_out = np.where(c >= 0, twist_angle(moved, axis), 0.0)
    phi = _fraction(rig.coef_in, twist_in) + _fraction(rig.coef_out, twist_out)
    rot = wj @ axis_rotation(axis, phi) @ bt(bj, -1, -2)[None]
    if rig.helper.any():
        # Half the swing of the joint below the bend, pivoting at that joint, without twist:
        # W_p B_p^T B_j S^(1/2) B_j^T where own = S T.
        h = np.flatnonzero(rig.helper)
        swing = own[:, h] @ axis_rotation(axis[:, h], -twist_angle(own[:, h], axis[:, h]))
        half = Rotation.from_rotvec(
            0.5 * Rotation.from_matrix(swing.reshape(-1, 3, 3)).as_rotvec()
        ).as_matrix()
        half = half.reshape(n_frames, len(h), 3, 3)
        ph = p[h]
        rot[:, h] = (
            world_rot[:, ph]
            @ bt(bind_rot[ph], -1, -2)[None]
            @ bj[h][None]
            @ half
            @ bt(bj[h], -1, -2)[None]
        )
    out[..., :3, :3] = rot
    out[..., :3, 3] = world_pos[:, j] - np.einsum("fnab,nb->fna", rot, bind_pos[j])
    return out


def split_weights(rig: TwistRig, weights: np.ndarray, points: np.ndarray, bind_pos: np.ndarray):
    """Hand each segment joint's weight (V, J + n) on to its influences along the bone.

    points and bind_pos in the same units. Helpers take the middle of each elbow or knee blend
    (where the two bones' weights cross), twist influences ramp linearly along the segment.
    """
    w = weights.copy()
    for parent, joint, helper in rig.helpers:
        total = w[:, parent] + w[:, joint]
        t = w[:, joint] / np.maximum(total, 1e-12)
        w[:, parent] = total * np.clip(1.0 - 2.0 * t, 0.0, 1.0)
        w[:, helper] = total * (1.0 - np.abs(2.0 * t - 1.0))
        w[:, joint] = total * np.clip(2.0 * t - 1.0, 0.0, 1.0)
    for joint, end, lead, tail, nodes in rig.segments:
        a, b = bind_pos[joint], bind_pos[end]
        s = (points - a) @ (b - a) / ((b - a) @ (b - a))
        s = np.clip((s - lead) / (1.0 - lead - tail), 0.0, 1.0)
        own = w[:, joint].copy()
        w[:, joint] = 0.0
        for index, at in nodes:
            w[:, index] += own * np.clip(1.0 - np.abs(s - at) * TWIST_STEPS, 0.0, 1.0)
    return w
