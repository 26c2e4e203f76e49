"""A procedural mannequin from any skeleton's bone lengths: mesh, skin, suit charts, capsules.

The names below load on first use (PEP 562), so that a stage needing only `guess_unit_cm`
(reconstruct) does not pay for the mesh, chart and interpolation modules at start-up.
"""

import importlib

_EXPORTS = {
    "guess_unit_cm": "mirrorfit.body.bind",
    "CapsuleSet": "mirrorfit.body.capsules",
    "SUIT_CHARTS": "mirrorfit.body.charts",
    "SUIT_PARTS": "mirrorfit.body.charts",
    "BodyConfig": "mirrorfit.body.config",
    "Girth": "mirrorfit.body.config",
    "PARTS": "mirrorfit.body.layout",
    "SKIN_PARTS": "mirrorfit.body.layout",
    "BodyModel": "mirrorfit.body.model",
    "build_body": "mirrorfit.body.model",
    "skin_normals": "mirrorfit.body.model",
    "skin_vertices": "mirrorfit.body.model",
    "skinning_matrices": "mirrorfit.body.model",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mirrorfit.body' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
