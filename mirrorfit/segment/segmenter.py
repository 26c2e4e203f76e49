"""Per-frame segmentation: a coarse graph cut, then a full-resolution cut in a narrow band.

The coarse solve labels every pixel of the frame at 1/coarse_factor with that scale's
tables; its largest component, scaled up, fixes every full-resolution pixel except a band
around its boundary, which a second cut relabels with the full-resolution tables. Only the
band's bounding box is ever looked at in full resolution. History (the two previous masks,
the previous frame) is the segmenter's own output.
"""

import time

import cv2
import numpy as np

from mirrorfit.segment.config import SegmentConfig, TablesConfig
from mirrorfit.segment.energy import LevelTables, solve, unary
from mirrorfit.segment.features import FrameFeatures, Quantiser, scaled, scaled_labels
from mirrorfit.segment.postprocess import fill_holes, largest_component


class _Level:
    """One scale's tables and the history it needs."""

    def __init__(self, tables: dict, config: SegmentConfig, quantiser: Quantiser, scale: int):
        self.lt = LevelTables.build(tables, config)
        self.q = quantiser
        self.scale = scale


class Segmenter:
    """Segments successive frames of one clip; call it once per frame, in order."""

    def __init__(
        self,
        tables: dict[int, dict[str, np.ndarray]],
        tables_config: TablesConfig,
        config: SegmentConfig,
    ):
        config.validate()
        self.config = config
        quantiser = Quantiser(tables_config)
        factor = config.coarse_factor
        if factor not in tables:
            raise ValueError(f"the model has no tables at scale 1/{factor}")
        self.fine = _Level(tables[1], config, quantiser, 1)
        self.coarse = _Level(tables[factor], config, quantiser, factor) if factor > 1 else None
        self.history: list[tuple[np.ndarray, np.ndarray]] = []  # (frame, mask 0/1), newest last
        self.seconds = {"coarse": 0.0, "fine": 0.0, "post": 0.0}
        self.parts = {1: {}, factor: {}}  # per scale: CPU seconds of graph building, maxflow

    def reset(self) -> None:
        self.history = []

    def _histories(self, scale: int, box: tuple[slice, slice] | None):
        """(previous gray, labels t-1, labels t-2) at `scale`, cut to `box` (full scale only)."""
        past = self.history
        if not past:
            return None, None, None

        def cut(a):
            return a if box is None else a[box]

        prev_frame, prev1 = past[-1]
        prev_gray = cv2.cvtColor(cut(scaled(prev_frame, scale)), cv2.COLOR_RGB2GRAY)
        prev1 = cut(scaled_labels(prev1, scale))
        prev2 = cut(scaled_labels(past[-2][1], scale)) if len(past) > 1 else None
        return prev_gray, prev1, prev2

    def _level_solve(self, level, feats, nodes, fixed, prev_gray, prev1, prev2):
        pix = np.flatnonzero(nodes)
        motion = feats.motion(prev_gray) if prev_gray is not None and level.lt.use["M"] else None
        cost = unary(level.lt, feats, pix, motion, prev1, prev2)
        return solve(
            level.lt, feats, nodes, fixed, cost, self.config.connectivity, self.parts[level.scale]
        )

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """The person mask (H, W) uint8, 0/1, of the next frame."""
        h, w = frame.shape[:2]
        cfg = self.config
        t0 = time.thread_time()
        if self.coarse is None:
            feats = FrameFeatures(frame, self.fine.q)
            nodes = np.ones((h, w), bool)
            fixed = np.zeros((h, w), np.uint8)
            labels = self._level_solve(self.fine, feats, nodes, fixed, *self._histories(1, None))
            t1 = t2 = time.thread_time()
            if cfg.largest_component:
                labels = largest_component(labels)
            mask = fill_holes(labels, int(cfg.fill_holes_max_area * h * w))
        else:
            f = self.coarse.scale
            small = scaled(frame, f)
            feats = FrameFeatures(small, self.coarse.q)
            nodes = np.ones(small.shape[:2], bool)
            fixed = np.zeros(small.shape[:2], np.uint8)
            coarse = self._level_solve(self.coarse, feats, nodes, fixed, *self._histories(f, None))
            if cfg.largest_component:
                coarse = largest_component(coarse)
            t1 = time.thread_time()
            mask = np.zeros((h, w), np.uint8)
            if coarse.any():
                mask = self._refine(frame, coarse, mask)
            t2 = time.thread_time()
        self.seconds["coarse"] += t1 - t0
        self.seconds["fine"] += t2 - t1
        self.history = [*self.history[-1:], (frame, mask)]
        self.seconds["post"] += time.thread_time() - t2
        return mask

    def _refine(self, frame: np.ndarray, coarse: np.ndarray, mask: np.ndarray) -> np.ndarray:
        cfg = self.config
        f = self.coarse.scale
        h, w = mask.shape
        r = cfg.band_px
        ys, xs = np.nonzero(coarse)
        pad = r + 2
        y0, y1 = max(0, ys.min() * f - pad), min(h, (ys.max() + 1) * f + pad)
        x0, x1 = max(0, xs.min() * f - pad), min(w, (xs.max() + 1) * f + pad)
        box = (slice(y0, y1), slice(x0, x1))
        # The coarse labels at full resolution, inside the box.
        up = np.repeat(np.repeat(coarse, f, axis=0), f, axis=1)
        big = np.zeros((h, w), np.uint8)
        big[: up.shape[0], : up.shape[1]] = up[:h, :w]
        fixed = np.ascontiguousarray(big[box])
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
        nodes = cv2.dilate(fixed, kernel) != cv2.erode(fixed, kernel)
        feats = FrameFeatures(np.ascontiguousarray(frame[box]), self.fine.q)
        labels = self._level_solve(self.fine, feats, nodes, fixed, *self._histories(1, box))
        if cfg.largest_component:
            labels = largest_component(labels)
        labels = fill_holes(labels, int(cfg.fill_holes_max_area * h * w))
        mask[box] = labels
        return mask
