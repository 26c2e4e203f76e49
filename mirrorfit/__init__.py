"""mirrorfit: monocular pose reconstruction and virtual try-on from a marker-suit video."""

__version__ = "0.1.0"
