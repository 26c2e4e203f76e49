"""`mirrorfit segment --video V --model seg.npz --out MASKDIR [--frames A:B]`."""

import json

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.config import load_config
from mirrorfit.segment.config import SegmentConfig


@click.command(
    help="Segment the person in every frame with a model from train-seg; write one PNG mask "
    "per frame (000000.png, 255 = person) into MASKDIR."
)
@click.option("--video", required=True, type=click.Path(), help="Video file or frame folder.")
@click.option("--model", "model", required=True, type=click.Path(dir_okay=False), help="seg.npz.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Mask folder.")
@click.option("--frames", default=None, help="Segment only frames A:B (B excluded).")
@click.option(
    "--timings", is_flag=True, help="Also print the milliseconds per frame of each part (JSON)."
)
@common_options
@reports_errors
def command(video, model, out, frames, timings, seed, config_path, quiet, debug):
    config = load_config(SegmentConfig, config_path, None, "segment")
    from mirrorfit.stages import segment as stage

    with ProgressBar(quiet) as bar:
        report = stage.run(video, model, out, config, frames, progress=bar)
    if not quiet:
        click.echo(
            f"wrote {report.frames} masks to {out} ({report.frames_per_second:.1f} frames/s)",
            err=True,
        )
    if timings:
        parts = {k: round(1000 * v, 2) for k, v in report.parts.items() if "nodes" not in k}
        parts["nodes"] = {k: round(v) for k, v in report.parts.items() if "nodes" in k}
        click.echo(
            json.dumps(
                {
                    "frames_per_second": report.frames_per_second,
                    "background_frames": report.background_frames,
                    "ms": parts,
                }
            ),
            err=True,
        )
