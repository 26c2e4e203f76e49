"""`mirrorfit motion KIND --out X.bvh`."""

import click

from cli.common import common_options, reports_errors
from mirrorfit.config import load_config
from mirrorfit.skeleton.procedural import KINDS
from mirrorfit.stages import motion as stage

DEFAULTS = stage.MotionConfig()


@click.command(help="Write a built-in procedural motion on the 20-joint skeleton as BVH.")
@click.argument("kind", type=click.Choice(KINDS), required=False)
@click.option(
    "--frames", type=int, default=None, show_default=str(DEFAULTS.frames), help="Frames at 30 fps."
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output BVH file.")
@common_options
@reports_errors
def command(kind, frames, out, seed, config_path, quiet, debug):
    """KIND is one of babble, walk, wave (default babble)."""
    config = load_config(
        stage.MotionConfig, config_path, {"kind": kind, "frames": frames, "seed": seed}, "motion"
    )
    stage.run(out, config)
    if not quiet:
        click.echo(f"wrote {out} ({config.kind}, {config.frames} frames)", err=True)
