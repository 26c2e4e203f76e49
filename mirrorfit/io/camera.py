"""Pinhole camera in OpenCV's convention (x_cam = R X_world + t; x right, y down, z forward)."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit.errors import InputError
from mirrorfit.io.atomic import atomic_file

CAMERA_FORMAT = "mirrorfit.camera"
CAMERA_FORMAT_VERSION = 1


@dataclass
class Camera:
    image_size: tuple[int, int]  # (width, height) in pixels
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    world_unit_m: float = 0.01
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.dist = np.asarray(self.dist, dtype=np.float64).reshape(5)
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates."""
        return -self.R.T @ self.t

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) and depth along the optical axis (...) of world points."""
        cam = self.to_camera(points)
        z = cam[..., 2]
        xn = cam[..., 0] / z
        yn = cam[..., 1] / z
        k1, k2, p1, p2, k3 = self.dist
        if np.any(self.dist):
            r2 = xn * xn + yn * yn
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
            xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
            yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
            xn, yn = xd, yd
        u = self.K[0, 0] * xn + self.K[0, 1] * yn + self.K[0, 2]
        v = self.K[1, 1] * yn + self.K[1, 2]
        return np.stack([u, v], axis=-1), z

    def unproject(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points at the given depth behind (undistorted) pixel coordinates."""
        pixels = np.asarray(pixels, dtype=np.float64)
        ones = np.ones(pixels.shape[:-1] + (1,))
        rays = np.concatenate([pixels, ones], axis=-1) @ np.linalg.inv(self.K).T
        cam = rays * np.asarray(depth)[..., None]
        return (cam - self.t) @ self.R

    def to_json(self) -> dict:
        return {
            "format": CAMERA_FORMAT,
            "format_version": CAMERA_FORMAT_VERSION,
            "image_size": list(self.image_size),
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "world_unit_m": self.world_unit_m,
            **self.extra,
        }


def write_camera(path: str | Path, camera: Camera) -> None:
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(camera.to_json(), indent=2) + "\n")


def read_camera(path: str | Path) -> Camera:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a camera JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(path, "not a camera JSON file")
    version = data.get("format_version", 1)
    if not isinstance(version, int) or version > CAMERA_FORMAT_VERSION:
        raise InputError(path, f"camera format_version {version} is newer than this mirrorfit")
    try:
        known = {"format", "format_version", "image_size", "K", "dist", "R", "t", "world_unit_m"}
        return Camera(
            image_size=tuple(data["image_size"]),
            K=data["K"],
            R=data["R"],
            t=data["t"],
            dist=data.get("dist", [0, 0, 0, 0, 0]),
            world_unit_m=float(data.get("world_unit_m", 0.01)),
            extra={k: v for k, v in data.items() if k not in known},
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"bad camera field ({exc})") from None
