"""`mirrorfit composite --video V --cloth C --camera K [--pose P] --out out.mp4`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.composite.config import MESHES, PRESETS, CompositeConfig, load_composite_config

DEFAULTS = CompositeConfig()


@click.command(
    help="Render the simulated garment from the camera and blend it into the video (H.264)."
)
@click.option("--video", required=True, type=click.Path(), help="Input video or frame folder.")
@click.option("--cloth", required=True, type=click.Path(dir_okay=False), help="cloth.npz.")
@click.option("--camera", required=True, type=click.Path(dir_okay=False), help="camera.json.")
@click.option(
    "--pose",
    type=click.Path(dir_okay=False),
    default=None,
    help="BVH driving the body that occludes the garment (limbs in front hide it).",
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output .mp4.")
@click.option(
    "--debug-out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also a video with the mask's outline, detected markers and the reprojected skeleton.",
)
@click.option(
    "--masks", type=click.Path(file_okay=False), default=None, help="Mask folder (debug video)."
)
@click.option(
    "--features",
    type=click.Path(dir_okay=False),
    default=None,
    help="features.npz with detected markers (debug video).",
)
@click.option(
    "--samples",
    type=int,
    default=None,
    show_default=str(DEFAULTS.samples),
    help="MSAA samples on the garment (1, 2, 4, 8).",
)
@click.option(
    "--mesh",
    type=click.Choice(MESHES),
    default=None,
    show_default=DEFAULTS.mesh,
    help="render: the smooth render mesh; proxy: the simulated mesh; auto: proxy when small.",
)
@click.option(
    "--preset",
    type=click.Choice(PRESETS),
    default=None,
    show_default=DEFAULTS.preset,
    help="x264 preset.",
)
@click.option("--crf", type=int, default=None, show_default=str(DEFAULTS.crf), help="x264 quality.")
@common_options
@reports_errors
def command(
    video, cloth, camera, pose, out, debug_out, masks, features, samples, mesh, preset, crf,
    seed, config_path, quiet, debug,
):  # fmt: skip
    overrides = {"samples": samples, "mesh": mesh, "preset": preset, "crf": crf, "seed": seed}
    config = load_composite_config(config_path, overrides)
    from mirrorfit.stages import composite as stage  # the renderer's imports load only when needed

    with ProgressBar(quiet) as bar:
        report = stage.run(
            video, cloth, camera, out, pose, debug_out, masks, features, config, progress=bar
        )
    if not quiet:
        width, height = report.size
        click.echo(
            f"wrote {out} ({report.n_frames} frames, {width}x{height}, {report.mesh} mesh,"
            f" {report.frames_per_second:.1f} frames/s)",
            err=True,
        )
