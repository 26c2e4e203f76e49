"""The segmentation model file (seg.npz): the tables of every scale, versioned.

Holds `format`, `format_version`, `mirrorfit_version`, `config` (the TablesConfig as JSON),
`frame_size` [w, h], `scales`, and per scale s the arrays `s{s}_C`, `s{s}_N`, ...; from
format version 2 also, at coarse scales, the room's background image `s{s}_background`
(h, w, 3) float16 RGB, NaN where unseen) and its residual spread `s{s}_background_spread`.
Version 1 files (no background) are still read.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.config import from_dict, to_dict
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.artifact import read_artifact
from mirrorfit.io.atomic import atomic_file
from mirrorfit.io.cloth import write_npz_deterministic
from mirrorfit.segment.config import TablesConfig
from mirrorfit.segment.tables import TABLE_NAMES, SegmentationTables

SEG_FORMAT = "mirrorfit.segmentation"
SEG_FORMAT_VERSION = 2


@dataclass
class SegmentationModel:
    tables: dict[int, dict[str, np.ndarray]]
    config: TablesConfig
    frame_size: tuple[int, int]  # (w, h)
    record: dict  # what it was trained from
    # scale -> (background image (h, w, 3) float32 RGB at that scale, NaN: unseen; spread)
    backgrounds: dict = field(default_factory=dict)


def save_model(path: str | Path, fitted: SegmentationTables, record: dict) -> Path:
    fitted.check_fitted()
    config = fitted.config()
    arrays = {
        "format": np.array(SEG_FORMAT),
        "format_version": np.array(SEG_FORMAT_VERSION),
        "mirrorfit_version": np.array(__version__),
        "config": np.array(json.dumps(to_dict(config), sort_keys=True)),
        "record": np.array(json.dumps(record, sort_keys=True)),
        "frame_size": np.array(fitted.frame_size_, np.int64),
        "scales": np.array(sorted(fitted.tables_), np.int64),
    }
    for scale, tables in fitted.tables_.items():
        for name in TABLE_NAMES:
            arrays[f"s{scale}_{name}"] = tables[name]
    for scale, (image, spread) in getattr(fitted, "backgrounds_", {}).items():
        arrays[f"s{scale}_background"] = image.astype(np.float16)  # 8-bit medians: exact
        arrays[f"s{scale}_background_spread"] = np.array(spread, np.float32)
    with atomic_file(path) as tmp:
        write_npz_deterministic(tmp, arrays)
    return Path(path)


def load_model(path: str | Path) -> SegmentationModel:
    arrays = read_artifact(path, SEG_FORMAT, SEG_FORMAT_VERSION, "a segmentation model")
    try:
        config = from_dict(TablesConfig, json.loads(str(arrays["config"])), f"{path} config")
        scales = [int(s) for s in arrays["scales"]]
        tables = {s: {n: arrays[f"s{s}_{n}"] for n in TABLE_NAMES} for s in scales}
        w, h = (int(v) for v in arrays["frame_size"])
        record = json.loads(str(arrays.get("record", "{}")))
        backgrounds = {
            s: (
                arrays[f"s{s}_background"].astype(np.float32),
                float(arrays[f"s{s}_background_spread"]),
            )
            for s in scales
            if f"s{s}_background" in arrays
        }
    except (KeyError, ValueError, ConfigError) as exc:
        raise InputError(path, f"incomplete segmentation model ({exc})") from None
    for s, named in tables.items():
        if not all(np.isfinite(t).all() for t in named.values()):
            raise InputError(path, f"the tables at scale 1/{s} are not finite")
    for s, (image, _) in backgrounds.items():
        if image.shape != (h // s, w // s, 3):
            raise InputError(path, f"the background at scale 1/{s} is {image.shape}")
    return SegmentationModel(tables, config, (w, h), record, backgrounds)
