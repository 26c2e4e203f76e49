"""`mirrorfit train-seg --video V --masks M [--frames A:B] --out seg.npz`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.config import load_config
from mirrorfit.segment.config import TablesConfig


@click.command(
    help="Learn the segmentation lookup tables (colour, neighbourhood, gradient, motion, "
    "temporal) from the frames of a video that have a mask; write seg.npz."
)
@click.option("--video", required=True, type=click.Path(), help="Video file or frame folder.")
@click.option(
    "--masks", required=True, type=click.Path(), help="Mask folder (000000.png = frame 0)."
)
@click.option(
    "--frames", default=None, help="Learn only from frames A:B (B excluded) that have a mask."
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output seg.npz.")
@common_options
@reports_errors
def command(video, masks, frames, out, seed, config_path, quiet, debug):
    config = load_config(TablesConfig, config_path, None, "train_seg")
    from mirrorfit.stages import train_seg as stage

    with ProgressBar(quiet) as bar:
        report = stage.run(video, masks, out, config, frames, progress=bar)
    if not quiet:
        click.echo(
            f"wrote {out}: tables from {report.masked_frames} masked frames "
            f"({report.first}..{report.last}) in {report.seconds:.1f} s",
            err=True,
        )
