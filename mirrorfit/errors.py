"""Errors the CLI turns into one `error:` line; anything else is a bug and keeps its traceback."""


class MirrorfitError(Exception):
    """A problem with the user's input or environment, explained in its message."""


class InputError(MirrorfitError):
    """An input file is missing, unreadable or malformed."""

    def __init__(self, path, problem: str, line: int | None = None):
        where = f"{path}" if line is None else f"{path}, line {line}"
        super().__init__(f"{where}: {problem}")
        self.path = path
        self.line = line


class OutputError(MirrorfitError):
    """An output location cannot be written."""


class ConfigError(MirrorfitError):
    """A config file or option has a bad field."""
