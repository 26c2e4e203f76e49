"""Options and error handling shared by every subcommand."""

import functools
import sys
from collections.abc import Callable

import click

from mirrorfit.errors import MirrorfitError


def common_options(func: Callable) -> Callable:
    """Add --seed, --config, --quiet and --debug."""
    func = click.option("--debug", is_flag=True, help="Show tracebacks instead of error lines.")(
        func
    )
    func = click.option("--quiet", "-q", is_flag=True, help="No progress bar.")(func)
    func = click.option(
        "--config",
        "config_path",
        type=click.Path(dir_okay=False),
        default=None,
        help="TOML file overriding the defaults in configs/.",
    )(func)
    func = click.option(
        "--seed", type=int, default=None, show_default="0", help="Seed for every random choice."
    )(func)
    return func


def fail(message: str) -> None:
    click.echo(f"error: {message}", err=True)
    sys.exit(1)


def reports_errors(func: Callable) -> Callable:
    """Turn known errors into one `error:` line and exit status 1 (tracebacks with --debug)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        debug = kwargs.get("debug", False)
        try:
            return func(*args, **kwargs)
        except MirrorfitError as exc:
            if debug:
                raise
            fail(str(exc))
        except OSError as exc:
            if debug:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            fail(f"{where}{exc.strerror or exc}")
        except KeyboardInterrupt:
            fail("interrupted")

    return wrapper


class ProgressBar:
    """A progress callback for the library that draws a click bar on a terminal's stderr."""

    def __init__(self, quiet: bool):
        self.enabled = not quiet and sys.stderr.isatty()
        self.bar = None
        self.label = None

    def __call__(self, done: int, total: int | None, label: str) -> None:
        if not self.enabled:
            return
        if self.bar is None or label != self.label:
            self.close()
            self.label = label
            self.bar = click.progressbar(length=total, label=label, file=sys.stderr)
            self.bar.__enter__()
            self.last = 0
        self.bar.update(done - self.last)
        self.last = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
