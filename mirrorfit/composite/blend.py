"""Blend a premultiplied garment layer over a frame, inside the layer's box only.

Frames are RGB (H, W, 3) or planar I420 (H * 3 / 2, W), as mirrorfit.io.video reads them; in
I420 the layer is converted with BT.601 limited range (the matrix of ffmpeg's and OpenCV's
RGB <-> yuv420p conversions), its chroma from 2 x 2 averages of the premultiplied colour.
"""

import cv2
import numpy as np

# BT.601 limited range: Y = 16 + Y_ROW . rgb, U = 128 + U_ROW . rgb, V = 128 + V_ROW . rgb.
YUV_FROM_RGB = np.array(
    [
        [0.256788, 0.504129, 0.097906],
        [-0.148223, -0.290993, 0.439216],
        [0.439216, -0.367788, -0.071427],
    ],
    dtype=np.float32,
)
YUV_OFFSET = np.array([16.0, 128.0, 128.0], dtype=np.float32)


def over(frame: np.ndarray, box: tuple[int, int, int, int], rgba: np.ndarray) -> None:
    """frame[box] = rgb + frame[box] * (1 - alpha), in place; rgba (h, w, 4) is premultiplied.

    OpenCV's saturating uint8 arithmetic keeps this a few passes over the box, whatever the
    frame's size.
    """
    x, y, w, h = box
    region = frame[y : y + h, x : x + w]
    keep = cv2.cvtColor(255 - rgba[..., 3], cv2.COLOR_GRAY2RGB)
    cv2.multiply(region, keep, dst=region, scale=1.0 / 255.0)
    cv2.add(region, np.ascontiguousarray(rgba[..., :3]), dst=region)


def i420_planes(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views of the Y (H, W), U and V (H / 2, W / 2) planes of an I420 frame (H * 3 / 2, W)."""
    rows, width = frame.shape
    height = rows * 2 // 3
    flat = frame.reshape(-1)
    n = width * height
    y = flat[:n].reshape(height, width)
    u = flat[n : n + n // 4].reshape(height // 2, width // 2)
    v = flat[n + n // 4 :].reshape(height // 2, width // 2)
    return y, u, v


def over_i420(frame: np.ndarray, box: tuple[int, int, int, int], rgba: np.ndarray) -> None:
    """As `over`, for an I420 frame; the box's x, y, width and height must be even.

    Luma stays in OpenCV's uint8 arithmetic (the full-resolution passes); chroma, a quarter of
    the pixels, in float32.
    """
    x, y, w, h = box
    if x % 2 or y % 2 or w % 2 or h % 2:
        raise ValueError(f"an I420 blend needs an even box, got {box}")
    plane_y, plane_u, plane_v = i420_planes(frame)
    rgba = np.ascontiguousarray(rgba)
    # With premultiplied colour a * c: a * (offset + M . c) = M . (a * c) + offset * a.
    to_yuv = np.concatenate([YUV_FROM_RGB, YUV_OFFSET[:, None] / 255.0], axis=1)
    luma = cv2.transform(rgba, to_yuv[:1])
    region = plane_y[y : y + h, x : x + w]
    cv2.multiply(region, 255 - rgba[..., 3], dst=region, scale=1.0 / 255.0)
    cv2.add(region, luma, dst=region)
    quarter = cv2.resize(rgba, (w // 2, h // 2), interpolation=cv2.INTER_AREA).astype(np.float32)
    chroma = cv2.transform(quarter, to_yuv[1:])
    keep = 1.0 - quarter[..., 3] * (1.0 / 255.0)
    rows, cols = slice(y // 2, (y + h) // 2), slice(x // 2, (x + w) // 2)
    for k, plane in enumerate((plane_u, plane_v)):
        part = plane[rows, cols]
        mixed = part.astype(np.float32) * keep + chroma[..., k] + 0.5
        np.copyto(part, np.clip(mixed, 0, 255).astype(np.uint8))
