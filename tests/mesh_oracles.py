"""Brute-force references for mesh tests: slow, obviously right, independent of the library."""

import numpy as np


def solid_angle_winding(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Generalised winding number at points by summing every triangle's solid angle (Van
    Oosterom and Strackee): 1 inside a closed mesh, 0 outside, n where n layers overlap."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    out = np.zeros(len(points))
    tri = np.asarray(verts, np.float64)[faces]
    for i in range(0, len(points), 64):
        p = points[i : i + 64, None, None, :]
        a, b, c = (tri[None, :, k] - p[:, :, 0] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("ntk,ntk->nt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ntk,ntk->nt", a, b) * lc
            + np.einsum("ntk,ntk->nt", b, c) * la
            + np.einsum("ntk,ntk->nt", c, a) * lb
        )
        out[i : i + 64] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out
