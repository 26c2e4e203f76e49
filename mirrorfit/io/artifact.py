"""Versioned npz artifacts (SPEC.md: `format`, `format_version`, no pickles): one reader.

Every artifact's loader starts here, so a missing, unreadable, foreign or newer file is
refused with the same clear InputError whatever the artifact.
"""

import zipfile
from pathlib import Path

import numpy as np

from mirrorfit.errors import InputError


def read_artifact(path: str | Path, fmt: str, max_version: int, what: str) -> dict:
    """The arrays of a `fmt` npz of format_version <= max_version.

    what: the artifact with its article, as error lines name it ("a features file").
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(path, f"not a readable npz file ({exc})") from None
    found = str(arrays["format"]) if "format" in arrays else None
    if found != fmt:
        raise InputError(path, f"not {what} (format {found}, expected {fmt})")
    try:
        version = int(arrays.get("format_version", 0))
    except (TypeError, ValueError):
        raise InputError(path, "format_version is not a number") from None
    if version > max_version:
        raise InputError(
            path,
            f"format_version {version} is newer than this mirrorfit reads ({max_version});"
            " upgrade mirrorfit",
        )
    return arrays
