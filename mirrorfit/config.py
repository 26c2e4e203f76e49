"""Stage configs: one dataclass per stage holds the defaults; TOML files and options override them.

Precedence is command line > `--config FILE.toml` > dataclass defaults. `configs/*.toml`
mirror the defaults (a test keeps them equal).
"""

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from mirrorfit.errors import ConfigError

C = TypeVar("C")


def _coerce(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return from_dict(hint, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in pairs)
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        _, vt = typing.get_args(hint)
        return {k: _coerce(v, vt, f"{where}.{k}") for k, v in value.items()}
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[C], data: dict, where: str = "config", base: C | None = None) -> C:
    """Build `cls` from a plain dict, over `base` (or the defaults); unknown keys are errors."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"{where}: unknown field {unknown[0]!r} (known: {', '.join(sorted(names))})"
        )
    current = base if base is not None else cls()
    changes = {}
    for key, value in data.items():
        hint = hints[key]
        sub = getattr(current, key)
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            changes[key] = from_dict(hint, value, f"{where}.{key}", sub)
        else:
            changes[key] = _coerce(value, hint, f"{where}.{key}")
    config = dataclasses.replace(current, **changes)
    validate = getattr(config, "validate", None)
    if validate is not None:
        validate()
    return config


def read_toml(path: str | Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def load_config(
    cls: type[C], path: str | Path | None = None, overrides: dict | None = None, section: str = ""
) -> C:
    """Defaults, then the TOML file (its `[section]` table when given), then the overrides."""
    config = cls()
    if path is not None:
        data = read_toml(path)
        if section and section in data:
            data = data[section]
        config = from_dict(cls, data, str(path), config)
    if overrides:
        given = {k: v for k, v in overrides.items() if v is not None}
        config = from_dict(cls, given, "option", config)
    return config


def to_dict(config: Any) -> dict:
    """A JSON- and TOML-friendly dict of a config dataclass."""

    def plain(value: Any) -> Any:
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return value

    return plain(dataclasses.asdict(config))
