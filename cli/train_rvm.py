"""`mirrorfit train-rvm --features F --pose truth.bvh --camera C [...] --out rvm.npz`."""

import click

from cli.common import ProgressBar, common_options, fail, reports_errors
from mirrorfit.config import load_config
from mirrorfit.rvm.config import TrainRVMConfig
from mirrorfit.rvm.descriptors import KINDS
from mirrorfit.rvm.regressor import KERNELS

DEFAULTS = TrainRVMConfig()
FILE = click.Path(dir_okay=False)


@click.command(
    help="Train the RVM pose regressor on clips: features.npz (from describe), the true pose "
    "BVH and the camera, one triple per clip (repeat the three options, in order)."
)
@click.option("--features", multiple=True, required=True, type=FILE, help="features.npz.")
@click.option("--pose", multiple=True, required=True, type=FILE, help="True pose BVH.")
@click.option("--camera", multiple=True, required=True, type=FILE, help="camera.json.")
@click.option("--out", required=True, type=FILE, help="Output model rvm.npz.")
@click.option(
    "--descriptor",
    type=click.Choice(KINDS),
    default=None,
    show_default=DEFAULTS.descriptor.kind,
    help="Frame descriptor.",
)
@click.option(
    "--basis",
    type=int,
    default=None,
    show_default=DEFAULTS.regressor.n_basis,
    help="S: candidate basis functions.",
)
@click.option(
    "--kernel",
    type=click.Choice(KERNELS),
    default=None,
    show_default=DEFAULTS.regressor.kernel,
    help="RVM kernel of the descriptor distance.",
)
@click.option(
    "--video",
    multiple=True,
    type=click.Path(),
    help="The clip's video (or folder of frames), to train the skin classifier (one per "
    "triple, with --skin-masks).",
)
@click.option(
    "--skin-masks",
    multiple=True,
    type=click.Path(file_okay=False),
    help="The clip's skin mask folder (synth's skin/), one per --video.",
)
@common_options
@reports_errors
def command(
    features, pose, camera, out, descriptor, basis, kernel, video, skin_masks,
    seed, config_path, quiet, debug,
):  # fmt: skip
    if not len(features) == len(pose) == len(camera):
        fail(
            f"give --features, --pose and --camera once per clip: got {len(features)}, "
            f"{len(pose)} and {len(camera)}"
        )
    if len(video) != len(skin_masks) or (video and len(video) != len(features)):
        fail(
            f"give --video and --skin-masks once per clip or not at all: got {len(video)} and "
            f"{len(skin_masks)} for {len(features)} clips"
        )
    overrides = {"seed": seed, "descriptor": {}, "regressor": {}}
    if descriptor is not None:
        overrides["descriptor"]["kind"] = descriptor
    if basis is not None:
        overrides["regressor"]["n_basis"] = basis
    if kernel is not None:
        overrides["regressor"]["kernel"] = kernel
    config = load_config(TrainRVMConfig, config_path, overrides, "train_rvm")
    from mirrorfit.stages import train_rvm as stage

    videos = list(video) or [None] * len(features)
    skins = list(skin_masks) or [None] * len(features)
    clips = [
        stage.Clip(f, p, c, v, s)
        for f, p, c, v, s in zip(features, pose, camera, videos, skins, strict=True)
    ]
    with ProgressBar(quiet) as bar:
        result = stage.run(clips, out, config, progress=bar)
    if quiet:
        return
    left_out = result.n_frames - result.n_trained
    seconds = result.seconds
    click.echo(
        f"wrote {out}: {result.n_trained} training frames from {len(clips)} clip(s)"
        f" ({left_out} without a person left out); {config.descriptor.kind} descriptor of"
        f" {result.n_features} values; {result.n_relevant} of {result.n_basis} basis functions"
        f" relevant{'' if result.converged else ' (not converged)'};"
        f" {'skin classifier trained; ' if result.skin else ''}"
        f"trained in {seconds['total']:.1f} s (descriptors {seconds['descriptor']:.1f} s,"
        f" RVM {seconds['regressor']:.1f} s)"
    )
