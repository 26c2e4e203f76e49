"""Assertions the CLI tests share."""


def one_error_line(result) -> str:
    """The single `error:` line of a run that failed with exit status 1 (asserted)."""
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 1, result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    return lines[0]
