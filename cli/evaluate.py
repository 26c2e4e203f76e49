"""`mirrorfit evaluate --pred P.bvh [--label L] ... --truth T.bvh [--json J] [--plot F.png]`."""

import click

from cli.common import common_options, reports_errors
from mirrorfit.config import load_config
from mirrorfit.stages import evaluate as stage


@click.command(
    help="Compare predicted BVH poses with the true one: per-joint Euler and geodesic "
    "errors, MPJPE and PA-MPJPE over the limb joints and head."
)
@click.option(
    "--pred",
    "preds",
    required=True,
    multiple=True,
    type=click.Path(dir_okay=False),
    help="A predicted BVH (repeat for several).",
)
@click.option(
    "--label",
    "labels",
    multiple=True,
    help="Name of each --pred in the table and plot, in order (default: the file's stem).",
)
@click.option("--truth", required=True, type=click.Path(dir_okay=False), help="The true BVH.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the figures.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), help="Write a PNG plot.")
@common_options
@reports_errors
def command(preds, labels, truth, json_path, plot_path, seed, config_path, quiet, debug):
    config = load_config(stage.EvaluateConfig, config_path, {}, "evaluate")
    result = stage.run(list(preds), truth, list(labels), json_path, plot_path, config)
    click.echo(result.table)
    if not quiet:
        for what, path in (("figures", json_path), ("plot", plot_path)):
            if path:
                click.echo(f"wrote {what} to {path}", err=True)
