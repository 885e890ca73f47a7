"""Validated, immutable parameter objects and the named presets.

One frozen dataclass per physical subsystem (PHYSICS.md section 2, EMA-PARAMETERS.md
section 3). Every field carries its allowed range in its metadata; construction validates
each field and then the cross-field rules (assembly, interference, undercut), and any
violation raises ``ValueError`` naming the field, the value and the rule.

Presets:

- ``thesis``: the 18/18/54, module 5 mm gear set of the source thesis (PHYSICS.md section 2),
  with a documented valid ring tip (addendum 0.8 m instead of the full-depth 1.0 m, which
  interferes with the planet) and an optional switch for the thesis script's 10 kg masses.
- ``ema``: the realistic flap-actuator stage 20/19/58, module 0.8 mm, 6 mm face width,
  ring addendum 0.8 m (EMA-PARAMETERS.md section 3).

Parameters can be loaded from a dict or a TOML file; unknown keys are errors.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from simulator.geometry import check_gear_set
from simulator.validation import Validated, field_spec

__all__ = [
    "Material",
    "Lubricant",
    "GearSet",
    "DriveLine",
    "GearboxParameters",
    "PRESETS",
    "preset",
    "from_dict",
    "load_toml",
]


# --------------------------------------------------------------------------------------
# Material and lubricant
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Material(Validated):
    """Isotropic linear-elastic gear steel."""

    youngs_modulus_pa: float = field(
        default=206e9, metadata=field_spec(1e9, 1e12, "Pa", "Young's modulus", lo_open=True)
    )
    poisson_ratio: float = field(default=0.3, metadata=field_spec(0.0, 0.5, "-", "Poisson's ratio", lo_open=True))
    density_kg_per_m3: float = field(
        default=7850.0, metadata=field_spec(100.0, 30000.0, "kg/m3", "density")
    )

    @property
    def shear_modulus_pa(self) -> float:
        """G = E / (2 (1 + nu))."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Lubricant(Validated):
    """Gear oil: viscosity-temperature by ASTM D341 (Walther), density by thermal expansion.

    PHYSICS.md section 6: log10(log10(nu_cSt + 0.7)) = A - B log10(T_K), with A, B fitted to
    the two catalogue points (40 and 100 C); rho(T) = rho_ref exp(-beta (T - T_ref)).
    The thesis constants c1, c2 do not reproduce its own data points and are not used.
    """

    name: str = "Mobilgear SHC XMP 220"
    kinematic_viscosity_40c_cst: float = field(
        default=220.0, metadata=field_spec(1.0, 1e5, "cSt", "kinematic viscosity at 40 C", lo_open=True)
    )
    kinematic_viscosity_100c_cst: float = field(
        default=27.8, metadata=field_spec(0.5, 1e4, "cSt", "kinematic viscosity at 100 C", lo_open=True)
    )
    density_15c_kg_per_m3: float = field(
        default=859.0, metadata=field_spec(500.0, 2000.0, "kg/m3", "density at 15 C")
    )
    thermal_expansion_per_k: float = field(
        default=6.4e-4, metadata=field_spec(0.0, 5e-3, "1/K", "volumetric thermal expansion coefficient")
    )
    pressure_viscosity_m2_per_n: float = field(
        default=1.67e-8, metadata=field_spec(0.0, 1e-7, "m2/N", "pressure-viscosity coefficient")
    )

    def check_rules(self) -> None:
        if not self.kinematic_viscosity_100c_cst < self.kinematic_viscosity_40c_cst:
            raise ValueError(
                "Lubricant.kinematic_viscosity_100c_cst: value "
                f"{self.kinematic_viscosity_100c_cst!r} cSt must be below the 40 C value "
                f"{self.kinematic_viscosity_40c_cst!r} cSt (viscosity falls with temperature)"
            )

    @property
    def walther_coefficients(self) -> tuple[float, float]:
        """(A, B) of ASTM D341 fitted exactly through the 40 C and 100 C points."""
        t1, t2 = math.log10(313.15), math.log10(373.15)
        y1 = math.log10(math.log10(self.kinematic_viscosity_40c_cst + 0.7))
        y2 = math.log10(math.log10(self.kinematic_viscosity_100c_cst + 0.7))
        b = (y1 - y2) / (t2 - t1)
        return y1 + b * t1, b

    def kinematic_viscosity_m2_per_s(self, temperature_c):
        """ASTM D341 kinematic viscosity [m2/s] at ``temperature_c`` (scalar or array)."""
        a, b = self.walther_coefficients
        t_k = np.asarray(temperature_c, dtype=float) + 273.15
        nu_cst = 10.0 ** (10.0 ** (a - b * np.log10(t_k))) - 0.7
        return nu_cst * 1e-6

    def density_kg_per_m3(self, temperature_c):
        """rho(T) = rho_15 exp(-beta (T - 15 C)) (PHYSICS.md eq. 3.27 form)."""
        t = np.asarray(temperature_c, dtype=float)
        return self.density_15c_kg_per_m3 * np.exp(-self.thermal_expansion_per_k * (t - 15.0))

    def dynamic_viscosity_pa_s(self, temperature_c):
        return self.kinematic_viscosity_m2_per_s(temperature_c) * self.density_kg_per_m3(temperature_c)


# --------------------------------------------------------------------------------------
# Gear set
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GearSet(Validated):
    """Single-stage planetary: sun input, equally spaced planets on a carrier, ring fixed.

    Standard (x = 0) involute spur gears cut by an ISO 53 basic rack. The ring addendum is a
    separate coefficient because a full-depth ring tip interferes with the planet for both
    presets (PHYSICS.md section 2). Lengths in metres, angles in degrees where the name says so.
    """

    sun_teeth: int = field(
        default=20, metadata=field_spec(6, None, "teeth", "number of sun teeth", integer=True))
    planet_teeth: int = field(
        default=19, metadata=field_spec(6, None, "teeth", "number of planet teeth", integer=True))
    ring_teeth: int = field(
        default=58, metadata=field_spec(12, None, "teeth", "number of ring teeth", integer=True))
    n_planets: int = field(default=3, metadata=field_spec(3, None, "-", "number of planets", integer=True))
    module_m: float = field(default=0.8e-3, metadata=field_spec(0.0, 0.1, "m", "module", lo_open=True))
    pressure_angle_deg: float = field(
        default=20.0, metadata=field_spec(10.0, 35.0, "deg", "pressure angle")
    )
    face_width_m: float = field(default=6e-3, metadata=field_spec(0.0, 1.0, "m", "face width", lo_open=True))
    addendum_coefficient: float = field(
        default=1.0, metadata=field_spec(0.0, 2.0, "-", "sun and planet addendum / module", lo_open=True)
    )
    ring_addendum_coefficient: float = field(
        default=0.8, metadata=field_spec(0.0, 2.0, "-", "ring addendum / module", lo_open=True)
    )
    dedendum_coefficient: float = field(
        default=1.25, metadata=field_spec(0.0, 2.5, "-", "dedendum / module (all gears)", lo_open=True)
    )
    rack_tip_radius_coefficient: float = field(
        default=0.38, metadata=field_spec(0.0, 0.6, "-", "basic-rack tip radius / module (ISO 53 A: 0.38)")
    )
    backlash_m: float = field(default=20e-6, metadata=field_spec(0.0, 1e-3, "m", "normal backlash per mesh"))
    sun_bore_radius_m: float = field(
        default=4.0e-3, metadata=field_spec(0.0, None, "m", "sun bore (shaft) radius", lo_open=True)
    )
    planet_bore_radius_m: float = field(
        default=3.5e-3, metadata=field_spec(0.0, None, "m", "planet bore (pin) radius", lo_open=True)
    )
    ring_outer_radius_m: float = field(
        default=28.0e-3, metadata=field_spec(0.0, None, "m", "ring rim outer radius", lo_open=True)
    )
    carrier_inertia_kg_m2: float = field(
        default=1.7e-5,
        metadata=field_spec(0.0, None, "kg m2", "carrier body inertia without the planets", lo_open=True),
    )
    gear_mass_override_kg: float | None = field(
        default=None,
        metadata=field_spec(0.0, None, "kg", "mass used for every gear instead of the pitch cylinder",
                            lo_open=True, optional=True),
    )

    # --- derived quantities ---------------------------------------------------------------
    @property
    def pressure_angle_rad(self) -> float:
        return math.radians(self.pressure_angle_deg)

    @property
    def ratio(self) -> float:
        """i = w_sun / w_carrier = 1 + z_r / z_s (ring fixed)."""
        return 1.0 + self.ring_teeth / self.sun_teeth

    @property
    def carrier_radius_m(self) -> float:
        """Centre distance sun-planet = carrier arm (standard centre distance)."""
        return 0.5 * self.module_m * (self.sun_teeth + self.planet_teeth)

    def pitch_radius_m(self, gear: str) -> float:
        return 0.5 * self.module_m * self.teeth(gear)

    def teeth(self, gear: str) -> int:
        try:
            return {"sun": self.sun_teeth, "planet": self.planet_teeth, "ring": self.ring_teeth}[gear]
        except KeyError:
            raise ValueError(f"gear: value {gear!r} must be one of 'sun', 'planet', 'ring'") from None

    def mass_kg(self, gear: str, material: Material) -> float:
        """Pitch-cylinder mass m = rho pi r^2 b (thesis eq. 2.12/2.14), or the override."""
        if self.gear_mass_override_kg is not None:
            return self.gear_mass_override_kg
        r = self.pitch_radius_m(gear)
        return material.density_kg_per_m3 * math.pi * r * r * self.face_width_m

    def inertia_kg_m2(self, gear: str, material: Material) -> float:
        """Polar inertia of the pitch cylinder I = m d^2 / 8 (thesis eq. 2.13/2.15)."""
        d = 2.0 * self.pitch_radius_m(gear)
        return self.mass_kg(gear, material) * d * d / 8.0

    def planet_orbital_inertia_kg_m2(self, material: Material) -> float:
        """N m_p r_c^2: the planets' contribution to the carrier inertia (PHYSICS.md section 4)."""
        return self.n_planets * self.mass_kg("planet", material) * self.carrier_radius_m**2

    @property
    def planet_angles_rad(self) -> tuple[float, ...]:
        """Equally spaced planet positions psi_n = 2 pi (n - 1) / N."""
        return tuple(2.0 * math.pi * n / self.n_planets for n in range(self.n_planets))

    # --- cross-field rules ----------------------------------------------------------------
    def check_rules(self) -> None:
        zs, zp, zr, n = self.sun_teeth, self.planet_teeth, self.ring_teeth, self.n_planets
        if zr != zs + 2 * zp:
            raise ValueError(
                f"GearSet.ring_teeth: value {zr} must equal sun_teeth + 2 planet_teeth = "
                f"{zs + 2 * zp} (coaxial standard centre distance, no profile shift)"
            )
        if (zs + zr) % n != 0:
            raise ValueError(
                f"GearSet.n_planets: value {n} cannot be equally spaced: (sun_teeth + ring_teeth)"
                f" / n_planets = {zs + zr}/{n} must be an integer (assembly condition)"
            )
        # adjacency: neighbouring planet tips must clear each other
        tip_p = self.pitch_radius_m("planet") + self.addendum_coefficient * self.module_m
        gap = 2.0 * self.carrier_radius_m * math.sin(math.pi / n) - 2.0 * tip_p
        if gap <= 0.0:
            raise ValueError(
                f"GearSet.n_planets: value {n} makes neighbouring planets collide "
                f"(tip clearance {gap * 1e3:.3f} mm must be > 0)"
            )
        if self.dedendum_coefficient <= self.addendum_coefficient:
            raise ValueError(
                f"GearSet.dedendum_coefficient: value {self.dedendum_coefficient} must exceed "
                f"addendum_coefficient {self.addendum_coefficient} (tip clearance)"
            )
        if self.sun_bore_radius_m >= self.pitch_radius_m("sun") - self.dedendum_coefficient * self.module_m:
            raise ValueError(
                f"GearSet.sun_bore_radius_m: value {self.sun_bore_radius_m} m must be below the "
                "sun root radius"
            )
        if self.planet_bore_radius_m >= self.pitch_radius_m("planet") - self.dedendum_coefficient * self.module_m:
            raise ValueError(
                f"GearSet.planet_bore_radius_m: value {self.planet_bore_radius_m} m must be below"
                " the planet root radius"
            )
        if self.ring_outer_radius_m <= self.pitch_radius_m("ring") + self.dedendum_coefficient * self.module_m:
            raise ValueError(
                f"GearSet.ring_outer_radius_m: value {self.ring_outer_radius_m} m must exceed the "
                "ring root radius"
            )
        check_gear_set(self)  # undercut and involute interference


# --------------------------------------------------------------------------------------
# The whole gearbox parameter set and presets
# --------------------------------------------------------------------------------------


def shaft_torsional_stiffness(radius_m: float, length_m: float, shear_modulus_pa: float) -> float:
    """Solid round shaft, K = pi r^4 G / (2 L) (thesis eq. 2.17)."""
    return math.pi * radius_m**4 * shear_modulus_pa / (2.0 * length_m)


@dataclass(frozen=True)
class DriveLine(Validated):
    """The gearbox's installation: input shaft from the motor (or drive) to the sun, output
    shaft from the carrier to the load, the end inertias, and the damping ratios
    (PHYSICS.md section 4, eq. 2.17-2.20 and 2.38-2.39)."""

    motor_inertia_kg_m2: float = field(
        default=8.3e-5, metadata=field_spec(0.0, None, "kg m2", "motor rotor + coupling inertia", lo_open=True))
    load_inertia_kg_m2: float = field(
        default=1.5e-4, metadata=field_spec(0.0, None, "kg m2", "load inertia at the output shaft end", lo_open=True))
    input_shaft_stiffness_n_m_per_rad: float = field(
        default=3.89e3, metadata=field_spec(0.0, None, "N m/rad", "input shaft torsional stiffness", lo_open=True))
    output_shaft_stiffness_n_m_per_rad: float = field(
        default=1.27e4, metadata=field_spec(0.0, None, "N m/rad", "output shaft torsional stiffness", lo_open=True))
    shaft_damping_ratio: float = field(
        default=0.05, metadata=field_spec(0.0, 1.0, "-", "shaft damping ratio (on the two-body mode)"))
    mesh_damping_ratio: float = field(
        default=0.1, metadata=field_spec(0.0, 1.0, "-", "mesh damping ratio zeta (thesis 0.1)"))


@dataclass(frozen=True)
class GearboxParameters(Validated):
    """Everything the gearbox layers need: gear set, material, lubricant, drive line, crack
    geometry."""

    name: str = "ema"
    gear_set: GearSet = field(default_factory=GearSet)
    material: Material = field(default_factory=Material)
    lubricant: Lubricant = field(default_factory=Lubricant)
    drive_line: DriveLine = field(default_factory=DriveLine)
    crack_angle_deg: float = field(
        default=90.0,
        metadata=field_spec(0.0, 90.0, "deg", "crack direction to the tooth centreline (90 = across)",
                       lo_open=True),
    )


def thesis_carrier_inertia_kg_m2(gs: GearSet, material: Material, k: float = 2.5) -> float:
    """Carrier body inertia, thesis eq. 2.16: 2 pi k/(256 i^2) N rho b d_s^2 (d_s + d_p)^2.

    The planets' orbital inertia is *not* part of this; it is added by the dynamics.
    """
    d_s = 2 * gs.pitch_radius_m("sun")
    d_p = 2 * gs.pitch_radius_m("planet")
    return (2 * math.pi * k / (256 * gs.ratio**2) * gs.n_planets * material.density_kg_per_m3
            * gs.face_width_m * d_s**2 * (d_s + d_p) ** 2)


def _thesis(thesis_masses: bool = False) -> GearboxParameters:
    """PHYSICS.md section 2. Ring addendum 0.8 m: the full-depth 1.0 m ring tip cuts the line of
    action beyond the planet's base-circle tangency point (involute interference); 0.8 m is the
    largest round value that clears the planet's form circle (limit 0.855 m)."""
    material = Material()
    gs = GearSet(
        sun_teeth=18, planet_teeth=18, ring_teeth=54, n_planets=3, module_m=5e-3,
        pressure_angle_deg=20.0, face_width_m=25e-3, addendum_coefficient=1.0,
        ring_addendum_coefficient=0.8, dedendum_coefficient=1.25, rack_tip_radius_coefficient=0.38,
        backlash_m=0.0, sun_bore_radius_m=15e-3, planet_bore_radius_m=15e-3,
        ring_outer_radius_m=160e-3, carrier_inertia_kg_m2=5.9e-4,
        gear_mass_override_kg=10.0 if thesis_masses else None,
    )
    gs = gs.replace(carrier_inertia_kg_m2=thesis_carrier_inertia_kg_m2(gs, material))
    g = material.shear_modulus_pa
    drive = DriveLine(
        motor_inertia_kg_m2=2.853e-5,  # thesis script Jm
        load_inertia_kg_m2=5e-2,  # estimate: dynamometer side
        input_shaft_stiffness_n_m_per_rad=shaft_torsional_stiffness(4e-3, 40e-3, g),  # script: d 8, L 40 mm
        output_shaft_stiffness_n_m_per_rad=shaft_torsional_stiffness(15e-3, 100e-3, g),  # estimate
    )
    return GearboxParameters(name="thesis", gear_set=gs, material=material, lubricant=Lubricant(),
                             drive_line=drive)


def _ema() -> GearboxParameters:
    """EMA-PARAMETERS.md section 3: 20/19/58, m 0.8 mm, b 6 mm, ring addendum 0.8 m,
    backlash 20 um, carrier plate 1.7e-5 kg m2. Bore radii are estimates (sun on a 8 mm shaft,
    planets on 7 mm pins, ring rim to 28 mm): they only enter the fillet-foundation term.
    Drive line: rotor 8.3e-5 kg m2 (sheet section 1); load at the carrier = screw 7.5e-5 + the
    half flap reflected to the carrier 7.6e-5 kg m2 (sheet section 4); shafts estimated as
    solid steel, input r 5 mm x 20 mm (3.9e3 N m/rad), output r 8 mm x 40 mm (1.27e4 N m/rad)."""
    material = Material()
    g = material.shear_modulus_pa
    drive = DriveLine(
        input_shaft_stiffness_n_m_per_rad=shaft_torsional_stiffness(5e-3, 20e-3, g),
        output_shaft_stiffness_n_m_per_rad=shaft_torsional_stiffness(8e-3, 40e-3, g),
    )
    return GearboxParameters(name="ema", gear_set=GearSet(), material=material, lubricant=Lubricant(),
                             drive_line=drive)


PRESETS = {"thesis": _thesis, "ema": _ema}


def preset(name: str, **options: Any) -> GearboxParameters:
    """A named preset: ``preset("ema")``, ``preset("thesis", thesis_masses=True)``."""
    try:
        factory = PRESETS[name]
    except KeyError:
        raise ValueError(f"preset: value {name!r} must be one of {sorted(PRESETS)}") from None
    return factory(**options)


# --------------------------------------------------------------------------------------
# dict / TOML loading
# --------------------------------------------------------------------------------------


def _build(cls, data: Mapping[str, Any], where: str):
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a table of {cls.__name__} fields, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {unknown} for {cls.__name__}; allowed: {sorted(fields)}"
        )
    kwargs = {}
    for key, value in data.items():
        ftype = fields[key].type
        nested = {"GearSet": GearSet, "Material": Material, "Lubricant": Lubricant,
                  "DriveLine": DriveLine}.get(str(ftype))
        kwargs[key] = _build(nested, value, f"{where}.{key}") if nested else value
    return cls(**kwargs)


def from_dict(data: Mapping[str, Any], base: str | None = None, where: str = "parameters") -> GearboxParameters:
    """Build parameters from a dict. With ``base`` (a preset name, or the key ``preset`` in
    ``data``) the dict overrides that preset's values field by field."""
    data = dict(data)
    base = data.pop("preset", base)
    if base is None:
        return _build(GearboxParameters, data, where)
    start = preset(base).to_dict()
    for key, value in data.items():
        if isinstance(value, Mapping) and isinstance(start.get(key), dict):
            start[key] = {**start[key], **value}
        else:
            start[key] = value
    return _build(GearboxParameters, start, where)


def load_toml(path: str | Path) -> GearboxParameters:
    """Parameters from a TOML file (optionally ``preset = "ema"`` plus overrides)."""
    path = Path(path)
    with path.open("rb") as fh:
        data = tomllib.load(fh)
    return from_dict(data, where=str(path))
