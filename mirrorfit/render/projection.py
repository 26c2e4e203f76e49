"""OpenGL matrices that reproduce an OpenCV pinhole camera (y down) pixel for pixel.

Clip coordinates are built straight from camera coordinates x_cam = R X + t, so that
NDC y grows with the image row: framebuffer row r holds image row r (top-down readback, no
flip). OpenCV puts pixel (0, 0) at the first pixel's centre, GL at its corner: hence the +0.5.
"""

import numpy as np


def projection_from_K(
    K: np.ndarray, image_size: tuple[int, int], near: float, far: float
) -> np.ndarray:
    """(4, 4) matrix from camera coordinates to clip coordinates (w = depth z)."""
    width, height = image_size
    fx, skew, cx = K[0, 0], K[0, 1], K[0, 2]
    fy, cy = K[1, 1], K[1, 2]
    proj = np.zeros((4, 4))
    proj[0, 0] = 2.0 * fx / width
    proj[0, 1] = 2.0 * skew / width
    proj[0, 2] = 2.0 * (cx + 0.5) / width - 1.0
    proj[1, 1] = 2.0 * fy / height
    proj[1, 2] = 2.0 * (cy + 0.5) / height - 1.0
    proj[2, 2] = (far + near) / (far - near)
    proj[2, 3] = -2.0 * far * near / (far - near)
    proj[3, 2] = 1.0
    return proj


def view_from_Rt(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) world -> camera transform."""
    view = np.eye(4)
    view[:3, :3] = R
    view[:3, 3] = t
    return view


def gl_matrix_bytes(matrix: np.ndarray) -> bytes:
    """A row-major numpy 4x4 as the column-major float32 bytes GLSL expects."""
    return np.ascontiguousarray(np.asarray(matrix, dtype=np.float32).T).tobytes()
