"""Config dataclasses from TOML tables: the one reader every package's config uses.

Each package keeps its own config dataclass and error class; these two functions build the
dataclass from a mapping (unknown keys are an error naming them) and read one table of a TOML
file. :mod:`tracker.settings` reads a whole ``qftrack track`` config (every table, with type
checks) on top of the package configs.
"""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping, TypeVar

__all__ = ["dataclass_from_mapping", "read_toml", "toml_table"]

T = TypeVar("T")


def dataclass_from_mapping(cls: type[T], values: Mapping[str, Any], error: type[Exception],
                           where: str) -> T:
    """``cls(**values)``; keys that are not fields of ``cls`` raise ``error`` naming them
    (``"{where}: unknown field(s) 'a', 'b'"``)."""
    unknown = sorted(set(values) - {f.name for f in fields(cls)})
    if unknown:
        raise error(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
    return cls(**dict(values))


def read_toml(path: str | Path, error: type[Exception]) -> dict[str, Any]:
    """The TOML file ``path`` as a dict; an unreadable file or bad TOML raises ``error`` naming
    the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such configuration file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read config: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file") from None


def toml_table(path: str | Path, table: str, error: type[Exception]) -> dict[str, Any]:
    """The ``[table]`` table of the TOML file ``path`` (the whole file if it has none)."""
    data = read_toml(path, error)
    return data.get(table, data)
