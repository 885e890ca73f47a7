"""Self-checking parameter objects: field specifications and the ``Validated`` mixin.

A frozen dataclass that inherits ``Validated`` checks itself on construction: every field
whose metadata is a ``field_spec`` must be a finite number in its range (an integer where
the spec says so; None where it is optional), then ``check_rules`` applies the cross-field
rules. A violation raises ``ValueError`` naming ``Class.field``, the value and the rule.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

__all__ = ["field_spec", "Validated"]


def field_spec(lo: float | None, hi: float | None, unit: str, doc: str, *, lo_open: bool = False,
               integer: bool = False, optional: bool = False) -> dict[str, Any]:
    """Field metadata: allowed range [lo, hi] (``lo_open``: (lo, hi]; None: unbounded), unit,
    description; ``integer`` requires an int, ``optional`` also allows None."""
    meta = {"range": (lo, hi), "lo_open": lo_open, "unit": unit, "doc": doc}
    if integer:
        meta["integer"] = True
    if optional:
        meta["optional"] = True
    return meta


def _check_field(owner: str, f: dataclasses.Field, value: Any) -> None:
    """Raise ValueError unless ``value`` satisfies the field's ``field_spec``."""
    meta = f.metadata
    if meta.get("integer") and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f"{owner}.{f.name}: value {value!r} must be an integer")
    if "range" not in meta or (value is None and meta.get("optional")):
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{owner}.{f.name}: value {value!r} is not a number ({meta['doc']})")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{f.name}: value {value!r} must be finite")
    lo, hi = meta["range"]
    unit = meta["unit"]
    if lo is not None:
        if meta["lo_open"] and not value > lo:
            raise ValueError(f"{owner}.{f.name}: value {value!r} {unit} must be > {lo} {unit}")
        if not meta["lo_open"] and not value >= lo:
            raise ValueError(f"{owner}.{f.name}: value {value!r} {unit} must be >= {lo} {unit}")
    if hi is not None and not value <= hi:
        raise ValueError(f"{owner}.{f.name}: value {value!r} {unit} must be <= {hi} {unit}")


class Validated:
    """Mixin of frozen dataclasses: checks every field against its ``field_spec`` on
    construction, then ``check_rules``."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            _check_field(owner, f, getattr(self, f.name))
        self.check_rules()

    def check_rules(self) -> None:
        """Cross-field rules (override to add them); raise ValueError naming the field."""

    def replace(self, **changes: Any):
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a nested dict (``dataclasses.asdict``)."""
        return dataclasses.asdict(self)
