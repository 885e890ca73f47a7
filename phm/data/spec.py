"""Checked reading of TOML specifications (recipes, import specs): every error names the file
and the dotted key, the value and the rule."""

from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["SpecContext", "REQUIRED", "read_toml"]

def read_toml(path, what: str) -> tuple[str, dict[str, Any]]:
    """(text, table) of the TOML file ``path``; ``what`` names it in the errors ("recipe",
    "import spec"): a ValueError naming the file for a missing or unreadable file, text that is
    not UTF-8 (with the byte offset) or is not valid TOML."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"{path}: {what} file not found") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a directory, not a {what} file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start} ({exc.reason}); "
                         f"save the {what} as UTF-8") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None


#: The default of a key that must be given.
REQUIRED = object()
_REQUIRED = REQUIRED


class SpecContext:
    """Reads the values of a TOML table, checking each; every error names the file (``where``)
    and the dotted key, the value and the rule."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, key: str, value: Any, rule: str):
        raise ValueError(f"{self.where}: key {key!r}: value {value!r} {rule}")

    def table(self, data: Any, key: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(data, dict):
            self.fail(key, data, "must be a table")
        unknown = [k for k in data if k not in allowed]
        if unknown:
            full = f"{key}.{unknown[0]}" if key else unknown[0]
            raise ValueError(f"{self.where}: unknown key {full!r} (allowed in {'[' + key + ']' if key else 'the top level'}"
                             f": {', '.join(allowed)})")
        return data

    def get(self, d: dict, key: str, prefix: str, default=_REQUIRED, doc: str = ""):
        full = f"{prefix}.{key}" if prefix else key
        if key not in d:
            if default is _REQUIRED:
                raise ValueError(f"{self.where}: key {full!r} is required{' (' + doc + ')' if doc else ''}")
            return default, full
        return d[key], full

    def number(self, d: dict, key: str, prefix: str = "", default=_REQUIRED, *, lo=None, hi=None,
               lo_open=False, unit="", integer=False, doc="") -> Any:
        value, full = self.get(d, key, prefix, default, doc)
        if value is default and default is not _REQUIRED:
            return value
        return self.check_number(full, value, lo=lo, hi=hi, lo_open=lo_open, unit=unit, integer=integer)

    def check_number(self, full, value, *, lo=None, hi=None, lo_open=False, unit="", integer=False):
        u = f" {unit}" if unit else ""
        if integer:
            if isinstance(value, bool) or not isinstance(value, int):
                self.fail(full, value, "must be an integer")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(full, value, "must be a number")
        if isinstance(value, float) and not math.isfinite(value) or not integer and abs(value) > sys.float_info.max:
            self.fail(full, value, "must be finite")
        if lo is not None and (value <= lo if lo_open else value < lo):
            self.fail(full, value, f"must be {'>' if lo_open else '>='} {lo}{u}")
        if hi is not None and value > hi:
            self.fail(full, value, f"must be <= {hi}{u}")
        return value if integer else float(value)

    def string(self, d: dict, key: str, prefix: str = "", default=_REQUIRED, *, choices=None, doc="") -> Any:
        value, full = self.get(d, key, prefix, default, doc)
        if value is default and default is not _REQUIRED:
            return value
        if not isinstance(value, str):
            self.fail(full, value, "must be a string")
        if choices is not None and value not in choices:
            self.fail(full, value, f"must be one of {list(choices)}")
        if choices is None and not value.strip():
            self.fail(full, value, "must not be empty")
        return value

    def boolean(self, d: dict, key: str, prefix: str = "", default=_REQUIRED) -> Any:
        value, full = self.get(d, key, prefix, default)
        if value is default and default is not _REQUIRED:
            return value
        if not isinstance(value, bool):
            self.fail(full, value, "must be true or false")
        return value

    def numbers(self, d: dict, key: str, prefix: str = "", default=_REQUIRED, *, what="grid", **kw) -> Any:
        value, full = self.get(d, key, prefix, default)
        if value is default and default is not _REQUIRED:
            return value
        if not isinstance(value, list):
            self.fail(full, value, "must be a list of numbers")
        if not value:
            raise ValueError(f"{self.where}: key {full!r}: the list is empty (a {what} needs at least one value)")
        return tuple(self.check_number(f"{full}[{i}]", v, **kw) for i, v in enumerate(value))

    def tables(self, d: dict, key: str, prefix: str = "", default=_REQUIRED) -> Any:
        value, full = self.get(d, key, prefix, default)
        if value is default and default is not _REQUIRED:
            return value
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.fail(full, value, "must be an array of tables ([[...]])")
        if not value:
            raise ValueError(f"{self.where}: key {full!r}: the array is empty (at least one entry is needed)")
        return value
