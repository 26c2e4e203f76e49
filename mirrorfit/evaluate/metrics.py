"""Error measures over plain arrays, vectorised over frames."""

import numpy as np

# The joints whose positions MPJPE and PA-MPJPE compare: the limbs' joints and the head.
# (role, label): the shoulder is where the upper arm turns, the elbow the forearm, ...
POSITION_ROLES = (
    ("upper_arm_l", "shoulder_l"),
    ("upper_arm_r", "shoulder_r"),
    ("forearm_l", "elbow_l"),
    ("forearm_r", "elbow_r"),
    ("hand_l", "wrist_l"),
    ("hand_r", "wrist_r"),
    ("thigh_l", "hip_l"),
    ("thigh_r", "hip_r"),
    ("shin_l", "knee_l"),
    ("shin_r", "knee_r"),
    ("foot_l", "ankle_l"),
    ("foot_r", "ankle_r"),
    ("head", "head"),
)


def wrap_degrees(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-180, 180)."""
    return (np.asarray(angles, dtype=np.float64) + 180.0) % 360.0 - 180.0


def geodesic_degrees(pred_rot: np.ndarray, truth_rot: np.ndarray) -> np.ndarray:
    """Angle (degrees) of the rotation taking each predicted matrix to the true one (..., 3, 3)."""
    relative = np.einsum("...ji,...jk->...ik", pred_rot, truth_rot)
    cos = (np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def similarity_align(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """`pred` (F, K, 3) moved onto `truth` per frame by the least-squares similarity
    (scale, rotation, translation; Umeyama 1991)."""
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    pred_mean = pred.mean(axis=1, keepdims=True)
    truth_mean = truth.mean(axis=1, keepdims=True)
    p = pred - pred_mean
    t = truth - truth_mean
    cov = np.einsum("fki,fkj->fij", t, p)  # truth x pred
    u, s, vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(u @ vt))
    sign[sign == 0] = 1.0
    d = np.ones_like(s)
    d[:, 2] = sign
    rot = u @ (d[:, :, None] * vt)
    spread = np.einsum("fki,fki->f", p, p)
    scale = np.where(spread > 0, np.sum(s * d, axis=1) / np.maximum(spread, 1e-300), 1.0)
    return scale[:, None, None] * np.einsum("fij,fkj->fki", rot, p) + truth_mean


def mpjpe(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame, per-joint distance (F, K) between positions already in one unit and frame."""
    return np.linalg.norm(np.asarray(pred) - np.asarray(truth), axis=-1)


def pa_mpjpe(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame, per-joint distance (F, K) after the similarity Procrustes of each frame."""
    return mpjpe(similarity_align(pred, truth), truth)
