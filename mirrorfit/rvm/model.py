"""PoseModel: what rvm.npz holds (docs/pose_pipeline.md): descriptor codebooks, the RVM,
the pose vector's encoder (with the training skeleton) and optionally a skin classifier."""

from dataclasses import dataclass, field

import numpy as np

from mirrorfit.io.features import FeatureSet
from mirrorfit.rvm.config import TrainRVMConfig
from mirrorfit.rvm.descriptors import FrameDescriptor
from mirrorfit.rvm.regressor import RVMRegressor
from mirrorfit.skeleton.pose_vector import PoseEncoder


@dataclass
class PoseModel:
    descriptor: FrameDescriptor  # fitted
    regressor: RVMRegressor  # fitted, descriptor -> pose vector
    encoder: PoseEncoder  # fitted on the training motion: the skeleton and vector layout
    skin: object | None = None  # fitted mirrorfit.describe.skin.SkinClassifier, or None
    describe_config: dict = field(default_factory=dict)  # how the training features were made

    def predict_vectors(self, features: FeatureSet) -> np.ndarray:
        """(F, encoder.n_features_) pose vectors; frames without a person get the regressor's
        answer for an empty descriptor (callers fill them from valid frames)."""
        return self.regressor.predict(self.descriptor.transform(features))


def make_descriptor(config: TrainRVMConfig) -> FrameDescriptor:
    d = config.descriptor
    return FrameDescriptor(
        kind=d.kind,
        n_fc=d.n_fc,
        n_hog=d.n_hog,
        n_sil=d.n_sil,
        votes=d.votes,
        fc_radius=d.fc_radius,
        fc_inner=d.fc_inner,
        sc_inner=d.sc_inner,
        sc_outer=d.sc_outer,
        hog_mode=d.hog_mode,
        sil_box=d.sil_box,
        box_weight=d.box_weight,
        fc_place=d.fc_place,
        hog_place=d.hog_place,
        fc_class=d.fc_class,
        norm=d.norm,
        codebook_rows=d.codebook_rows,
        codebook_frames=d.codebook_frames,
        kmeans_iter=d.kmeans_iter,
        random_state=config.seed,
    )


def output_scale(config: TrainRVMConfig, n_outputs: int) -> np.ndarray | None:
    """`fit`'s y_scale for pose vectors: 0 (the output's spread) for the root's image position
    and depth, 1 for the (sin, cos) values (angle errors count alike); None for "all"."""
    if config.regressor.output_scale == "all":
        return None
    scale = np.ones(n_outputs)
    scale[:3] = 0.0
    return scale


def make_regressor(config: TrainRVMConfig) -> RVMRegressor:
    r = config.regressor
    return RVMRegressor(
        n_basis=r.n_basis,
        kernel=r.kernel,
        width=r.width if r.width > 0 else None,
        width_scale=r.width_scale,
        bias=r.bias,
        max_iter=r.max_iter,
        tol=r.tol,
        refresh_every=r.refresh_every,
        kmeans_iter=r.kmeans_iter,
        part_scale=r.part_scale,
        part_kernel=r.part_kernel,
        random_state=config.seed,
    )
