"""Progress reporting: the library calls a callback, the CLI draws the bar."""

from collections.abc import Callable

# progress(done, total, label): called by long stages; total may be None when unknown.
Progress = Callable[[int, int | None, str], None]


def no_progress(done: int, total: int | None, label: str) -> None:
    """The default callback: report nothing."""
