"""The likelihood lookup tables of paper 3.1.1 (eqs. 2-6), learned from masked frames.

Per image scale the model holds, as negative log likelihoods (nats):
  C[a, colour]            colour (hue x saturation) given the label a (0 background, 1 person)
  N[a_p, a_q, diff]       hue and saturation difference of 3x3 neighbours given their labels
  G[a, gradient]          (|horizontal|, |vertical|) gradient given the label
  M[a_t, a_t-1, motion]   (gradient magnitude, temporal change) given the label change
  T[a_t, a_t-1, a_t-2]    the label given the two previous ones (second-order Markov chain)
  prior[a]                the label's share, for frames before T has its history
Counts are smoothed (Gaussian over bins, then a pseudo-count), so no bin is infinite.
Beyond the paper, the coarse scales also keep the room's background image (per pixel the
median colour where the masks show background): with a static camera every later take in
the same room shows it again, and it tells a static background in the suit's colours and
texture (a bookshelf, a board) from the person, which the tables cannot.
"""

import warnings
from collections.abc import Iterable

import cv2
import numpy as np

from mirrorfit.segment.config import TablesConfig
from mirrorfit.segment.features import (
    DIRECTIONS,
    FrameFeatures,
    Pyramid,
    Quantiser,
    scaled_labels,
)

TABLE_NAMES = ("C", "N", "G", "M", "T", "prior")
# Coarse scales that also learn the room's background image (a static camera: the masked
# frames show every pixel the person leaves free), and how many frames it keeps per scale.
BACKGROUND_MIN_SCALE = 2
BACKGROUND_MAX_FRAMES = 32
BACKGROUND_MIN_SAMPLES = 3


class _Background:
    """The background image of one coarse scale: per pixel the median colour of the frames
    where the pixel is surely background (not within one pixel of the person), NaN where
    fewer than BACKGROUND_MIN_SAMPLES frames show it; and the residuals' robust spread."""

    def __init__(self):
        self.images: list[np.ndarray] = []

    def add(self, image: np.ndarray, labels: np.ndarray) -> None:
        near = cv2.dilate(labels, np.ones((3, 3), np.uint8)) > 0
        sample = image.astype(np.float16)  # exact for 8-bit values, half the memory
        sample[near] = np.nan
        self.images.append(sample)
        if len(self.images) > BACKGROUND_MAX_FRAMES:  # every other one: spread over the run
            self.images = self.images[::2]

    def result(self) -> tuple[np.ndarray, float]:
        stack = np.stack(self.images)
        seen = np.isfinite(stack[..., 0]).sum(axis=0)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # pixels never seen: NaN
            median = np.nanmedian(stack, axis=0)
            residual = np.abs(stack - median)
            spread = float(
                1.4826 * np.nanmedian(residual[np.isfinite(residual)].astype(np.float32))
            )
        median[seen < BACKGROUND_MIN_SAMPLES] = np.nan
        return median.astype(np.float32), spread if np.isfinite(spread) else 0.0


class NotFittedError(RuntimeError):
    """A model used before `fit`."""


def _neg_log(counts: np.ndarray, shape: tuple[int, ...], blur: float, pseudo: float, wrap: tuple):
    """-log p over the last axis of `counts` (a flattened grid of `shape` bins), smoothed."""
    lead = counts.shape[:-1]
    grid = counts.reshape(*lead, *shape).astype(np.float64)
    if blur > 0:
        from scipy.ndimage import gaussian_filter  # only training needs scipy

        sigma = (0,) * len(lead) + (blur,) * len(shape)
        mode = ("nearest",) * len(lead) + tuple("wrap" if w else "nearest" for w in wrap)
        grid = gaussian_filter(grid, sigma, mode=mode)
    grid = grid + pseudo
    axes = tuple(range(len(lead), grid.ndim))
    prob = grid / grid.sum(axis=axes, keepdims=True)
    return (-np.log(prob)).reshape(counts.shape).astype(np.float32)


class _Counts:
    """Histograms of one scale, accumulated frame by frame."""

    def __init__(self, q: Quantiser):
        self.q = q
        self.colour = np.zeros((2, q.n_colour), np.int64)
        self.gradient = np.zeros((2, q.n_gradient), np.int64)
        self.difference = np.zeros((2, 2, q.n_difference), np.int64)
        self.motion = np.zeros((2, 2, q.n_motion), np.int64)
        self.temporal = np.zeros((2, 2, 2), np.int64)
        self.labels = np.zeros(2, np.int64)

    def add(self, feats: FrameFeatures, labels, prev_gray, prev1, prev2, where=None) -> None:
        """Count one frame's pixels (only those in the bool mask `where`, when given)."""
        q = self.q
        lab = labels.astype(np.int64)

        def count(index: np.ndarray, n: int, region=None) -> np.ndarray:
            if where is not None:
                index = index[where if region is None else where[region]]
            return np.bincount(index.ravel(), minlength=n)

        self.labels += count(lab, 2)
        self.colour += count(lab * q.n_colour + feats.colour, 2 * q.n_colour).reshape(2, -1)
        self.gradient += count(lab * q.n_gradient + feats.gradient, 2 * q.n_gradient).reshape(2, -1)
        for dy, dx in DIRECTIONS:
            diff, p, qq = feats.difference_dense(dy, dx)
            pair = lab[p] * 2 + lab[qq]
            self.difference += count(pair * q.n_difference + diff, 4 * q.n_difference, p).reshape(
                2, 2, -1
            )
        if prev1 is not None:
            change = lab * 2 + prev1
            motion = feats.motion(prev_gray)
            self.motion += count(change * q.n_motion + motion, 4 * q.n_motion).reshape(2, 2, -1)
            if prev2 is not None:
                self.temporal += count(lab * 4 + prev1 * 2 + prev2, 8).reshape(2, 2, 2)

    def tables(self, config: TablesConfig) -> dict[str, np.ndarray]:
        c = config
        blur, pseudo = c.blur_bins, c.pseudo_count
        d = c.difference_bins
        temporal = self.temporal.astype(np.float64) + pseudo
        # T is p(a_t | a_t-1, a_t-2): normalised over a_t.
        t_table = -np.log(temporal / temporal.sum(axis=0, keepdims=True))
        prior = (self.labels + pseudo) / (self.labels.sum() + 2 * pseudo)
        return {
            "C": _neg_log(
                self.colour,
                (c.hue_bins, c.saturation_bins, c.value_bins),
                blur,
                pseudo,
                (True, False, False),
            ),
            "N": _neg_log(
                self.difference, (d, d, c.luma_difference_bins), blur, pseudo, (False,) * 3
            ),
            "G": _neg_log(
                self.gradient, (c.gradient_bins, c.gradient_bins), blur, pseudo, (False, False)
            ),
            "M": _neg_log(
                self.motion, (c.gradient_bins, c.change_bins), blur, pseudo, (False, False)
            ),
            "T": t_table.astype(np.float32),
            "prior": (-np.log(prior)).astype(np.float32),
        }


def boundary_band(labels: np.ndarray, radius: int) -> np.ndarray:
    """Pixels within `radius` of the boundary between the labels (bool)."""
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(labels, kernel) != cv2.erode(labels, kernel)


class SegmentationTables:
    """Learns the lookup tables from successive frames and their masks (scikit-learn style).

    `fit(frames, masks)` takes two aligned iterables: RGB frames (H, W, 3) uint8 and masks
    (H, W) (nonzero = person) or None for frames without a mask; frames are streamed. The
    temporal tables M and T learn only from runs of successive masked frames.
    """

    def __init__(
        self,
        *,
        hue_bins: int = 32,
        saturation_bins: int = 32,
        value_bins: int = 8,
        gradient_bins: int = 16,
        change_bins: int = 8,
        difference_bins: int = 12,
        luma_difference_bins: int = 6,
        pseudo_count: float = 1.0,
        blur_bins: float = 0.75,
        scales: tuple[int, ...] = (1, 2, 4, 8),
        fine_band_px: int = 8,
    ):
        self.hue_bins = hue_bins
        self.saturation_bins = saturation_bins
        self.value_bins = value_bins
        self.gradient_bins = gradient_bins
        self.change_bins = change_bins
        self.difference_bins = difference_bins
        self.luma_difference_bins = luma_difference_bins
        self.pseudo_count = pseudo_count
        self.blur_bins = blur_bins
        self.scales = scales
        self.fine_band_px = fine_band_px

    @classmethod
    def from_config(cls, config: TablesConfig) -> "SegmentationTables":
        return cls(**{k: getattr(config, k) for k in TablesConfig.__dataclass_fields__})

    def config(self) -> TablesConfig:
        return TablesConfig(**{k: getattr(self, k) for k in TablesConfig.__dataclass_fields__})

    def fit(
        self, frames: Iterable[np.ndarray], masks: Iterable[np.ndarray | None]
    ) -> "SegmentationTables":
        config = self.config()
        config.validate()
        quantiser = Quantiser(config)
        counts = {s: _Counts(quantiser) for s in config.scales}
        history = {s: [] for s in config.scales}  # [(gray, labels)] of the previous frames
        backgrounds = {s: _Background() for s in config.scales if s >= BACKGROUND_MIN_SCALE}
        frame_size = None
        n_masked = 0
        for frame, mask in zip(frames, masks, strict=True):
            if frame_size is None:
                frame_size = (frame.shape[1], frame.shape[0])
            if mask is None:
                history = {s: [] for s in config.scales}
                continue
            n_masked += 1
            labels_full = (np.asarray(mask) > 0).astype(np.uint8)
            pyramid = Pyramid(frame, config.scales)  # the images `segment` sees
            for s in config.scales:
                feats = FrameFeatures(pyramid.rgb[s], quantiser, pyramid.gray[s])
                labels = scaled_labels(labels_full, s)
                past = history[s]
                prev_gray, prev1 = (past[-1][0], past[-1][1]) if past else (None, None)
                prev2 = past[-2][1] if len(past) > 1 else None
                where = None
                if s == 1 and config.fine_band_px > 0 and len(config.scales) > 1:
                    where = boundary_band(labels, config.fine_band_px)
                counts[s].add(feats, labels, prev_gray, prev1, prev2, where)
                if s in backgrounds:
                    backgrounds[s].add(pyramid.rgb[s], labels)
                history[s] = [*past[-1:], (feats.gray, labels)]
        if n_masked == 0:
            raise ValueError("no masked frame to learn from")
        self.tables_ = {s: counts[s].tables(config) for s in config.scales}
        self.counts_ = {s: int(counts[s].labels.sum()) for s in config.scales}
        self.temporal_samples_ = int(counts[1].temporal.sum())
        self.backgrounds_ = {s: b.result() for s, b in backgrounds.items()}
        self.frame_size_ = frame_size
        self.n_frames_ = n_masked
        return self

    def check_fitted(self) -> None:
        if not hasattr(self, "tables_"):
            raise NotFittedError("SegmentationTables is not fitted; call fit first")
