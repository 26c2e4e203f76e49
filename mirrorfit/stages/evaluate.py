"""`evaluate`: predicted BVH poses against the true one; a table, JSON and a per-joint plot."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.config import to_dict
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.evaluate.compare import PoseComparison, compare_motions, position_joints
from mirrorfit.evaluate.report import comparison_dict, format_table
from mirrorfit.io.atomic import atomic_file
from mirrorfit.io.bvh import read_bvh

EVALUATION_FORMAT = "mirrorfit.evaluation"
EVALUATION_FORMAT_VERSION = 1


@dataclass
class EvaluateConfig:
    # Role -> joint name, for skeletons whose names roles.py does not recognise
    # (e.g. {head = "Skull"}); the limb joints and head are found by role.
    roles: dict[str, str] = field(default_factory=dict)


@dataclass
class EvaluateResult:
    labels: list[str]
    comparisons: list[PoseComparison]
    n_frames: int
    table: str
    data: dict


def run(
    preds: list[str | Path],
    truth: str | Path,
    labels: list[str] | None = None,
    json_path: str | Path | None = None,
    plot_path: str | Path | None = None,
    config: EvaluateConfig | None = None,
) -> EvaluateResult:
    config = config or EvaluateConfig()
    if not preds:
        raise ConfigError("evaluate needs at least one --pred")
    labels = list(labels or [])
    if len(labels) > len(preds):
        raise ConfigError(f"{len(labels)} --label for {len(preds)} --pred")
    labels += [Path(p).stem for p in preds[len(labels) :]]
    truth_motion = read_bvh(truth)
    if truth_motion.n_frames == 0:
        raise InputError(truth, "the truth BVH has no frames")
    try:
        position_joints(truth_motion.skeleton, config.roles)
    except ConfigError as exc:
        raise InputError(truth, str(exc)) from None

    comparisons = []
    for path in preds:
        motion = read_bvh(path)
        if motion.n_frames != truth_motion.n_frames:
            raise InputError(
                path,
                f"has {motion.n_frames} frames but the truth {truth} has {truth_motion.n_frames}",
            )
        try:
            comparisons.append(compare_motions(truth_motion, motion, config.roles))
        except (ValueError, ConfigError) as exc:
            raise InputError(path, str(exc)) from None

    # A joint counts as regressed where it rotates in the truth or in any prediction, so
    # every prediction's mean is over the same joints.
    moving: dict[str, bool] = {}
    for comparison in comparisons:
        for name, flag in zip(comparison.joints, comparison.regressed, strict=True):
            moving[name] = moving.get(name, False) or bool(flag)
    for comparison in comparisons:
        comparison.regressed = np.array([moving[name] for name in comparison.joints], dtype=bool)

    data = {
        "format": EVALUATION_FORMAT,
        "format_version": EVALUATION_FORMAT_VERSION,
        "mirrorfit_version": __version__,
        "config": to_dict(config),
        "truth": str(truth),
        "n_frames": truth_motion.n_frames,
        "predictions": [
            comparison_dict(label, str(path), c)
            for label, path, c in zip(labels, preds, comparisons, strict=True)
        ],
    }
    if json_path is not None:
        with atomic_file(json_path) as tmp:
            tmp.write_text(json.dumps(data, indent=1) + "\n")
    if plot_path is not None:
        from mirrorfit.evaluate.plot import plot_errors

        with atomic_file(plot_path) as tmp:
            plot_errors(tmp, labels, comparisons)
    table = format_table(labels, comparisons, truth_motion.n_frames)
    return EvaluateResult(labels, comparisons, truth_motion.n_frames, table, data)
