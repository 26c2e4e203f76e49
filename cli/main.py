"""`mirrorfit`: the command group."""

import click

from cli.not_implemented import PENDING, pending_command
from mirrorfit import __version__

BUILT: dict[str, str] = {}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mirrorfit")
def main() -> None:
    """Monocular pose reconstruction and virtual try-on from a marker-suit video."""


def _register() -> None:
    import importlib

    for name, module in BUILT.items():
        main.add_command(importlib.import_module(module).command, name)
    for name, help_text in PENDING.items():
        if name not in BUILT:
            main.add_command(pending_command(name, help_text), name)


_register()
