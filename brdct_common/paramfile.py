"""Validated loading of TOML parameter files.

Every bench variant and firmware calibration is one TOML file. This module reads it with
``tomllib`` and gives typed accessors that fail with a message naming the file, the section,
the key and the offending value, and that reject keys nobody reads (a typo in a parameter name
must not silently fall back to a default).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any


class ParamError(ValueError):
    """A parameter file is missing, malformed or holds an impossible value."""


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; errors name the file (and the line for syntax errors)."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParamError(f"{p}: parameter file not found") from None
    except IsADirectoryError:
        raise ParamError(f"{p}: is a directory, expected a TOML parameter file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{p}: not valid TOML: {exc}") from None


class Section:
    """Typed, validated access to one table of a parameter file.

    Call :meth:`finish` after reading all keys: it rejects keys that were never read.
    """

    def __init__(self, data: dict[str, Any], source: str, name: str):
        self._source = source
        self._name = name
        if name:
            if name not in data:
                raise ParamError(f"{source}: missing section [{name}]")
            table = data[name]
            if not isinstance(table, dict):
                raise ParamError(f"{source}: [{name}] must be a table")
        else:
            table = data
        self._table = table
        self._read: set[str] = set()

    def _where(self, key: str) -> str:
        return f"{self._source}: [{self._name}].{key}" if self._name else f"{self._source}: {key}"

    def _get(self, key: str) -> Any:
        self._read.add(key)
        if key not in self._table:
            raise ParamError(f"{self._where(key)}: missing")
        return self._table[key]

    def has(self, key: str) -> bool:
        return key in self._table

    def number(self, key: str, *, minimum: float | None = None, maximum: float | None = None,
               exclusive_min: bool = False) -> float:
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(f"{self._where(key)}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{self._where(key)}: must be finite, got {value!r}")
        if minimum is not None:
            if exclusive_min and value <= minimum:
                raise ParamError(f"{self._where(key)}: must be > {minimum}, got {value!r}")
            if not exclusive_min and value < minimum:
                raise ParamError(f"{self._where(key)}: must be >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise ParamError(f"{self._where(key)}: must be <= {maximum}, got {value!r}")
        return value

    def positive(self, key: str, *, maximum: float | None = None) -> float:
        return self.number(key, minimum=0.0, exclusive_min=True, maximum=maximum)

    def nonnegative(self, key: str, *, maximum: float | None = None) -> float:
        return self.number(key, minimum=0.0, maximum=maximum)

    def integer(self, key: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(f"{self._where(key)}: expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise ParamError(f"{self._where(key)}: must be >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise ParamError(f"{self._where(key)}: must be <= {maximum}, got {value!r}")
        return value

    def choice(self, key: str, choices: tuple[str, ...]) -> str:
        value = self._get(key)
        if value not in choices:
            raise ParamError(f"{self._where(key)}: expected one of {', '.join(choices)}, got {value!r}")
        return value

    def error(self, key: str, message: str) -> ParamError:
        """A ParamError located at ``key`` (for cross-field checks)."""
        return ParamError(f"{self._where(key)}: {message}")

    def finish(self, ignore: tuple[str, ...] = ()) -> None:
        unknown = [k for k in self._table if k not in self._read and k not in ignore
                   and not isinstance(self._table[k], dict)]
        if unknown:
            raise ParamError(f"{self._where(unknown[0])}: unknown parameter "
                             f"(known: {', '.join(sorted(self._read))})")
