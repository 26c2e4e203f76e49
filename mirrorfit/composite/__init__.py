"""Composite: the simulated garment rendered from the camera and blended into the video."""

from mirrorfit.composite.blend import over
from mirrorfit.composite.config import CompositeConfig, LookConfig, load_composite_config

__all__ = ["CompositeConfig", "LookConfig", "load_composite_config", "over"]
