"""The marker suit's random layout: one colour per (chart, grid cell) of the body's suit charts."""

import colorsys

import numpy as np

from mirrorfit.render.suit_renderer import SuitPattern
from mirrorfit.synth.config import SuitConfig


def hsv_rgb(hue_deg: float, saturation: float, value: float) -> np.ndarray:
    """(3,) RGB in 0..1."""
    return np.array(colorsys.hsv_to_rgb((hue_deg % 360.0) / 360.0, saturation, value))


def suit_palette(config: SuitConfig) -> np.ndarray:
    """(4, 3) RGB: the ground, then the three marker colours (same saturation and value)."""
    hues = (config.ground_hue_deg, *config.marker_hues_deg)
    return np.stack([hsv_rgb(h, config.saturation, config.value) for h in hues])


def make_suit_pattern(
    corner_uv_cm: np.ndarray,
    face_chart: np.ndarray,
    n_charts: int,
    config: SuitConfig,
    rng: np.random.Generator,
) -> SuitPattern:
    """A random marker colour for every grid cell that each chart's faces reach.

    Cells of all charts are packed into one small table, chart after chart (rows).
    """
    pitch = config.pitch_cm
    face_chart = np.asarray(face_chart)
    cell_of_corner = np.floor(np.asarray(corner_uv_cm, dtype=np.float64) / pitch).astype(np.int64)
    base = np.zeros((max(n_charts, 1), 2), dtype=np.int32)
    extents = []
    row = 0
    for chart in range(n_charts):
        cells = cell_of_corner[face_chart == chart].reshape(-1, 2)
        if len(cells) == 0:
            extents.append((0, 0, 1, 1, row))
            row += 1
            continue
        lo = cells.min(axis=0)
        hi = cells.max(axis=0)
        cols, rows = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
        base[chart] = (-lo[0], row - lo[1])
        extents.append((int(lo[0]), int(lo[1]), cols, rows, row))
        row += rows
    width = max((e[2] for e in extents), default=1)
    table = rng.integers(0, 3, size=(max(row, 1), width), dtype=np.uint8)
    return SuitPattern(
        palette_rgb=suit_palette(config).astype(np.float32),
        cells=table,
        cell_base=base,
        pitch_cm=pitch,
        square_cm=config.square_cm,
        max_filter_cm=config.max_filter_cm,
    )


def pattern_summary(pattern: SuitPattern) -> dict:
    """The layout for meta.json, compactly.

    The marker colour of chart c's cell (u, v), cells being floor(uv_cm / pitch_cm), is digit
    `u + cell_base[c][0]` of row `v + cell_base[c][1]` of `cells`: 0, 1, 2 = the marker colours
    in `palette_rgb` after the ground (row 0).
    """
    return {
        "square_cm": float(pattern.square_cm),
        "pitch_cm": float(pattern.pitch_cm),
        "palette_rgb": np.round(np.asarray(pattern.palette_rgb, dtype=np.float64), 6).tolist(),
        "cell_base": np.asarray(pattern.cell_base).tolist(),
        "cells": ["".join(map(str, row)) for row in np.asarray(pattern.cells).tolist()],
    }
