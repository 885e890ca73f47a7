"""Input data model of the feature code: one recording = channels + metadata, and the gear data.

Nothing here knows about file formats or the simulator: a :class:`Signals` is built from a
pandas DataFrame (``Signals.from_frame``, e.g. the frame written by ``phm simulate ema`` or
read from a test bench), or directly from arrays.

Conventions
-----------
- ``channels`` hold physical units (A, rad, rad/s, N m, V). The channel name carries the unit
  as a suffix (``ia_a``, ``motor_speed_rad_s``, ``output_torque_nm``); the feature columns
  reuse it (``<channel>__<feature>__<unit>``).
- ``motor_angle_rad`` may wrap (0..2 pi, as a resolver gives it): :meth:`Signals.unwrapped_angle`
  unwraps it with ``np.unwrap``.
- ``truth_*`` columns are kept apart in ``truth`` and never enter a feature; the transformers
  only copy their window means into ``label_`` columns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from pandas.api.types import is_numeric_dtype

from phm.data.gear_train import CharacteristicFrequencies, GearTrain

__all__ = ["Signals", "GearTrain", "CharacteristicFrequencies"]


def _infer_rate(time_s: np.ndarray) -> float:
    dt = np.diff(np.asarray(time_s, dtype=float))
    if dt.size == 0 or not np.all(np.isfinite(dt)) or np.median(dt) <= 0:
        raise ValueError("Signals.from_frame: cannot infer sample_rate_hz from 'time_s'; pass sample_rate_hz")
    med = float(np.median(dt))
    if np.max(np.abs(dt - med)) > 1e-3 * med:
        raise ValueError("Signals.from_frame: 'time_s' is not uniformly sampled")
    return 1.0 / med


@dataclass
class Signals:
    """One recording: channels (1-D float arrays, physical units, common sample rate) + metadata.

    Attributes
    ----------
    sample_rate_hz : common sample rate of all channels.
    channels : channel name -> 1-D float64 array (``ia_a``, ``ib_a``, ``ic_a``,
        ``motor_angle_rad``, ``motor_speed_rad_s``, ``carrier_speed_rad_s``,
        ``output_torque_nm``, ...).
    conditions : operating condition (speeds, loads, temperature, mission phase, ...); copied
        to ``cond_`` columns.
    labels : truth labels (crack depth, cracked, ...); copied to ``label_`` columns.
    truth : ``truth_*`` channels (same length); never used by features, only their window
        means go to ``label_truth_*`` columns.
    name : identifier of the recording (``recording_id`` column); defaults to its index in
        the list given to ``transform``.
    t0_s : time of the first sample.
    gear_train : the recording's planetary stage (from its ``phm.gear_train`` metadata), or
        None when the caller gives the gear to the feature extractor.
    """

    sample_rate_hz: float
    channels: dict[str, np.ndarray]
    conditions: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, Any] = field(default_factory=dict)
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    name: str | None = None
    t0_s: float = 0.0
    gear_train: GearTrain | None = None

    def __post_init__(self):
        if not (self.sample_rate_hz > 0 and math.isfinite(self.sample_rate_hz)):
            raise ValueError(f"Signals.sample_rate_hz: value {self.sample_rate_hz!r} must be > 0")
        n = None
        for group in ("channels", "truth"):
            d = getattr(self, group)
            for k, v in list(d.items()):
                a = np.ascontiguousarray(v, dtype=np.float64)
                if a.ndim != 1:
                    raise ValueError(f"Signals.{group}[{k!r}]: must be 1-D, got shape {a.shape}")
                if n is None:
                    n = a.size
                elif a.size != n:
                    raise ValueError(f"Signals.{group}[{k!r}]: length {a.size} differs from {n}")
                d[k] = a
        if not self.channels:
            raise ValueError("Signals.channels: at least one channel is needed")
        if self.gear_train is not None and not isinstance(self.gear_train, GearTrain):
            raise ValueError(f"Signals.gear_train: value {self.gear_train!r} must be a GearTrain or None")

    @property
    def n_samples(self) -> int:
        return next(iter(self.channels.values())).size

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate_hz

    def unwrapped_angle(self, channel: str = "motor_angle_rad") -> np.ndarray:
        """``np.unwrap`` of a wrapping angle channel [rad]."""
        return np.unwrap(self.channels[channel])

    @classmethod
    def from_frame(cls, df, sample_rate_hz: float | None = None, *, conditions: Mapping | None = None,
                   labels: Mapping | None = None, name: str | None = None, time_column: str = "time_s",
                   channels: list[str] | None = None, gear_train: GearTrain | None = None) -> "Signals":
        """From a DataFrame with a ``time_s`` column and channel columns in physical units.

        ``truth_*`` columns go to ``truth`` (never to a feature or a label). Non-numeric
        columns are skipped. ``sample_rate_hz`` defaults to 1 / median(diff(time_s)).
        ``channels`` selects columns (default: every other numeric column). ``labels`` are
        kept as given.
        """
        t = df[time_column].to_numpy(dtype=float) if time_column in df.columns else None
        if sample_rate_hz is None:
            if t is None:
                raise ValueError(f"Signals.from_frame: no {time_column!r} column; pass sample_rate_hz")
            sample_rate_hz = _infer_rate(t)
        chans: dict[str, np.ndarray] = {}
        truth: dict[str, np.ndarray] = {}
        for col in df.columns:
            if col == time_column or not is_numeric_dtype(df[col].dtype):
                continue
            if str(col).startswith("truth_"):
                truth[str(col)] = df[col].to_numpy(dtype=float)
            elif channels is None or col in channels:
                chans[str(col)] = df[col].to_numpy(dtype=float)
        if channels is not None:
            missing = [c for c in channels if c not in chans]
            if missing:
                raise ValueError(f"Signals.from_frame: channels {missing} not in the frame")
        t0 = float(t[0]) if t is not None and t.size else 0.0
        return cls(float(sample_rate_hz), chans, dict(conditions or {}), dict(labels or {}), truth, name, t0,
                   gear_train)

    @classmethod
    def from_recording(cls, rec) -> "Signals":
        """A recording as Signals: a ``phm.data.Recording`` (read from a dataset) or a simulator
        recording (``simulator.simulate(...)``), told apart by their attributes (this module
        never imports the simulator).

        Sensor channels in physical units named ``<name>_<unit>`` (``ia_a``,
        ``motor_angle_rad``, ``motor_speed_rad_s``, ``output_torque_nm``, ...), truth channels
        in ``truth``, the recording's conditions and labels as written (plus ``unit_id``, the
        same value as a ``unit`` label), ``name`` its ``recording_id``, and its gear train
        (``GearTrain.from_metadata``; a recording without one is a ValueError saying what to
        add). A ``phm.data.Recording`` whose channels do not share one sample rate, length and
        start is a ValueError naming it."""
        if hasattr(rec, "channels"):  # phm.data.Recording
            rate = rec.sample_rate_hz  # raises (naming the recording) without a common time base
            name, where = rec.recording_id or None, rec.source or rec.recording_id or "recording"
            channels: dict[str, np.ndarray] = {}
            truth: dict[str, np.ndarray] = {}
            for ch in rec.channels.values():
                (channels if ch.role == "sensor" else truth)[ch.frame_column()] = ch.values()
            if not channels:
                raise ValueError(f"{where}: no sensor channel (only truth channels)")
            t0 = rec.t0_s
        else:  # simulator.api.Recording
            frame = rec.to_frame()
            rate, name, where, t0 = rec.sample_rate_hz, None, "simulated recording", rec.t0_s
            truth = {c: frame[c].to_numpy(dtype=float) for c in frame.columns if c.startswith("truth_")}
            channels = {c: frame[c].to_numpy(dtype=float) for c in frame.columns
                        if c != "time_s" and not c.startswith("truth_")}
        labels = dict(rec.labels)
        if labels.get("unit") is not None and "unit_id" not in labels:
            labels["unit_id"] = labels["unit"]
        return cls(float(rate), channels, dict(rec.conditions), labels, truth, name, t0,
                   GearTrain.from_metadata(rec.gear_train, where))
