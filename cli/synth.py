"""`mirrorfit synth --motion X.bvh --out DIR`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.synth.config import (
    BACKGROUNDS,
    ROOT_MODES,
    SynthConfig,
    load_synth_config,
    parse_size,
)

DEFAULTS = SynthConfig()


@click.command(
    help="Render a body in a marker suit driven by a BVH: video.mp4, masks/, pose.bvh, "
    "camera.json and meta.json in DIR."
)
@click.option(
    "--motion",
    "motions",
    required=True,
    multiple=True,
    type=click.Path(dir_okay=False),
    help="BVH motion to render; give it again to render several one after another (same "
    "skeleton). Each is split where it jumps (a cut) and re-centred per piece.",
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
def command(motions, out, fps, size, frames, background, root, seed, config_path, quiet, debug):
    overrides = {
        "fps": fps,
        "size": None if size is None else parse_size(size),
        "frames": frames,
        "background": background,
        "root": root,
        "seed": seed,
    }
    config = load_synth_config(config_path, overrides)
    from mirrorfit.stages import synth as stage  # the renderer's imports load only when needed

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
