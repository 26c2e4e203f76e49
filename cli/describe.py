"""`mirrorfit describe --video V --masks M --out features.npz`."""

import click

from cli.common import ProgressBar, common_options, reports_errors
from mirrorfit.synth.config import parse_frames


def frame_list(frames: list[int], limit: int = 12) -> str:
    """'3, 7-9, 12' (runs joined), the first `limit` runs, then how many more frames."""
    runs = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:limit])
    rest = sum(b - a + 1 for a, b in runs[limit:])
    return text + (f" and {rest} more" if rest else "")


@click.command(
    help="Per-frame raw features of a video and its person masks (markers, silhouette box, "
    "HOG block histograms, contour samples) into features.npz."
)
@click.option("--video", required=True, type=click.Path(), help="Video file or frame folder.")
@click.option(
    "--masks", required=True, type=click.Path(file_okay=False), help="Mask folder (NNNNNN.png)."
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Output features.npz.")
@click.option(
    "--frames", default=None, help="Video frames A:B only (B excluded; either may be left out)."
)
@common_options
@reports_errors
def command(video, masks, out, frames, seed, config_path, quiet, debug):
    from mirrorfit.stages import describe as stage

    config = stage.load_describe_config(config_path)
    start, stop = parse_frames(frames) if frames else (0, None)
    with ProgressBar(quiet) as bar:
        report = stage.run(video, masks, out, config, (start, stop), progress=bar)
    if report.no_person:
        click.echo(
            f"warning: no person in {len(report.no_person)} of {report.n_frames} frames: "
            f"{frame_list(report.no_person)}",
            err=True,
        )
    if not quiet:
        click.echo(
            f"wrote {out} ({report.n_frames} frames, {report.n_markers / report.n_frames:.1f} "
            f"markers per frame, {report.frames_per_second:.1f} frames/s)",
            err=True,
        )
