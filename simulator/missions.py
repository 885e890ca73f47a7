"""Flap linkage, hinge loads, Dryden gusts, mission profiles and cracked-tooth cycle counts.

References: EMA-PARAMETERS.md section 0 (key relations), 4 (ball screw and flap linkage),
5 (hinge-moment model, Dryden gusts), 6 (the ``ema`` mission); PHYSICS.md section 8.

Sign convention (sheet section 0). The flap angle delta is positive trailing edge down
(extension); 0 is retracted. Every moment, force and torque here is positive in the
extension sense, per actuator:

- hinge moment H: what the air and the panel weight exert on the flap about its hinge.
  The air load always pushes toward retraction (C_h < 0, so H_aero < 0); the weight of the
  panel, hanging aft of the hinge, pulls toward extension (H_weight > 0).
- actuator force F = -H / r_arm: what the actuator must push with to balance H (F > 0 in
  flight). A bench load ``load_force_n`` is given the same way (> 0: resists extension).
- carrier torque T_c: what the gearbox carrier applies to the screw to make F. Its size
  depends on whether the load opposes or aids the motion, its sign does not: in flight
  T_c > 0 whether the flap extends or retracts, so the same sun flank is loaded.

Units are SI (angles in rad). TOML files may spell a quantity in other units only where the
key says so: ``_deg``, ``_deg_per_s``, ``_per_deg``, ``_min``, ``_ft``, ``_keas`` (knots EAS).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy.signal import bilinear, lfilter

from simulator.validation import Validated, field_spec

__all__ = [
    "KNOT_M_PER_S",
    "FOOT_M",
    "SEA_LEVEL_DENSITY_KG_PER_M3",
    "TURBULENCE_LEVELS",
    "FlapLinkage",
    "AeroLoad",
    "dynamic_pressure_pa",
    "isa_density_ratio",
    "dryden_scales",
    "DrydenGust",
    "GustRecord",
    "FlightSegment",
    "FlapMove",
    "MissionSummary",
    "MissionProfile",
    "engagements_per_flap_rad",
    "cracked_tooth_engagements",
    "MoveLoad",
    "move_load_spectrum",
    "EngagementLoads",
    "engagement_loads",
    "from_dict",
    "load_mission",
    "MISSIONS_DIR",
    "MISSIONS",
    "mission",
]

KNOT_M_PER_S = 1852.0 / 3600.0
FOOT_M = 0.3048
SEA_LEVEL_DENSITY_KG_PER_M3 = 1.225  # ISA rho0 (q = 1/2 rho0 V_EAS^2, sheet section 5)
STANDARD_GRAVITY_M_PER_S2 = 9.80665
_DEG = math.pi / 180.0


def _fail(where: str, value: Any, rule: str):
    raise ValueError(f"{where}: value {value!r} {rule}")


# --------------------------------------------------------------------------------------
# Ball screw and flap linkage (sheet sections 0 and 4)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FlapLinkage(Validated):
    """Ball screw (carrier to nut) and crank (nut to flap), sheet sections 0 and 4.

    x = lead theta_c / (2 pi) and delta = x / r_arm: the sheet's small-angle (arc-length)
    crank, which is also what its 1/980 rad/rad and 104.7 mm stroke are computed with.
    """

    screw_lead_m: float = field(default=5e-3, metadata=field_spec(0.0, 0.1, "m", "screw lead", lo_open=True))
    screw_efficiency_direct: float = field(
        default=0.90, metadata=field_spec(0.0, 1.0, "-", "screw efficiency, rotation to thrust", lo_open=True))
    screw_efficiency_back: float = field(
        default=0.85, metadata=field_spec(0.0, 1.0, "-", "screw efficiency, thrust to rotation", lo_open=True))
    crank_arm_m: float = field(default=0.20, metadata=field_spec(0.0, 2.0, "m", "effective crank arm", lo_open=True))
    travel_min_rad: float = field(default=0.0, metadata=field_spec(-0.5, 1.0, "rad", "mechanical travel, lower end"))
    travel_max_rad: float = field(
        default=math.radians(35.0), metadata=field_spec(-0.5, 1.0, "rad", "mechanical travel, upper end"))
    rate_max_rad_per_s: float = field(
        default=math.radians(6.0), metadata=field_spec(0.0, 2.0, "rad/s", "maximum surface rate", lo_open=True))

    def check_rules(self) -> None:
        if not self.travel_max_rad > self.travel_min_rad:
            _fail("FlapLinkage.travel_max_rad", self.travel_max_rad,
                  f"rad must exceed travel_min_rad {self.travel_min_rad!r} rad")

    # --- kinematics -------------------------------------------------------------------
    @property
    def flap_per_carrier_rad(self) -> float:
        """d delta / d theta_c = lead / (2 pi r_arm); divide by i for the motor (sheet: 1/980)."""
        return self.screw_lead_m / (2.0 * math.pi * self.crank_arm_m)

    def nut_position_m(self, flap_rad):
        """x = r_arm delta."""
        return self.crank_arm_m * np.asarray(flap_rad, dtype=float)

    def flap_angle_rad(self, nut_position_m):
        """delta = x / r_arm."""
        return np.asarray(nut_position_m, dtype=float) / self.crank_arm_m

    def carrier_angle_rad(self, nut_position_m):
        """theta_c = 2 pi x / lead."""
        return 2.0 * math.pi * np.asarray(nut_position_m, dtype=float) / self.screw_lead_m

    def nut_position_from_carrier_m(self, carrier_rad):
        """x = lead theta_c / (2 pi)."""
        return self.screw_lead_m * np.asarray(carrier_rad, dtype=float) / (2.0 * math.pi)

    def carrier_angle_from_flap_rad(self, flap_rad):
        return self.carrier_angle_rad(self.nut_position_m(flap_rad))

    def flap_angle_from_carrier_rad(self, carrier_rad):
        return self.flap_angle_rad(self.nut_position_from_carrier_m(carrier_rad))

    def carrier_speed_rad_per_s(self, flap_rate_rad_per_s):
        return np.asarray(flap_rate_rad_per_s, dtype=float) / self.flap_per_carrier_rad

    def inertia_at_carrier_kg_m2(self, hinge_inertia_kg_m2: float) -> float:
        """A hinge inertia reflected to the carrier, J (d delta / d theta_c)^2."""
        return hinge_inertia_kg_m2 * self.flap_per_carrier_rad**2

    # --- statics ----------------------------------------------------------------------
    def actuator_force_n(self, hinge_moment_nm):
        """F = -H / r_arm: the push that balances the hinge moment (module sign convention)."""
        return -np.asarray(hinge_moment_nm, dtype=float) / self.crank_arm_m

    def carrier_torque_nm(self, actuator_force_n, flap_rate_rad_per_s=0.0):
        """Torque the carrier applies to the screw to exert F while the flap moves at the rate.

        Load opposing the motion (F and the rate of one sign; also at rest, as the sheet
        does for its holds): T_c = F lead / (2 pi eta_s). Load aiding the motion (the screw
        is back-driven): T_c = F lead eta_s' / (2 pi). Sheet section 0.
        """
        f = np.asarray(actuator_force_n, dtype=float)
        rate = np.asarray(flap_rate_rad_per_s, dtype=float)
        per_turn = f * self.screw_lead_m / (2.0 * math.pi)
        aiding = f * rate < 0.0
        return np.where(aiding, per_turn * self.screw_efficiency_back, per_turn / self.screw_efficiency_direct)


# --------------------------------------------------------------------------------------
# Hinge moment (sheet section 5)
# --------------------------------------------------------------------------------------


def dynamic_pressure_pa(airspeed_eas_m_per_s):
    """q = 1/2 rho0 V_EAS^2 (sheet section 5)."""
    v = np.asarray(airspeed_eas_m_per_s, dtype=float)
    return 0.5 * SEA_LEVEL_DENSITY_KG_PER_M3 * v * v


def isa_density_ratio(altitude_m):
    """ISA troposphere rho / rho0 = (1 - 0.0065 h / 288.15)^4.2559 (h <= 11 km)."""
    h = np.asarray(altitude_m, dtype=float)
    return (1.0 - 0.0065 * h / 288.15) ** 4.2559


@dataclass(frozen=True)
class AeroLoad(Validated):
    """Flap panel and its hinge moment per actuator, sheet sections 4 and 5.

    H_aero = f q S_f c_f C_h, C_h = C_h0 + C_hdelta delta_eff + C_halpha alpha, with delta_eff =
    delta up to 20 deg and 20 deg + 0.5 (delta - 20 deg) above. H_weight = f m g x_cg cos delta
    (toward extension). f is the share of one actuator (0.5 for two per panel).
    """

    flap_area_m2: float = field(default=3.5, metadata=field_spec(0.0, 100.0, "m2", "flap area S_f", lo_open=True))
    flap_chord_m: float = field(default=0.8, metadata=field_spec(0.0, 10.0, "m", "flap chord c_f", lo_open=True))
    c_h0: float = field(default=-0.02, metadata=field_spec(-1.0, 1.0, "-", "hinge-moment coefficient at zero"))
    c_h_delta_per_rad: float = field(
        default=-0.012 / _DEG, metadata=field_spec(-10.0, 10.0, "1/rad", "dC_h/d delta (sheet: -0.012 /deg)"))
    c_h_alpha_per_rad: float = field(
        default=-0.006 / _DEG, metadata=field_spec(-10.0, 10.0, "1/rad", "dC_h/d alpha (sheet: -0.006 /deg)"))
    delta_saturation_rad: float = field(
        default=math.radians(20.0), metadata=field_spec(0.0, 1.0, "rad", "flap angle where effectiveness saturates"))
    saturation_slope: float = field(
        default=0.5, metadata=field_spec(0.0, 1.0, "-", "d delta_eff / d delta above the saturation angle"))
    actuator_fraction: float = field(
        default=0.5, metadata=field_spec(0.0, 1.0, "-", "share of the panel load on one actuator", lo_open=True))
    flap_mass_kg: float = field(default=45.0, metadata=field_spec(0.0, 1000.0, "kg", "flap panel mass"))
    flap_cg_arm_m: float = field(
        default=0.4, metadata=field_spec(0.0, 10.0, "m", "hinge to panel centre of gravity (uniform plate: c_f/2)"))

    def effective_deflection_rad(self, flap_rad):
        d = np.asarray(flap_rad, dtype=float)
        ds = self.delta_saturation_rad
        return np.where(d <= ds, d, ds + self.saturation_slope * (d - ds))

    def hinge_coefficient(self, flap_rad, alpha_rad=0.0):
        """C_h = C_h0 + C_hdelta delta_eff + C_halpha alpha."""
        return (self.c_h0 + self.c_h_delta_per_rad * self.effective_deflection_rad(flap_rad)
                + self.c_h_alpha_per_rad * np.asarray(alpha_rad, dtype=float))

    def aero_moment_nm(self, flap_rad, q_pa, alpha_rad=0.0):
        """H_aero = f q S_f c_f C_h: the sheet section 5 load table column."""
        return (self.actuator_fraction * np.asarray(q_pa, dtype=float) * self.flap_area_m2 * self.flap_chord_m
                * self.hinge_coefficient(flap_rad, alpha_rad))

    def weight_moment_nm(self, flap_rad):
        """H_weight = f m g x_cg cos delta: the q = 0 load (sheet: about 77 N m)."""
        return (self.actuator_fraction * self.flap_mass_kg * STANDARD_GRAVITY_M_PER_S2 * self.flap_cg_arm_m
                * np.cos(np.asarray(flap_rad, dtype=float)))

    def hinge_moment_nm(self, flap_rad, q_pa, alpha_rad=0.0):
        """H = H_aero + H_weight, per actuator (module sign convention)."""
        return self.aero_moment_nm(flap_rad, q_pa, alpha_rad) + self.weight_moment_nm(flap_rad)

    @property
    def flap_inertia_kg_m2(self) -> float:
        """Panel inertia about the hinge per actuator, f m c_f^2 / 3 (uniform plate, sheet 4)."""
        return self.actuator_fraction * self.flap_mass_kg * self.flap_chord_m**2 / 3.0


# --------------------------------------------------------------------------------------
# Dryden turbulence, MIL-F-8785C (sheet section 5)
# --------------------------------------------------------------------------------------

TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")
_W20_KT = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}
# MIL-F-8785C Fig. 7, sigma [ft/s] against altitude [ft], as tabulated in JSBSim FGWinds.cpp;
# rows 3 (light, POE 1e-2), 4 (moderate, 1e-3), 6 (severe, 1e-5).
_POE_ALTITUDE_FT = np.array([500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0,
                             55000.0, 65000.0, 75000.0, 80000.0])
_POE_SIGMA_FT_PER_S = {
    "none": np.zeros(12),
    "light": np.array([6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0]),
    "moderate": np.array([8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0]),
    "severe": np.array([15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1]),
}


def _check_turbulence(where: str, level: Any) -> None:
    if level not in TURBULENCE_LEVELS:
        _fail(where, level, f"must be one of {list(TURBULENCE_LEVELS)}")


def dryden_scales(altitude_m: float, turbulence: str) -> tuple[float, float, float, float]:
    """(L_u, L_w, sigma_u, sigma_w) in m and m/s, MIL-F-8785C as coded in JSBSim FGWinds.

    h <= 1000 ft: L_w = h, L_u = h/(0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20,
    sigma_u = sigma_w/(0.177 + 0.000823 h)^0.4 (h clipped at 10 ft, all in ft). Above 2000 ft:
    L = 1750 ft and sigma from the Fig. 7 table at h. In between: linear blend from the
    1000 ft values toward L = 1750 ft and the table value at h (JSBSim's form).
    """
    _check_turbulence("dryden_scales.turbulence", turbulence)
    h = max(altitude_m / FOOT_M, 10.0)
    sigma_low = 0.1 * _W20_KT[turbulence] * KNOT_M_PER_S / FOOT_M  # ft/s
    sigma_table = float(np.interp(h, _POE_ALTITUDE_FT, _POE_SIGMA_FT_PER_S[turbulence]))
    if h <= 1000.0:
        c = 0.177 + 0.000823 * h
        l_u, l_w = h / c**1.2, h
        s_w = sigma_low
        s_u = s_w / c**0.4
    elif h <= 2000.0:
        blend = (h - 1000.0) / 1000.0
        l_u = l_w = 1000.0 + 750.0 * blend
        s_u = s_w = sigma_low + blend * (sigma_table - sigma_low)
    else:
        l_u = l_w = 1750.0
        s_u = s_w = sigma_table
    return l_u * FOOT_M, l_w * FOOT_M, s_u * FOOT_M, s_w * FOOT_M


@dataclass(frozen=True)
class GustRecord:
    """Longitudinal and vertical gust velocities (w > 0 raises the angle of attack)."""

    time_s: np.ndarray
    u_m_per_s: np.ndarray
    w_m_per_s: np.ndarray


@dataclass(frozen=True)
class DrydenGust(Validated):
    """Dryden gusts at one flight condition, discrete forms of sheet section 5.

    u: xi[k] = (1 - T/tau_u) xi[k-1] + sigma_u sqrt(2T/tau_u) nu (MIL-STD-1797A, Yeager 1998).
    w: ``w_form = "dryden"`` (default) filters white noise through the second-order
    H_w = sigma_w sqrt(L_w/(pi V)) (1 + sqrt(3) tau_w s)/(1 + tau_w s)^2 (bilinear transform,
    gain set for variance sigma_w^2);
    ``"milspec"`` is the sheet's first-order xi[k] = (1 - 2T/tau_w) xi[k-1] + sigma_w sqrt(4T/tau_w) nu.
    Both have variance sigma_w^2 and integral time scale tau_w/2. tau = L/V, V true airspeed.
    """

    altitude_m: float = field(default=152.4, metadata=field_spec(0.0, 25000.0, "m", "altitude above ground"))
    airspeed_m_per_s: float = field(
        default=115 * KNOT_M_PER_S, metadata=field_spec(0.0, 400.0, "m/s", "true airspeed", lo_open=True))
    turbulence: str = "moderate"
    w_form: str = "dryden"

    def check_rules(self) -> None:
        _check_turbulence("DrydenGust.turbulence", self.turbulence)
        if self.w_form not in ("dryden", "milspec"):
            _fail("DrydenGust.w_form", self.w_form, "must be 'dryden' or 'milspec'")

    @cached_property
    def _scales(self) -> tuple[float, float, float, float]:
        return dryden_scales(self.altitude_m, self.turbulence)

    @property
    def scale_lengths_m(self) -> tuple[float, float]:
        """(L_u, L_w)."""
        return self._scales[0], self._scales[1]

    @property
    def intensities_m_per_s(self) -> tuple[float, float]:
        """(sigma_u, sigma_w)."""
        return self._scales[2], self._scales[3]

    @property
    def time_constants_s(self) -> tuple[float, float]:
        """(tau_u, tau_w) = (L_u, L_w) / V."""
        return self._scales[0] / self.airspeed_m_per_s, self._scales[1] / self.airspeed_m_per_s

    def sample(self, duration_s: float, dt_s: float, rng: np.random.Generator) -> GustRecord:
        """A stationary gust record on t = 0, dt, ..., duration (a 10 tau warm-up is discarded).

        dt must be at most tau/10 (tau_w/2 for the milspec w). The Euler forms' variance is
        sigma^2 / (1 - T/(2 tau)), i.e. high by at most 5 %; the "dryden" w is exact.
        """
        if not isinstance(rng, np.random.Generator):
            _fail("DrydenGust.sample.rng", rng, "must be a numpy.random.Generator")
        if not duration_s > 0.0:
            _fail("DrydenGust.sample.duration_s", duration_s, "s must be > 0")
        tau_u, tau_w = self.time_constants_s
        tau_min = min(tau_u, tau_w / 2.0 if self.w_form == "milspec" else tau_w)
        if not 0.0 < dt_s <= tau_min / 10.0:
            _fail("DrydenGust.sample.dt_s", dt_s, f"s must be in (0, tau/10 = {tau_min / 10.0:.4g} s]")
        n = int(round(duration_s / dt_s)) + 1
        n_warm = int(math.ceil(10.0 * max(tau_u, tau_w) / dt_s))
        nu = rng.standard_normal((2, n_warm + n))
        sigma_u, sigma_w = self.intensities_m_per_s
        u = _first_order_gust(nu[0], sigma_u, tau_u, dt_s)
        if self.w_form == "milspec":
            w = _first_order_gust(nu[1], sigma_w, tau_w / 2.0, dt_s)
        else:
            w = _dryden_w_gust(nu[1], sigma_w, tau_w, dt_s)
        return GustRecord(np.arange(n) * dt_s, u[n_warm:], w[n_warm:])

    def hinge_moment_fluctuation(self, u_m_per_s, w_m_per_s, c_h, c_h_alpha_per_rad):
        """Delta H / H = 2 u_g/V + (C_halpha/C_h) w_g/V (sheet section 5)."""
        v = self.airspeed_m_per_s
        return 2.0 * np.asarray(u_m_per_s) / v + (c_h_alpha_per_rad / c_h) * np.asarray(w_m_per_s) / v

    def hinge_moment_fluctuation_rms(self, c_h: float, c_h_alpha_per_rad: float) -> float:
        """RMS of Delta H / H, the two independent terms combined as a root sum of squares."""
        sigma_u, sigma_w = self.intensities_m_per_s
        v = self.airspeed_m_per_s
        return math.hypot(2.0 * sigma_u / v, (c_h_alpha_per_rad / c_h) * sigma_w / v)


def _first_order_gust(nu, sigma, tau, dt):
    """xi[k] = (1 - T/tau) xi[k-1] + sigma sqrt(2T/tau) nu[k]."""
    return lfilter([sigma * math.sqrt(2.0 * dt / tau)], [1.0, -(1.0 - dt / tau)], nu)


def _dryden_w_gust(nu, sigma, tau, dt):
    """Second-order Dryden H_w by the bilinear transform. Its spectral tail falls only as
    1/omega^2, and the transform folds it into Nyquist, losing about 0.7 T/tau of the variance;
    the gain is therefore set from the impulse response so that the variance is sigma^2."""
    b, a = bilinear([math.sqrt(3.0) * tau, 1.0], [tau * tau, 2.0 * tau, 1.0], fs=1.0 / dt)
    impulse = np.zeros(int(math.ceil(40.0 * tau / dt)))
    impulse[0] = 1.0
    energy = float(np.sum(lfilter(b, a, impulse) ** 2))
    return lfilter(sigma / math.sqrt(energy) * b, a, nu)


# --------------------------------------------------------------------------------------
# Mission profile (sheet section 6)
# --------------------------------------------------------------------------------------

_TIME_TOL_S = 1e-6
_ANGLE_TOL_RAD = 1e-9


@dataclass(frozen=True)
class FlightSegment(Validated):
    """One contiguous piece of a mission.

    The flap command starts at ``flap_waypoints_rad[0]`` and runs through the waypoints at
    ``rate_rad_per_s`` from the segment start, then holds the last one (one waypoint: hold).
    Airspeed (EAS), altitude and angle of attack go linearly from their start to end values.
    """

    name: str
    start_s: float = field(metadata=field_spec(0.0, None, "s", "segment start time"))
    duration_s: float = field(metadata=field_spec(0.0, None, "s", "segment duration", lo_open=True))
    flap_waypoints_rad: tuple[float, ...] = (0.0,)
    rate_rad_per_s: float | None = field(
        default=None, metadata=field_spec(0.0, None, "rad/s", "flap rate of the moves", lo_open=True, optional=True))
    airspeed_start_m_per_s: float = field(default=0.0, metadata=field_spec(0.0, 200.0, "m/s", "airspeed EAS at start"))
    airspeed_end_m_per_s: float = field(default=0.0, metadata=field_spec(0.0, 200.0, "m/s", "airspeed EAS at end"))
    altitude_start_m: float = field(default=0.0, metadata=field_spec(0.0, 11000.0, "m", "altitude at start"))
    altitude_end_m: float = field(default=0.0, metadata=field_spec(0.0, 11000.0, "m", "altitude at end"))
    alpha_start_rad: float = field(default=0.0, metadata=field_spec(-0.35, 0.35, "rad", "angle of attack at start"))
    alpha_end_rad: float = field(default=0.0, metadata=field_spec(-0.35, 0.35, "rad", "angle of attack at end"))
    turbulence: str = "none"
    brake: bool = False
    on_ground: bool = False
    load_force_n: float = field(
        default=0.0, metadata=field_spec(-1e5, 1e5, "N", "external (bench) load at the nut, > 0 resists extension"))

    def check_rules(self) -> None:
        where = "FlightSegment"
        if not isinstance(self.name, str) or not self.name:
            _fail(f"{where}.name", self.name, "must be a non-empty string")
        wp = self.flap_waypoints_rad
        if not isinstance(wp, tuple) or not wp:
            _fail(f"{where}.flap_waypoints_rad", wp, "must be a non-empty tuple of angles")
        for x in wp:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                _fail(f"{where}.flap_waypoints_rad", wp, "must hold finite numbers only")
        _check_turbulence(f"{where}.turbulence", self.turbulence)
        for key in ("brake", "on_ground"):
            if not isinstance(getattr(self, key), bool):
                _fail(f"{where}.{key}", getattr(self, key), "must be true or false")
        if self.is_move and self.rate_rad_per_s is None:
            _fail(f"{where}.rate_rad_per_s", None, "is required when the flap moves (several waypoints)")
        if self.is_move and self.brake:
            _fail(f"{where}.brake", True, "cannot be engaged while the flap moves")
        if self.move_time_s > self.duration_s + _TIME_TOL_S:
            _fail(f"{where}.duration_s", self.duration_s,
                  f"s is shorter than the moves need ({self.move_time_s:.6g} s at rate_rad_per_s)")

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def is_move(self) -> bool:
        return any(abs(b - a) > _ANGLE_TOL_RAD for a, b in zip(self.flap_waypoints_rad, self.flap_waypoints_rad[1:]))

    @property
    def travel_rad(self) -> float:
        wp = self.flap_waypoints_rad
        return float(sum(abs(b - a) for a, b in zip(wp, wp[1:])))

    @property
    def move_time_s(self) -> float:
        return self.travel_rad / self.rate_rad_per_s if self.is_move else 0.0

    def legs(self) -> list[tuple[float, float, float, float]]:
        """(t_start, t_end, from, to) of each move, skipping zero-length legs."""
        out, t = [], self.start_s
        wp = self.flap_waypoints_rad
        for a, b in zip(wp, wp[1:]):
            if abs(b - a) > _ANGLE_TOL_RAD:
                dt = abs(b - a) / self.rate_rad_per_s
                out.append((t, t + dt, float(a), float(b)))
                t += dt
        return out


@dataclass(frozen=True)
class FlapMove:
    """One rate-limited flap ramp."""

    segment_index: int
    segment: str
    start_s: float
    end_s: float
    flap_from_rad: float
    flap_to_rad: float

    @property
    def travel_rad(self) -> float:
        return abs(self.flap_to_rad - self.flap_from_rad)

    @property
    def rate_rad_per_s(self) -> float:
        """Signed rate (> 0 extending)."""
        return (self.flap_to_rad - self.flap_from_rad) / (self.end_s - self.start_s)


@dataclass(frozen=True)
class MissionSummary:
    n_moves: int
    total_travel_rad: float
    time_moving_s: float
    duration_s: float
    time_airborne_s: float
    time_brake_s: float

    @property
    def total_travel_deg(self) -> float:
        return math.degrees(self.total_travel_rad)


@dataclass(frozen=True)
class MissionProfile(Validated):
    """A mission: contiguous, ordered segments, plus the linkage and the panel that turn it
    into loads. ``bench = True`` means a test rig: no air, no panel weight, only
    ``load_force_n``."""

    name: str
    segments: tuple[FlightSegment, ...]
    description: str = ""
    bench: bool = False
    linkage: FlapLinkage = field(default_factory=FlapLinkage)
    aero: AeroLoad = field(default_factory=AeroLoad)
    gust_w_form: str = "dryden"

    def check_rules(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            _fail("MissionProfile.name", self.name, "must be a non-empty string")
        if not isinstance(self.description, str):
            _fail("MissionProfile.description", self.description, "must be a string")
        if not isinstance(self.bench, bool):
            _fail("MissionProfile.bench", self.bench, "must be true or false")
        if self.gust_w_form not in ("dryden", "milspec"):
            _fail("MissionProfile.gust_w_form", self.gust_w_form, "must be 'dryden' or 'milspec'")
        segs = self.segments
        if not isinstance(segs, tuple) or not segs or not all(isinstance(s, FlightSegment) for s in segs):
            _fail("MissionProfile.segments", segs, "must be a non-empty tuple of FlightSegment")
        lk = self.linkage
        for k, s in enumerate(segs):
            at = f"MissionProfile.segments[{k}]"
            if k:
                prev = segs[k - 1]
                if s.start_s < prev.start_s:
                    _fail(f"{at}.start_s", s.start_s,
                          f"s is before the start of segment[{k - 1}] ({prev.start_s!r} s): segments must be ordered")
                if s.start_s < prev.end_s - _TIME_TOL_S:
                    _fail(f"{at}.start_s", s.start_s,
                          f"s overlaps segment[{k - 1}], which ends at {prev.end_s!r} s")
                if s.start_s > prev.end_s + _TIME_TOL_S:
                    _fail(f"{at}.start_s", s.start_s,
                          f"s leaves a gap after segment[{k - 1}], which ends at {prev.end_s!r} s "
                          "(segments must be contiguous)")
                if abs(s.flap_waypoints_rad[0] - prev.flap_waypoints_rad[-1]) > _ANGLE_TOL_RAD:
                    _fail(f"{at}.flap_waypoints_rad", s.flap_waypoints_rad,
                          f"must start where segment[{k - 1}] ends ({prev.flap_waypoints_rad[-1]!r} rad)")
            for x in s.flap_waypoints_rad:
                if not lk.travel_min_rad - _ANGLE_TOL_RAD <= x <= lk.travel_max_rad + _ANGLE_TOL_RAD:
                    _fail(f"{at}.flap_waypoints_rad", s.flap_waypoints_rad,
                          f"leaves the travel [{lk.travel_min_rad!r}, {lk.travel_max_rad!r}] rad (FlapLinkage)")
            if s.is_move and s.rate_rad_per_s > lk.rate_max_rad_per_s * (1.0 + 1e-12):
                _fail(f"{at}.rate_rad_per_s", s.rate_rad_per_s,
                      f"rad/s ({math.degrees(s.rate_rad_per_s):.4g} deg/s) must be <= "
                      f"{lk.rate_max_rad_per_s!r} rad/s ({math.degrees(lk.rate_max_rad_per_s):.4g} deg/s, "
                      "FlapLinkage.rate_max_rad_per_s)")
            if s.turbulence != "none" and min(s.airspeed_start_m_per_s, s.airspeed_end_m_per_s) <= 0.0:
                _fail(f"{at}.turbulence", s.turbulence, "needs an airspeed > 0 throughout the segment")
            if self.bench and (s.airspeed_start_m_per_s or s.airspeed_end_m_per_s or s.turbulence != "none"):
                _fail(f"{at}.airspeed_start_m_per_s", s.airspeed_start_m_per_s,
                      "must be 0, with turbulence 'none', on a bench profile")

    # --- time bases --------------------------------------------------------------------
    @property
    def start_s(self) -> float:
        return self.segments[0].start_s

    @property
    def end_s(self) -> float:
        return self.segments[-1].end_s

    @cached_property
    def _table(self) -> dict[str, np.ndarray]:
        """Segment fields as arrays, and the knots of the piecewise-linear flap command."""
        segs = self.segments
        tab = {name: np.array([getattr(s, name) for s in segs]) for name in (
            "start_s", "duration_s", "airspeed_start_m_per_s", "airspeed_end_m_per_s", "altitude_start_m",
            "altitude_end_m", "alpha_start_rad", "alpha_end_rad", "load_force_n", "brake", "on_ground")}
        knot_t, knot_d = [segs[0].start_s], [segs[0].flap_waypoints_rad[0]]
        for s in segs:
            for t0, t1, _a, b in s.legs():
                if t0 > knot_t[-1]:
                    knot_t.append(t0)
                    knot_d.append(knot_d[-1])
                knot_t.append(t1)
                knot_d.append(b)
        if self.end_s > knot_t[-1]:
            knot_t.append(self.end_s)
            knot_d.append(knot_d[-1])
        tab["knot_t"], tab["knot_d"] = np.array(knot_t), np.array(knot_d)
        tab["knot_rate"] = np.diff(tab["knot_d"]) / np.diff(tab["knot_t"])
        return tab

    def segment_index(self, t_s) -> np.ndarray:
        """Index of the segment holding each time (clamped to the first and last)."""
        idx = np.searchsorted(self._table["start_s"], np.asarray(t_s, dtype=float), side="right") - 1
        return np.clip(idx, 0, len(self.segments) - 1)

    def _linear(self, t_s, key: str) -> np.ndarray:
        """Per-segment linear ramp of the field pair ``key`` with '*' = start / end."""
        tab, t = self._table, np.asarray(t_s, dtype=float)
        i = self.segment_index(t)
        frac = np.clip((t - tab["start_s"][i]) / tab["duration_s"][i], 0.0, 1.0)
        start, end = tab[key.replace("*", "start")][i], tab[key.replace("*", "end")][i]
        return start + frac * (end - start)

    # --- commands and flight condition -------------------------------------------------
    def position_command_rad(self, t_s) -> np.ndarray:
        """Flap angle command: rate-limited ramps between holds (np.interp over the knots)."""
        tab = self._table
        return np.interp(np.asarray(t_s, dtype=float), tab["knot_t"], tab["knot_d"])

    def rate_command_rad_per_s(self, t_s) -> np.ndarray:
        """Slope of the command (0 outside the mission)."""
        tab, t = self._table, np.asarray(t_s, dtype=float)
        i = np.searchsorted(tab["knot_t"], t, side="right") - 1
        inside = (i >= 0) & (i < len(tab["knot_rate"]))
        return np.where(inside, tab["knot_rate"][np.clip(i, 0, len(tab["knot_rate"]) - 1)], 0.0)

    def airspeed_eas_m_per_s(self, t_s) -> np.ndarray:
        return self._linear(t_s, "airspeed_*_m_per_s")

    def altitude_m(self, t_s) -> np.ndarray:
        return self._linear(t_s, "altitude_*_m")

    def angle_of_attack_rad(self, t_s) -> np.ndarray:
        return self._linear(t_s, "alpha_*_rad")

    def true_airspeed_m_per_s(self, t_s) -> np.ndarray:
        """V_TAS = V_EAS / sqrt(rho/rho0) (ISA)."""
        return self.airspeed_eas_m_per_s(t_s) / np.sqrt(isa_density_ratio(self.altitude_m(t_s)))

    def dynamic_pressure_pa(self, t_s) -> np.ndarray:
        return dynamic_pressure_pa(self.airspeed_eas_m_per_s(t_s))

    def brake_engaged(self, t_s) -> np.ndarray:
        return self._table["brake"][self.segment_index(t_s)]

    def on_ground(self, t_s) -> np.ndarray:
        return self._table["on_ground"][self.segment_index(t_s)]

    def load_force_n(self, t_s) -> np.ndarray:
        return self._table["load_force_n"][self.segment_index(t_s)].astype(float)

    # --- loads ----------------------------------------------------------------------------
    def segment_gust(self, k: int) -> DrydenGust:
        """Gust model of segment k at its mean altitude and mean true airspeed."""
        s = self.segments[k]
        h = 0.5 * (s.altitude_start_m + s.altitude_end_m)
        v = 0.5 * (s.airspeed_start_m_per_s + s.airspeed_end_m_per_s) / math.sqrt(float(isa_density_ratio(h)))
        return DrydenGust(altitude_m=h, airspeed_m_per_s=v, turbulence=s.turbulence, w_form=self.gust_w_form)

    def gust_velocities_m_per_s(self, t_s, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(u_g, w_g) at the times. Each turbulent segment gets one record over its whole span
        (drawn from rng in segment order, so the gust at a time does not depend on which times
        are asked for), sampled at tau_min/50 and interpolated; gusts are far slower than the
        actuator (sheet section 5)."""
        t = np.asarray(t_s, dtype=float)
        u, w = np.zeros_like(t), np.zeros_like(t)
        idx = self.segment_index(t)
        for k, s in enumerate(self.segments):
            if s.turbulence == "none":
                continue
            gust = self.segment_gust(k)
            tau_u, tau_w = gust.time_constants_s
            dt = min(tau_u, tau_w / 2.0 if self.gust_w_form == "milspec" else tau_w) / 50.0
            rec = gust.sample(s.duration_s, dt, rng)
            mask = idx == k
            u[mask] = np.interp(t[mask] - s.start_s, rec.time_s, rec.u_m_per_s)
            w[mask] = np.interp(t[mask] - s.start_s, rec.time_s, rec.w_m_per_s)
        return u, w

    def hinge_moment_nm(self, t_s, rng: np.random.Generator | None = None) -> np.ndarray:
        """Hinge moment per actuator: air + panel weight (+ any ``load_force_n``). With ``rng``,
        gusts modulate the air part, H_aero = f q S c [C_h (1 + 2 u_g/V) + C_halpha w_g/V], V the
        true airspeed (sheet section 5). On a bench profile only -load_force_n r_arm."""
        t = np.asarray(t_s, dtype=float)
        delta = self.position_command_rad(t)
        bench_moment = -self.load_force_n(t) * self.linkage.crank_arm_m
        if self.bench:
            return bench_moment
        ae = self.aero
        q = self.dynamic_pressure_pa(t)
        c_h = ae.hinge_coefficient(delta, self.angle_of_attack_rad(t))
        if rng is not None:
            u, w = self.gust_velocities_m_per_s(t, rng)
            v = self.true_airspeed_m_per_s(t)
            v_safe = np.where(v > 0.0, v, 1.0)
            c_h = np.where(v > 0.0, c_h * (1.0 + 2.0 * u / v_safe) + ae.c_h_alpha_per_rad * w / v_safe, c_h)
        aero = ae.actuator_fraction * q * ae.flap_area_m2 * ae.flap_chord_m * c_h
        return aero + ae.weight_moment_nm(delta) + bench_moment

    def actuator_force_n(self, t_s, rng: np.random.Generator | None = None) -> np.ndarray:
        return self.linkage.actuator_force_n(self.hinge_moment_nm(t_s, rng))

    def carrier_torque_nm(self, t_s, rng: np.random.Generator | None = None) -> np.ndarray:
        return self.linkage.carrier_torque_nm(self.actuator_force_n(t_s, rng), self.rate_command_rad_per_s(t_s))

    # --- bookkeeping --------------------------------------------------------------------
    def moves(self) -> tuple[FlapMove, ...]:
        return tuple(FlapMove(k, s.name, t0, t1, a, b)
                     for k, s in enumerate(self.segments) for t0, t1, a, b in s.legs())

    def summary(self) -> MissionSummary:
        moves = self.moves()
        d = np.array([s.duration_s for s in self.segments])
        return MissionSummary(
            n_moves=len(moves),
            total_travel_rad=float(sum(m.travel_rad for m in moves)),
            time_moving_s=float(sum(m.end_s - m.start_s for m in moves)),
            duration_s=float(self.end_s - self.start_s),
            time_airborne_s=float(d[[not s.on_ground for s in self.segments]].sum()),
            time_brake_s=float(d[[s.brake for s in self.segments]].sum()),
        )


# --------------------------------------------------------------------------------------
# Cracked-tooth engagements and per-move loads (sheet sections 0 and 6)
# --------------------------------------------------------------------------------------


def engagements_per_flap_rad(linkage: FlapLinkage, ratio: float = 3.9, n_planets: int = 3) -> float:
    """N (theta_s - theta_c)/(2 pi) per rad of flap: N (i - 1) r_arm / lead (sheet: 91 per 15 deg)."""
    if not ratio > 1.0:
        _fail("ratio", ratio, "must be > 1 (sun input, carrier output)")
    if isinstance(n_planets, bool) or not isinstance(n_planets, int) or n_planets < 1:
        _fail("n_planets", n_planets, "must be a positive integer")
    return n_planets * (ratio - 1.0) / (2.0 * math.pi * linkage.flap_per_carrier_rad)


def cracked_tooth_engagements(profile: MissionProfile, ratio: float = 3.9, n_planets: int = 3) -> float:
    """Expected number of cracked-sun-tooth meshes in the profile: sum over the moves of
    N (theta_s - theta_c)/(2 pi) = N (i - 1) |Delta theta_c| / (2 pi). Holds add none."""
    per_rad = engagements_per_flap_rad(profile.linkage, ratio, n_planets)
    return per_rad * sum(m.travel_rad for m in profile.moves())


@dataclass(frozen=True)
class MoveLoad:
    """Load levels of one move (mean load, no gusts). Peak: the sample with the largest |F|."""

    move: FlapMove
    engagements: float
    force_start_n: float
    force_end_n: float
    force_peak_n: float
    carrier_torque_start_nm: float
    carrier_torque_end_nm: float
    carrier_torque_peak_nm: float


def _move_force_and_torque(profile: MissionProfile, move: FlapMove, t) -> tuple[np.ndarray, np.ndarray]:
    """F and T_c along a move; the direction comes from the move (not from the knot slope)."""
    f = profile.actuator_force_n(t)
    return f, profile.linkage.carrier_torque_nm(f, np.full_like(f, move.rate_rad_per_s))


def move_load_spectrum(profile: MissionProfile, ratio: float = 3.9, n_planets: int = 3,
                       samples_per_move: int = 201) -> tuple[MoveLoad, ...]:
    """Per move: cracked-tooth engagements and the actuator force / carrier torque at its
    start, end and peak: the load spectrum of one flight for a life model."""
    per_rad = engagements_per_flap_rad(profile.linkage, ratio, n_planets)
    out = []
    for m in profile.moves():
        t = np.linspace(m.start_s, m.end_s, samples_per_move)
        f, tc = _move_force_and_torque(profile, m, t)
        j = int(np.argmax(np.abs(f)))
        out.append(MoveLoad(m, per_rad * m.travel_rad, float(f[0]), float(f[-1]), float(f[j]),
                            float(tc[0]), float(tc[-1]), float(tc[j])))
    return tuple(out)


@dataclass(frozen=True)
class EngagementLoads:
    """One entry per cracked-tooth engagement, at the instant it happens."""

    time_s: np.ndarray
    flap_rad: np.ndarray
    flap_rate_rad_per_s: np.ndarray
    actuator_force_n: np.ndarray
    carrier_torque_nm: np.ndarray
    move_index: np.ndarray


def engagement_loads(profile: MissionProfile, ratio: float = 3.9, n_planets: int = 3, *,
                     phase: float = 0.5, rng: np.random.Generator | None = None) -> EngagementLoads:
    """Engagement-resolved load sequence. The relative sun-carrier angle accumulates over the
    moves; engagement k happens when it reaches (k + phase) engagement spacings, and takes
    the load at that instant (with gusts if ``rng`` is given)."""
    if not 0.0 <= phase < 1.0:
        _fail("engagement_loads.phase", phase, "must be in [0, 1)")
    per_rad = engagements_per_flap_rad(profile.linkage, ratio, n_planets)
    moves = profile.moves()
    t0 = np.array([m.start_s for m in moves] or [0.0])
    t1 = np.array([m.end_s for m in moves] or [1.0])
    rates = np.array([m.rate_rad_per_s for m in moves] or [0.0])
    counts = np.array([per_rad * m.travel_rad for m in moves] or [0.0])
    ends = np.cumsum(counts)  # cumulative engagements at the end of each move
    n = int(math.floor(ends[-1] - phase)) + 1 if ends[-1] >= phase else 0
    c = np.arange(n) + phase
    k = np.minimum(np.searchsorted(ends, c, side="right"), len(counts) - 1)
    t = t0[k] + (c - (ends[k] - counts[k])) / counts[k] * (t1[k] - t0[k])
    f = profile.actuator_force_n(t, rng)
    return EngagementLoads(t, profile.position_command_rad(t), rates[k], f,
                           profile.linkage.carrier_torque_nm(f, rates[k]), k)


# --------------------------------------------------------------------------------------
# dict / TOML loading
# --------------------------------------------------------------------------------------

# TOML suffix -> (SI suffix, factor); longest first so that "_deg_per_s" wins over "_deg".
_UNIT_SUFFIXES = (
    ("_deg_per_s", "_rad_per_s", _DEG),
    ("_per_deg", "_per_rad", 1.0 / _DEG),
    ("_deg", "_rad", _DEG),
    ("_min", "_s", 60.0),
    ("_ft", "_m", FOOT_M),
    ("_keas", "_m_per_s", KNOT_M_PER_S),
)
_SEGMENT_KEYS = ("name", "start_s", "duration_s", "flap_rad", "rate_rad_per_s", "airspeed_m_per_s",
                 "altitude_m", "alpha_rad", "turbulence", "brake", "on_ground", "load_force_n")
_RANGED_KEYS = {"airspeed_m_per_s": "airspeed", "altitude_m": "altitude", "alpha_rad": "alpha"}
_PROFILE_KEYS = ("name", "description", "bench", "gust_w_form", "linkage", "aero", "segment")


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _to_si(key: str, value: Any, where: str) -> tuple[str, Any]:
    """Map a unit-spelled key to its SI key and scale the number(s)."""
    for suffix, si_suffix, factor in _UNIT_SUFFIXES:
        if key.endswith(suffix):
            si_key = key[: -len(suffix)] + si_suffix
            if _is_number(value):
                return si_key, value * factor
            if isinstance(value, list) and value and all(_is_number(v) for v in value):
                return si_key, [v * factor for v in value]
            _fail(f"{where}: key {key!r}", value, "must be a number or a non-empty list of numbers")
    return key, value


def _si_table(data: Any, allowed: tuple[str, ...], where: str) -> tuple[dict[str, Any], dict[str, str]]:
    """SI-keyed copy of a table and the map SI key -> key as written; unknown keys are errors."""
    if not isinstance(data, Mapping):
        _fail(where, data, "must be a table")
    out, spelled = {}, {}
    for key, value in data.items():
        si_key, si_value = _to_si(key, value, where)
        if si_key not in allowed:
            raise ValueError(f"{where}: unknown key {key!r}; allowed: {list(allowed)} "
                             "(numbers may use the _deg, _deg_per_s, _per_deg, _min, _ft, _keas spellings)")
        if si_key in out:
            raise ValueError(f"{where}: key {key!r} repeats {spelled[si_key]!r} (same quantity given twice)")
        out[si_key], spelled[si_key] = si_value, key
    return out, spelled


def _name_key(err: ValueError, pattern: str, spelled: Mapping[str, str], where: str) -> ValueError:
    """Prefix an error with where it came from and the key as written in the file."""
    msg = str(err)
    m = re.match(pattern, msg)
    key = spelled.get(m.group(1)) if m else None
    return ValueError(f"{where}: key {key!r}: {msg}" if key else f"{where}: {msg}")


def _segment(data: Any, where: str) -> tuple[FlightSegment, dict[str, str]]:
    table, spelled = _si_table(data, _SEGMENT_KEYS, where)
    for key in ("name", "start_s", "duration_s", "flap_rad"):
        if key not in table:
            raise ValueError(f"{where}: missing key {key!r} (or its _min / _deg spelling)")
    kwargs: dict[str, Any] = {}
    field_keys: dict[str, str] = {}  # FlightSegment field -> key as written
    for key, value in table.items():
        if key == "flap_rad":
            waypoints = value if isinstance(value, list) else [value]
            if not waypoints or not all(_is_number(v) for v in waypoints):
                _fail(f"{where}: key {spelled[key]!r}", data[spelled[key]], "must be an angle or a list of angles")
            kwargs["flap_waypoints_rad"] = tuple(float(v) for v in waypoints)
            field_keys["flap_waypoints_rad"] = spelled[key]
        elif key in _RANGED_KEYS:
            pair = value if isinstance(value, list) else [value, value]
            if len(pair) != 2:
                _fail(f"{where}: key {spelled[key]!r}", data[spelled[key]], "must be a number or a [start, end] pair")
            stem, unit = _RANGED_KEYS[key], key[len(_RANGED_KEYS[key]):]
            for part, v in zip(("start", "end"), pair):
                kwargs[f"{stem}_{part}{unit}"] = v
                field_keys[f"{stem}_{part}{unit}"] = spelled[key]
        else:
            kwargs[key] = value
            field_keys[key] = spelled[key]
    try:
        seg = FlightSegment(**kwargs)
    except ValueError as err:
        raise _name_key(err, r"FlightSegment\.(\w+)", field_keys, where) from None
    except TypeError as err:  # e.g. a list where a number belongs
        raise ValueError(f"{where}: {err}") from None
    return seg, field_keys


def _params(cls, data: Any, where: str):
    allowed = tuple(f.name for f in dataclasses.fields(cls))
    table, spelled = _si_table(data, allowed, where)
    try:
        return cls(**table)
    except ValueError as err:
        raise _name_key(err, rf"{cls.__name__}\.(\w+)", spelled, where) from None


def from_dict(data: Mapping[str, Any], where: str = "mission") -> MissionProfile:
    """A profile from a dict shaped like the TOML files (``[[segment]]`` tables)."""
    table, _ = _si_table(data, _PROFILE_KEYS, where)
    for key in ("name", "segment"):
        if key not in table:
            raise ValueError(f"{where}: missing key {key!r}")
    raw = table.pop("segment")
    if not isinstance(raw, list) or not raw:
        _fail(f"{where}: key 'segment'", raw, "must be a non-empty array of tables ([[segment]])")
    segments, field_keys = [], []
    for k, item in enumerate(raw):
        name = item.get("name") if isinstance(item, Mapping) else None
        seg, keys = _segment(item, f"{where}: segment[{k}] ({name!r})")
        segments.append(seg)
        field_keys.append(keys)
    kwargs: dict[str, Any] = {"segments": tuple(segments)}
    for key in ("linkage", "aero"):
        if key in table:
            kwargs[key] = _params({"linkage": FlapLinkage, "aero": AeroLoad}[key], table.pop(key), f"{where}: [{key}]")
    kwargs.update(table)
    try:
        return MissionProfile(**kwargs)
    except ValueError as err:
        m = re.match(r"MissionProfile\.segments\[(\d+)\]\.(\w+)", str(err))
        if m:
            k = int(m.group(1))
            key = field_keys[k].get(m.group(2), m.group(2))
            raise ValueError(f"{where}: segment[{k}] ({segments[k].name!r}): key {key!r}: {err}") from None
        raise ValueError(f"{where}: {err}") from None


def load_mission(path: str | Path) -> MissionProfile:
    """A profile from a TOML file; every error names the file and the key."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: not valid TOML: {err}") from None
    return from_dict(data, where=str(path))


MISSIONS_DIR = Path(__file__).resolve().parent.parent / "datasets" / "missions"
MISSIONS = {name: MISSIONS_DIR / f"{name}.toml" for name in ("ema_flight", "bench_constant_speed", "bit_sweep")}


def mission(name: str) -> MissionProfile:
    """A shipped profile by name (``MISSIONS``)."""
    try:
        path = MISSIONS[name]
    except KeyError:
        raise ValueError(f"mission: value {name!r} must be one of {sorted(MISSIONS)}") from None
    return load_mission(path)
