"""`mirrorfit simulate --pose X.bvh --garment tshirt|dress|FILE --out cloth.npz`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.cloth.params import ARCHES
from mirrorfit.config import load_config
from mirrorfit.stages import simulate as stage

DEFAULTS = stage.SimulateConfig()


@click.command(help="Simulate a garment on the body driven by a BVH and write cloth.npz.")
@click.option("--pose", required=True, type=click.Path(dir_okay=False), help="BVH motion.")
@click.option(
    "--garment",
    default="tshirt",
    show_default=True,
    help="tshirt, dress, or a garment TOML file (see configs/garments/).",
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output cloth.npz.")
@click.option(
    "--export-obj", type=click.Path(file_okay=False), default=None, help="Also an OBJ per frame."
)
@click.option(
    "--export-pc2", type=click.Path(dir_okay=False), default=None, help="Also a PC2 point cache."
)
@click.option(
    "--export-body",
    type=click.Path(file_okay=False),
    default=None,
    help="Also the skinned body as an OBJ per frame.",
)
@click.option(
    "--arch", type=click.Choice(ARCHES), default=None, show_default=DEFAULTS.arch, help="Backend."
)
@click.option(
    "--substeps", type=int, default=None, show_default=DEFAULTS.substeps, help="Steps per frame."
)
@click.option(
    "--fps", type=float, default=None, help="Simulate at this frame rate (default: the BVH's)."
)
@click.option(
    "--cuts",
    default=None,
    help="Frames of the BVH where the pose jumps (e.g. 120,245): the garment is draped afresh "
    "there, as at every jump found ([redrape] in the config).",
)
@common_options
@reports_errors
def command(
    pose, garment, out, export_obj, export_pc2, export_body, arch, substeps, fps, cuts,
    seed, config_path, quiet, debug,
):  # fmt: skip
    config = load_config(
        stage.SimulateConfig,
        config_path,
        {"arch": arch, "substeps": substeps, "fps": fps, "seed": seed},
        "simulate",
    )
    named = stage.parse_cuts(cuts)
    with ProgressBar(quiet) as bar:
        report = stage.run(
            pose, garment, out, config, export_obj, export_pc2, export_body, bar, named
        )
    if not quiet:
        click.echo(
            f"wrote {out}: {report.frames} frames, {report.render_vertices} vertices "
            f"({report.vertices} simulated), {report.substeps} substeps on {report.arch}; "
            f"{report.frames_per_second:.1f} frames/s after {report.compile_s:.1f} s compiling",
            err=True,
        )
        if report.redrape_frames:
            frames = ", ".join(str(f) for f in report.redrape_frames)
            click.echo(
                f"re-draped at {len(report.redrape_frames)} cut(s), frames {frames} "
                f"({report.named_cuts} named by --cuts)",
                err=True,
            )
