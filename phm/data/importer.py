"""Import a user's own recordings (CSV or Parquet tables) into the project's format.

A source is one table file or a folder of them (``*.csv``, ``*.parquet``): one file per
recording (its id is the file stem) or tables holding several recordings, told apart by a
recording column. An import spec (TOML, docs/user-guide.md "Your own recordings") says which
column is which project channel and in which unit, how the samples are timed (a sample rate or a
time column), the gear train, and the labels and conditions. ``import_recordings`` writes one MCAP
file per recording (float channels of role ``sensor`` in the project's units), ``manifest.jsonl``
and ``dataset.json``, so that ``phm dataset verify`` and every command that reads datasets work
on the result as on a generated dataset.

Timing: with a time column, the times must increase; the sample rate is the median step's
(unless ``source.sample_rate_hz`` is also given, and then they must agree within
``RATE_TOLERANCE``); a step longer than ``MAX_GAP_SAMPLES`` median steps is a gap and an error.
If any step differs from the median by more than ``JITTER_TOLERANCE`` of it, every channel is
resampled onto the uniform grid ``t0 + k / rate`` (``t0`` the first time, up to the last time) by
linear interpolation (an angle channel is unwrapped first and stays unwrapped); otherwise the
samples are kept as they are. The summary says how many recordings were resampled and the largest
jitter.

Nothing is written before every file has been read and checked: a problem anywhere is a
``ValueError`` naming the spec key (or the file) and the rule. Each file is written atomically;
the manifest and ``dataset.json`` come last (a folder without them is an interrupted import).
"""

from __future__ import annotations

import io
import json
import math
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pandas as pd

from phm.data.format import (
    FORMAT_VERSION,
    Channel,
    Recording,
    atomic_write_bytes,
    encode_recording,
    read_info,
    sha256_hex,
)
from phm.data.gear_train import GearTrain
from phm.data.manifest import DATASET_NAME, MANIFEST_NAME, entry_from_info, write_manifest
from phm.data.spec import SpecContext, read_toml
from simulator.version import package_version

__all__ = ["import_recordings", "load_import_spec", "import_spec_from_dict", "ImportSpec", "ChannelSpec",
           "ImportSummary", "UNITS", "CHANNEL_UNITS", "JITTER_TOLERANCE", "MAX_GAP_SAMPLES", "RATE_TOLERANCE"]

#: Source units the importer understands: unit -> (the project's unit, factor); project value =
#: source value x factor.
UNITS: dict[str, tuple[str, float]] = {
    "A": ("A", 1.0), "mA": ("A", 1e-3),
    "V": ("V", 1.0), "mV": ("V", 1e-3),
    "rad": ("rad", 1.0), "mrad": ("rad", 1e-3), "deg": ("rad", math.pi / 180.0),
    "rad/s": ("rad/s", 1.0), "rpm": ("rad/s", 2.0 * math.pi / 60.0), "rev/s": ("rad/s", 2.0 * math.pi),
    "deg/s": ("rad/s", math.pi / 180.0),
    "N m": ("N m", 1.0), "N mm": ("N m", 1e-3), "kN m": ("N m", 1e3),
    "s": ("s", 1.0), "ms": ("s", 1e-3), "us": ("s", 1e-6),
}
#: The project's sensor channels (the names the features read) and their units.
CHANNEL_UNITS: dict[str, str] = {
    "ia": "A", "ib": "A", "ic": "A", "bus_current": "A", "bus_voltage": "V", "motor_angle": "rad",
    "motor_speed": "rad/s", "carrier_speed": "rad/s", "output_torque": "N m",
}
#: A time step further than this fraction of the median step from it makes the importer resample.
JITTER_TOLERANCE = 0.01
#: A time step longer than this many median steps is a gap (an error).
MAX_GAP_SAMPLES = 3.0
#: Largest relative difference between ``source.sample_rate_hz`` and the time column's rate.
RATE_TOLERANCE = 1e-3
#: Significant digits of a sample rate estimated from a time column (drops float noise).
_RATE_DIGITS = 12
_READERS = {".csv": pd.read_csv, ".parquet": pd.read_parquet}
_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TOP = ("name", "description", "source", "channels", "gear_train", "labels", "label_columns", "conditions",
        "condition_columns", "recordings")
_KINDS = ("labels", "conditions")
#: The copy of the spec in the dataset folder.
SPEC_COPY = "import-spec.toml"


# --------------------------------------------------------------------------------------
# The spec
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelSpec:
    """One project channel: its source ``column``, the column's ``unit`` and an optional
    ``scale`` applied before the unit conversion."""

    name: str
    column: str
    unit: str
    scale: float = 1.0

    @property
    def project_unit(self) -> str:
        return CHANNEL_UNITS[self.name]

    @property
    def factor(self) -> float:
        """Project value = source value x factor."""
        return self.scale * UNITS[self.unit][1]


@dataclass(frozen=True)
class ImportSpec:
    """A validated import spec (``load_import_spec``)."""

    channels: tuple[ChannelSpec, ...]
    gear_train: dict[str, Any]
    sample_rate_hz: float | None = None
    time_column: str | None = None
    time_unit: str | None = None
    recording_column: str | None = None
    labels: dict[str, Any] = field(default_factory=dict)
    label_columns: dict[str, str] = field(default_factory=dict)
    conditions: dict[str, Any] = field(default_factory=dict)
    condition_columns: dict[str, str] = field(default_factory=dict)
    recordings: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    name: str | None = None
    description: str = ""
    where: str = "spec"
    source_text: str = ""  # the TOML text (empty for a spec given as a dict)
    sha256: str = ""  # of the TOML text (of the canonical JSON of a spec given as a dict)

    def columns_of(self, kind: str) -> dict[str, str]:
        return self.label_columns if kind == "labels" else self.condition_columns


def load_import_spec(path) -> ImportSpec:
    """Read and validate an import spec TOML file (ValueError naming the file and key)."""
    path = Path(path)
    text, data = read_toml(path, "import spec")
    return import_spec_from_dict(data, f"spec {path}", source_text=text)


def import_spec_from_dict(data: dict, where: str = "spec", source_text: str = "") -> ImportSpec:
    """Validate a parsed import spec; ``where`` names it in the errors."""
    c = SpecContext(where)
    c.table(data, "", _TOP)
    source = c.table(data.get("source", {}), "source", ("recording_column", "time_column", "time_unit",
                                                        "sample_rate_hz"))
    rate = c.number(source, "sample_rate_hz", "source", None, lo=0.0, lo_open=True, unit="Hz")
    time_column = c.string(source, "time_column", "source", None)
    time_units = [u for u, (to, _) in UNITS.items() if to == "s"]
    time_unit = c.string(source, "time_unit", "source", None, choices=time_units)
    if time_column is not None and time_unit is None:
        raise ValueError(f"{where}: key 'source.time_unit' is required with source.time_column "
                         f"(one of {time_units})")
    if time_column is None and time_unit is not None:
        c.fail("source.time_unit", time_unit, "needs source.time_column (the column it is the unit of)")
    if rate is None and time_column is None:
        raise ValueError(f"{where}: neither 'source.sample_rate_hz' nor 'source.time_column' is given: one of them "
                         "must say when the samples were taken")
    channels = c.table(data.get("channels", {}), "channels", tuple(CHANNEL_UNITS))
    if not channels:
        raise ValueError(f"{where}: key 'channels': at least one channel table [channels.<name>] is needed "
                         f"(names: {', '.join(CHANNEL_UNITS)})")
    name = c.string(data, "name", default=None)
    if name is not None and not _ID_RE.match(name):
        c.fail("name", name, f"must match {_ID_RE.pattern} (the dataset name)")
    spec = ImportSpec(
        channels=tuple(_channel_spec(c, k, v) for k, v in channels.items()), gear_train=_gear_train(data, where),
        sample_rate_hz=rate, time_column=time_column, time_unit=time_unit,
        recording_column=c.string(source, "recording_column", "source", None),
        labels=_values(c, data, "labels"), label_columns=_columns(c, data, "label_columns"),
        conditions=_values(c, data, "conditions"), condition_columns=_columns(c, data, "condition_columns"),
        recordings=_per_recording(c, data), name=name, description=c.string(data, "description", default=""),
        where=where, source_text=source_text,
        sha256=sha256_hex((source_text or json.dumps(data, sort_keys=True, default=str)).encode("utf-8")))
    for kind in _KINDS:
        _check_given_once(spec, kind)
    return spec


def _check_given_once(spec: ImportSpec, kind: str) -> None:
    """A label (condition) comes from one place: the constant table, a column, or per recording."""
    fixed = {k: f"{kind}.{k}" for k in getattr(spec, kind)}
    columns = {k: f"{kind[:-1]}_columns.{k}" for k in spec.columns_of(kind)}
    twice = [(fixed[k], columns[k]) for k in columns if k in fixed]
    given = {**columns, **fixed}
    twice += [(given[k], f"recordings.{rid}.{kind}.{k}") for rid, r in spec.recordings.items() for k in r[kind]
              if k in given]
    if twice:
        a, b = twice[0]
        raise ValueError(f"{spec.where}: keys {a!r} and {b!r} both give {kind[:-1]} {a.rsplit('.', 1)[1]!r} "
                         "(contradictory: give it in one place)")


def _channel_spec(c: SpecContext, name: str, table: Any) -> ChannelSpec:
    prefix = f"channels.{name}"
    c.table(table, prefix, ("column", "unit", "scale"))
    target = CHANNEL_UNITS[name]
    allowed = [u for u, (to, _) in UNITS.items() if to == target]
    unit = c.string(table, "unit", prefix)
    if unit not in allowed:
        c.fail(f"{prefix}.unit", unit, f"must be one of {allowed} (the units convertible to {target!r}, the unit of "
                                       f"channel {name!r})")
    scale = c.number(table, "scale", prefix, 1.0)
    if scale == 0.0:
        c.fail(f"{prefix}.scale", scale, "must not be 0")
    return ChannelSpec(name, c.string(table, "column", prefix), unit, scale)


def _gear_train(data: dict, where: str) -> dict[str, Any]:
    return GearTrain.from_metadata(data.get("gear_train"), f"{where}: key 'gear_train'").to_metadata()


def _any_table(c: SpecContext, data: dict, key: str, prefix: str = "") -> dict:
    """``data[key]`` (default empty): a table with keys of the user's choosing."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        c.fail(f"{prefix}.{key}" if prefix else key, value, "must be a table")
    return value


def _values(c: SpecContext, data: dict, kind: str, prefix: str = "") -> dict[str, Any]:
    full = f"{prefix}.{kind}" if prefix else kind
    table = _any_table(c, data, kind, prefix)
    return {k: _checked(kind, k, v, f"{c.where}: key '{full}.{k}'") for k, v in table.items()}


def _columns(c: SpecContext, data: dict, key: str) -> dict[str, str]:
    table = _any_table(c, data, key)
    return {k: c.string(table, k, key) for k in table}


def _per_recording(c: SpecContext, data: dict) -> dict[str, dict[str, dict[str, Any]]]:
    out = {}
    for rid, table in _any_table(c, data, "recordings").items():
        prefix = f"recordings.{rid}"
        c.table(table, prefix, _KINDS)
        out[rid] = {kind: _values(c, table, kind, prefix) for kind in _KINDS}
    return out


# --------------------------------------------------------------------------------------
# Labels and conditions
# --------------------------------------------------------------------------------------


def _checked(kind: str, key: str, value: Any, where: str) -> Any:
    """A label or condition value, JSON-plain; the labels the pipeline reads are type-checked:
    ``crack_depth_m`` a number >= 0 [m], ``cracked`` true/false (or 0/1), ``unit`` an integer or
    a string."""
    if isinstance(value, np.generic):  # a value read from a column
        value = value.item()
    if not (value is None or isinstance(value, (bool, int, float, str))):
        raise ValueError(f"{where}: value {value!r} must be a number, a string or true/false")
    if kind != "labels":
        return value
    if key == "crack_depth_m" and (isinstance(value, bool) or not isinstance(value, (int, float))
                                   or not math.isfinite(value) or value < 0):
        raise ValueError(f"{where}: value {value!r} must be a crack depth in metres, a finite number >= 0")
    if key == "cracked":
        if value not in (True, False) or isinstance(value, float):
            raise ValueError(f"{where}: value {value!r} must be true or false (or 1 / 0)")
        return bool(value)
    if key == "unit" and (isinstance(value, (bool, float)) or not isinstance(value, (int, str))):
        raise ValueError(f"{where}: value {value!r} must be an integer or a string (the actuator unit)")
    return float(value) if key == "crack_depth_m" else value


def _metadata(kind: str, spec: ImportSpec, rid: str, frame: pd.DataFrame, where: str) -> dict[str, Any]:
    """The labels (or conditions) of one recording: the spec's constants, its per-recording
    values and its columns (one value per recording). Labels: ``cracked`` follows from
    ``crack_depth_m`` when not given; both given must agree."""
    out = {**getattr(spec, kind), **spec.recordings.get(rid, {}).get(kind, {})}
    for key, column in spec.columns_of(kind).items():
        what = f"{where}: column {column!r} (spec {kind[:-1]}_columns.{key})"
        values = pd.unique(_column(frame, column, f"{kind[:-1]}_columns.{key}", spec, where))
        if len(values) != 1:
            raise ValueError(f"{what} has {len(values)} different values in the recording "
                             f"({pd.Series(values[:4]).tolist()}...): it must hold one value per recording")
        out[key] = _checked(kind, key, values[0], what)
    if kind == "labels" and "crack_depth_m" in out:
        cracked = out["crack_depth_m"] > 0
        if out.setdefault("cracked", cracked) != cracked:
            raise ValueError(f"{where}: labels crack_depth_m = {out['crack_depth_m']!r} and cracked = "
                             f"{out['cracked']!r} contradict each other (cracked means crack_depth_m > 0)")
    return out


# --------------------------------------------------------------------------------------
# Reading the tables
# --------------------------------------------------------------------------------------


def _source_files(source: Path) -> list[Path]:
    if source.is_file():
        if source.suffix.lower() not in _READERS:
            raise ValueError(f"source: {source} is not a {' or '.join(_READERS)} file")
        return [source]
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.is_file() and p.suffix.lower() in _READERS)
        if not files:
            raise ValueError(f"source: folder {source} holds no {' or '.join(_READERS)} file")
        return files
    raise ValueError(f"source: {source} does not exist")


def _read_table(path: Path) -> tuple[pd.DataFrame, str]:
    """The table and the SHA-256 of the file's bytes."""
    try:
        data = path.read_bytes()
        return _READERS[path.suffix.lower()](io.BytesIO(data)), sha256_hex(data)
    except (OSError, ValueError) as exc:  # pandas' and pyarrow's parse errors are ValueErrors
        raise ValueError(f"source: cannot read {path} as a table ({type(exc).__name__}: {exc})") from None


def _column(frame: pd.DataFrame, column: str, key: str, spec: ImportSpec, where: str) -> pd.Series:
    if column not in frame.columns:
        raise ValueError(f"{spec.where}: key {key!r}: value {column!r} is not a column of {where} "
                         f"(columns: {list(map(str, frame.columns))})")
    return frame[column]


def _numeric(frame: pd.DataFrame, column: str, key: str, spec: ImportSpec, where: str) -> np.ndarray:
    values = _column(frame, column, key, spec, where)
    if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
        raise ValueError(f"{spec.where}: key {key!r}: column {column!r} of {where} is not numeric "
                         f"(dtype {values.dtype}, e.g. {values.iloc[0]!r})")
    return values.to_numpy(dtype=np.float64)


def _split(frame: pd.DataFrame, path: Path, spec: ImportSpec) -> list[tuple[str, pd.DataFrame, str]]:
    """(recording id, its rows, where) of one table."""
    if spec.recording_column is None:
        return [(path.stem, frame, str(path))]
    ids = _column(frame, spec.recording_column, "source.recording_column", spec, str(path))
    if ids.isna().any():
        raise ValueError(f"{path}: recording column {spec.recording_column!r} is empty in row "
                         f"{int(np.flatnonzero(ids.isna().to_numpy())[0])}")
    return [(str(k), g, f"{path} (recording {str(k)!r})") for k, g in frame.groupby(ids, sort=False)]


# --------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _TimeBase:
    t0_s: float
    sample_rate_hz: float
    n_samples: int
    jitter: float  # largest |step - median step| / median step (0 without a time column)
    source_times: np.ndarray | None  # the measured times when the channels are resampled

    @property
    def resampled(self) -> bool:
        return self.source_times is not None


def _time_base(frame: pd.DataFrame, spec: ImportSpec, where: str) -> _TimeBase:
    n = len(frame)
    if n < 2:
        raise ValueError(f"{where}: {n} row(s): a recording needs at least 2 samples")
    if spec.time_column is None:
        return _TimeBase(0.0, spec.sample_rate_hz, n, 0.0, None)
    t = _numeric(frame, spec.time_column, "source.time_column", spec, where) * UNITS[spec.time_unit][1]
    step = np.diff(t)
    bad = np.flatnonzero(~(step > 0))  # NaN steps too
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(f"{where}: time column {spec.time_column!r} does not increase at sample {k}: "
                         f"{float(t[k])!r} s after {float(t[k - 1])!r} s (times must be finite and increasing)")
    median = float(np.median(step))
    gap = np.flatnonzero(step > MAX_GAP_SAMPLES * median)
    if gap.size:
        k = int(gap[0])
        raise ValueError(f"{where}: time column {spec.time_column!r} has a gap of {step[k]:.6g} s "
                         f"({step[k] / median:.1f} sample periods) after {float(t[k])!r} s: at most "
                         f"{MAX_GAP_SAMPLES:g} periods between samples (split the recording at the gap)")
    rate = float(f"{1.0 / median:.{_RATE_DIGITS}g}")
    if spec.sample_rate_hz is not None:
        if abs(rate - spec.sample_rate_hz) > RATE_TOLERANCE * spec.sample_rate_hz:
            raise ValueError(f"{where}: source.sample_rate_hz = {spec.sample_rate_hz:g} Hz but time column "
                             f"{spec.time_column!r} gives {rate:.6g} Hz (median step): contradictory, they must "
                             f"agree within {RATE_TOLERANCE:g} (or give only one)")
        rate = spec.sample_rate_hz
    if t[0] < 0:
        raise ValueError(f"{where}: time column {spec.time_column!r} starts at {float(t[0])!r} s: recording times "
                         "must be >= 0")
    jitter = float(np.max(np.abs(step - median)) / median)
    if jitter <= JITTER_TOLERANCE:
        return _TimeBase(float(t[0]), rate, n, jitter, None)
    n_grid = int(math.floor((t[-1] - t[0]) * rate * (1 + 1e-12))) + 1
    return _TimeBase(float(t[0]), rate, n_grid, jitter, t)


def _on_grid(values: np.ndarray, tb: _TimeBase, angle: bool) -> np.ndarray:
    """The channel on the uniform grid (linear interpolation; an angle unwrapped first)."""
    if not tb.resampled:
        return values
    grid = tb.t0_s + np.arange(tb.n_samples) / tb.sample_rate_hz
    return np.interp(grid, tb.source_times, np.unwrap(values) if angle else values)


# --------------------------------------------------------------------------------------
# Recordings
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Imported:
    recording: Recording
    source_file: str
    time_base: _TimeBase


def _recordings(files: list[Path], root: Path, spec: ImportSpec) -> Iterator[_Imported]:
    """Every recording of the source files, converted (one table in memory at a time)."""
    for path in files:
        frame, digest = _read_table(path)
        rel = path.relative_to(root).as_posix() if path != root else path.name
        for rid, rows, where in _split(frame, path, spec):
            if not _ID_RE.match(rid):
                raise ValueError(f"{where}: recording id {rid!r} must match {_ID_RE.pattern} (it names the file; "
                                 "rename the file or the recording)")
            tb = _time_base(rows, spec, where)
            channels = {}
            for ch in spec.channels:
                values = _numeric(rows, ch.column, f"channels.{ch.name}.column", spec, where) * ch.factor
                channels[ch.name] = Channel(ch.name, ch.project_unit, tb.sample_rate_hz,
                                            _on_grid(values, tb, ch.project_unit == "rad"), t0_s=tb.t0_s)
            provenance = {"importer": "phm.data.importer", "package_version": package_version(),
                          "source_file": rel, "source_sha256": digest, "spec_sha256": spec.sha256,
                          "source_rows": len(rows), "resampled": tb.resampled,
                          "max_time_jitter_fraction": tb.jitter,
                          "time_source": (f"column {spec.time_column!r} [{spec.time_unit}]" if spec.time_column
                                          else "source.sample_rate_hz")}
            rec = Recording(channels, conditions=_metadata("conditions", spec, rid, rows, where),
                            labels=_metadata("labels", spec, rid, rows, where), provenance=provenance,
                            recording_id=rid, gear_train=spec.gear_train)
            yield _Imported(rec, rel, tb)


def _check_plan(plan: list[tuple[str, str]], spec: ImportSpec) -> None:
    """At least one recording; ids unique; every per-recording spec table names a recording."""
    if not plan:
        raise ValueError("source: no recording found (the tables have no rows)")
    seen: dict[str, str] = {}
    for rid, source_file in plan:
        if rid in seen:
            raise ValueError(f"source: recording id {rid!r} appears twice ({seen[rid]} and {source_file}); ids must "
                             "be unique (they name the files)")
        seen[rid] = source_file
    unknown = sorted(set(spec.recordings) - set(seen))
    if unknown:
        raise ValueError(f"{spec.where}: key 'recordings.{unknown[0]}': no such recording in the source "
                         f"(recordings: {sorted(seen)[:10]}{'...' if len(seen) > 10 else ''})")


def _check_output(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"output_dir: {out} exists and is not a directory")
    if out.is_dir() and ((out / MANIFEST_NAME).exists() or any(out.glob("*.mcap"))):
        raise ValueError(f"output_dir: {out} already holds recordings ({MANIFEST_NAME} or *.mcap files); import "
                         "into a new or empty folder")


@dataclass(frozen=True)
class ImportSummary:
    """What ``import_recordings`` did; ``to_dict`` is the ``--json`` object."""

    output: str
    manifest: str
    n_recordings: int
    n_resampled: int
    max_time_jitter_fraction: float
    channels: list[dict[str, Any]]
    gear_train: dict[str, Any]
    recordings: list[dict[str, Any]]
    recorded_seconds: float
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def import_recordings(source, output_dir, spec: ImportSpec | str | Path) -> ImportSummary:
    """Import the recordings of ``source`` (a ``.csv`` / ``.parquet`` file or a folder of them)
    into a new dataset folder ``output_dir`` as described by ``spec`` (an ``ImportSpec`` or the
    path of its TOML file). Every file is read and checked before anything is written; a
    problem is a ValueError naming the spec key or the file and the rule (module docstring)."""
    t_start = time.perf_counter()
    spec = spec if isinstance(spec, ImportSpec) else load_import_spec(spec)
    root, out = Path(source), Path(output_dir)
    files = _source_files(root)
    _check_output(out)
    plan = [(imp.recording.recording_id, imp.source_file) for imp in _recordings(files, root, spec)]
    _check_plan(plan, spec)

    out.mkdir(parents=True, exist_ok=True)
    entries, rows = [], []
    for imp in _recordings(files, root, spec):
        rec, tb = imp.recording, imp.time_base
        path = out / f"{rec.recording_id}.mcap"
        data = encode_recording(rec)
        atomic_write_bytes(path, data)
        entries.append(entry_from_info(read_info(path, data=data), out))
        rows.append({"recording_id": rec.recording_id, "path": path.name, "source_file": imp.source_file,
                     "n_samples": tb.n_samples, "sample_rate_hz": tb.sample_rate_hz, "resampled": tb.resampled,
                     "max_time_jitter_fraction": tb.jitter})
    manifest = write_manifest(out, entries)
    meta = {"format": "phm.data.dataset", "format_version": FORMAT_VERSION, "name": spec.name or out.name,
            "description": spec.description, "mode": "import", "source": str(root),
            "spec_file": SPEC_COPY if spec.source_text else None, "spec_sha256": spec.sha256, "planned": len(plan),
            "recordings": len(entries), "complete": True, "manifest": MANIFEST_NAME}
    atomic_write_bytes(out / DATASET_NAME, (json.dumps(meta, indent=2) + "\n").encode())
    if spec.source_text:
        atomic_write_bytes(out / SPEC_COPY, spec.source_text.encode("utf-8"))
    return ImportSummary(
        output=str(out), manifest=str(manifest), n_recordings=len(entries),
        n_resampled=sum(r["resampled"] for r in rows),
        max_time_jitter_fraction=max(r["max_time_jitter_fraction"] for r in rows),
        channels=[{"name": ch.name, "column": ch.column, "source_unit": ch.unit, "unit": ch.project_unit,
                   "factor": ch.factor} for ch in spec.channels],
        gear_train=dict(spec.gear_train), recordings=rows, recorded_seconds=sum(e.duration_s for e in entries),
        seconds=time.perf_counter() - t_start)
