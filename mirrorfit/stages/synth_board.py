"""`synth --calibration-board WxH`: a checkerboard clip with its camera as the truth.

Writes into one folder (atomically): video.mp4, masks/ (board coverage), camera.json (the
truth, lens included), board.npz (per frame the board's pose and its true inner-corner
pixels) and meta.json (naming `origin_frame`, where the board lies on the floor at the world
origin). The look (size, light, backdrop, moving objects, flicker, noise, H.264 settings and
camera intrinsics and height) is the person clips' (`SynthConfig`).
"""

import json
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from mirrorfit.config import to_dict
from mirrorfit.errors import ConfigError
from mirrorfit.io.atomic import atomic_dir, atomic_file
from mirrorfit.io.camera import Camera, write_camera
from mirrorfit.io.masks import write_mask
from mirrorfit.io.video import VideoWriter
from mirrorfit.progress import Progress, no_progress
from mirrorfit.render import FrameLook, renderer_name
from mirrorfit.render.board_renderer import BoardRenderer
from mirrorfit.stages.synth import MAX_PENDING, META_FORMAT, META_FORMAT_VERSION, SynthResult
from mirrorfit.stages.synth import _versions as versions
from mirrorfit.synth.background import make_scene
from mirrorfit.synth.board import Board, board_camera, board_path, corner_truth
from mirrorfit.synth.config import SynthConfig
from mirrorfit.synth.lens import make_lens
from mirrorfit.synth.lighting import make_light
from mirrorfit.synth.suit import suit_palette

BOARD_FORMAT = "mirrorfit.board"
BOARD_FORMAT_VERSION = 1
WORLD_UNIT_M = 0.01  # the BVH world: centimetres
ORIGIN_FRAME = 0


def write_board_truth(path: Path, board: Board, poses, corners_px, in_view, config) -> None:
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                format=BOARD_FORMAT,
                format_version=BOARD_FORMAT_VERSION,
                config=json.dumps(to_dict(config)),
                board_size=np.array([board.cols, board.rows]),
                square=board.square,
                world_unit_m=WORLD_UNIT_M,
                origin_frame=ORIGIN_FRAME,
                board_to_world=poses.astype(np.float64),
                corners_px=corners_px.astype(np.float64),
                in_view=in_view,
            )


def run(
    board_size: tuple[int, int],
    square_m: float,
    out: str | Path,
    config: SynthConfig | None = None,
    progress: Progress = no_progress,
    camera: Camera | None = None,
) -> SynthResult:
    """Render the clip into the folder `out`. camera: film through this one (e.g. a person
    clip's, to calibrate the camera a person was filmed with) instead of placing one over the
    floor board; its lens is kept and config.distortion ignored."""
    config = config or SynthConfig()
    config.validate()
    if not 0.001 <= square_m <= 1.0:
        raise ConfigError(f"square must be within 0.001..1 metres, got {square_m}")
    board = Board(*board_size, square_m / WORLD_UNIT_M, config.board.margin_squares)
    seconds: dict[str, float] = {}
    t_start = time.perf_counter()
    seeds = np.random.SeedSequence(config.seed)
    rng_camera, rng_path, rng_light, rng_room, rng_objects, rng_flicker = (
        np.random.default_rng(s) for s in seeds.spawn(6)
    )
    height = config.camera.height_m / WORLD_UNIT_M
    placed = board_camera(
        board, config.size, config.camera.hfov_deg, height, config.board, rng_camera, WORLD_UNIT_M
    )
    if camera is None:
        camera = placed
        camera.dist = np.array([*config.distortion, 0.0, 0.0, 0.0])
    elif camera.image_size != tuple(config.size) or camera.world_unit_m != WORLD_UNIT_M:
        raise ConfigError("the given camera must have the clip's size and centimetre units")
    lens = make_lens(camera)
    poses = board_path(board, camera, config.board, rng_path)
    corners_px, in_view = corner_truth(board, camera, poses)
    light = make_light(camera.center, config.light, rng_light)
    backdrop, objects, flicker = make_scene(
        config.size, config.background, config.scene, suit_palette(config.suit),
        rng_room, rng_objects, rng_flicker,
    )  # fmt: skip
    noise_seed = int(seeds.generate_state(1)[0])
    render_camera = camera if lens is None else lens.render_camera
    canvas = backdrop if lens is None else lens.pad_image(backdrop)
    per_m = 1.0 / WORLD_UNIT_M
    seconds["setup"] = time.perf_counter() - t_start

    with atomic_dir(out) as tmp:
        masks_dir = tmp / "masks"
        masks_dir.mkdir()
        renderer = BoardRenderer(
            board,
            render_camera,
            canvas,
            seed=noise_seed,
            near=config.camera.near_m * per_m,
            far=config.camera.far_m * per_m,
        )
        gl_name = renderer_name(renderer.ctx)
        pending: deque[Future] = deque()
        video = VideoWriter(tmp / "video.mp4", config.fps, config.size, config.crf, config.preset)
        n_frames = len(poses)
        with (
            renderer,
            video,
            ThreadPoolExecutor(1, thread_name_prefix="video") as video_pool,
            ThreadPoolExecutor(config.mask_threads, thread_name_prefix="masks") as mask_pool,
        ):
            for index in range(n_frames):
                time_s = index / config.fps
                light_dir, intensity, ambient = light.at(time_s)
                look = FrameLook(
                    light_dir=light_dir,
                    light=intensity,
                    ambient=ambient,
                    gain=flicker.gain(index, config.fps),
                    noise=config.noise,
                    frame_index=index,
                    objects=None if objects is None else objects.at(time_s),
                )
                rgba = renderer.render_rgba(poses[index], look)
                if lens is not None:
                    rgba = lens.remap(rgba)
                pending.append(video_pool.submit(video.write, renderer.rgb_of(rgba)))
                mask = renderer.mask_from_coverage(rgba)
                pending.append(mask_pool.submit(write_mask, masks_dir, index, mask))
                while len(pending) > 2 * MAX_PENDING:
                    pending.popleft().result()
                progress(index + 1, n_frames, "synth board")
            while pending:
                pending.popleft().result()
        write_camera(tmp / "camera.json", camera)
        write_board_truth(tmp / "board.npz", board, poses, corners_px, in_view, config)
        meta = {
            "format": META_FORMAT,
            "format_version": META_FORMAT_VERSION,
            "kind": "calibration-board",
            "versions": versions(gl_name),
            "seed": config.seed,
            "config": to_dict(config),
            "fps": config.fps,
            "n_frames": n_frames,
            "size": list(config.size),
            "background": config.background,
            "board": {
                "size": [board.cols, board.rows],
                "square_m": square_m,
                "margin_squares": board.margin,
                "corner0_square": "black",
            },
            "origin_frame": ORIGIN_FRAME,
            "origin": "board on the floor, grid centre at the world origin, rows along +X, "
            "columns along +Z, printed side up (+Y)",
            "frames_in_view": int(in_view.sum()),
            "distortion": camera.dist.tolist(),
            "light": light.to_dict(),
            "flicker": flicker.to_dict(),
            "noise_seed": noise_seed,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    seconds["total"] = time.perf_counter() - t_start
    return SynthResult(Path(out), n_frames, camera, seconds)
