"""Synthetic training clips: the marker suit's layout, the camera, the light, the backdrop and
the root handling of `mirrorfit synth` (arrays only; rendering is in mirrorfit.render)."""
