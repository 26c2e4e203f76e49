"""The segmentation model file (seg.npz): the tables of every scale, versioned.

Holds `format`, `format_version`, `mirrorfit_version`, `config` (the TablesConfig as JSON),
`frame_size` [w, h], `scales`, and per scale s the arrays `s{s}_C`, `s{s}_N`, ...
"""

import json
from dataclasses import dataclass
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
SEG_FORMAT_VERSION = 1


@dataclass
class SegmentationModel:
    tables: dict[int, dict[str, np.ndarray]]
    config: TablesConfig
    frame_size: tuple[int, int]  # (w, h)
    record: dict  # what it was trained from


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
    except (KeyError, ValueError, ConfigError) as exc:
        raise InputError(path, f"incomplete segmentation model ({exc})") from None
    for s, named in tables.items():
        if not all(np.isfinite(t).all() for t in named.values()):
            raise InputError(path, f"the tables at scale 1/{s} are not finite")
    return SegmentationModel(tables, config, (w, h), record)
