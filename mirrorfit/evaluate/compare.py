"""One predicted motion against the true one: joints matched by name, frame by frame."""

from dataclasses import dataclass

import numpy as np

from mirrorfit.body.bind import guess_unit_cm
from mirrorfit.errors import ConfigError
from mirrorfit.evaluate.metrics import (
    POSITION_ROLES,
    geodesic_degrees,
    mpjpe,
    pa_mpjpe,
    wrap_degrees,
)
from mirrorfit.skeleton.kinematics import forward_kinematics, joint_channels, local_rotations
from mirrorfit.skeleton.model import Motion, Skeleton
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.skeleton.rotations import matrix_to_euler

STILL_DEG = 1e-6  # a rotation channel moving less than this over a motion is not regressed


@dataclass
class PoseComparison:
    """Errors of one prediction. Joint arrays follow `joints` (names found in both motions
    with rotation channels, in the truth's order); position arrays follow `position_labels`."""

    joints: list[str]
    regressed: np.ndarray  # (J,) bool: the joint rotates in the truth or the prediction
    euler_deg: np.ndarray  # (J,) mean absolute wrapped Euler-angle error, channels averaged
    geodesic_deg: np.ndarray  # (J,) mean geodesic error of the local rotation
    position_labels: list[str]  # shoulder_l, elbow_l, ... head
    position_joints: list[str]  # the truth's joint behind each label
    mpjpe_mm: np.ndarray  # (K,) mean over frames, after root alignment
    pa_mpjpe_mm: np.ndarray  # (K,) mean over frames, after a similarity Procrustes per frame
    mpjpe_frames_mm: np.ndarray  # (F,) mean over the K joints, per frame
    pa_mpjpe_frames_mm: np.ndarray  # (F,)
    root_frames_mm: np.ndarray  # (F,) distance between the predicted and true root (hips)

    @property
    def mean_angular_deg(self) -> float:
        """The paper's figure: mean Euler-angle error over the regressed joints."""
        return float(self.euler_deg[self.regressed].mean()) if self.regressed.any() else 0.0

    @property
    def mean_geodesic_deg(self) -> float:
        return float(self.geodesic_deg[self.regressed].mean()) if self.regressed.any() else 0.0

    @property
    def mean_mpjpe_mm(self) -> float:
        return float(self.mpjpe_frames_mm.mean())

    @property
    def mean_pa_mpjpe_mm(self) -> float:
        return float(self.pa_mpjpe_frames_mm.mean())

    @property
    def mean_root_mm(self) -> float:
        return float(self.root_frames_mm.mean())


def _euler_error(truth: Motion, pred: Motion, jt: int, jp: int, rot_t, rot_p) -> np.ndarray:
    """(F,) absolute wrapped error per frame, averaged over the truth joint's rotation channels."""
    _, angles_t, order_t = joint_channels(truth.skeleton, truth.values, jt)
    _, angles_p, order_p = joint_channels(pred.skeleton, pred.values, jp)
    if order_p != order_t:
        # Another channel layout: read both rotations in the truth's order.
        axes = order_t + "".join(a for a in "XYZ" if a not in order_t)
        angles_t = matrix_to_euler(rot_t, axes)[:, : len(order_t)]
        angles_p = matrix_to_euler(rot_p, axes)[:, : len(order_t)]
    return np.abs(wrap_degrees(angles_p - angles_t)).mean(axis=1)


def _moves(skeleton: Skeleton, values: np.ndarray, joint: int) -> bool:
    _, angles, _ = joint_channels(skeleton, values, joint)
    return bool(angles.size) and bool(np.any(np.ptp(angles, axis=0) > STILL_DEG))


def position_joints(skeleton: Skeleton, roles: dict[str, str] | None = None) -> dict[str, int]:
    """{label: joint index} of the limb joints and head, the hips role under `root`."""
    found = find_roles(skeleton, roles)
    missing = [role for role, _ in POSITION_ROLES if role not in found] + (
        [] if "hips" in found else ["hips"]
    )
    if missing:
        raise ConfigError(
            f"the skeleton lacks joints for {', '.join(missing)} (set them under [evaluate.roles])"
        )
    picked = {label: found[role] for role, label in POSITION_ROLES}
    picked["root"] = found["hips"]
    return picked


def world_positions_mm(motion: Motion, picked: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (F, K, 3) in mm of the POSITION_ROLES joints, and of the root (F, 3)."""
    mm_per_unit = 10.0 * guess_unit_cm(motion.skeleton)
    world, _ = forward_kinematics(motion.skeleton, motion.values)
    columns = [picked[label] for _, label in POSITION_ROLES]
    return world[:, columns] * mm_per_unit, world[:, picked["root"]] * mm_per_unit


def compare_motions(
    truth: Motion, pred: Motion, roles: dict[str, str] | None = None
) -> PoseComparison:
    """Errors of `pred` against `truth` (same frame count; joints matched by name)."""
    if truth.n_frames != pred.n_frames:
        raise ValueError(f"the prediction has {pred.n_frames} frames, the truth {truth.n_frames}")
    sk_t, sk_p = truth.skeleton, pred.skeleton
    rot_t = local_rotations(sk_t, truth.values)
    rot_p = local_rotations(sk_p, pred.values)
    joints, regressed, euler, geodesic = [], [], [], []
    for jt, name in enumerate(sk_t.names):
        if name not in sk_p.names or not sk_t.rotation_order(jt):
            continue
        jp = sk_p.index(name)
        joints.append(name)
        regressed.append(_moves(sk_t, truth.values, jt) or _moves(sk_p, pred.values, jp))
        euler.append(_euler_error(truth, pred, jt, jp, rot_t[:, jt], rot_p[:, jp]).mean())
        geodesic.append(geodesic_degrees(rot_p[:, jp], rot_t[:, jt]).mean())
    if not joints:
        raise ValueError("the prediction shares no rotating joint (by name) with the truth")

    picked_t = position_joints(sk_t, roles)
    picked_p = position_joints(sk_p, roles)
    pos_t, root_t = world_positions_mm(truth, picked_t)
    pos_p, root_p = world_positions_mm(pred, picked_p)
    root_aligned = mpjpe(pos_p - root_p[:, None], pos_t - root_t[:, None])
    procrustes = pa_mpjpe(pos_p, pos_t)
    return PoseComparison(
        joints=joints,
        regressed=np.array(regressed, dtype=bool),
        euler_deg=np.array(euler),
        geodesic_deg=np.array(geodesic),
        position_labels=[label for _, label in POSITION_ROLES],
        position_joints=[sk_t.names[picked_t[label]] for _, label in POSITION_ROLES],
        mpjpe_mm=root_aligned.mean(axis=0),
        pa_mpjpe_mm=procrustes.mean(axis=0),
        mpjpe_frames_mm=root_aligned.mean(axis=1),
        pa_mpjpe_frames_mm=procrustes.mean(axis=1),
        root_frames_mm=np.linalg.norm(root_p - root_t, axis=1),
    )
