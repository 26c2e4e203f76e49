"""Per-frame segmentation: a coarse graph cut, then cuts in narrow bands at finer scales.

The first scale labels every pixel of the frame at 1/scales[0] with that scale's tables;
its largest component, scaled up, fixes every pixel of the next scale except a band around
its boundary, which a cut at that scale relabels with that scale's tables, and so on down to
full resolution. Finer scales only ever look at the band's bounding box. History (the two
previous masks, the previous frame) is the segmenter's own output.
"""

import time
from collections.abc import Callable
from functools import partial

import cv2
import maxflow
import numpy as np

from mirrorfit.segment.config import SegmentConfig, TablesConfig
from mirrorfit.segment.energy import LevelTables, solve, unary
from mirrorfit.segment.features import FrameFeatures, Pyramid, Quantiser, scaled_labels
from mirrorfit.segment.postprocess import clean, cut_thin_parts, largest_component, snap_edges

# The room's image matches a frame after a global gain within 1 / MAX_GAIN..MAX_GAIN (the
# light's flicker); farther, the frame is not of this room.
MAX_GAIN = 1.25
THIN_PART_ROWS = 1080  # the frame height thin_part_px is given for


def _full_box(scale: int, box) -> tuple[slice, slice]:
    """The full-resolution slices of a box of the image at 1/scale."""
    ys, xs = box
    return slice(ys.start * scale, ys.stop * scale), slice(xs.start * scale, xs.stop * scale)


def _median(values: np.ndarray) -> float:
    """The median of a 1-D array (np.median's NaN check imports numpy.ma, 70 ms at start-up)."""
    n = len(values)
    part = np.partition(values, [(n - 1) // 2, n // 2])
    return 0.5 * float(part[(n - 1) // 2] + part[n // 2])


class _Past:
    """One earlier frame: its gray images and mask, read at any scale inside a box of it."""

    def __init__(self, pyramid: Pyramid, mask: np.ndarray):
        self.mask = mask
        self.box = None  # (y, x, h, w) of the mask's foreground at full resolution
        self._gray = pyramid.gray  # whole-frame gray images, by scale

    def gray(self, scale: int, box) -> np.ndarray:
        return np.ascontiguousarray(self._gray[scale][box])

    def labels(self, scale: int, box) -> np.ndarray:
        return scaled_labels(np.ascontiguousarray(self.mask[_full_box(scale, box)]), scale)


class _Room:
    """The room's background image at one scale, ready for per-frame comparisons."""

    UNSEEN = np.float32(-1e4)  # a colour no pixel matches

    def __init__(self, image: np.ndarray):
        self.known = image[..., 0] == image[..., 0]  # NaN: unseen
        self.image = np.array(image, np.float32)  # a copy: patched below
        cv2.patchNaNs(self.image, float(self.UNSEEN))  # in place, much faster than np.where
        self.brightness = cv2.transform(self.image, np.ones((1, 3), np.float32))

    def difference(self, pixels: np.ndarray, box, gain: float) -> np.ndarray:
        """The largest channel difference of `pixels` (float32 RGB of `box`) from the room
        times `gain` (unseen pixels: a huge difference)."""
        channels = cv2.split(cv2.absdiff(pixels, np.float32(gain) * self.image[box]))
        return cv2.max(cv2.max(channels[0], channels[1]), channels[2])


class Segmenter:
    """Segments successive frames of one clip; call it once per frame, in order."""

    def __init__(
        self,
        tables: dict[int, dict[str, np.ndarray]],
        tables_config: TablesConfig,
        config: SegmentConfig,
        backgrounds: dict[int, tuple[np.ndarray, float]] | None = None,
    ):
        config.validate()
        self.config = config
        self.quantiser = Quantiser(tables_config)
        missing = [s for s in config.scales if s not in tables]
        if missing:
            raise ValueError(f"the model has no tables at scale 1/{missing[0]}")
        self.levels = {s: LevelTables.build(tables[s], config) for s in config.scales}
        self.rooms = {
            s: _Room(image) for s, (image, _) in (backgrounds or {}).items() if s in config.scales
        }
        self.background_used = 0  # frames whose coarse solve used the background model
        self._room_gain: float | None = None  # this frame's gain against it
        self._room_on = False  # whether this frame matches the room (its finer scales too)
        self.history: list[_Past] = []  # newest last, at most two
        self._graphs: dict = {}  # one PyMaxflow graph per scale, reset for every solve
        # CPU seconds of this thread per part, summed over frames (CPU, not wall: the figures
        # stay meaningful on a loaded machine; OpenCV's own worker threads are not counted).
        self.seconds: dict[str, float] = {}
        self.parts: dict[int, dict[str, float]] = {s: {} for s in config.scales}
        self.frames = 0

    def reset(self) -> None:
        self.history = []

    def _tick(self, name: str, since: float) -> float:
        now = time.thread_time()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - since
        return now

    def _solve(self, scale: int, nodes, fixed, box) -> np.ndarray:
        """Labels of the frame at `scale` inside `box`: a cut over `nodes`."""
        lt = self.levels[scale]
        t = time.thread_time()
        # Contiguous crops: OpenCV and numpy's flat gathers would copy views again and again.
        image = np.ascontiguousarray(self._pyramid.rgb[scale][box])
        gray = np.ascontiguousarray(self._pyramid.gray[scale][box])
        feats = FrameFeatures(image, self.quantiser, gray)
        past = self.history
        prev_gray = past[-1].gray(scale, box) if past else None
        prev1 = past[-1].labels(scale, box) if past else None
        prev2 = past[-2].labels(scale, box) if len(past) > 1 and lt.use["T"] else None
        if scale == 1:
            self._fine_gray = (box, feats.gray)  # the edge snap's luma, of this box
        pix = np.flatnonzero(nodes)
        shape = None
        if scale == self.config.scales[0]:
            if prev1 is not None:
                shape = self._shape_prior(scale, prev1)
            room = self._background_cost(scale, image, box, prev1)
            if room is not None:
                shape = room if shape is None else shape + room
        elif self._room_on and scale in self.rooms:
            difference = self.rooms[scale].difference(
                image.astype(np.float32), box, self._room_gain
            )
            shape = self._match_cost(difference)
        cost = unary(lt, feats, pix, prev_gray, prev1, prev2, shape)
        t = self._tick(f"features+unary@1/{scale}", t)
        if scale not in self._graphs:
            self._graphs[scale] = maxflow.Graph[float]()
        cfg = self.config
        graph = self._graphs[scale]
        labels = solve(lt, feats, nodes, fixed, cost, cfg.connectivity, self.parts[scale], graph)
        self._tick(f"pairwise+cut@1/{scale}", t)
        return labels

    def _search_box(self, scale: int, h: int, w: int) -> tuple[slice, slice]:
        """Where the coarse solve looks: near the previous silhouette, or the whole frame."""
        margin = self.config.search_margin_px
        past = self.history[-1] if self.history else None
        if margin <= 0 or past is None or past.box is None:
            return slice(0, h), slice(0, w)
        y, x, bh, bw = past.box
        return (
            slice(max(0, (y - margin) // scale), min(h, (y + bh + margin) // scale + 1)),
            slice(max(0, (x - margin) // scale), min(w, (x + bw + margin) // scale + 1)),
        )

    def _background_cost(self, scale: int, image: np.ndarray, box, previous) -> np.ndarray | None:
        """F - B cost from the room's background image at `scale` (None: no model, or this
        frame does not match it: another room)."""
        cfg = self.config
        self._room_gain, self._room_on = None, False
        if scale not in self.rooms or cfg.background_weight <= 0:
            return None
        room = self.rooms[scale]
        known = room.known[box]
        away = known
        if previous is not None and previous.any():  # the gain and the match from elsewhere
            near = cv2.dilate(previous, np.ones((9, 9), np.uint8))
            away = known & (near == 0)
        if np.count_nonzero(away) < 64:
            return None
        pixels = image.astype(np.float32)
        brightness = cv2.transform(pixels, np.ones((1, 3), np.float32))
        gain = _median(brightness[away] / np.maximum(room.brightness[box][away], 1))
        if not 1 / MAX_GAIN <= gain <= MAX_GAIN:  # not this room's light
            return None
        self._room_gain = gain
        difference = room.difference(pixels, box, gain)
        tolerance = np.float32(cfg.background_tolerance)
        if np.mean(difference[away] < tolerance) < cfg.background_min_match:
            return None
        self.background_used += 1
        self._room_on = True
        return self._match_cost(difference)

    def _match_cost(self, difference: np.ndarray) -> np.ndarray:
        """background_weight nats at a match, falling to 0 at background_tolerance."""
        cfg = self.config
        match = 1 - difference * np.float32(1 / cfg.background_tolerance)
        return np.float32(cfg.background_weight) * np.clip(match, 0, 1)

    def _shape_prior(self, scale: int, previous: np.ndarray) -> np.ndarray | None:
        """F - B cost growing with the distance from the previous silhouette (labels at scale)."""
        cfg = self.config
        if (cfg.shape_weight <= 0 and cfg.shape_inside_weight <= 0) or not previous.any():
            return None
        cost = np.zeros(previous.shape, np.float32)
        if cfg.shape_weight > 0:
            outside = np.ascontiguousarray(1 - previous)
            distance = cv2.distanceTransform(outside, cv2.DIST_L2, 3) * np.float32(scale)
            excess = np.maximum(distance - np.float32(cfg.shape_margin_px), 0)
            cost += np.float32(cfg.shape_weight / cfg.shape_scale_px) * excess
        if cfg.shape_inside_weight > 0:
            # Deep inside the previous silhouette the person is still there: a bonus, which
            # keeps suit pixels whose colour the room shares (a suit-green box) from leaving.
            depth = cv2.distanceTransform(previous, cv2.DIST_L2, 3) * np.float32(scale)
            deep = np.maximum(depth - np.float32(cfg.shape_inside_margin_px), 0)
            cost -= np.float32(cfg.shape_inside_weight / cfg.shape_scale_px) * deep
        return cost

    def __call__(self, frame: np.ndarray | Pyramid) -> np.ndarray:
        """The person mask (H, W) uint8, 0/1, of the next frame (RGB, or its Pyramid at
        this segmenter's scales when another thread made it)."""
        return self.cut(frame)()

    def cut(self, frame: np.ndarray | Pyramid) -> Callable[[], np.ndarray]:
        """Cuts the next frame; returns the function that finishes its mask (the edge snap
        and the clean-up), which another thread may run while this one cuts the next frame.
        The history (the next frames' M, T, shape prior and room) is the cut's labels."""
        cfg = self.config
        pyramid = frame if isinstance(frame, Pyramid) else Pyramid(frame, cfg.scales)
        self._pyramid = frame = pyramid
        frame = pyramid.frame
        h, w = frame.shape[:2]
        t = time.thread_time()
        first = cfg.scales[0]
        h_first, w_first = h // first, w // first
        everything = (slice(0, h_first), slice(0, w_first))
        search = self._search_box(first, h_first, w_first)
        self._fine_gray = None
        shape = pyramid.rgb[first][search].shape[:2]
        labels = np.zeros((h_first, w_first), np.uint8)
        labels[search] = self._solve(first, np.ones(shape, bool), np.zeros(shape, np.uint8), search)
        t = time.thread_time()
        if cfg.largest_component:
            labels = largest_component(labels)
        box = everything
        for level, scale in enumerate(cfg.scales[1:]):
            t = self._tick("post", t)
            if not labels.any():
                break
            labels, box = self._refine(frame, labels, cfg.scales[level], scale, cfg.band_px[level])
            t = time.thread_time()
        mask = labels if labels.shape == (h, w) else np.zeros((h, w), np.uint8)
        if cfg.clean_history and mask.any():
            mask[box] = self._clean(np.ascontiguousarray(mask[box]), (h, w))
        past = _Past(pyramid, mask)
        if mask.any():
            x, y, bw, bh = cv2.boundingRect(np.ascontiguousarray(mask[box]))
            past.box = (box[0].start + y, box[1].start + x, bh, bw)
        self.history = [*self.history[-1:], past]
        self._tick("post", t)
        self.frames += 1
        return partial(self._finish, mask, box, self._fine_gray)

    def _finish(self, labels: np.ndarray, box, fine) -> np.ndarray:
        """The mask from a frame's cut labels (left as they are: they are its history).

        All of it happens in `box` (the last scale's box): the labels are 0 outside it."""
        cfg = self.config
        t = time.thread_time()
        region = np.ascontiguousarray(labels[box])  # a copy
        snap_box, fine_gray = fine or (None, None)
        if cfg.edge_snap_px > 0 and region.any() and snap_box is not None:
            inside = tuple(
                slice(a.start - b.start, a.stop - b.start)
                for a, b in zip(snap_box, box, strict=True)
            )
            region[inside] = snap_edges(
                fine_gray,
                np.ascontiguousarray(region[inside]),
                cfg.edge_snap_px,
                cfg.edge_snap_window,
                cfg.edge_snap_contrast,
            )
        t = self._tick("edge snap", t)
        # A radius for 1080 rows: smaller frames have thinner wrists (off below 540 rows).
        thin_radius = cfg.thin_part_px * labels.shape[0] // THIN_PART_ROWS
        if thin_radius > 0 and region.any():
            region = cut_thin_parts(region, thin_radius)
        if region.any():
            region = self._clean(region, labels.shape)
        mask = np.zeros_like(labels)
        mask[box] = region
        self._tick("clean", t)
        return mask

    def _clean(self, labels: np.ndarray, frame_shape: tuple[int, int]) -> np.ndarray:
        """Post-processing: the largest component, small holes filled."""
        cfg = self.config
        keep = cfg.largest_component and len(cfg.scales) > 1
        holes = int(cfg.fill_holes_max_area * frame_shape[0] * frame_shape[1])
        return clean(labels, keep, holes)

    def _refine(self, frame, coarse: np.ndarray, coarse_scale: int, scale: int, radius: int):
        """Labels at `scale` from the labels at `coarse_scale`: a cut in a band of `radius`."""
        t = time.thread_time()
        k = coarse_scale // scale
        h, w = frame.shape[0] // scale, frame.shape[1] // scale
        bx, by, bw, bh = cv2.boundingRect(coarse)
        pad = radius + 2
        y0, y1 = max(0, by * k - pad), min(h, (by + bh) * k + pad)
        x0, x1 = max(0, bx * k - pad), min(w, (bx + bw) * k + pad)
        box = (slice(y0, y1), slice(x0, x1))
        # The coarse labels of the box, scaled up: coarse pixel (y // k, x // k) (rows and
        # columns past the coarse image's last repeat it).
        cy0, cx0 = y0 // k, x0 // k
        cy1, cx1 = min(-(-y1 // k), coarse.shape[0]), min(-(-x1 // k), coarse.shape[1])
        block = np.ascontiguousarray(coarse[cy0:cy1, cx0:cx1])
        up = cv2.resize(block, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
        fy, fx = y1 - cy0 * k, x1 - cx0 * k
        if up.shape[0] < fy or up.shape[1] < fx:
            up = np.pad(up, ((0, max(0, fy - up.shape[0])), (0, max(0, fx - up.shape[1]))), "edge")
        fixed = np.ascontiguousarray(up[y0 - cy0 * k : fy, x0 - cx0 * k : fx])
        labels = np.zeros((h, w), np.uint8)
        if radius == 0:  # no cut at full resolution: the edge snap places the boundary
            self._fine_gray = (box, self._pyramid.gray[scale][box])
            labels[box] = fixed
            self._tick(f"band@1/{scale}", t)
            return labels, box
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * radius + 1, 2 * radius + 1))
        nodes = cv2.dilate(fixed, kernel) != cv2.erode(fixed, kernel)
        t = self._tick(f"band@1/{scale}", t)
        labels[box] = self._solve(scale, nodes, fixed, box)
        return labels, box
