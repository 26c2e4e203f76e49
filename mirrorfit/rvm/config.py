"""`train-rvm`'s settings; defaults equal to configs/rvm.toml (a test keeps them so).

A `--config` file holds a `[train_rvm]` table with `[train_rvm.descriptor]`,
`[train_rvm.regressor]` and `[train_rvm.skin]`; command-line options override it.
"""

from dataclasses import dataclass, field

from mirrorfit.errors import ConfigError
from mirrorfit.rvm.descriptors import HOG_MODES, KINDS, NORMS
from mirrorfit.rvm.regressor import KERNELS, PART_SCALES

OUTPUT_SCALES = ("root", "all")


@dataclass
class DescriptorConfig:
    """FrameDescriptor's settings (paper 3.1.2-3.1.4)."""

    kind: str = "fc+hog"  # fc+hog | fc | hog | silhouette
    n_fc: int = 200  # FC codebook centres
    n_hog: int = 100  # HOG codebook centres
    n_sil: int = 100  # shape-context codebook centres (silhouette baseline)
    votes: int = 5  # nearest centres each histogram votes into
    fc_radius: float = 0.3  # FC neighbourhood radius R, as a fraction of the box height
    fc_inner: float = 0.08  # innermost log-radius edge, fraction of R
    sc_inner: float = 0.125  # shape context radial range, in mean contour point distances
    sc_outer: float = 2.0
    hog_mode: str = "block"  # block: each block's 36 bins vote | frame: the whole 16x16x36 grid
    sil_box: bool = True  # the silhouette baseline also gets the 4 box values
    box_weight: float = 1.0  # scale of the box values against the unit-length histograms
    fc_place: float = 0.3  # weight of each marker's place in the box ((x, y) - box corner) /
    # box height, appended to its FC histogram before quantising; 0: a bag of words (older)
    hog_place: float = 0.4  # the same for each HOG block's centre (hog_mode block)
    fc_class: float = 0.3  # weight of the marker's own colour (one-hot) appended to its FC
    # histogram before quantising (the histogram holds only its neighbours' colours); 0: none
    norm: str = "l2"  # codebook votes: l2 (divided by their length) | hellinger (sqrt shares)
    codebook_rows: int = 60000  # histograms at most (drawn at random) per codebook's k-means
    codebook_frames: int = 10000  # frames at most those are drawn from
    kmeans_iter: int = 30  # Lloyd iterations of the codebooks

    def validate(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"descriptor.kind: {self.kind!r} is not one of {', '.join(KINDS)}")
        if self.hog_mode not in HOG_MODES:
            raise ConfigError(f"descriptor.hog_mode: {self.hog_mode!r} is not frame or block")
        if self.norm not in NORMS:
            raise ConfigError(f"descriptor.norm: {self.norm!r} is not l2 or hellinger")
        if self.fc_place < 0 or self.hog_place < 0 or self.fc_class < 0:
            raise ConfigError("descriptor: fc_place, hog_place and fc_class must be >= 0")
        if min(self.n_fc, self.n_hog, self.n_sil, self.votes, self.kmeans_iter) < 1:
            raise ConfigError("descriptor: codebook sizes, votes and kmeans_iter must be >= 1")
        if not (self.fc_radius > 0 and 0 < self.fc_inner < 1):
            raise ConfigError("descriptor: need fc_radius > 0 and 0 < fc_inner < 1")
        if not 0 < self.sc_inner < self.sc_outer:
            raise ConfigError("descriptor: need 0 < sc_inner < sc_outer")
        if self.box_weight < 0 or self.codebook_rows < 1 or self.codebook_frames < 1:
            raise ConfigError("descriptor: box_weight >= 0, codebook_rows and _frames >= 1")


@dataclass
class RegressorConfig:
    """RVMRegressor's settings (paper 3.2)."""

    n_basis: int = 1000  # S: candidate basis functions (paper: 512, 768, 1024, 1500)
    kernel: str = "gaussian"  # gaussian exp(-d^2 / (2 w^2)) | linear (the distance d)
    width: float = 0.0  # kernel width w; 0: width_scale x the median basis distance
    width_scale: float = 0.7  # validation (train split, styles old+sad held out, S = 1500,
    # part_scale median): fc+hog 6.44 deg / 59.5 mm at 0.7 against 6.58 / 62.8 at 1.0
    bias: bool = True  # a constant basis function besides the kernels
    max_iter: int = 5000  # sparse Bayesian updates at most
    tol: float = 1e-7  # stop below this log-likelihood gain per output and frame
    refresh_every: int = 25  # noise re-estimated, posterior recomputed every so many updates
    kmeans_iter: int = 15  # Lloyd iterations of the basis selection
    part_scale: str = "median"  # median: each descriptor part (FC, HOG, box; shape contexts,
    # box) divided by its own median distance before the kernel | none: the parts as they are
    part_kernel: str = "product"  # product: one Gaussian of the whole descriptor per basis
    # frame (a product over its parts) | parts: and one Gaussian per part alone, all candidates
    output_scale: str = "root"  # root: (sin, cos) values as they are, the root's position and
    # depth divided by their spread, all sharing one noise level | all: every output by its spread

    def validate(self) -> None:
        if self.output_scale not in OUTPUT_SCALES:
            raise ConfigError(f"regressor.output_scale: {self.output_scale!r} is not root or all")
        if self.kernel not in KERNELS:
            raise ConfigError(f"regressor.kernel: {self.kernel!r} is not gaussian or linear")
        if self.part_scale not in PART_SCALES:
            raise ConfigError(f"regressor.part_scale: {self.part_scale!r} is not none or median")
        if self.part_kernel not in ("product", "parts"):
            raise ConfigError(f"regressor.part_kernel: {self.part_kernel!r} is not product/parts")
        if self.n_basis < 1 or self.max_iter < 1 or self.refresh_every < 1:
            raise ConfigError("regressor: n_basis, max_iter and refresh_every must be >= 1")
        if self.width < 0 or self.width_scale <= 0 or self.tol < 0:
            raise ConfigError("regressor: width >= 0, width_scale > 0 and tol >= 0")
        if self.kmeans_iter < 1:
            raise ConfigError("regressor.kmeans_iter must be >= 1")


@dataclass
class SkinTrainConfig:
    """The skin classifier trained when --video and --skin-masks are given."""

    bins: int = 32  # RGB histogram bins per channel (a divisor of 256)
    frame_step: int = 5  # every so many frames are sampled
    pixels_per_frame: int = 4000  # pixels drawn per sampled frame, half of them skin

    def validate(self) -> None:
        if not (2 <= self.bins <= 256 and 256 % self.bins == 0):
            raise ConfigError("skin.bins must divide 256 and be within 2..256")
        if self.frame_step < 1 or self.pixels_per_frame < 2:
            raise ConfigError("skin: frame_step >= 1 and pixels_per_frame >= 2")


@dataclass
class TrainRVMConfig:
    seed: int = 0  # k-means seeding and every sample drawn
    pose_root: str = ""  # joint whose image position and depth the vector holds; "": automatic
    camera_relative: bool = True  # the top joint's rotation is taken relative to the camera
    descriptor: DescriptorConfig = field(default_factory=DescriptorConfig)
    regressor: RegressorConfig = field(default_factory=RegressorConfig)
    skin: SkinTrainConfig = field(default_factory=SkinTrainConfig)

    def validate(self) -> None:
        for table in (self.descriptor, self.regressor, self.skin):
            table.validate()
