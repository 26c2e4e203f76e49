"""A procedural mannequin from any skeleton's bone lengths: mesh, skin, suit charts, capsules."""

from mirrorfit.body.bind import guess_unit_cm
from mirrorfit.body.capsules import CapsuleSet
from mirrorfit.body.charts import SUIT_CHARTS, SUIT_PARTS
from mirrorfit.body.config import BodyConfig, Girth
from mirrorfit.body.layout import PARTS, SKIN_PARTS
from mirrorfit.body.model import (
    BodyModel,
    build_body,
    skin_normals,
    skin_vertices,
    skinning_matrices,
)

__all__ = [
    "PARTS",
    "SKIN_PARTS",
    "SUIT_CHARTS",
    "SUIT_PARTS",
    "BodyConfig",
    "BodyModel",
    "CapsuleSet",
    "Girth",
    "build_body",
    "guess_unit_cm",
    "skin_normals",
    "skin_vertices",
    "skinning_matrices",
]
