"""`calibrate`: a checkerboard clip (video or frame folder) -> camera.json.

Frames are streamed once: each searched frame keeps only its detected corners. Then a
well-spread subset of the usable views calibrates the intrinsics and lens (OpenCV), and the
board in the origin frame, lying on the floor at the world origin, gives the camera's pose
in the world. camera.json is written atomically, with the RMS reprojection error and the
number of views used.
"""

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mirrorfit.calibrate.config import CalibrateConfig, world_unit_m
from mirrorfit.calibrate.detect import Detection, detect_board, probe_board_size
from mirrorfit.calibrate.select import spread_views, view_features
from mirrorfit.calibrate.solve import calibrate_intrinsics, world_pose
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.camera import Camera, write_camera
from mirrorfit.io.video import count_frames, read_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.synth.board import Board

PROBE_FRAMES = 12  # frames kept (small) to name the printed board's size when --board is wrong


@dataclass
class CalibrateResult:
    camera: Camera
    n_frames: int
    n_found: int  # frames where the whole board was found
    n_usable: int
    n_views: int  # used by the final fit
    rms_px: float
    origin_rms_px: float
    seconds: dict[str, float] = field(default_factory=dict)


def frame_count_hint(source: str | Path) -> int | None:
    """About how many frames the clip has (for the progress bar); None when unknown."""
    try:  # images in a folder, or packets by stream copy: nothing decoded
        return count_frames(source)
    except InputError:
        return None  # read_frames reports the problem properly


@dataclass
class Scan:
    """What one pass over the clip keeps: corners, not frames."""

    usable: list[Detection]
    origin: Detection | None  # the origin frame's detection, usable or not
    n_found: int  # frames where the whole grid was found
    n_larger: int  # ... of which the checker went on past the grid (--board too small)
    n_frames: int
    image_size: tuple[int, int]
    probes: list[np.ndarray]  # a few small frames without a matching board, to name its size


def _small(frame: np.ndarray) -> np.ndarray:
    step = max(1, frame.shape[1] // 720)
    return np.ascontiguousarray(frame[::step, ::step])


def scan(
    source: str | Path, pattern: tuple[int, int], config: CalibrateConfig, progress: Progress
) -> Scan:
    total = frame_count_hint(source)
    probe_every = max(1, (total or PROBE_FRAMES) // PROBE_FRAMES)
    usable: list[Detection] = []
    origin: Detection | None = None
    probes: list[np.ndarray] = []
    image_size = None
    n_frames = n_found = n_larger = 0
    for index, frame in enumerate(read_frames(source)):
        n_frames = index + 1
        size = (frame.shape[1], frame.shape[0])
        if image_size is None:
            image_size = size
        elif size != image_size:
            raise InputError(
                source,
                f"frame {index} is {size[0]}x{size[1]}, frame 0 is {image_size[0]}x{image_size[1]}",
            )
        is_origin = index == config.origin_frame
        if index % config.every == 0 or is_origin:
            found = detect_board(
                frame,
                index,
                pattern,
                config.detect_width,
                config.max_edge_width_px,
                config.min_contrast,
                config.border_px,
                thorough=is_origin,
            )
            n_found += found is not None
            if found is not None and found.usable:
                usable.append(found)
            if is_origin:
                origin = found
            mismatched = found is not None and found.part_of_larger
            n_larger += mismatched
            if (mismatched or (found is None and index % probe_every == 0)) and len(
                probes
            ) < PROBE_FRAMES:
                probes.append(_small(frame))
        progress(min(n_frames, total or n_frames), max(total or 0, n_frames), "calibrate")
    if n_frames == 0:
        raise InputError(source, "the clip has no frames")
    return Scan(usable, origin, n_found, n_larger, n_frames, image_size, probes)


def check_board_size(source, found: Scan, board_size: tuple[int, int]) -> None:
    """A clear error when the clip's board is not the --board size: none of that size found
    (or mostly parts of a larger one) and a board of another size is seen."""
    cols, rows = board_size
    mostly_larger = found.n_larger > 0 and 2 * found.n_larger >= found.n_found
    if not mostly_larger and (found.usable or found.origin is not None):
        return
    for probe in found.probes:
        printed = probe_board_size(probe)
        if printed is not None and sorted(printed) != sorted(board_size):
            # The probe cannot tell rows from columns: name them in the user's order.
            printed = min(printed, printed[::-1], key=lambda p: abs(p[0] - cols))
            raise InputError(
                source,
                f"the clip's board has {printed[0]}x{printed[1]} inner corners, not "
                f"{cols}x{rows} (--board counts inner corners along a row x down a column)",
            )
    if mostly_larger:
        raise InputError(
            source,
            f"the clip's board is larger than {cols}x{rows} inner corners (--board counts inner"
            " corners along a row x down a column)",
        )
    raise InputError(
        source, f"no {cols}x{rows} checkerboard found in any of its {found.n_frames} frames"
    )


def run(
    source: str | Path,
    board_size: tuple[int, int],
    square_m: float,
    out: str | Path,
    config: CalibrateConfig | None = None,
    progress: Progress = no_progress,
) -> CalibrateResult:
    config = config or CalibrateConfig()
    config.validate()
    if not 0 < square_m <= 10:
        raise ConfigError(f"square must be a positive size in metres, got {square_m}")
    unit_m = world_unit_m(config.world_unit)
    cols, rows = board_size
    board = Board(cols, rows, square_m / unit_m)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    found = scan(source, board_size, config, progress)
    seconds["detect"] = time.perf_counter() - t0
    if config.origin_frame >= found.n_frames:
        raise InputError(
            source,
            f"--origin-frame {config.origin_frame} is beyond the clip ({found.n_frames} frames)",
        )
    check_board_size(source, found, board_size)
    usable, origin, image_size = found.usable, found.origin, found.image_size
    if len(usable) < config.min_views:
        raise InputError(
            source,
            f"only {len(usable)} usable views of the {cols}x{rows} board (found in"
            f" {found.n_found} frames; usable: sharp, whole, away from the frame's edge);"
            f" calibration needs at least {config.min_views}",
        )
    if origin is None or origin.part_of_larger:
        raise InputError(
            source,
            f"the {cols}x{rows} board is not found in --origin-frame {config.origin_frame}",
        )

    t1 = time.perf_counter()
    features = np.stack([view_features(d.corners, board_size, image_size) for d in usable])
    chosen = spread_views(features, config.max_views)
    object_points = board.object_points()
    intrinsics = calibrate_intrinsics(
        object_points,
        [usable[k].corners for k in chosen],
        image_size,
        fix_k3=config.fix_k3,
        fix_tangential=config.fix_tangential,
        outlier_factor=config.outlier_factor,
        min_views=config.min_views,
    )
    R, t, origin_rms = world_pose(
        intrinsics.K, intrinsics.dist, object_points, origin.corners, board.centre, config.world_up
    )
    seconds["solve"] = time.perf_counter() - t1
    used_frames = [usable[chosen[k]].frame for k in intrinsics.views]
    camera = Camera(
        image_size=image_size,
        K=intrinsics.K,
        R=R,
        t=t,
        dist=intrinsics.dist,
        world_unit_m=unit_m,
        extra={
            "rms_px": intrinsics.rms_px,
            "n_views": len(used_frames),
            "origin_frame": config.origin_frame,
            "origin_rms_px": origin_rms,
            "board": {"size": [cols, rows], "square_m": square_m},
            "world_up": config.world_up,
            "view_frames": used_frames,
            "usable_views": len(usable),
        },
    )
    write_camera(out, camera)
    seconds["total"] = time.perf_counter() - t0
    return CalibrateResult(
        camera,
        found.n_frames,
        found.n_found,
        len(usable),
        len(used_frames),
        intrinsics.rms_px,
        origin_rms,
        seconds,
    )
