"""The gear train of a recording: the contract between recordings and the features.

Every recording carries its planetary stage in the ``phm.gear_train`` metadata
(docs/dataset-format.md): tooth counts, planets, which member is fixed, which is the input and
which the output, and the motor's pole pairs. :class:`GearTrain` is that record checked, and the
stage's characteristic frequencies (FEATURES-REFERENCE.md section 1). Only the arrangement the
actuator has is supported: ring fixed, sun input (motor shaft), carrier output.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

__all__ = ["GearTrain", "CharacteristicFrequencies", "GEAR_TRAIN_KEYS"]

#: The keys of a gear-train record, in the order they are written.
GEAR_TRAIN_KEYS = ("sun_teeth", "planet_teeth", "ring_teeth", "n_planets", "fixed_member", "input_member",
                   "output_member", "pole_pairs")
_ARRANGEMENT = {"fixed_member": "ring", "input_member": "sun", "output_member": "carrier"}


@dataclass(frozen=True)
class CharacteristicFrequencies:
    """Characteristic frequencies of a ring-fixed, sun-in, carrier-out planetary stage [Hz].

    FEATURES-REFERENCE.md section 1.1, PHYSICS.md section 3 (Feng & Zuo 2012):
    f_c = f_s / i, f_mesh = z_r f_c = z_s (f_s - f_c), f_rel = f_s - f_c,
    f_sp = N (f_s - f_c) (sun local fault, one cracked tooth meeting N planets),
    f_e = p f_s (motor electrical frequency).
    """

    f_sun_hz: float
    f_carrier_hz: float
    f_mesh_hz: float
    f_rel_hz: float
    f_sp_hz: float
    f_e_hz: float


@dataclass(frozen=True)
class GearTrain:
    """Tooth counts and planet count of the planetary stage, and the motor's pole pairs.

    Sun = input (motor shaft), ring fixed, carrier = output. Presets: :meth:`ema`
    (20/19/58, 3 planets, sequentially phased, non-degenerate frequencies) and :meth:`thesis`
    (18/18/54, 3 planets, in phase, degenerate: f_sp = 9 f_c); both with a 4-pole-pair motor.
    """

    sun_teeth: int
    planet_teeth: int
    ring_teeth: int
    n_planets: int
    pole_pairs: int = 4

    def __post_init__(self):
        for name in ("sun_teeth", "planet_teeth", "ring_teeth", "n_planets", "pole_pairs"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ValueError(f"GearTrain.{name}: value {v!r} must be a positive integer")
        if self.ring_teeth != self.sun_teeth + 2 * self.planet_teeth:
            raise ValueError(f"GearTrain.ring_teeth: value {self.ring_teeth} must equal sun_teeth + 2 planet_teeth"
                             f" = {self.sun_teeth + 2 * self.planet_teeth}")
        if (self.sun_teeth + self.ring_teeth) % self.n_planets:
            raise ValueError(f"GearTrain.n_planets: value {self.n_planets} cannot be equally spaced: "
                             f"(sun_teeth + ring_teeth) / n_planets must be an integer")

    @classmethod
    def from_metadata(cls, record: Mapping[str, Any] | None, where: str = "recording") -> "GearTrain":
        """From a recording's gear-train record (the keys of :data:`GEAR_TRAIN_KEYS`;
        ``pole_pairs`` defaults to 4). ``where`` names the recording in the errors."""
        if not record:
            raise ValueError(f"{where}: no gear train (phm.gear_train metadata): add sun_teeth, planet_teeth, "
                             f"ring_teeth, n_planets, fixed_member = 'ring' (and pole_pairs) to the recording "
                             f"(for imported data: the [gear_train] table of the import spec)")
        unknown = sorted(set(record) - set(GEAR_TRAIN_KEYS))
        if unknown:
            raise ValueError(f"{where}: gear train keys {unknown} are unknown (allowed: {list(GEAR_TRAIN_KEYS)})")
        missing = [k for k in ("sun_teeth", "planet_teeth", "ring_teeth", "n_planets") if k not in record]
        if missing:
            raise ValueError(f"{where}: gear train misses {missing}")
        for key, allowed in _ARRANGEMENT.items():
            value = record.get(key, allowed)
            if value != allowed:
                raise ValueError(f"{where}: gear train {key} value {value!r} is not supported "
                                 f"(only ring fixed, sun input, carrier output: {key} = {allowed!r})")
        try:
            return cls(*(record[k] for k in ("sun_teeth", "planet_teeth", "ring_teeth", "n_planets")),
                       record.get("pole_pairs", 4))
        except ValueError as exc:  # a tooth count, the planets or the pole pairs: name the record
            raise ValueError(f"{where}: {exc}") from None

    def to_metadata(self) -> dict[str, Any]:
        """The gear-train record (inverse of :meth:`from_metadata`)."""
        return {"sun_teeth": int(self.sun_teeth), "planet_teeth": int(self.planet_teeth),
                "ring_teeth": int(self.ring_teeth), "n_planets": int(self.n_planets), **_ARRANGEMENT,
                "pole_pairs": int(self.pole_pairs)}

    @classmethod
    def ema(cls) -> "GearTrain":
        """The realistic EMA stage (EMA-PARAMETERS.md): 20/19/58, 3 planets, 4 pole pairs."""
        return cls(20, 19, 58, 3, 4)

    @classmethod
    def thesis(cls) -> "GearTrain":
        """The thesis stage (PHYSICS.md section 2): 18/18/54, 3 planets, 4 pole pairs."""
        return cls(18, 18, 54, 3, 4)

    @property
    def ratio(self) -> float:
        """i = w_sun / w_carrier = 1 + z_r / z_s."""
        return 1.0 + self.ring_teeth / self.sun_teeth

    @property
    def in_phase(self) -> bool:
        """True when all planets mesh simultaneously (z_r divisible by N)."""
        return self.ring_teeth % self.n_planets == 0

    @property
    def motor_revs_per_relative_rev(self) -> float:
        """Sun (motor) revolutions per revolution of the sun relative to the carrier:
        i / (i - 1) = (z_s + z_r) / z_r."""
        return (self.sun_teeth + self.ring_teeth) / self.ring_teeth

    def frequencies(self, f_sun_hz: float) -> CharacteristicFrequencies:
        """Characteristic frequencies at sun (motor) speed ``f_sun_hz`` (>= 0)."""
        f_s = abs(float(f_sun_hz))
        f_c = f_s / self.ratio
        f_rel = f_s - f_c
        return CharacteristicFrequencies(f_s, f_c, self.ring_teeth * f_c, f_rel, self.n_planets * f_rel,
                                         self.pole_pairs * f_s)

    def sideband_orders(self, mesh_harmonic: int, k_max: int) -> list[int]:
        """Sun-relative orders k (|k| <= k_max) of the sun-fault lines around mesh harmonic m
        in torque, speed and i_q: m f_mesh + k (f_s - f_c) exists only where
        k = -m z_s (mod N) (FEATURES-REFERENCE.md section 1.4, PHYSICS.md section 9).

        18/18/54: k in {..., -6, -3, 0, 3, 6, ...} (f_mesh +/- j f_sp, symmetric);
        20/19/58, m = 1: k in {..., -5, -2, 1, 4, ...} (shifted, asymmetric). k = 0 (the mesh
        line itself) is included when allowed.
        """
        n = self.n_planets
        r = (-mesh_harmonic * self.sun_teeth) % n
        return [k for k in range(-k_max, k_max + 1) if k % n == r]
