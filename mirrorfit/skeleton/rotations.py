"""Euler angles, rotation matrices and rotation vectors in numpy, vectorised over frames.

BVH channels are intrinsic rotations in channel order (uppercase axes, as scipy's Rotation
names them). These few conversions are all the pose path needs; importing scipy.spatial for
them cost about 0.4 s of every command's start-up (it loads the k-d tree, qhull and distance
modules with it). Orders that repeat an axis (proper Euler angles, never seen in BVH files)
are handed to scipy.
"""

import numpy as np

_AXIS = {"X": 0, "Y": 1, "Z": 2}
# Below this |cos| of the middle angle the first and third axes line up (gimbal lock).
_LOCKED_COS = 1e-7


def axis_rotations(axis: str, angles_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by `angles_rad` (N,) about one of the axes "X", "Y", "Z"."""
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    cos, sin = np.cos(angles_rad), np.sin(angles_rad)
    out = np.zeros((len(angles_rad), 3, 3))
    out[:, i, i] = 1.0
    out[:, j, j] = cos
    out[:, k, k] = cos
    out[:, j, k] = -sin
    out[:, k, j] = sin
    return out


def euler_to_matrix(order: str, angles_deg: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of intrinsic Euler angles (N, len(order)) in degrees."""
    angles = np.radians(np.asarray(angles_deg, dtype=np.float64).reshape(-1, len(order)))
    out = axis_rotations(order[0], angles[:, 0])
    for column, axis in enumerate(order[1:], start=1):
        out = out @ axis_rotations(axis, angles[:, column])
    return out


def matrix_to_euler(matrices: np.ndarray, order: str) -> np.ndarray:
    """(N, 3) intrinsic Euler angles in degrees, each in (-180, 180], the middle one in
    [-90, 90], of rotations (N, 3, 3), for an order of three distinct axes. In gimbal lock the
    third angle is 0."""
    matrices = np.asarray(matrices, dtype=np.float64).reshape(-1, 3, 3)
    if len(order) != 3 or len(set(order)) != 3:
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(matrices).as_euler(order, degrees=True)
    i, j, k = (_AXIS[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for the cyclic orders XYZ, YZX, ZXY
    m = matrices
    cos_mid = np.hypot(m[:, j, k], m[:, k, k])
    middle = np.arctan2(sign * m[:, i, k], cos_mid)  # arcsin loses digits near +-90
    first = np.arctan2(-sign * m[:, j, k], m[:, k, k])
    third = np.arctan2(-sign * m[:, i, j], m[:, i, i])
    locked = cos_mid < _LOCKED_COS
    if locked.any():
        # R = Ri(first) Rj(middle) once the third is 0: its j-th column is Ri(first) e_j.
        first[locked] = np.arctan2(sign * m[locked, k, j], m[locked, j, j])
        third[locked] = 0.0
    return np.degrees(np.stack([first, middle, third], axis=1))


def rotvec_to_matrix(rotvecs: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of rotation vectors (N, 3) (axis times angle in radians)."""
    rotvecs = np.asarray(rotvecs, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(rotvecs, axis=1)
    unit = np.divide(rotvecs, angle[:, None], out=np.zeros_like(rotvecs), where=angle[:, None] > 0)
    x, y, z = unit.T
    cross = np.zeros((len(rotvecs), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -z, y, -x
    cross[:, 1, 0], cross[:, 2, 0], cross[:, 2, 1] = z, -y, x
    sin, cos = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + sin * cross + (1.0 - cos) * (cross @ cross)
