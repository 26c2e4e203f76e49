"""`mirrorfit reconstruct --video V --rvm R --camera C (--seg S | --masks M | --features F)
--out pose.bvh`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.config import load_config
from mirrorfit.reconstruct.config import ReconstructConfig

DEFAULTS = ReconstructConfig()


@click.command(
    help="Reconstruct the 3D pose in every video frame with a trained pose model; "
    "write it as BVH with the training skeleton, one frame per video frame."
)
@click.option("--video", required=True, type=click.Path(), help="Video file or frame folder.")
@click.option("--rvm", required=True, type=click.Path(dir_okay=False), help="rvm.npz model.")
@click.option("--camera", required=True, type=click.Path(dir_okay=False), help="camera.json.")
@click.option("--seg", type=click.Path(dir_okay=False), help="Segmentation model (segment stage).")
@click.option("--masks", type=click.Path(file_okay=False), help="Mask folder (NNNNNN.png).")
@click.option("--features", type=click.Path(dir_okay=False), help="features.npz from describe.")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output BVH.")
@click.option(
    "--no-rigid", is_flag=True, help="Skip the rigid correction onto head, hands and feet."
)
@click.option(
    "--workers",
    type=int,
    default=None,
    show_default=DEFAULTS.workers,
    help="Threads for per-frame features.",
)
@common_options
@reports_errors
def command(
    video, rvm, camera, seg, masks, features, out, no_rigid, workers,
    seed, config_path, quiet, debug,
):  # fmt: skip
    overrides = {"workers": workers, "seed": seed}
    if no_rigid:
        overrides["rigid"] = {"enabled": False}
    config = load_config(ReconstructConfig, config_path, overrides, "reconstruct")
    from mirrorfit.stages import reconstruct as stage  # heavy imports only when it runs

    with ProgressBar(quiet) as bar:
        result = stage.run(video, rvm, camera, out, masks, features, seg, config, bar)
    warning = result.warning()
    if warning:
        click.echo(f"warning: {warning}", err=True)
    if not quiet:
        click.echo(
            f"wrote {out} ({result.n_frames} frames at {result.fps:g} fps; rigid correction "
            f"moved {result.corrected}; {result.frames_per_second:.1f} frames/s, "
            f"{result.cpu_ms_per_frame:.1f} ms CPU per frame)",
            err=True,
        )
