"""Per-clip Lambert light from the camera's side, with slow changes of direction and strength."""

from dataclasses import asdict, dataclass

import numpy as np

from mirrorfit.synth.config import LightConfig

UP = np.array([0.0, 1.0, 0.0])


@dataclass
class LightSchedule:
    toward_camera: tuple[float, float, float]  # horizontal unit vector, subject -> camera
    azimuth_deg: float  # of the light about the vertical, relative to the camera's side
    elevation_deg: float
    intensity: float
    ambient: float
    drift_deg: float
    drift_intensity: float
    periods_s: tuple[float, float, float]  # azimuth, elevation and intensity swings
    phases: tuple[float, float, float]

    def at(self, time_s: float) -> tuple[np.ndarray, float, float]:
        """(unit direction towards the light, Lambert intensity, ambient) at a time."""
        swing = np.sin(2 * np.pi * time_s / np.asarray(self.periods_s) + np.asarray(self.phases))
        azimuth = np.radians(self.azimuth_deg + self.drift_deg * swing[0])
        elevation = np.radians(
            np.clip(self.elevation_deg + 0.5 * self.drift_deg * swing[1], -89, 89)
        )
        x, _, z = self.toward_camera
        c, s = np.cos(azimuth), np.sin(azimuth)
        horizontal = np.array([c * x + s * z, 0.0, -s * x + c * z])
        direction = np.cos(elevation) * horizontal + np.sin(elevation) * UP
        intensity = self.intensity * (1.0 + self.drift_intensity * swing[2])
        return direction / np.linalg.norm(direction), float(intensity), float(self.ambient)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def make_light(
    toward_camera: np.ndarray, config: LightConfig, rng: np.random.Generator
) -> LightSchedule:
    toward = np.asarray(toward_camera, dtype=np.float64).copy()
    toward[1] = 0.0
    toward /= np.linalg.norm(toward)
    return LightSchedule(
        toward_camera=tuple(float(v) for v in toward),
        azimuth_deg=float(rng.uniform(-config.azimuth_deg, config.azimuth_deg)),
        elevation_deg=float(rng.uniform(*config.elevation_deg)),
        intensity=float(rng.uniform(*config.intensity)),
        ambient=float(rng.uniform(*config.ambient)),
        drift_deg=float(config.drift_deg),
        drift_intensity=float(config.drift_intensity),
        periods_s=tuple(float(p) for p in rng.uniform(*config.period_s, size=3)),
        phases=tuple(float(p) for p in rng.uniform(0, 2 * np.pi, size=3)),
    )
