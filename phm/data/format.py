"""One recording per MCAP file: write, read, validate (docs/dataset-format.md is the spec).

Layout of a file (format version 1):

- topic ``/sensor/<name>`` (schema ``phm.data.v1.CountsBlock``): a sensor channel as the
  integer ADC counts it produced, with ``scale`` and ``offset`` (physical = counts * scale +
  offset), in blocks of ``block_samples`` consecutive samples; a float sensor channel (e.g.
  test-bench data already in physical units) uses ``FloatBlock`` on the same topic pattern.
- topic ``/truth/<name>`` (``phm.data.v1.FloatBlock``): a truth channel, float64.
- topic ``/preview`` (``phm.data.v1.Preview``): every channel decimated to about
  ``preview_rate_hz`` (plain sample picking, for viewing only), one message per sample.
- metadata records ``phm.recording`` (format, version, id, channel list), ``phm.labels``,
  ``phm.conditions``, ``phm.provenance`` and ``phm.gear_train`` (the planetary stage, checked
  with ``phm.data.gear_train.GearTrain`` before anything is written; absent when the recording
  has none): every value is a JSON text.
- zstd-compressed chunks, chunk CRCs, summary CRC and data-section CRC all written.

Reading checks the MCAP magic at both ends, the footer, the summary CRC, the data-section CRC
(which covers every byte before the DataEnd record, chunks and metadata included), then decodes
with ``mcap.reader.make_reader(..., validate_crcs=True)`` (chunk CRCs), and that every channel
has all its samples. Any failure is a ``DataFormatError`` naming the file and the reason.

This module does not import ``simulator``: it reads and writes test-bench data as well.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd
from mcap.writer import CompressionType, Writer
from mcap.exceptions import McapError
from mcap.reader import make_reader

from phm.data import schema as S
from phm.data.files import atomic_write_bytes
from phm.data.gear_train import GearTrain
from simulator.version import package_version

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "METADATA_RECORDING",
    "METADATA_LABELS",
    "METADATA_CONDITIONS",
    "METADATA_PROVENANCE",
    "METADATA_GEAR_TRAIN",
    "DEFAULT_BLOCK_SAMPLES",
    "DEFAULT_PREVIEW_RATE_HZ",
    "DataFormatError",
    "Channel",
    "ChannelInfo",
    "Recording",
    "RecordingInfo",
    "from_simulated",
    "encode_recording",
    "write_recording",
    "read_recording",
    "read_info",
    "atomic_write_bytes",
    "sha256_hex",
    "json_plain",
    "unit_suffix",
]

FORMAT_NAME = "phm.data.recording"
FORMAT_VERSION = 1
METADATA_RECORDING = "phm.recording"
METADATA_LABELS = "phm.labels"
METADATA_CONDITIONS = "phm.conditions"
METADATA_PROVENANCE = "phm.provenance"
METADATA_GEAR_TRAIN = "phm.gear_train"
DEFAULT_BLOCK_SAMPLES = 4096
DEFAULT_PREVIEW_RATE_HZ = 1000.0
DEFAULT_CHUNK_BYTES = 1 << 20

_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, record length, summary_start, summary_offset_start, summary_crc
_DATA_END_LEN = 1 + 8 + 4
_OP_FOOTER, _OP_DATA_END = 0x02, 0x0F
_ROLES = ("sensor", "truth")


class DataFormatError(ValueError):
    """A recording file that cannot be used: ``path`` and ``reason`` say which and why."""

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


# --------------------------------------------------------------------------------------
# JSON values of the metadata (every MCAP metadata value is a str)
# --------------------------------------------------------------------------------------


def json_plain(value: Any) -> Any:
    """A JSON-plain copy: numpy scalars to Python, tuples and arrays to lists, keys to str."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"metadata key {k!r} must be a str")
            out[k] = json_plain(v)
        return out
    if isinstance(value, (list, tuple)):
        return [json_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ValueError(f"metadata value {value!r} ({type(value).__name__}) is not JSON-encodable")


def _dumps(value: Any) -> str:
    # allow_nan: non-finite floats are written as NaN / Infinity / -Infinity (documented)
    return json.dumps(value, separators=(",", ":"), allow_nan=True, ensure_ascii=False)


def _encode_dict(d: Mapping[str, Any]) -> dict[str, str]:
    return {k: _dumps(v) for k, v in d.items()}


def _decode_dict(d: Mapping[str, str], where: str, path) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError as exc:
            raise DataFormatError(path, f"metadata '{where}' key {k!r}: value is not JSON ({exc})") from None
    return out


def _f(x: float) -> str:
    return repr(float(x))  # repr round-trips a float64 exactly


# --------------------------------------------------------------------------------------
# In-memory model
# --------------------------------------------------------------------------------------


_UNIT_SUFFIX = {"A": "a", "V": "v", "rad": "rad", "rad/s": "rad_s", "N m": "nm", "N·m": "nm"}


def unit_suffix(unit: str) -> str:
    """Column suffix of a sensor channel in ``to_frame`` (same as the simulator's frames)."""
    return _UNIT_SUFFIX.get(unit, unit.replace(" ", "_").replace("/", "_"))


_TRUTH_UNITS = (("_n_per_m", "N/m"), ("_rad_s", "rad/s"), ("_nm", "N m"), ("_rad", "rad"), ("_m", "m"),
                ("_n", "N"), ("_a", "A"), ("_v", "V"), ("_s", "s"), ("_hz", "Hz"), ("_c", "degC"))


def _truth_unit(name: str) -> str:
    """Unit of a simulator truth channel from its name suffix; "1" (dimensionless) otherwise."""
    base = name.rstrip("0123456789").rstrip("_") if name[-1:].isdigit() else name
    for suffix, unit in _TRUTH_UNITS:
        if base.endswith(suffix):
            return unit
    return "1"


@dataclass(eq=False)
class Channel:
    """One sampled channel: integer ADC counts with ``scale``/``offset`` (``physical = counts *
    scale + offset``), or float64 values (``scale`` None). ``role`` is "sensor" (what a sensor
    measured) or "truth" (simulator ground truth, SI units)."""

    name: str
    unit: str
    sample_rate_hz: float
    data: np.ndarray
    role: str = "sensor"
    scale: float | None = None
    offset: float | None = None
    t0_s: float = 0.0
    n_clipped: int = 0
    wrap_counts: int | None = None

    def __post_init__(self):
        where = f"Channel {self.name!r}"
        if not isinstance(self.name, str) or not S.FIELD_NAME_RE.match(self.name) or self.name == "t_s":
            raise ValueError(f"Channel.name: value {self.name!r} must match {S.FIELD_NAME_RE.pattern} (not 't_s')")
        if self.role not in _ROLES:
            raise ValueError(f"{where}.role: value {self.role!r} must be one of {list(_ROLES)}")
        if not (isinstance(self.sample_rate_hz, (int, float)) and math.isfinite(self.sample_rate_hz)
                and self.sample_rate_hz > 0):
            raise ValueError(f"{where}.sample_rate_hz: value {self.sample_rate_hz!r} must be a finite number > 0")
        self.sample_rate_hz = float(self.sample_rate_hz)
        self.t0_s = float(self.t0_s)
        if not (math.isfinite(self.t0_s) and self.t0_s >= 0.0):
            raise ValueError(f"{where}.t0_s: value {self.t0_s!r} must be finite and >= 0 (MCAP log times are unsigned)")
        data = np.asarray(self.data)
        if data.ndim != 1:
            raise ValueError(f"{where}.data: shape {data.shape} must be 1-D")
        if self.scale is None:
            if self.offset is not None:
                raise ValueError(f"{where}.offset: value {self.offset!r} needs a scale (counts channel)")
            if data.dtype.kind not in "fiu" or data.dtype.itemsize > 8:
                raise ValueError(f"{where}.data: dtype {data.dtype} must be a float (or integer) array")
            data = data.astype(np.float64, copy=False)  # lossless from float32 / small ints
        else:
            if data.dtype.kind not in "iu" or (data.dtype.kind == "u" and data.dtype.itemsize > 4):
                raise ValueError(f"{where}.data: dtype {data.dtype} must be int8..int64 or uint8..uint32 counts")
            self.scale = float(self.scale)
            self.offset = 0.0 if self.offset is None else float(self.offset)
            if not (math.isfinite(self.scale) and self.scale != 0.0 and math.isfinite(self.offset)):
                raise ValueError(f"{where}.scale/offset: values {self.scale!r}/{self.offset!r} must be finite, scale != 0")
        self.data = np.ascontiguousarray(data)
        self.n_clipped = int(self.n_clipped)
        if self.wrap_counts is not None:
            self.wrap_counts = int(self.wrap_counts)

    @property
    def is_counts(self) -> bool:
        return self.scale is not None

    @property
    def counts(self) -> np.ndarray:
        if not self.is_counts:
            raise ValueError(f"channel {self.name!r} is stored as float values, not counts")
        return self.data

    @property
    def n_samples(self) -> int:
        return int(self.data.size)

    @property
    def time_s(self) -> np.ndarray:
        return self.t0_s + np.arange(self.n_samples) / self.sample_rate_hz

    def values(self) -> np.ndarray:
        """Physical values, float64 (``counts * scale + offset`` for a counts channel)."""
        if self.is_counts:
            return self.data.astype(np.float64) * self.scale + self.offset
        return self.data

    def frame_column(self) -> str:
        return f"{self.name}_{unit_suffix(self.unit)}" if self.role == "sensor" else self.name


@dataclass(eq=False)
class Recording:
    """The format-side recording: channels, operating conditions, labels, provenance and the
    gear train.

    ``labels``, ``conditions``, ``provenance`` and ``gear_train`` are JSON-plain dicts
    (normalised on construction: tuples become lists, numpy scalars Python numbers).
    ``gear_train`` is the ``phm.gear_train`` record (``phm.data.gear_train.GEAR_TRAIN_KEYS``;
    checked when written); empty for a file written without one."""

    channels: dict[str, Channel]
    conditions: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    recording_id: str = ""
    source: str | None = None  # the file it was read from
    gear_train: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not self.channels:
            raise ValueError("Recording.channels: at least one channel is needed")
        chans = dict(self.channels)
        for key, ch in chans.items():
            if not isinstance(ch, Channel):
                raise ValueError(f"Recording.channels[{key!r}]: value {ch!r} must be a Channel")
            if key != ch.name:
                raise ValueError(f"Recording.channels: key {key!r} differs from the channel name {ch.name!r}")
        self.channels = chans
        self.conditions = json_plain(self.conditions)
        self.labels = json_plain(self.labels)
        self.provenance = json_plain(self.provenance)
        self.gear_train = json_plain(self.gear_train)
        self.recording_id = str(self.recording_id)

    def __getitem__(self, name: str) -> Channel:
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(f"no channel {name!r} (channels: {list(self.channels)})") from None

    @property
    def sensors(self) -> dict[str, Channel]:
        return {k: c for k, c in self.channels.items() if c.role == "sensor"}

    @property
    def truth(self) -> dict[str, Channel]:
        return {k: c for k, c in self.channels.items() if c.role == "truth"}

    def array(self, name: str) -> np.ndarray:
        """Physical values of one channel (float64)."""
        return self[name].values()

    def _uniform(self) -> Channel:
        first = next(iter(self.channels.values()))
        odd = [c.name for c in self.channels.values()
               if (c.sample_rate_hz, c.n_samples, c.t0_s) != (first.sample_rate_hz, first.n_samples, first.t0_s)]
        if odd:
            raise ValueError(f"recording {self.recording_id or self.source!r}: channels {odd} differ from "
                             f"{first.name!r} in sample rate, length or start time (no common time base)")
        return first

    @property
    def sample_rate_hz(self) -> float:
        return self._uniform().sample_rate_hz

    @property
    def n_samples(self) -> int:
        return self._uniform().n_samples

    @property
    def t0_s(self) -> float:
        return self._uniform().t0_s

    @property
    def duration_s(self) -> float:
        c = self._uniform()
        return c.n_samples / c.sample_rate_hz

    @property
    def time_s(self) -> np.ndarray:
        return self._uniform().time_s

    def to_frame(self, channels: Iterable[str] | None = None):
        """pandas DataFrame: ``time_s``, then each channel in physical units: sensor channels
        as ``<name>_<unit>`` (as the simulator's frames: ``ia_a``, ``motor_speed_rad_s``), truth
        channels by name. The channels must share a time base."""
        names = list(self.channels) if channels is None else list(channels)
        chans = [self[n] for n in names]
        base = self._uniform()
        cols = {"time_s": base.time_s}
        for c in chans:
            cols[c.frame_column()] = c.values()
        return pd.DataFrame(cols)


@dataclass(frozen=True)
class ChannelInfo:
    """What the file says about a channel without decoding its samples."""

    name: str
    role: str
    unit: str
    storage: str  # "counts" or "float64"
    dtype: str
    sample_rate_hz: float
    t0_s: float
    n_samples: int
    scale: float | None
    offset: float | None
    n_clipped: int
    wrap_counts: int | None
    topic: str


@dataclass(frozen=True)
class RecordingInfo:
    """A file's metadata, channel descriptions, size and checksum (no samples decoded)."""

    path: str
    recording_id: str
    format_version: int
    channels: dict[str, ChannelInfo]
    labels: dict[str, Any]
    conditions: dict[str, Any]
    provenance: dict[str, Any]
    size_bytes: int
    sha256: str
    gear_train: dict[str, Any] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        c = next(iter(self.channels.values()))
        return c.n_samples / c.sample_rate_hz

    @property
    def sample_rate_hz(self) -> float:
        return next(iter(self.channels.values())).sample_rate_hz

    @property
    def n_samples(self) -> int:
        return next(iter(self.channels.values())).n_samples


def from_simulated(rec, recording_id: str = "") -> Recording:
    """Convert a ``simulator.api.Recording`` (duck-typed: ``measurements`` of objects with
    ``counts, scale, offset, unit, sample_rate_hz, t0_s, n_clipped, wrap_counts``; ``truth``
    float arrays at ``sample_rate_hz`` from ``t0_s``; ``conditions``, ``labels``,
    ``provenance``, ``gear_train`` dicts) to the format's ``Recording``. Counts are kept as
    they are."""
    channels: dict[str, Channel] = {}
    for name, m in rec.measurements.items():
        channels[name] = Channel(name=name, unit=m.unit, sample_rate_hz=m.sample_rate_hz, data=m.counts,
                                 role="sensor", scale=m.scale, offset=m.offset, t0_s=getattr(m, "t0_s", rec.t0_s),
                                 n_clipped=getattr(m, "n_clipped", 0), wrap_counts=getattr(m, "wrap_counts", None))
    for name, x in rec.truth.items():
        if name in channels:
            raise ValueError(f"from_simulated: channel name {name!r} is both a measurement and a truth channel")
        channels[name] = Channel(name=name, unit=_truth_unit(name), sample_rate_hz=rec.sample_rate_hz,
                                 data=np.asarray(x, dtype=np.float64), role="truth", t0_s=rec.t0_s)
    return Recording(channels, conditions=dict(rec.conditions), labels=dict(rec.labels),
                     provenance=dict(rec.provenance), recording_id=recording_id, gear_train=dict(rec.gear_train))


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _topic(ch: Channel) -> str:
    return f"/{ch.role}/{ch.name}"


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def _gear_train_record(rec: Recording) -> dict[str, Any] | None:
    """The ``phm.gear_train`` record to write (``GearTrain.to_metadata``: every key, in order),
    None when the recording has no gear train; a ValueError naming the key if it is invalid."""
    if not rec.gear_train:
        return None
    where = f"recording {rec.recording_id!r}: Recording.gear_train ({METADATA_GEAR_TRAIN})"
    return GearTrain.from_metadata(rec.gear_train, where).to_metadata()


def encode_recording(rec: Recording, *, block_samples: int = DEFAULT_BLOCK_SAMPLES,
                     preview_rate_hz: float | None = DEFAULT_PREVIEW_RATE_HZ,
                     chunk_bytes: int = DEFAULT_CHUNK_BYTES) -> bytes:
    """The MCAP bytes of a recording (deterministic: the same recording gives the same bytes).

    ``preview_rate_hz`` None (or 0) writes no preview topic."""
    if isinstance(block_samples, bool) or not isinstance(block_samples, int) or not 16 <= block_samples <= 1 << 20:
        raise ValueError(f"block_samples: value {block_samples!r} must be an integer in [16, 1048576]")
    if preview_rate_hz is not None and not (math.isfinite(preview_rate_hz) and preview_rate_hz >= 0):
        raise ValueError(f"preview_rate_hz: value {preview_rate_hz!r} must be >= 0 (0 or None: no preview)")
    gear_train = _gear_train_record(rec)
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=chunk_bytes, compression=CompressionType.ZSTD, enable_crcs=True,
               enable_data_crcs=True)
    w.start(profile="", library=f"phm.data/{FORMAT_VERSION}")
    schema_ids = {"counts": w.register_schema(S.COUNTS_BLOCK, "protobuf", S.block_schema_data("counts")),
                  "float": w.register_schema(S.FLOAT_BLOCK, "protobuf", S.block_schema_data("float"))}
    classes = {k: S.message_class(n, S.block_schema_data(k)) for k, n in (("counts", S.COUNTS_BLOCK),
                                                                         ("float", S.FLOAT_BLOCK))}
    messages: list[tuple[int, int, int, int, bytes]] = []  # (log_time, order, channel_id, seq, data)
    order = 0
    for ch in rec.channels.values():
        kind = "counts" if ch.is_counts else "float"
        meta = {
            "role": ch.role, "name": ch.name, "unit": ch.unit, "storage": "counts" if ch.is_counts else "float64",
            "dtype": str(ch.data.dtype), "sample_rate_hz": _f(ch.sample_rate_hz), "t0_s": _f(ch.t0_s),
            "n_samples": str(ch.n_samples), "block_samples": str(block_samples),
            "scale": _f(ch.scale) if ch.is_counts else "", "offset": _f(ch.offset) if ch.is_counts else "",
            "n_clipped": str(ch.n_clipped), "wrap_counts": "" if ch.wrap_counts is None else str(ch.wrap_counts),
        }
        cid = w.register_channel(_topic(ch), "protobuf", schema_ids[kind], meta)
        cls = classes[kind]
        for seq, first in enumerate(range(0, ch.n_samples, block_samples)):
            part = ch.data[first:first + block_samples]
            t_block = ch.t0_s + first / ch.sample_rate_hz
            if ch.is_counts:
                msg = cls(channel=ch.name, first_sample=first, t0_s=t_block, sample_rate_hz=ch.sample_rate_hz,
                          scale=ch.scale, offset=ch.offset, unit=ch.unit)
                msg.counts.extend(part.tolist())
            else:
                msg = cls(channel=ch.name, first_sample=first, t0_s=t_block, sample_rate_hz=ch.sample_rate_hz,
                          unit=ch.unit)
                msg.values.extend(part.tolist())
            messages.append((_ns(t_block), order, cid, seq, msg.SerializeToString(deterministic=True)))
            order += 1

    preview_fields: list[str] = []
    preview_cid = None
    if preview_rate_hz:
        base = next(iter(rec.channels.values()))
        same = [c for c in rec.channels.values()
                if (c.sample_rate_hz, c.n_samples, c.t0_s) == (base.sample_rate_hz, base.n_samples, base.t0_s)]
        step = max(1, int(round(base.sample_rate_hz / preview_rate_hz)))
        preview_fields = [c.name for c in same]
        data = S.preview_schema_data(tuple(preview_fields))
        sid = w.register_schema(S.PREVIEW, "protobuf", data)
        pmeta = {"role": "preview", "decimation": str(step), "sample_rate_hz": _f(base.sample_rate_hz / step),
                 "source_sample_rate_hz": _f(base.sample_rate_hz), "fields": _dumps(
                     [{"field": c.name, "channel": c.name, "role": c.role, "unit": c.unit} for c in same])}
        cid = preview_cid = w.register_channel("/preview", "protobuf", sid, pmeta)
        cls = S.message_class(S.PREVIEW, data)
        idx = np.arange(0, base.n_samples, step)
        t = base.t0_s + idx / base.sample_rate_hz
        cols = [c.values()[idx].astype(np.float32).tolist() for c in same]
        names = preview_fields
        for k in range(idx.size):
            msg = cls(t_s=float(t[k]), **{n: col[k] for n, col in zip(names, cols)})
            messages.append((_ns(float(t[k])), order, cid, k, msg.SerializeToString(deterministic=True)))
            order += 1

    # Block messages first, in time order, then the preview in chunks of its own, so a reader
    # of the samples never parses the (many small) preview messages.
    blocks = sorted((m for m in messages if m[2] != preview_cid), key=lambda m: (m[0], m[1]))
    for log_time, _, cid, seq, payload in blocks:
        w.add_message(cid, log_time=log_time, data=payload, publish_time=log_time, sequence=seq)
    if preview_cid is not None:
        w.flush()  # ends the chunk in progress
        for log_time, _, cid, seq, payload in messages:
            if cid == preview_cid:
                w.add_message(cid, log_time=log_time, data=payload, publish_time=log_time, sequence=seq)

    w.add_metadata(METADATA_RECORDING, {
        "format": FORMAT_NAME,
        "format_version": str(FORMAT_VERSION),
        "recording_id": rec.recording_id,
        "channels": _dumps(list(rec.channels)),
        "block_samples": str(block_samples),
        "preview_fields": _dumps(preview_fields),
        "writer": f"phm.data (ema-phm {package_version()})",
    })
    w.add_metadata(METADATA_LABELS, _encode_dict(rec.labels))
    w.add_metadata(METADATA_CONDITIONS, _encode_dict(rec.conditions))
    w.add_metadata(METADATA_PROVENANCE, _encode_dict(rec.provenance))
    if gear_train is not None:
        w.add_metadata(METADATA_GEAR_TRAIN, _encode_dict(gear_train))
    w.finish()
    return buf.getvalue()


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class WrittenFile:
    path: str
    sha256: str
    size_bytes: int


def write_recording(rec: Recording, path, **encode_options) -> WrittenFile:
    """Encode and write one recording atomically (``NAME.mcap.tmp`` then rename)."""
    data = encode_recording(rec, **encode_options)
    atomic_write_bytes(path, data)
    return WrittenFile(str(path), sha256_hex(data), len(data))


# --------------------------------------------------------------------------------------
# Reading and validation
# --------------------------------------------------------------------------------------


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise DataFormatError(path, "file not found") from None
    except IsADirectoryError:
        raise DataFormatError(path, "is a directory, not a recording file") from None
    except OSError as exc:
        raise DataFormatError(path, f"cannot read ({exc.strerror or exc})") from None


def _check_structure(buf: bytes, path) -> None:
    """Magic at both ends, footer, summary CRC and data-section CRC (docs: "Validation")."""
    n = len(buf)
    if n == 0:
        raise DataFormatError(path, "empty file (0 bytes)")
    if n < 8 and _MAGIC.startswith(buf):
        raise DataFormatError(path, f"truncated: {n} bytes, cut inside the MCAP magic")
    if buf[:8] != _MAGIC:
        raise DataFormatError(path, f"not an MCAP file (starts with {buf[:8]!r}, expected the MCAP magic {_MAGIC!r})")
    if n < 8 + _DATA_END_LEN + _FOOTER_LEN + 8 or buf[-8:] != _MAGIC:
        raise DataFormatError(path, f"truncated: {n} bytes and no MCAP end magic (the file was cut short or "
                                    "its writer never finished)")
    fstart = n - 8 - _FOOTER_LEN
    op, length, summary_start, _summary_offset_start, summary_crc = struct.unpack_from("<BQQQI", buf, fstart)
    if op != _OP_FOOTER or length != 20:
        raise DataFormatError(path, "corrupt: no valid footer record before the end magic")
    if summary_start and not 8 < summary_start <= fstart:
        raise DataFormatError(path, f"corrupt: footer summary offset {summary_start} outside the file")
    if summary_crc:
        start = summary_start or fstart
        crc = zlib.crc32(buf[start:n - 8 - 4])
        if crc != summary_crc:
            raise DataFormatError(path, f"corrupt: summary section CRC mismatch (stored {summary_crc:#010x}, "
                                        f"computed {crc:#010x})")
    dend = (summary_start or fstart) - _DATA_END_LEN
    if dend < 8:
        raise DataFormatError(path, "corrupt: no DataEnd record")
    op, length, data_crc = struct.unpack_from("<BQI", buf, dend)
    if op != _OP_DATA_END or length != 4:
        raise DataFormatError(path, "corrupt: no DataEnd record before the summary")
    if data_crc:
        crc = zlib.crc32(buf[:dend])
        if crc != data_crc:
            raise DataFormatError(path, f"corrupt: data section CRC mismatch (stored {data_crc:#010x}, computed "
                                        f"{crc:#010x}): a byte changed in the chunks or metadata")


class _Parsed:
    """An opened, structurally validated file: summary, channels, metadata."""

    def __init__(self, buf: bytes, path):
        self.path = path
        self.buf = buf
        _check_structure(buf, path)
        try:
            self.reader = make_reader(io.BytesIO(buf), validate_crcs=True)
            self.summary = self.reader.get_summary()
            meta = {}
            for m in self.reader.iter_metadata():
                if m.name in meta:
                    raise DataFormatError(path, f"metadata record {m.name!r} appears twice")
                meta[m.name] = dict(m.metadata)
        except DataFormatError:
            raise
        except (McapError, struct.error, ValueError, EOFError, KeyError, IndexError) as exc:
            raise DataFormatError(path, f"corrupt: cannot read the MCAP summary or metadata "
                                        f"({type(exc).__name__}: {exc})") from None
        if self.summary is None:
            raise DataFormatError(path, "not a phm recording: the MCAP file has no summary section")
        rec = meta.get(METADATA_RECORDING)
        if rec is None:
            raise DataFormatError(path, f"not a phm recording: no {METADATA_RECORDING!r} metadata record "
                                        f"(records: {sorted(meta)})")
        if rec.get("format") != FORMAT_NAME:
            raise DataFormatError(path, f"not a phm recording: format {rec.get('format')!r}, expected {FORMAT_NAME!r}")
        version = rec.get("format_version")
        if version != str(FORMAT_VERSION):
            raise DataFormatError(path, f"unsupported format version {version!r} (this reader reads version "
                                        f"{FORMAT_VERSION}); regenerate the file or upgrade phm")
        self.format_version = int(version)
        self.recording_meta = rec
        self.recording_id = rec.get("recording_id", "")
        try:
            self.channel_names = json.loads(rec["channels"])
        except (KeyError, json.JSONDecodeError):
            raise DataFormatError(path, f"metadata {METADATA_RECORDING!r}: missing or invalid 'channels'") from None
        self.labels = _decode_dict(meta.get(METADATA_LABELS, {}), METADATA_LABELS, path)
        self.conditions = _decode_dict(meta.get(METADATA_CONDITIONS, {}), METADATA_CONDITIONS, path)
        self.provenance = _decode_dict(meta.get(METADATA_PROVENANCE, {}), METADATA_PROVENANCE, path)
        self.gear_train = _decode_dict(meta.get(METADATA_GEAR_TRAIN, {}), METADATA_GEAR_TRAIN, path)
        by_name = {}
        for ch in self.summary.channels.values():
            md = ch.metadata
            if md.get("role") in _ROLES and "name" in md:
                by_name[md["name"]] = ch
        self.mcap_channels = by_name
        self.infos: dict[str, ChannelInfo] = {}
        for name in self.channel_names:
            ch = by_name.get(name)
            if ch is None:
                raise DataFormatError(path, f"missing channel {name!r}: listed in {METADATA_RECORDING!r} but no "
                                            f"'/sensor/{name}' or '/truth/{name}' channel in the file")
            self.infos[name] = self._info(name, ch)

    def _info(self, name: str, ch) -> ChannelInfo:
        md = ch.metadata
        try:
            storage = md["storage"]
            counts = storage == "counts"
            return ChannelInfo(
                name=name, role=md["role"], unit=md["unit"], storage=storage, dtype=md["dtype"],
                sample_rate_hz=float(md["sample_rate_hz"]), t0_s=float(md["t0_s"]), n_samples=int(md["n_samples"]),
                scale=float(md["scale"]) if counts else None, offset=float(md["offset"]) if counts else None,
                n_clipped=int(md.get("n_clipped", "0") or 0),
                wrap_counts=int(md["wrap_counts"]) if md.get("wrap_counts") else None, topic=ch.topic)
        except (KeyError, ValueError) as exc:
            raise DataFormatError(self.path, f"channel {name!r}: invalid channel metadata ({type(exc).__name__}: "
                                             f"{exc})") from None

    def decode(self, names: list[str]) -> dict[str, Channel]:
        path = self.path
        infos = {n: self.infos[n] for n in names}
        arrays, filled = {}, {}
        for n, info in infos.items():
            try:
                dtype = np.dtype(info.dtype)
            except TypeError:
                raise DataFormatError(path, f"channel {n!r}: unknown dtype {info.dtype!r}") from None
            if (info.storage == "counts") != (dtype.kind in "iu"):
                raise DataFormatError(path, f"channel {n!r}: storage {info.storage!r} with dtype {info.dtype!r}")
            arrays[n] = np.empty(info.n_samples, dtype=dtype)
            filled[n] = 0
        topic_to_name = {infos[n].topic: n for n in names}
        try:
            for sch, ch, message in self.reader.iter_messages(topics=list(topic_to_name), log_time_order=False):
                n = topic_to_name[ch.topic]
                info = infos[n]
                cls = S.message_class(sch.name, sch.data)
                msg = cls.FromString(message.data)
                vals = msg.counts if info.storage == "counts" else msg.values
                first, k = msg.first_sample, len(vals)
                if first + k > info.n_samples:
                    raise DataFormatError(path, f"channel {n!r}: block at sample {first} of {k} samples runs past "
                                                f"the channel's {info.n_samples} samples")
                arrays[n][first:first + k] = np.array(vals, dtype=arrays[n].dtype)  # raises if out of range
                filled[n] += k
        except DataFormatError:
            raise
        except Exception as exc:  # mcap (CRCValidationError, McapError), zstd, protobuf errors on damaged data
            name = type(exc).__name__
            what = ("chunk CRC mismatch" if "CRC" in name else
                    "cannot decode a chunk" if isinstance(exc, McapError) else "cannot decode the messages")
            raise DataFormatError(path, f"corrupt: {what} ({name}: {exc})") from None
        for n, info in infos.items():
            if filled[n] != info.n_samples:
                raise DataFormatError(path, f"channel {n!r}: {filled[n]} of {info.n_samples} samples in the file "
                                            "(blocks missing or duplicated)")
        out = {}
        for n, info in infos.items():
            counts = info.storage == "counts"
            out[n] = Channel(name=n, unit=info.unit, sample_rate_hz=info.sample_rate_hz, data=arrays[n], role=info.role,
                             scale=info.scale, offset=info.offset if counts else None, t0_s=info.t0_s,
                             n_clipped=info.n_clipped, wrap_counts=info.wrap_counts)
        return out


def _load(path, data: bytes | None, expected_sha256: str | None) -> tuple[Path, bytes, str]:
    path = Path(path)
    buf = _read_bytes(path) if data is None else data
    digest = sha256_hex(buf)
    if expected_sha256 is not None and digest != expected_sha256:
        raise DataFormatError(path, f"checksum mismatch: sha256 {digest} but the manifest says {expected_sha256}")
    return path, buf, digest


def read_recording(path, channels: Iterable[str] | None = None, *, expected_sha256: str | None = None,
                   data: bytes | None = None) -> Recording:
    """Read a recording file (all channels, or the named ones) with every CRC validated.

    ``expected_sha256``: also check the file's checksum (as listed in a manifest). ``data``:
    the file's bytes if already in memory (``path`` is then only used in messages).
    Raises ``DataFormatError`` (a ``ValueError``) naming the file and the reason."""
    path, buf, _ = _load(path, data, expected_sha256)
    parsed = _Parsed(buf, path)
    names = parsed.channel_names if channels is None else list(channels)
    missing = [n for n in names if n not in parsed.infos]
    if missing:
        raise DataFormatError(path, f"missing channel {missing[0]!r} (the file has: {parsed.channel_names})")
    chans = parsed.decode(names)
    return Recording(chans, conditions=parsed.conditions, labels=parsed.labels, provenance=parsed.provenance,
                     recording_id=parsed.recording_id, source=str(path), gear_train=parsed.gear_train)


def read_info(path, *, decode: bool = False, expected_sha256: str | None = None,
              data: bytes | None = None) -> RecordingInfo:
    """A file's metadata and channel descriptions, with magic, footer, summary CRC and
    data-section CRC checked (which covers every chunk); ``decode=True`` also decodes every
    message with chunk-CRC validation and checks that every sample is there (what
    ``phm dataset verify`` does)."""
    path, buf, digest = _load(path, data, expected_sha256)
    parsed = _Parsed(buf, path)
    if decode:
        parsed.decode(parsed.channel_names)
    return RecordingInfo(path=str(path), recording_id=parsed.recording_id, format_version=parsed.format_version,
                         channels=parsed.infos, labels=parsed.labels, conditions=parsed.conditions,
                         provenance=parsed.provenance, size_bytes=len(buf), sha256=digest,
                         gear_train=parsed.gear_train)
