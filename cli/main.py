"""`mirrorfit`: the command group."""

import importlib
import sys

import click

from mirrorfit import __version__

# Every subcommand: name -> module with a `command`.
BUILT: dict[str, str] = {
    "motion": "cli.motion",
    "synth": "cli.synth",
    "simulate": "cli.simulate",
    "calibrate": "cli.calibrate",
    "train-seg": "cli.train_seg",
    "segment": "cli.segment",
    "describe": "cli.describe",
    "train-rvm": "cli.train_rvm",
    "reconstruct": "cli.reconstruct",
    "composite": "cli.composite",
    "evaluate": "cli.evaluate",
}


class MirrorfitGroup(click.Group):
    """Loads a subcommand's module only when it runs (heavy imports stay off other commands),
    and reports usage mistakes like every other bad input: one `error:` line, exit status 1."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(BUILT)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in BUILT:
            return importlib.import_module(BUILT[name]).command
        return None

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            click.echo(f"error: {exc.format_message()}", err=True)
            sys.exit(1)
        except click.exceptions.Abort:
            click.echo("error: aborted", err=True)
            sys.exit(1)


@click.group(cls=MirrorfitGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mirrorfit")
def main() -> None:
    """Monocular pose reconstruction and virtual try-on from a marker-suit video."""
