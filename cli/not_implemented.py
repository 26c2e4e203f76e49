"""Subcommands of SPEC.md that are registered but not built yet."""

import click

from cli.common import fail

PENDING = {
    "calibrate": "Calibrate a camera from a checkerboard video.",
    "simulate": "Simulate a garment on the posed body.",
    "composite": "Composite the rendered garment into the video.",
}


def pending_command(name: str, help_text: str) -> click.Command:
    @click.command(
        name=name,
        help=f"{help_text} (not implemented yet)",
        context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
    )
    @click.pass_context
    def command(ctx: click.Context) -> None:
        fail(f"{name} is not implemented yet")

    return command
