"""`mirrorfit synth --motion X.bvh --out DIR`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.errors import ConfigError
from mirrorfit.synth.board import parse_board
from mirrorfit.synth.config import (
    BACKGROUNDS,
    ROOT_MODES,
    SynthConfig,
    load_synth_config,
    parse_distortion,
    parse_size,
)

DEFAULTS = SynthConfig()


@click.command(
    help="Render a body in a marker suit driven by a BVH: video.mp4, masks/, pose.bvh, "
    "camera.json and meta.json in DIR. With --calibration-board: a checkerboard clip instead "
    "(video.mp4, masks/, camera.json, board.npz, meta.json)."
)
@click.option(
    "--motion",
    "motions",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="BVH motion to render; give it again to render several one after another (same "
    "skeleton). Each is split where it jumps (a cut) and re-centred per piece.",
)
@click.option(
    "--calibration-board",
    "board",
    default=None,
    help="Render a calibration clip of a COLSxROWS (inner corners) checkerboard, no body.",
)
@click.option(
    "--square",
    type=float,
    default=0.03,
    show_default=True,
    help="The calibration board's square edge in metres.",
)
@click.option(
    "--distortion",
    default=None,
    show_default="0,0",
    help="Lens distortion K1,K2 (OpenCV) to render through; written in camera.json.",
)
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder DIR.")
@click.option(
    "--fps", type=float, default=None, show_default=f"{DEFAULTS.fps:g}", help="Video frame rate."
)
@click.option(
    "--size",
    default=None,
    show_default="{}x{}".format(*DEFAULTS.size),
    help="Frame size WIDTHxHEIGHT in pixels.",
)
@click.option(
    "--frames",
    default=None,
    show_default=DEFAULTS.frames,
    help="Source frames A:B of each BVH (B excluded; either may be left out).",
)
@click.option(
    "--background",
    type=click.Choice(BACKGROUNDS),
    default=None,
    show_default=DEFAULTS.background,
    help="dynamic: room with moving objects and flicker; static: the room; plain: flat grey.",
)
@click.option(
    "--root",
    type=click.Choice(ROOT_MODES),
    default=None,
    show_default=DEFAULTS.root,
    help="center: remove the horizontal drift; keep: fit the camera to the whole path.",
)
@common_options
@reports_errors
def command(
    motions, board, square, distortion, out, fps, size, frames, background, root,
    seed, config_path, quiet, debug,
):  # fmt: skip
    overrides = {
        "distortion": None if distortion is None else parse_distortion(distortion),
        "fps": fps,
        "size": None if size is None else parse_size(size),
        "frames": frames,
        "background": background,
        "root": root,
        "seed": seed,
    }
    config = load_synth_config(config_path, overrides)
    if bool(motions) == (board is not None):
        raise ConfigError("give either --motion X.bvh or --calibration-board COLSxROWS")
    if board is not None:
        from mirrorfit.stages import synth_board as board_stage

        with ProgressBar(quiet) as bar:
            result = board_stage.run(parse_board(board), square, out, config, progress=bar)
    else:
        from mirrorfit.stages import synth as stage  # the renderer's imports load when needed

        with ProgressBar(quiet) as bar:
            result = stage.run(list(motions), out, config, progress=bar)
    if not quiet:
        total = result.seconds.get("total", 0.0)
        rate = result.n_frames / total if total > 0 else 0.0
        click.echo(
            f"wrote {out} ({result.n_frames} frames, {config.size[0]}x{config.size[1]},"
            f" {rate:.1f} frames/s)",
            err=True,
        )
