"""`mirrorfit calibrate --video board.mp4 --board 9x6 --square 0.03 --out camera.json`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.calibrate.config import WORLD_UPS, CalibrateConfig
from mirrorfit.config import load_config
from mirrorfit.synth.board import parse_board

DEFAULTS = CalibrateConfig()


@click.command(
    help="Calibrate a camera from a checkerboard clip: intrinsics, lens distortion and its pose "
    "in the world of the board on the floor in --origin-frame; writes camera.json."
)
@click.option(
    "--video",
    required=True,
    type=click.Path(),
    help="Checkerboard clip: a video file or a folder of PNG/JPEG frames.",
)
@click.option(
    "--board",
    required=True,
    help="Inner corners COLSxROWS (along a row x down a column), e.g. 9x6.",
)
@click.option("--square", required=True, type=float, help="Edge of one square in metres.")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output camera.json.")
@click.option(
    "--origin-frame",
    type=int,
    default=None,
    show_default=DEFAULTS.origin_frame,
    help="Frame where the board lies on the floor at the world origin (rows along world x).",
)
@click.option(
    "--world-up",
    type=click.Choice(WORLD_UPS),
    default=None,
    show_default=DEFAULTS.world_up,
    help="World axis pointing up from the floor.",
)
@click.option(
    "--world-unit",
    default=None,
    show_default=DEFAULTS.world_unit,
    help="World length unit: m, cm, mm, or metres per unit.",
)
@click.option(
    "--max-views", type=int, default=None, show_default=DEFAULTS.max_views, help="Views used."
)
@common_options
@reports_errors
def command(
    video, board, square, out, origin_frame, world_up, world_unit, max_views,
    seed, config_path, quiet, debug,
):  # fmt: skip
    board_size = parse_board(board)
    overrides = {
        "origin_frame": origin_frame,
        "world_up": world_up,
        "world_unit": world_unit,
        "max_views": max_views,
    }
    config = load_config(CalibrateConfig, config_path, overrides, "calibrate")
    config.validate()
    from mirrorfit.stages import calibrate as stage

    with ProgressBar(quiet) as bar:
        result = stage.run(video, board_size, square, out, config, progress=bar)
    if not quiet:
        cam = result.camera
        click.echo(
            f"wrote {out}: fx {cam.K[0, 0]:.1f} fy {cam.K[1, 1]:.1f} cx {cam.K[0, 2]:.1f}"
            f" cy {cam.K[1, 2]:.1f}, k1 {cam.dist[0]:.4f} k2 {cam.dist[1]:.4f};"
            f" RMS {result.rms_px:.3f} px over {result.n_views} views"
            f" ({result.n_usable} usable of {result.n_found} found in {result.n_frames} frames)",
            err=True,
        )
