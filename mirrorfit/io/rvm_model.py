"""rvm.npz: a trained PoseModel (format `mirrorfit.rvm`), plain arrays only.

Keys: format, format_version, mirrorfit_version, config (JSON of the train-rvm config),
encoder (JSON: the training skeleton's hierarchy, offsets and channels, the regressed joints,
the pose vector's layout), describe_config (JSON), descriptor_* (codebooks; descriptor_params
JSON), regressor_* (basis, relevance, weights, ...; regressor_params JSON) and, with a skin
classifier, skin_* (its arrays).
"""

import json
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.errors import InputError
from mirrorfit.io.artifact import read_artifact
from mirrorfit.io.atomic import atomic_file
from mirrorfit.io.cloth import write_npz_deterministic
from mirrorfit.rvm.descriptors import FrameDescriptor
from mirrorfit.rvm.model import PoseModel
from mirrorfit.rvm.regressor import RVMRegressor
from mirrorfit.skeleton.pose_vector import PoseEncoder

RVM_FORMAT = "mirrorfit.rvm"
RVM_FORMAT_VERSION = 2  # 2: regressor_column_scale (part scaling); 1 read as all ones


def _text(value) -> np.ndarray:
    return np.array(json.dumps(value, sort_keys=True))


def pose_model_arrays(model: PoseModel, config: dict) -> dict[str, np.ndarray]:
    arrays = {
        "format": np.array(RVM_FORMAT),
        "format_version": np.array(RVM_FORMAT_VERSION, np.int64),
        "mirrorfit_version": np.array(__version__),
        "config": _text(config),
        "encoder": _text(model.encoder.to_dict()),
        "describe_config": _text(model.describe_config),
        "regressor_params": _text(model.regressor.get_params()),
    }
    arrays.update({f"descriptor_{k}": v for k, v in model.descriptor.to_arrays().items()})
    arrays.update({f"regressor_{k}": v for k, v in model.regressor.to_arrays().items()})
    if model.skin is not None:
        arrays.update({f"skin_{k}": v for k, v in model.skin.to_arrays().items()})
    return arrays


def save_pose_model(path: str | Path, model: PoseModel, config: dict) -> Path:
    """Write rvm.npz atomically (fixed zip timestamps: same model, same bytes)."""
    arrays = pose_model_arrays(model, config)
    with atomic_file(path) as tmp:
        write_npz_deterministic(tmp, arrays)
    return Path(path)


def _prefixed(arrays: dict, prefix: str) -> dict:
    return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}


def load_pose_model(path: str | Path) -> PoseModel:
    """The PoseModel in rvm.npz; a wrong, newer or broken file is an InputError."""
    arrays = read_artifact(path, RVM_FORMAT, RVM_FORMAT_VERSION, "an RVM pose model")
    if int(arrays["format_version"]) < 2:  # version 1: no part scaling, columns as they are
        arrays = {k: v for k, v in arrays.items() if k != "regressor_column_scale"}
    elif "regressor_column_scale" not in arrays:
        raise InputError(path, "broken RVM model (no regressor_column_scale)")
    try:
        encoder = PoseEncoder.from_dict(json.loads(str(arrays["encoder"])))
        descriptor = FrameDescriptor.from_arrays(_prefixed(arrays, "descriptor_"))
        regressor = RVMRegressor.from_arrays(
            json.loads(str(arrays["regressor_params"])), _prefixed(arrays, "regressor_")
        )
        describe_config = json.loads(str(arrays.get("describe_config", "{}")))
        skin = None
        if any(k.startswith("skin_") for k in arrays):
            from mirrorfit.describe.skin import SkinClassifier

            skin = SkinClassifier.from_arrays(_prefixed(arrays, "skin_"))
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise InputError(path, f"broken RVM model ({exc})") from None
    n_in = regressor.relevance_vectors_.shape[1]
    if n_in != descriptor.n_features_ or regressor.weights_.shape[1] != encoder.n_features_:
        raise InputError(
            path,
            f"inconsistent model: descriptor {descriptor.n_features_} values, regressor "
            f"{n_in} -> {regressor.weights_.shape[1]}, pose vector {encoder.n_features_}",
        )
    return PoseModel(descriptor, regressor, encoder, skin, describe_config)
