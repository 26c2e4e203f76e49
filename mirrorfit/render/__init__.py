"""OpenGL rendering (the only package that creates moderngl contexts)."""

from mirrorfit.render.context import create_context, renderer_name
from mirrorfit.render.projection import projection_from_K, view_from_Rt
from mirrorfit.render.suit_renderer import FrameLook, SuitPattern, SuitRenderer

__all__ = [
    "FrameLook",
    "SuitPattern",
    "SuitRenderer",
    "create_context",
    "projection_from_K",
    "renderer_name",
    "view_from_Rt",
]
