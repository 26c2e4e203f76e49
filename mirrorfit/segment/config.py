"""Segmentation settings (paper 3.1.1): what `train-seg` learns and how `segment` solves.

`TablesConfig` fixes the lookup tables' bins and smoothing (stored in the model);
`SegmentConfig` holds the energy's weights and switches, the coarse-to-fine solve and the
post-processing, and may change between runs of `segment` on the same model.
configs/segmentation.toml holds the same defaults under [train_seg] and [segment].
"""

from dataclasses import dataclass

from mirrorfit.errors import ConfigError

TERMS = ("C", "N", "G", "M", "T")


@dataclass
class TablesConfig:
    hue_bins: int = 32  # colour table C: hue bins (hue is circular)
    saturation_bins: int = 32  # colour table C: saturation bins
    # C also bins the HSV value (1: hue x saturation only, as the paper): it tells a dark
    # purple shelf from the suit's bright purple squares.
    value_bins: int = 8
    gradient_bins: int = 16  # G: bins of |horizontal| and |vertical| gradient; M: of magnitude
    change_bins: int = 8  # M: bins of the temporal intensity change |I_t - I_t-1|
    difference_bins: int = 12  # N: bins of the hue and of the saturation difference
    # N also bins the luma difference (1: hue and saturation only, as the paper): 4:2:0 video
    # blurs hue and saturation over two pixels, luma stays sharp at the silhouette.
    luma_difference_bins: int = 6
    pseudo_count: float = 1.0  # added to every bin, so that no likelihood is zero
    blur_bins: float = 0.75  # Gaussian smoothing of the counts, in bins (0: none)
    scales: tuple[int, ...] = (1, 2, 4, 8)  # image scales (1/s) with their own tables
    # Full-resolution tables learn only from pixels this near a mask boundary: the band that
    # the coarse-to-fine solve refines (0: every pixel, as a full-resolution solve wants).
    fine_band_px: int = 8

    def validate(self) -> None:
        if not 1 <= self.value_bins <= 64:
            raise ConfigError("train_seg.value_bins must be within 1..64")
        for name in ("hue_bins", "saturation_bins", "gradient_bins", "change_bins"):
            if not 2 <= getattr(self, name) <= 256:
                raise ConfigError(f"train_seg.{name} must be within 2..256")
        if not 1 <= self.luma_difference_bins <= 32:
            raise ConfigError("train_seg.luma_difference_bins must be within 1..32")
        if not 2 <= self.difference_bins <= 128:
            raise ConfigError("train_seg.difference_bins must be within 2..128")
        if self.pseudo_count <= 0:
            raise ConfigError("train_seg.pseudo_count must be positive (no infinite bin)")
        if self.blur_bins < 0:
            raise ConfigError("train_seg.blur_bins must not be negative")
        if not 0 <= self.fine_band_px <= 64:
            raise ConfigError("train_seg.fine_band_px must be within 0..64")
        if 1 not in self.scales or any(s not in (1, 2, 4, 8, 16) for s in self.scales):
            raise ConfigError("train_seg.scales must hold 1 and only values of 1, 2, 4, 8, 16")


@dataclass
class SegmentConfig:
    sigma_c: float = 1.25  # weight of colour C (hue x saturation)
    sigma_n: float = 1.5  # weight of the neighbourhood term N (pairwise)
    sigma_g: float = 1.0  # weight of gradient G
    sigma_m: float = 0.5  # weight of motion M (needs the previous frame's labels)
    sigma_t: float = 1.0  # weight of temporal T (needs the two previous frames' labels)
    use_c: bool = True  # switches for ablations
    use_n: bool = True
    use_g: bool = True
    use_m: bool = True
    use_t: bool = False  # off by default: it lowered IoU on the train-split clips (ablations)
    use_prior: bool = True  # -log p(label) where T cannot act (first frames, or T off)
    # Shape prior: the person moves coherently, so person pixels far from the previous
    # frame's silhouette cost shape_weight nats per shape_scale_px beyond shape_margin_px
    # (full-resolution pixels), in the coarse solve. It detaches objects that touch the
    # person only briefly (0: off).
    shape_weight: float = 1.0
    shape_margin_px: float = 24.0
    shape_scale_px: float = 8.0
    # Its other side: person pixels deeper than shape_inside_margin_px inside the previous
    # silhouette gain shape_inside_weight nats per shape_scale_px (0: off).
    shape_inside_weight: float = 0.0
    shape_inside_margin_px: float = 12.0
    # Background model (beyond the paper): train-seg's image of the room at 1/2..1/8, from
    # the masked frames. A pixel within background_tolerance gray levels of it (after the
    # frame's global gain) costs a person label up to background_weight nats, at 1/8 and in
    # the 1/2 band (on the train-split clips, a clear difference as evidence for the person
    # did not help). Used only in frames where at least background_min_match of its known
    # pixels away from the person match (the same room; 0 weight: off).
    background_weight: float = 16.0
    background_tolerance: float = 14.0
    background_min_match: float = 0.5
    # Solve every pixel at 1/scales[0], then only a band around the boundary at each finer
    # scale; the last must be 1 (full resolution). [1]: one full-resolution solve.
    scales: tuple[int, ...] = (8, 2, 1)
    # Band radius at scales[1:], in that scale's pixels; the last may be 0: no cut at full
    # resolution, the edge snap alone moves the upsampled boundary.
    band_px: tuple[int, ...] = (3, 2)
    # With a previous mask, the coarse solve only looks this far (full-resolution pixels)
    # around its bounding box: the person moves a few tens of pixels per frame (0: always
    # the whole frame).
    search_margin_px: int = 128
    # Edge snap: pixels this near the final boundary take the label the luma gives them
    # (postprocess.snap_edges: full-resolution luma against 4:2:0 chroma's blurred edge;
    # 0: off), comparing with the person and background means in a window of this radius,
    # where those differ by at least edge_snap_contrast gray levels.
    edge_snap_px: int = 2
    edge_snap_window: int = 3
    edge_snap_contrast: float = 10.0
    # Cut off what hangs on the person by parts thinner than 2 r + 1 pixels, r = thin_part_px
    # at 1080 rows, scaled with the frame's height and rounded down (postprocess.
    # cut_thin_parts; 0: off). At 480x360 it is off: there it cut wrists (the demo's pose
    # error 2.02 -> 2.57 deg).
    thin_part_px: int = 2  # of the output only (in the history too: worse on dev clips)
    # The next frames' history gets the cut's labels post-processed too (the edge snap and
    # the output's post-processing run beside the solver, on the writer's thread).
    clean_history: bool = True
    connectivity: int = 4  # 4 or 8 neighbours in the graph
    largest_component: bool = True  # keep only the largest foreground component
    fill_holes_max_area: float = 0.0005  # fill background holes up to this share of the image
    # PNG writers beside the solver: one keeps up (a few ms a mask), more only contend for
    # the interpreter's lock with the solver.
    writer_threads: int = 1
    # OpenCV's own threads while segmenting: 1 (the decoder, ffmpeg and the writer already
    # fill the other core; its thread pool's hand-offs cost more than they gain), 0: its
    # default.
    opencv_threads: int = 1
    queue_frames: int = 4  # decoded frames waiting for the solver

    def validate(self) -> None:
        for term in TERMS:
            if getattr(self, f"sigma_{term.lower()}") < 0:
                raise ConfigError(f"segment.sigma_{term.lower()} must not be negative")
        s = self.scales
        if not s or s[-1] != 1 or any(a <= b or a % b for a, b in zip(s, s[1:], strict=False)):
            raise ConfigError(
                f"segment.scales must fall to 1, each dividing the one before, got {list(s)}"
            )
        b = self.band_px
        if len(b) != len(s) - 1 or any(not 1 <= r <= 64 for r in b[:-1]) or (b and b[-1] > 64):
            raise ConfigError(
                f"segment.band_px needs one radius (1..64; 0 for the last: no full-resolution "
                f"cut) per scale after the first, got {list(b)} for scales {list(s)}"
            )
        if b and b[-1] < 0 or (b and b[-1] == 0 and self.edge_snap_px == 0):
            raise ConfigError("segment.band_px's last radius may be 0 only with the edge snap on")
        if (
            min(self.shape_weight, self.shape_margin_px) < 0
            or min(self.shape_inside_weight, self.shape_inside_margin_px) < 0
            or self.shape_scale_px <= 0
        ):
            raise ConfigError(
                "segment.shape_weight, shape_margin_px, shape_inside_weight and "
                "shape_inside_margin_px must not be negative, "
                "shape_scale_px must be positive"
            )
        if self.background_weight < 0 or not (
            self.background_tolerance > 0 and 0 <= self.background_min_match <= 1
        ):
            raise ConfigError(
                "segment.background_weight must not be negative,"
                " background_tolerance must be positive, background_min_match within 0..1"
            )
        if self.search_margin_px < 0:
            raise ConfigError("segment.search_margin_px must not be negative")
        if not 0 <= self.edge_snap_px <= 16 or not 1 <= self.edge_snap_window <= 16:
            raise ConfigError("segment.edge_snap_px must be within 0..16, edge_snap_window 1..16")
        if self.edge_snap_contrast < 0:
            raise ConfigError("segment.edge_snap_contrast must not be negative")
        if not 0 <= self.thin_part_px <= 16:
            raise ConfigError("segment.thin_part_px must be within 0..16")
        if self.connectivity not in (4, 8):
            raise ConfigError("segment.connectivity must be 4 or 8")
        if not 0 <= self.fill_holes_max_area <= 1:
            raise ConfigError("segment.fill_holes_max_area must be within 0..1")
        if not 0 <= self.opencv_threads <= 64:
            raise ConfigError("segment.opencv_threads must be within 0..64")
        if not 1 <= self.writer_threads <= 16 or not 1 <= self.queue_frames <= 64:
            raise ConfigError("segment.writer_threads and queue_frames must be within 1..16/64")

    def uses(self, term: str) -> bool:
        return getattr(self, f"use_{term.lower()}") and getattr(self, f"sigma_{term.lower()}") > 0
