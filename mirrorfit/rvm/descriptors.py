"""Frame descriptors from raw features (paper 3.1.2-3.1.4; Agarwal & Triggs 2004).

- FC: each marker's 180-bin feature context, vector-quantised into a codebook of n_fc
  k-means centres; each marker votes into its `votes` nearest centres.
- HOG: the 16 x 16 x 36 block histograms, quantised into n_hog centres (`hog_mode`
  "block", the default: each block's 36 bins vote, a bag of blocks; "frame": the whole
  9216-value grid of a frame is one vector, which keeps the block layout but leaves a frame
  only its `votes` nearest of n_hog frame prototypes). Measured on train-split clips
  (benchmarks/tune_rvm.py, 5626 training frames, 2029 validation frames of two held-out
  styles, S = 1000), blocks regressed better: HOG alone 7.13 against 7.34 degrees mean
  angle error, fc+hog 6.52 against 6.87 (mean training pose: 7.75), and describe 4x faster.
- Spatial words (fc_place, hog_place > 0): each marker's place in the box, ((x, y) - box
  corner) / box height, and each HOG block's centre (the same units), times the weight, are
  appended to its histogram before k-means and voting, so a word is "this pattern at this
  place in the body", not a bag of words without layout; 0 gives the bag. Measured as above
  (features_cur.npz, S = 1000, kernel width 1 x median): fc+hog 6.63 deg (bag) against
  6.51 (fc_place 0.3; 0.15 and 0.6: 6.52) and 6.57 (fc_place 0.3, hog_place 0.4); HOG
  alone 7.16 (bag), 7.06 / 7.07 / 7.03 (hog_place 0.2 / 0.4 / 1.0); with width_scale 0.7,
  fc+hog 6.45 (fc_place 0.3) and 6.40 (and hog_place 0.4). Silhouette: 6.72.
- Own colour (fc_class > 0): the FC histogram counts only the neighbours' colours, so a
  cyan and a red marker with the same neighbours made the same word; the marker's own class,
  one-hot times fc_class, is appended too. Measured (train split, styles old+sad held out,
  S = 1500, width_scale 0.7, part_scale none): fc+hog 6.34 deg / 61.3 mm at fc_class 0.3
  against 6.54 / 61.3 without.
- Box: the silhouette's centre relative to the frame and its width and height relative
  to the frame height (4 values).
- Silhouette: shape contexts of the contour samples, quantised into n_sil centres.

Soft votes: a row's weight for its k-th nearest centre is exp(-(d_k^2 - d_1^2) / (2 s^2)),
s^2 the codebook's mean squared quantisation error on its training rows, and the row's
weights sum to 1. Unlike votes by rank, these change continuously as a histogram moves
between centres, so nearby poses get nearby descriptors (what a kernel regressor needs).
Each part is L2-normalised (norm "l2"), or "hellinger": the square roots of the votes'
shares (measured: 6.62 deg at fc_place 0.3, hog_place 1.0, against l2's 6.51 / 6.57 at
fc_place 0.3 and hog_place 0 / 0.4; not the default). All coordinates are divided by the
box (or the contour's mean point distance), so the descriptor does not depend on the
frame's size.
"""

import json

import numpy as np

from mirrorfit.io.features import FeatureSet
from mirrorfit.progress import Progress, no_progress
from mirrorfit.rvm.histograms import feature_context, shape_context
from mirrorfit.rvm.kmeans import KMeans, nearest
from mirrorfit.skeleton.pose_vector import NotFittedError

KINDS = ("fc+hog", "fc", "hog", "silhouette")
HOG_MODES = ("frame", "block")
NORMS = ("l2", "hellinger")
CHUNK_FRAMES = 256  # frames described at a time: memory flat in clip length


class Codebook:
    """k-means centres with soft voting (fitted state: centers_, sigma2_)."""

    def __init__(self, *, n_centres: int, votes: int, kmeans_iter: int, random_state: int):
        self.n_centres = n_centres
        self.votes = votes
        self.kmeans_iter = kmeans_iter
        self.random_state = random_state

    def fit(self, rows: np.ndarray) -> "Codebook":
        rows = rows[np.any(rows != 0, axis=1)]
        if len(rows) == 0:
            raise ValueError("no non-empty histograms to learn a codebook from")
        km = KMeans(
            n_clusters=self.n_centres,
            max_iter=self.kmeans_iter,
            max_samples=None,
            random_state=self.random_state,
        ).fit(rows)
        centres = km.cluster_centers_
        if len(centres) < self.n_centres:  # fewer rows than centres: repeat, votes split
            centres = centres[np.arange(self.n_centres) % len(centres)]
        self.centers_ = centres
        self.sigma2_ = max(km.inertia_ / len(rows), 1e-12)
        return self

    def vote(
        self, rows: np.ndarray, owner: np.ndarray, n_frames: int, norm: str = "l2"
    ) -> np.ndarray:
        """(n_frames, n_centres) soft-vote histograms, unit length: "l2" the votes divided
        by their length, "hellinger" the square roots of the votes' shares; all-zero rows
        and frames without rows vote nothing."""
        out = np.zeros((n_frames, self.n_centres))
        live = np.any(rows != 0, axis=1)
        if np.any(live):
            index, d2 = nearest(rows[live], self.centers_, self.votes)
            d2 = d2.astype(np.float64)
            weights = np.exp(-(d2 - d2[:, :1]) / (2.0 * self.sigma2_))
            weights /= weights.sum(axis=1, keepdims=True)
            flat = owner[live][:, None] * self.n_centres + index
            out = np.bincount(
                flat.ravel(), weights.ravel(), minlength=n_frames * self.n_centres
            ).reshape(n_frames, self.n_centres)
        if norm == "hellinger":
            out = np.sqrt(out)  # then unit length is sqrt of shares summing to 1
        return _l2_rows(out)

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}centers": self.centers_, f"{prefix}sigma2": np.array(self.sigma2_)}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str, votes: int) -> "Codebook":
        centres = np.asarray(arrays[f"{prefix}centers"], dtype=np.float64)
        book = cls(n_centres=len(centres), votes=votes, kmeans_iter=0, random_state=0)
        book.centers_ = centres
        book.sigma2_ = float(arrays[f"{prefix}sigma2"])
        return book


def _with_place(rows: np.ndarray, place: np.ndarray, weight: float) -> np.ndarray:
    """Rows with their item's place in the box appended (x 'weight'), so that a word is a
    pattern at a place; items with an empty histogram stay all-zero (they vote nothing)."""
    live = np.any(rows != 0, axis=1)
    place = np.where(live[:, None], weight * place, 0.0).astype(rows.dtype)
    return np.concatenate([rows, place], axis=1)


def _l2_rows(x: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, norm, out=np.zeros_like(x), where=norm > 0)


class FrameDescriptor:
    """Descriptors of frames from their raw features (scikit-learn style).

    kind: fc+hog (FC 200 + HOG 100 + box 4 = 304), fc (FC + box), hog (HOG + box) or
    silhouette (shape-context codebook + box, when sil_box); n_fc, n_hog, n_sil: codebook
    sizes; votes: nearest centres each histogram votes into; fc_radius: R, the feature
    context's radius, as a fraction of the silhouette box's height; fc_inner: the innermost
    log-radius bin edge as a fraction of R (nearer neighbours count in the first bin);
    sc_inner, sc_outer: the shape context's radial range in mean point distances;
    hog_mode: "frame" or "block" (see the module doc); fc_place, hog_place, fc_class: the
    weights of each marker's place, each HOG block's place and each marker's own colour
    appended to their histograms (see the module doc); box_weight: scale of the 4 box values
    against the unit-length histogram parts; codebook_rows: histograms (markers, blocks,
    contour points; or frames for hog_mode "frame") at most that a codebook is learnt from,
    drawn at random; codebook_frames: frames at most they are drawn from (bounds the memory
    of the whole-frame HOG codebook: 9216 values a frame); kmeans_iter: Lloyd iterations;
    random_state: seed.

    After `fit`: codebooks_ (dict part -> Codebook), n_features_.
    """

    def __init__(
        self,
        *,
        kind: str = "fc+hog",
        n_fc: int = 200,
        n_hog: int = 100,
        n_sil: int = 100,
        votes: int = 5,
        fc_radius: float = 0.3,
        fc_inner: float = 0.08,
        sc_inner: float = 0.125,
        sc_outer: float = 2.0,
        hog_mode: str = "block",
        sil_box: bool = True,
        box_weight: float = 1.0,
        fc_place: float = 0.3,
        hog_place: float = 0.4,
        fc_class: float = 0.3,
        norm: str = "l2",
        codebook_rows: int = 60_000,
        codebook_frames: int = 10_000,
        kmeans_iter: int = 30,
        random_state: int = 0,
    ):
        self.kind = kind
        self.n_fc = n_fc
        self.n_hog = n_hog
        self.n_sil = n_sil
        self.votes = votes
        self.fc_radius = fc_radius
        self.fc_inner = fc_inner
        self.sc_inner = sc_inner
        self.sc_outer = sc_outer
        self.hog_mode = hog_mode
        self.sil_box = sil_box
        self.box_weight = box_weight
        self.fc_place = fc_place
        self.hog_place = hog_place
        self.fc_class = fc_class
        self.norm = norm
        self.codebook_rows = codebook_rows
        self.codebook_frames = codebook_frames
        self.kmeans_iter = kmeans_iter
        self.random_state = random_state

    PARAMS = (
        "kind", "n_fc", "n_hog", "n_sil", "votes", "fc_radius", "fc_inner", "sc_inner",
        "sc_outer", "hog_mode", "sil_box", "box_weight", "fc_place", "hog_place", "fc_class",
        "norm", "codebook_rows", "codebook_frames",
        "kmeans_iter", "random_state",
    )  # fmt: skip

    def get_params(self) -> dict:
        return {k: getattr(self, k) for k in self.PARAMS}

    @property
    def parts(self) -> tuple[str, ...]:
        return {
            "fc+hog": ("fc", "hog"),
            "fc": ("fc",),
            "hog": ("hog",),
            "silhouette": ("sil",),
        }[self.kind]

    @property
    def part_sizes(self) -> list[int]:
        """Column counts of the descriptor's parts, in order (e.g. FC 200, HOG 100, box 4)."""
        self._check_fitted()
        sizes = [len(self.codebooks_[p].centers_) for p in self.parts]
        return sizes + [4] * self.uses_box

    @property
    def uses_box(self) -> bool:
        return self.kind != "silhouette" or self.sil_box

    def _validate(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(
                f"descriptor kind must be one of {', '.join(KINDS)}, not {self.kind!r}"
            )
        if self.hog_mode not in HOG_MODES:
            raise ValueError(f"hog_mode must be frame or block, not {self.hog_mode!r}")
        if self.norm not in NORMS:
            raise ValueError(f"norm must be l2 or hellinger, not {self.norm!r}")
        if self.fc_place < 0 or self.hog_place < 0 or self.fc_class < 0:
            raise ValueError("fc_place, hog_place and fc_class must be >= 0")
        if min(self.n_fc, self.n_hog, self.n_sil, self.votes) < 1:
            raise ValueError("codebook sizes and votes must be at least 1")
        if not (0 < self.fc_inner < 1 and self.fc_radius > 0 and 0 < self.sc_inner < self.sc_outer):
            raise ValueError("need fc_radius > 0, 0 < fc_inner < 1 and 0 < sc_inner < sc_outer")

    # --- per-part raw histograms of some frames -------------------------------

    def _fc_rows(self, features: FeatureSet, frames: np.ndarray):
        radius = self.fc_radius * features.box[frames, 3].astype(np.float64)
        radius = np.where(radius > 0, radius, 1.0)
        rows, owner = feature_context(
            features.marker_xy,
            features.marker_class,
            features.marker_offsets,
            frames,
            radius,
            self.fc_inner,
        )
        if self.fc_place <= 0 and self.fc_class <= 0:
            return rows, owner
        offsets = features.marker_offsets
        index = np.concatenate([np.arange(offsets[f], offsets[f + 1]) for f in frames] + [[]])
        index = index.astype(np.int64)
        if self.fc_class > 0:  # the marker's own colour, one-hot, beside its neighbours'
            own = np.clip(features.marker_class[index].astype(np.int64), 0, 2)
            rows = _with_place(rows, np.eye(3)[own], self.fc_class)
        if self.fc_place <= 0:
            return rows, owner
        box = features.box[frames].astype(np.float64)[owner]
        height = np.where(box[:, 3] > 0, box[:, 3], 1.0)
        xy = features.marker_xy[index].astype(np.float64)
        place = (xy - box[:, :2]) / height[:, None]
        return _with_place(rows, place, self.fc_place), owner

    def _sil_rows(self, features: FeatureSet, frames: np.ndarray):
        return shape_context(
            features.contour_xy, features.contour_offsets, frames, self.sc_inner, self.sc_outer
        )

    def _hog_rows(self, features: FeatureSet, frames: np.ndarray):
        hog = features.hog[frames].astype(np.float64)
        if self.hog_mode == "frame":
            rows = _l2_rows(hog.reshape(len(frames), -1)).astype(np.float32)
            return rows, np.arange(len(frames))
        blocks = hog.reshape(-1, hog.shape[-1])
        owner = np.repeat(np.arange(len(frames)), hog.shape[1] * hog.shape[2])
        if self.hog_place <= 0:
            return blocks, owner
        n_rows, n_cols = hog.shape[1:3]
        row, col = np.meshgrid(np.arange(n_rows), np.arange(n_cols), indexing="ij")
        # The grid spans the box; a block's centre as (x, y) fractions of the box's height.
        aspect = features.box[frames, 2].astype(np.float64) / np.maximum(
            features.box[frames, 3].astype(np.float64), 1e-9
        )
        x = (col.ravel() + 0.5) / n_cols * aspect[:, None]
        y = np.broadcast_to((row.ravel() + 0.5) / n_rows, x.shape)
        place = np.stack([x.ravel(), y.ravel()], axis=1)
        return _with_place(blocks, place, self.hog_place), owner

    def _rows(self, part: str, features: FeatureSet, frames: np.ndarray):
        return {"fc": self._fc_rows, "hog": self._hog_rows, "sil": self._sil_rows}[part](
            features, frames
        )

    # --- fitting and describing -----------------------------------------------

    def fit(self, features: FeatureSet) -> "FrameDescriptor":
        self._validate()
        frames = np.flatnonzero(features.has_person)
        if len(frames) == 0:
            raise ValueError("no frame with a person to learn the descriptor's codebooks from")
        sizes = {"fc": self.n_fc, "hog": self.n_hog, "sil": self.n_sil}
        self.codebooks_ = {}
        for part in self.parts:
            # Each part draws from its own stream: its codebook is the same whatever the kind.
            rng = np.random.default_rng([self.random_state, list(sizes).index(part)])
            # Enough frames for codebook_rows rows, then the rows themselves sampled.
            per_frame = self._rows_per_frame(part, features, frames)
            n_frames = int(min(len(frames), np.ceil(2 * self.codebook_rows / max(per_frame, 1))))
            n_frames = min(n_frames, self.codebook_frames)
            chosen = np.sort(rng.choice(frames, n_frames, replace=False))
            rows = np.concatenate(
                [
                    self._rows(part, features, chosen[s : s + CHUNK_FRAMES])[0]
                    for s in range(0, len(chosen), CHUNK_FRAMES)
                ]
            )
            rows = rows[np.any(rows != 0, axis=1)]
            if len(rows) > self.codebook_rows:
                rows = rows[np.sort(rng.choice(len(rows), self.codebook_rows, replace=False))]
            if len(rows) == 0:
                what = {"fc": "markers", "hog": "gradients", "sil": "contour points"}[part]
                raise ValueError(f"the training frames have no {what} to learn a codebook from")
            self.codebooks_[part] = Codebook(
                n_centres=sizes[part],
                votes=self.votes,
                kmeans_iter=self.kmeans_iter,
                random_state=self.random_state,
            ).fit(rows)
        self.n_features_ = sum(sizes[p] for p in self.parts) + 4 * self.uses_box
        return self

    def _rows_per_frame(self, part: str, features: FeatureSet, frames: np.ndarray) -> float:
        if part == "fc":
            return float(np.mean(np.diff(features.marker_offsets)[frames]))
        if part == "sil":
            return float(np.mean(np.diff(features.contour_offsets)[frames]))
        return 1.0 if self.hog_mode == "frame" else float(np.prod(features.hog.shape[1:3]))

    def _check_fitted(self) -> None:
        if not hasattr(self, "codebooks_"):
            raise NotFittedError("this FrameDescriptor is not fitted yet: call fit(features)")

    def transform(self, features: FeatureSet, progress: Progress = no_progress) -> np.ndarray:
        """(F, n_features_) descriptors; rows of frames without a person are zeros."""
        self._check_fitted()
        out = np.zeros((features.n_frames, self.n_features_))
        frames = np.flatnonzero(features.has_person)
        for s in range(0, len(frames), CHUNK_FRAMES):
            chunk = frames[s : s + CHUNK_FRAMES]
            out[chunk] = self._describe(features, chunk)
            progress(s + len(chunk), len(frames), "describing")
        return out

    def _describe(self, features: FeatureSet, frames: np.ndarray) -> np.ndarray:
        parts = []
        for part in self.parts:
            rows, owner = self._rows(part, features, frames)
            parts.append(self.codebooks_[part].vote(rows, owner, len(frames), self.norm))
        if self.uses_box:
            parts.append(self.box_weight * box_values(features.box[frames], features.frame_size))
        return np.concatenate(parts, axis=1)

    def fit_transform(self, features: FeatureSet) -> np.ndarray:
        return self.fit(features).transform(features)

    # --- persistence -------------------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        self._check_fitted()
        arrays = {"params": np.array(json.dumps(self.get_params(), sort_keys=True))}
        for part, book in self.codebooks_.items():
            arrays.update(book.to_arrays(f"{part}_"))
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "FrameDescriptor":
        params = json.loads(str(arrays["params"]))
        # Models saved before spatial words and norms were bags of words with l2 votes.
        params = {"fc_place": 0.0, "hog_place": 0.0, "fc_class": 0.0, "norm": "l2", **params}
        descriptor = cls(**params)
        descriptor._validate()
        descriptor.codebooks_ = {
            part: Codebook.from_arrays(arrays, f"{part}_", descriptor.votes)
            for part in descriptor.parts
        }
        sizes = {p: len(b.centers_) for p, b in descriptor.codebooks_.items()}
        descriptor.n_features_ = sum(sizes.values()) + 4 * descriptor.uses_box
        return descriptor


def box_values(boxes: np.ndarray, frame_size: tuple[int, int]) -> np.ndarray:
    """(F, 4): box centre x / frame width, centre y / frame height, box width and height /
    frame height (so the box's aspect is kept whatever the frame's)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    width, height = float(frame_size[0]), float(frame_size[1])
    return np.stack(
        [
            (boxes[:, 0] + 0.5 * boxes[:, 2]) / width,
            (boxes[:, 1] + 0.5 * boxes[:, 3]) / height,
            boxes[:, 2] / height,
            boxes[:, 3] / height,
        ],
        axis=1,
    )
