"""Fatigue crack at the sun-tooth root: stress, growth laws, load sequence, life.

PHYSICS.md section 7 is the reference (thesis ch. 4.1.1.3-4.1.1.4, eq. 4.40-4.44), and
EMA-PARAMETERS.md section 8 gives the tooth-root stress and the crack window of the ``ema``
preset.

Units: SI in every argument and result (m, Pa, N), except the stress intensities. The NASGRO
and Paris constants are published in MPa sqrt(m) and m/cycle, so every stress intensity
(dK, K_max, K_c, dK_0, dK_th) is in MPa sqrt(m), and the names say so.

Contents:

- ``CrackGrowthMaterial``: NASGRO and Paris constants, with the ``thesis`` and ``ema`` sets.
- Geometry factor Y(a/W) of an edge crack in a section of width W (the root chord s_Fn).
- Newman closure f, NASGRO threshold dK_th and rate da/dN (Forman-Mettu form), Paris rate.
- ISO 6336-3 method B form and stress-correction factors, and the root stress.
- Load-sequence effects: Wheeler retardation with an underload reset, corrosion (eq. 4.44).
- Life: cycles between two depths, depth after a number of cycles, critical and threshold
  depths.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from simulator.geometry import involute
from simulator.validation import Validated, field_spec

__all__ = [
    "CrackGrowthMaterial",
    "edge_crack_factor",
    "edge_crack_factor_tada",
    "constant_factor",
    "stress_intensity_range",
    "closure_coefficients",
    "newman_closure",
    "nasgro_threshold",
    "nasgro_rate",
    "paris_rate",
    "is_unstable",
    "crack_growth_rate",
    "RootFormFactors",
    "iso6336_root_factors",
    "root_stress_pa",
    "WheelerRetardation",
    "plastic_zone_size_m",
    "wheeler_factor",
    "SequenceResult",
    "grow_sequence",
    "corrosion_rate",
    "GrowthResult",
    "critical_crack_depth_m",
    "threshold_crack_depth_m",
    "cycles_to_grow",
    "grow_crack",
]

GeometryFactor = Callable[[np.ndarray], np.ndarray]
LAWS = ("nasgro", "paris")
_SCAN_POINTS = 2049  # grid used to bracket the first threshold / K_c crossing


def _fail(name: str, value, rule: str):
    raise ValueError(f"{name}: value {value!r} {rule}")


def _check_law(law: str) -> None:
    if law not in LAWS:
        _fail("law", law, f"must be one of {LAWS}")


def _check_r_ratio(r_ratio) -> np.ndarray:
    r = np.asarray(r_ratio, dtype=float)
    if np.any(~(r < 1.0)):
        _fail("r_ratio", r_ratio, "must be < 1 (R = S_min / S_max)")
    return r


def _check_non_negative(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if np.any(~(x >= 0.0)):
        _fail(name, x, "must be >= 0")
    return x


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _check_positive(name: str, x) -> float:
    if not (_is_number(x) and math.isfinite(x) and x > 0.0):
        _fail(name, x, "must be a finite number > 0")
    return float(x)


# --------------------------------------------------------------------------------------
# Material
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CrackGrowthMaterial(Validated):
    """NASGRO (eq. 4.40-4.43) and Paris constants; K in MPa sqrt(m), rates in m/cycle."""

    nasgro_c: float = field(default=1.701e-10, metadata=field_spec(
        0.0, 1e-3, "m/cycle", "NASGRO C", lo_open=True))
    nasgro_n: float = field(default=3.35, metadata=field_spec(0.0, 10.0, "-", "NASGRO n", lo_open=True))
    nasgro_p: float = field(default=0.5, metadata=field_spec(0.0, 5.0, "-", "NASGRO threshold exponent p"))
    nasgro_q: float = field(default=1.0, metadata=field_spec(0.0, 5.0, "-", "NASGRO instability exponent q"))
    delta_k0_mpa_sqrt_m: float = field(default=2.86, metadata=field_spec(
        0.0, 100.0, "MPa sqrt(m)", "threshold range dK_0 at R = 0"))
    constraint_alpha: float = field(default=1.5, metadata=field_spec(
        1.0, 3.0, "-", "plane-stress/strain constraint factor alpha (1 stress, 3 strain)"))
    k_c_mpa_sqrt_m: float = field(default=74.72, metadata=field_spec(
        0.0, None, "MPa sqrt(m)", "fracture toughness K_c", lo_open=True))
    c_th: float = field(default=1.5, metadata=field_spec(0.0, 5.0, "-", "threshold coefficient C_th"))
    smax_over_sigma0: float = field(default=0.9, metadata=field_spec(
        0.0, 1.0, "-", "maximum stress over flow stress S_max/sigma_0"))
    intrinsic_crack_m: float = field(default=1e-3, metadata=field_spec(
        0.0, 0.01, "m", "intrinsic crack length a_0 of the short-crack threshold"))
    initial_crack_m: float = field(default=1e-3, metadata=field_spec(
        0.0, 0.1, "m", "initial crack depth", lo_open=True))
    paris_c: float = field(default=1.701e-10, metadata=field_spec(
        0.0, 1e-3, "m/cycle", "Paris C", lo_open=True))
    paris_n: float = field(default=3.35, metadata=field_spec(0.0, 10.0, "-", "Paris n", lo_open=True))

    def check_rules(self) -> None:
        if not self.delta_k0_mpa_sqrt_m < self.k_c_mpa_sqrt_m:
            raise ValueError(
                f"CrackGrowthMaterial.delta_k0_mpa_sqrt_m: value {self.delta_k0_mpa_sqrt_m!r} "
                f"MPa sqrt(m) must be below k_c_mpa_sqrt_m {self.k_c_mpa_sqrt_m!r}"
            )

    @classmethod
    def thesis(cls) -> "CrackGrowthMaterial":
        """The thesis script's constants (PHYSICS.md section 7): a_0 = 1 mm, initial crack 1 mm."""
        return cls()

    @classmethod
    def ema(cls) -> "CrackGrowthMaterial":
        """Thesis material with NASGRO's standard a_0 = 0.0381 mm and a 0.3 mm initial flaw.

        EMA-PARAMETERS.md section 8: the m 0.8 mm sun has a 1.556 mm root chord, so the
        thesis's 1 -> 8 mm scale does not fit. With a_0 = 0.0381 mm (0.0015 in) the short-crack
        threshold is active: at the rated 79 MPa (R = 0, Y = 1.12) growth starts at 0.30 mm,
        at the 112 MPa current limit at 0.13 mm, at 72 MPa only beyond 0.36 mm. A 0.3 mm
        manufacturing flaw therefore sits at the rated-load threshold: it grows under rated,
        gust and limit loads, not under the lighter bulk of a mission. The thesis's
        a_0 = 1 mm would let any depth grow at any of those loads. With the section's own
        Y(a/W) (about 1.3 at 0.3 mm) the threshold depths are lower (0.23 mm at 79 MPa).
        """
        return cls(intrinsic_crack_m=0.0381e-3, initial_crack_m=0.3e-3)


# --------------------------------------------------------------------------------------
# Geometry factor and stress intensity
# --------------------------------------------------------------------------------------


def _a_over_w(a_m, section_width_m, upper: float = 1.0) -> np.ndarray:
    x = np.asarray(a_m, dtype=float) / section_width_m
    if np.any(~((x >= 0.0) & (x < upper))):
        _fail("a_over_w", x, f"must satisfy 0 <= a/W < {upper} (crack inside the section)")
    return x


def edge_crack_factor(a_over_w) -> np.ndarray:
    """Y = 1.12 - 0.23 x + 10.56 x^2 - 21.74 x^3, x = a/W (PHYSICS.md section 7).

    This is the thesis's cubic: the Gross-Srawley-Brown (NASA TN D-2395) single-edge-crack
    polynomial without its + 30.39 x^4 term. It is close to it only for x < 0.15, has its
    maximum at x = 0.31 and reaches zero at x = 0.61; use ``edge_crack_factor_tada`` for
    deep cracks.
    """
    x = _a_over_w(a_over_w, 1.0)
    return 1.12 - 0.23 * x + 10.56 * x**2 - 21.74 * x**3


def edge_crack_factor_tada(a_over_w) -> np.ndarray:
    """Single edge crack in tension, Tada-Paris-Irwin handbook closed form (0.5 % for any a/W).

    Y = sqrt(2/(pi x) tan(pi x/2)) [0.752 + 2.02 x + 0.37 (1 - sin(pi x/2))^3] / cos(pi x/2).
    """
    x = _a_over_w(a_over_w, 1.0)
    h = 0.5 * np.pi * x
    tan_over_h = np.divide(np.tan(h), h, out=np.ones_like(h), where=h > 0.0)  # -> 1 as a/W -> 0
    return np.sqrt(tan_over_h) * (0.752 + 2.02 * x + 0.37 * (1.0 - np.sin(h)) ** 3) / np.cos(h)


def constant_factor(y: float = 1.12) -> GeometryFactor:
    """Y independent of a/W (the wide-plate limit EMA-PARAMETERS.md section 8 uses, Y = 1.12)."""
    return lambda a_over_w: np.full_like(_a_over_w(a_over_w, 1.0), y)


def stress_intensity_range(delta_sigma_pa, a_m, section_width_m,
                           geometry: GeometryFactor = edge_crack_factor):
    """dK = Y(a/W) dS sqrt(pi a) in MPa sqrt(m), for dS in Pa and a, W in m (PHYSICS.md section 7)."""
    a = _check_non_negative("a_m", a_m)
    ds = _check_non_negative("delta_sigma_pa", delta_sigma_pa)
    y = geometry(_a_over_w(a, _check_positive("section_width_m", section_width_m)))
    return y * ds * 1e-6 * np.sqrt(np.pi * a)


# --------------------------------------------------------------------------------------
# Closure, threshold and growth rates
# --------------------------------------------------------------------------------------


def closure_coefficients(smax_over_sigma0: float, alpha: float) -> tuple[float, float, float, float]:
    """Newman's A0..A3 (thesis eq. 4.42, published form of PHYSICS.md section 7).

    A0 = (0.825 - 0.34 alpha + 0.05 alpha^2) cos(pi S_max/(2 sigma_0))^(1/alpha),
    A1 = (0.415 - 0.071 alpha) S_max/sigma_0, A3 = 2 A0 + A1 - 1, A2 = 1 - A0 - A1 - A3.
    """
    a0 = ((0.825 - 0.34 * alpha + 0.05 * alpha**2)
          * math.cos(0.5 * math.pi * smax_over_sigma0) ** (1.0 / alpha))
    a1 = (0.415 - 0.071 * alpha) * smax_over_sigma0
    a3 = 2.0 * a0 + a1 - 1.0
    a2 = 1.0 - a0 - a1 - a3
    return a0, a1, a2, a3


def newman_closure(r_ratio, smax_over_sigma0: float, alpha: float) -> np.ndarray:
    """Crack-opening function f (thesis eq. 4.41, PHYSICS.md section 7).

    f = max(R, A0 + A1 R + A2 R^2 + A3 R^3) for R >= 0; A0 + A1 R for -2 <= R < 0;
    A0 - 2 A1 for R < -2.
    """
    r = _check_r_ratio(r_ratio)
    a0, a1, a2, a3 = closure_coefficients(smax_over_sigma0, alpha)
    positive = np.maximum(r, a0 + a1 * r + a2 * r**2 + a3 * r**3)
    return np.select([r >= 0.0, r >= -2.0], [positive, a0 + a1 * r], a0 - 2.0 * a1)


def nasgro_threshold(a_m, r_ratio, material: CrackGrowthMaterial) -> np.ndarray:
    """dK_th = dK_0 sqrt(a/(a + a_0)) / [(1 - f)/((1 - A0)(1 - R))]^(1 + C_th R), MPa sqrt(m).

    Thesis eq. 4.43 as published (PHYSICS.md section 7); one C_th for all R.
    """
    a = _check_non_negative("a_m", a_m)
    r = _check_r_ratio(r_ratio)
    m = material
    f = newman_closure(r, m.smax_over_sigma0, m.constraint_alpha)
    a0 = closure_coefficients(m.smax_over_sigma0, m.constraint_alpha)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        short_crack = np.where(a > 0.0, np.sqrt(a / (a + m.intrinsic_crack_m)), 0.0)
    return m.delta_k0_mpa_sqrt_m * short_crack / ((1.0 - f) / ((1.0 - a0) * (1.0 - r))) ** (1.0 + m.c_th * r)


def is_unstable(delta_k_mpa_sqrt_m, r_ratio, k_c_mpa_sqrt_m: float) -> np.ndarray:
    """K_max = dK/(1 - R) >= K_c: unstable fracture (PHYSICS.md section 7)."""
    dk = _check_non_negative("delta_k_mpa_sqrt_m", delta_k_mpa_sqrt_m)
    return dk / (1.0 - _check_r_ratio(r_ratio)) >= k_c_mpa_sqrt_m


def nasgro_rate(delta_k_mpa_sqrt_m, r_ratio, closure_f, delta_k_th_mpa_sqrt_m, material: CrackGrowthMaterial):
    """NASGRO da/dN [m/cycle], thesis eq. 4.40 (Forman-Mettu form, PHYSICS.md section 7).

    da/dN = C [((1 - f)/(1 - R)) dK]^n (1 - dK_th/dK)^p / (1 - K_max/K_c)^q, K_max = dK/(1 - R).
    Exactly 0 for dK <= dK_th; inf for K_max >= K_c (see ``is_unstable``).
    """
    dk = _check_non_negative("delta_k_mpa_sqrt_m", delta_k_mpa_sqrt_m)
    r = _check_r_ratio(r_ratio)
    f = np.asarray(closure_f, dtype=float)
    dk_th = _check_non_negative("delta_k_th_mpa_sqrt_m", delta_k_th_mpa_sqrt_m)
    m = material
    unstable = is_unstable(dk, r, m.k_c_mpa_sqrt_m)
    grows = (dk > dk_th) & ~unstable
    dk_g = np.where(grows, dk, 1.0)  # placeholders keep the masked branches finite
    th_g = np.where(grows, dk_th, 0.0)
    rate = (m.nasgro_c * ((1.0 - f) / (1.0 - r) * dk_g) ** m.nasgro_n
            * (1.0 - th_g / dk_g) ** m.nasgro_p
            / (1.0 - dk_g / (1.0 - r) / m.k_c_mpa_sqrt_m) ** m.nasgro_q)
    return np.where(unstable, np.inf, np.where(grows, rate, 0.0))


def paris_rate(delta_k_mpa_sqrt_m, c: float, n: float) -> np.ndarray:
    """Paris da/dN = C dK^n [m/cycle] (PHYSICS.md section 7; thesis Fig. 4.19-4.20)."""
    return c * _check_non_negative("delta_k_mpa_sqrt_m", delta_k_mpa_sqrt_m) ** n


def crack_growth_rate(a_m, delta_sigma_pa, r_ratio, material: CrackGrowthMaterial, section_width_m: float,
                      law: str = "nasgro", geometry: GeometryFactor = edge_crack_factor) -> np.ndarray:
    """da/dN [m/cycle] at depth ``a_m`` for stress range ``delta_sigma_pa`` and ratio R.

    ``law="nasgro"``: eq. 4.40 with the material's closure and threshold; ``"paris"``:
    C dK^n with the material's Paris constants (no threshold, no K_c term).
    """
    _check_law(law)
    dk = stress_intensity_range(delta_sigma_pa, a_m, section_width_m, geometry)
    if law == "paris":
        return paris_rate(dk, material.paris_c, material.paris_n)
    f = newman_closure(r_ratio, material.smax_over_sigma0, material.constraint_alpha)
    return nasgro_rate(dk, r_ratio, f, nasgro_threshold(a_m, r_ratio, material), material)


# --------------------------------------------------------------------------------------
# Tooth-root stress: ISO 6336-3 method B
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RootFormFactors:
    """ISO 6336-3 method B results for load at the outer point of single-pair contact."""

    s_fn_m: float  # root chord at the 30 deg tangents: the section width W of the edge crack
    rho_f_m: float  # fillet radius at the critical section
    h_fe_m: float  # bending moment arm
    y_f: float  # form factor
    y_s: float  # stress correction factor
    theta_rad: float  # solution of the theta equation


def iso6336_root_factors(teeth: int, module_m: float, pressure_angle_deg: float,
                         dedendum_coefficient: float, rack_tip_radius_coefficient: float,
                         contact_ratio: float, tip_radius_m: float,
                         profile_shift: float = 0.0) -> RootFormFactors:
    """Y_F and Y_S of an external spur gear cut by a basic rack (EMA-PARAMETERS.md section 8).

    E = pi m/4 - h_fP tan a - (1 - sin a) rho_fP/cos a, G = rho_fP/m - h_fP/m + x,
    H = 2/z (pi/2 - E/m) - pi/3, theta = 2G/z tan(theta) - H (solved with brentq),
    s_Fn/m = z sin(pi/3 - theta) + sqrt(3)(G/cos theta - rho_fP/m),
    rho_F/m = rho_fP/m + 2G^2/(cos theta (z cos^2 theta - 2G)),
    d_en = 2 sqrt[(sqrt(r_a^2 - r_b^2) - p_b (eps_a - 1))^2 + r_b^2],
    gamma_e = (pi/2 + 2 x tan a)/z + inv a - inv a_en, a_Fen = a_en - gamma_e,
    h_Fe/m = [(cos g_e - sin g_e tan a_Fen) d_en/m - z cos(pi/3 - theta) - G/cos theta + rho_fP/m]/2,
    Y_F = 6 (h_Fe/m) cos a_Fen / ((s_Fn/m)^2 cos a),
    Y_S = (1.2 + 0.13 L) q_s^(1/(1.21 + 2.3/L)), L = s_Fn/h_Fe, q_s = s_Fn/(2 rho_F).
    """
    if isinstance(teeth, bool) or not isinstance(teeth, int) or teeth < 5:
        _fail("teeth", teeth, "must be an integer >= 5")
    m = _check_positive("module_m", module_m)
    alpha = math.radians(_check_positive("pressure_angle_deg", pressure_angle_deg))
    h_fp = _check_positive("dedendum_coefficient", dedendum_coefficient) * m
    if not rack_tip_radius_coefficient >= 0.0:
        _fail("rack_tip_radius_coefficient", rack_tip_radius_coefficient, "must be >= 0")
    rho_fp = rack_tip_radius_coefficient * m
    if not contact_ratio >= 1.0:
        _fail("contact_ratio", contact_ratio, "must be >= 1 (single-pair contact exists)")
    z = teeth
    r_b = 0.5 * m * z * math.cos(alpha)
    if not tip_radius_m > r_b:
        _fail("tip_radius_m", tip_radius_m, f"must exceed the base radius {r_b!r} m")

    e = math.pi / 4 * m - h_fp * math.tan(alpha) - (1 - math.sin(alpha)) * rho_fp / math.cos(alpha)
    g = rho_fp / m - h_fp / m + profile_shift
    h = 2.0 / z * (math.pi / 2 - e / m) - math.pi / 3
    def theta_eq(t):
        return t - 2 * g / z * math.tan(t) + h

    lo, hi = 1e-9, math.pi / 2 - 1e-9
    if theta_eq(lo) * theta_eq(hi) > 0.0:
        _fail("rack_tip_radius_coefficient", rack_tip_radius_coefficient,
              "gives no root of the ISO 6336-3 theta equation in (0, pi/2)")
    theta = brentq(theta_eq, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)

    s_fn = m * (z * math.sin(math.pi / 3 - theta) + math.sqrt(3) * (g / math.cos(theta) - rho_fp / m))
    rho_f = rho_fp + m * 2 * g**2 / (math.cos(theta) * (z * math.cos(theta) ** 2 - 2 * g))

    p_b = math.pi * m * math.cos(alpha)
    d_en = 2 * math.hypot(math.sqrt(tip_radius_m**2 - r_b**2) - p_b * (contact_ratio - 1), r_b)
    alpha_en = math.acos(2 * r_b / d_en)
    gamma_e = (math.pi / 2 + 2 * profile_shift * math.tan(alpha)) / z + involute(alpha) - involute(alpha_en)
    alpha_fen = alpha_en - gamma_e
    h_fe = 0.5 * m * ((math.cos(gamma_e) - math.sin(gamma_e) * math.tan(alpha_fen)) * d_en / m
                      - z * math.cos(math.pi / 3 - theta) - g / math.cos(theta) + rho_fp / m)

    y_f = 6 * (h_fe / m) * math.cos(alpha_fen) / ((s_fn / m) ** 2 * math.cos(alpha))
    big_l = s_fn / h_fe
    q_s = s_fn / (2 * rho_f)
    y_s = (1.2 + 0.13 * big_l) * q_s ** (1.0 / (1.21 + 2.3 / big_l))
    return RootFormFactors(s_fn, rho_f, h_fe, y_f, y_s, theta)


def root_stress_pa(tooth_force_n, face_width_m: float, module_m: float, y_f: float, y_s: float):
    """Tooth-root bending stress sigma_F = F/(b m) Y_F Y_S [Pa] (ISO 6336-3, PHYSICS.md section 7)."""
    force = _check_non_negative("tooth_force_n", tooth_force_n)
    b = _check_positive("face_width_m", face_width_m)
    return force / (b * _check_positive("module_m", module_m)) * y_f * y_s


# --------------------------------------------------------------------------------------
# Load-sequence effects
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WheelerRetardation(Validated):
    """Wheeler (1972) overload retardation, with an underload reset (ours).

    Wheeler, O.E., "Spectrum loading and crack growth", J. Basic Eng. 94 (1972) 181-186:
    da/dN = phi (da/dN)_CA, phi = [r_y/(a_OL + r_OL - a)]^m while a + r_y < a_OL + r_OL, else 1,
    with Irwin's plastic zone r = beta (K_max/sigma_y)^2, beta = 1/(2 pi) plane stress,
    1/(6 pi) plane strain. Underloads: Wheeler has no acceleration; here a cycle with
    R <= ``underload_r_ratio`` (a flank reversal) erases the overload zone, so growth returns
    to the constant-amplitude rate at once (the simple rule; it never accelerates beyond it).
    """

    yield_strength_pa: float = field(default=1000e6, metadata=field_spec(
        1e6, 1e10, "Pa", "yield strength sigma_y (estimate: carburized-steel core)", lo_open=True))
    shaping_exponent: float = field(default=1.5, metadata=field_spec(
        0.0, 10.0, "-", "Wheeler shaping exponent m (estimate)", lo_open=True))
    plastic_zone_factor: float = field(default=1.0 / (2.0 * math.pi), metadata=field_spec(
        0.0, 1.0, "-", "beta in r = beta (K_max/sigma_y)^2: 1/(2 pi) plane stress, 1/(6 pi) plane strain",
        lo_open=True))
    underload_r_ratio: float = field(default=-0.5, metadata=field_spec(
        None, 0.0, "-", "cycles with R at or below this reset the overload zone"))


def plastic_zone_size_m(k_max_mpa_sqrt_m, yield_strength_pa: float, plastic_zone_factor: float):
    """Irwin plastic-zone radius r = beta (K_max/sigma_y)^2 [m] (K in MPa sqrt(m), sigma_y in Pa)."""
    k = _check_non_negative("k_max_mpa_sqrt_m", k_max_mpa_sqrt_m)
    return plastic_zone_factor * (k * 1e6 / yield_strength_pa) ** 2


def wheeler_factor(a_m, plastic_zone_m, zone_end_m, shaping_exponent: float):
    """phi = [r_y/(zone_end - a)]^m if a + r_y < zone_end, else 1 (Wheeler 1972)."""
    a, r_y, end = (np.asarray(v, dtype=float) for v in (a_m, plastic_zone_m, zone_end_m))
    inside = a + r_y < end
    return np.where(inside, (r_y / np.where(inside, end - a, 1.0)) ** shaping_exponent, 1.0)


@dataclass(frozen=True)
class SequenceResult:
    """Cycle-by-cycle history: ``a_m[i]`` before cycle i (one more entry than cycles run)."""

    a_m: np.ndarray
    retardation: np.ndarray  # Wheeler phi of each cycle run
    reason: str  # "cycles" (sequence done) or "unstable" (K_max >= K_c in the last cycle)


def grow_sequence(a0_m: float, delta_sigma_pa, r_ratio, material: CrackGrowthMaterial,
                  section_width_m: float, retardation: WheelerRetardation | None = None,
                  law: str = "nasgro", geometry: GeometryFactor = edge_crack_factor) -> SequenceResult:
    """Grow a crack cycle by cycle through a load sequence (arrays of dS [Pa] and R).

    a_{i+1} = a_i + phi_i da/dN(a_i, dS_i, R_i); phi from ``retardation`` (Wheeler), 1 if None.
    Stops at the first cycle with K_max >= K_c.
    """
    _check_law(law)
    ds = np.atleast_1d(_check_non_negative("delta_sigma_pa", delta_sigma_pa))
    r = np.broadcast_to(_check_r_ratio(r_ratio), ds.shape)
    a = [_check_positive("a0_m", a0_m)]
    phis = []
    zone_end = 0.0
    for ds_i, r_i in zip(ds, r):
        dk = stress_intensity_range(ds_i, a[-1], section_width_m, geometry)
        if is_unstable(dk, r_i, material.k_c_mpa_sqrt_m):
            return SequenceResult(np.array(a), np.array(phis), "unstable")
        phi = 1.0
        if retardation is not None:
            if r_i <= retardation.underload_r_ratio:
                zone_end = a[-1]
            r_y = plastic_zone_size_m(dk / (1.0 - r_i), retardation.yield_strength_pa,
                                      retardation.plastic_zone_factor)
            phi = float(wheeler_factor(a[-1], r_y, zone_end, retardation.shaping_exponent))
            zone_end = max(zone_end, a[-1] + float(r_y))
        phis.append(phi)
        rate = crack_growth_rate(a[-1], ds_i, r_i, material, section_width_m, law, geometry)
        a.append(a[-1] + phi * float(rate))
    return SequenceResult(np.array(a), np.array(phis), "cycles")


def corrosion_rate(inert_rate_m_per_cycle, eac_rate_m_per_s, load_frequency_hz, phi: float = 1.0):
    """Corrosion fatigue, thesis eq. 4.44: da/dN = Phi (da/dN)_inert + (1/f) (da/dt)_EAC [m/cycle].

    The thesis writes the time-dependent term as (da/dN)_EAC; with the 1/f factor it is the
    environment-assisted growth per unit time, so it is taken in m/s here.
    """
    inert = _check_non_negative("inert_rate_m_per_cycle", inert_rate_m_per_cycle)
    eac = _check_non_negative("eac_rate_m_per_s", eac_rate_m_per_s)
    f = np.asarray(load_frequency_hz, dtype=float)
    if np.any(~(f > 0.0)):
        _fail("load_frequency_hz", load_frequency_hz, "must be > 0")
    if not phi >= 0.0:
        _fail("phi", phi, "must be >= 0")
    return phi * inert + eac / f


# --------------------------------------------------------------------------------------
# Life: critical and threshold depths, cycles between depths, depth after cycles
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GrowthResult:
    """Outcome of a constant-amplitude life integration.

    reason: "end_depth" (reached the requested depth), "cycles" (ran all cycles),
    "unstable" (K_max reached K_c at ``a_final_m``), "arrested" (dK fell to dK_th at
    ``a_final_m``: the crack stops there, and ``cycles_to_grow`` reports inf).
    """

    cycles: float
    a_final_m: float
    reason: str


def _first_root(g: Callable[[np.ndarray], np.ndarray], a_grid: np.ndarray) -> float | None:
    """Smallest a on the grid where g changes to >= 0 (refined with brentq); None if never."""
    values = g(a_grid)
    hits = np.flatnonzero(values >= 0.0)
    if hits.size == 0:
        return None
    i = hits[0]
    if i == 0:
        return float(a_grid[0])
    return brentq(lambda a: float(g(np.array(a))), a_grid[i - 1], a_grid[i], xtol=1e-15, rtol=1e-13)


def _instability_margin(delta_sigma_pa, r_ratio, material, section_width_m, geometry):
    """K_max(a) - K_c in MPa sqrt(m)."""
    return lambda a: (stress_intensity_range(delta_sigma_pa, a, section_width_m, geometry) / (1.0 - r_ratio)
                      - material.k_c_mpa_sqrt_m)


def _arrest_margin(delta_sigma_pa, r_ratio, material, section_width_m, law, geometry):
    """dK_th(a) - dK(a): >= 0 where the crack does not grow (Paris: dK_th = 0)."""
    def margin(a):
        dk = stress_intensity_range(delta_sigma_pa, a, section_width_m, geometry)
        return (nasgro_threshold(a, r_ratio, material) if law == "nasgro" else 0.0) - dk
    return margin


def critical_crack_depth_m(delta_sigma_pa: float, r_ratio: float, material: CrackGrowthMaterial,
                           section_width_m: float, geometry: GeometryFactor = edge_crack_factor) -> float:
    """Smallest depth with K_max = Y dS sqrt(pi a)/(1 - R) = K_c (brentq on a bracketing grid).

    inf if K_max stays below K_c across the section (then the tooth fails by a geometric
    criterion, e.g. EMA-PARAMETERS.md's 65-70 % of the root chord, not by K_c).
    """
    w = _check_positive("section_width_m", section_width_m)
    _check_r_ratio(r_ratio)
    grid = w * np.linspace(0.0, 1.0, 2 * _SCAN_POINTS)[1:-1]
    root = _first_root(_instability_margin(delta_sigma_pa, r_ratio, material, w, geometry), grid)
    return math.inf if root is None else root


def threshold_crack_depth_m(delta_sigma_pa: float, r_ratio: float, material: CrackGrowthMaterial,
                            section_width_m: float, geometry: GeometryFactor = edge_crack_factor) -> float:
    """Smallest depth where dK >= dK_th (NASGRO eq. 4.43); 0 if every depth grows, inf if none."""
    w = _check_positive("section_width_m", section_width_m)
    _check_r_ratio(r_ratio)
    arrest = _arrest_margin(delta_sigma_pa, r_ratio, material, w, "nasgro", geometry)
    grid = w * np.geomspace(1e-9, 1.0 - 1e-9, 2 * _SCAN_POINTS)
    if arrest(grid[:1])[0] < 0.0:
        return 0.0
    root = _first_root(lambda a: -arrest(a), grid)
    return math.inf if root is None else root


def _stop_depth(a_start, a_end, delta_sigma_pa, r_ratio, material, w, law, geometry) -> tuple[float, str]:
    """First of: arrest (dK <= dK_th), instability (K_max >= K_c), or ``a_end``."""
    grid = np.linspace(a_start, a_end, _SCAN_POINTS)
    candidates = [(a_end, "end_depth")]
    for name, g in (("unstable", _instability_margin(delta_sigma_pa, r_ratio, material, w, geometry)),
                    ("arrested", _arrest_margin(delta_sigma_pa, r_ratio, material, w, law, geometry))):
        root = _first_root(g, grid)
        if root is not None:
            candidates.append((root, name))
    return min(candidates, key=lambda c: c[0])


def _check_life_inputs(a_start_m, delta_sigma_pa, r_ratio, section_width_m, law):
    _check_law(law)
    _check_positive("a_start_m", a_start_m)
    _check_non_negative("delta_sigma_pa", delta_sigma_pa)
    _check_r_ratio(r_ratio)
    return _check_positive("section_width_m", section_width_m)


def _rate_of_depth(delta_sigma_pa, r_ratio, material, section_width_m, law, geometry):
    """da/dN as a function of depth alone, for one constant-amplitude block."""
    return lambda a: crack_growth_rate(a, delta_sigma_pa, r_ratio, material, section_width_m, law, geometry)


def _integrate_cycles(a_start, a_stop, rate, cycles_limit=None):
    """N(a) = integral of dN/da, integrated over ln a with RK45 (rtol 1e-10).

    Integrating N(a) instead of a(N) keeps the right-hand side finite at K_c (dN/da -> 0);
    an optional terminal event stops at N = ``cycles_limit``. Returns (N, a, event fired).
    """
    def dn_dlna(t, y):
        a = math.exp(t)
        return [a / float(rate(a))]

    def cycles_reached(t, y):
        return y[0] - cycles_limit

    cycles_reached.terminal = True
    events = None if cycles_limit is None else cycles_reached
    sol = solve_ivp(dn_dlna, (math.log(a_start), math.log(a_stop)), [0.0], method="RK45",
                    rtol=1e-10, atol=1e-9, events=events)
    if not sol.success:
        raise RuntimeError(f"crack life integration failed: {sol.message}")
    if events is not None and sol.t_events[0].size:
        return float(cycles_limit), math.exp(sol.t_events[0][0]), True
    return float(sol.y[0, -1]), math.exp(sol.t[-1]), False


def cycles_to_grow(a_start_m: float, a_end_m: float, delta_sigma_pa: float, r_ratio: float,
                   material: CrackGrowthMaterial, section_width_m: float, law: str = "nasgro",
                   geometry: GeometryFactor = edge_crack_factor) -> GrowthResult:
    """Cycles for a crack to grow from ``a_start_m`` to ``a_end_m`` at constant amplitude.

    N = integral da/(da/dN) (PHYSICS.md section 7), stopping early at K_max >= K_c
    ("unstable", the cycles to that depth) or where dK falls to dK_th ("arrested", inf).
    """
    w = _check_life_inputs(a_start_m, delta_sigma_pa, r_ratio, section_width_m, law)
    if not a_end_m > a_start_m:
        _fail("a_end_m", a_end_m, f"must exceed a_start_m {a_start_m!r}")
    _a_over_w(a_end_m, w)
    a_stop, reason = _stop_depth(a_start_m, a_end_m, delta_sigma_pa, r_ratio, material, w, law, geometry)
    if reason == "arrested":
        return GrowthResult(math.inf, a_stop, reason)
    if a_stop == a_start_m:
        return GrowthResult(0.0, a_stop, reason)
    rate = _rate_of_depth(delta_sigma_pa, r_ratio, material, w, law, geometry)
    cycles, _, _ = _integrate_cycles(a_start_m, a_stop, rate)
    return GrowthResult(cycles, a_stop, reason)


def grow_crack(a0_m: float, cycles: float, delta_sigma_pa: float, r_ratio: float,
               material: CrackGrowthMaterial, section_width_m: float, law: str = "nasgro",
               geometry: GeometryFactor = edge_crack_factor,
               failure_depth_m: float | None = None) -> GrowthResult:
    """Depth after ``cycles`` constant-amplitude cycles from ``a0_m``.

    Adaptive RK45 (rtol 1e-10) on N(a) with a terminal event at N = ``cycles``; it stops
    earlier at K_max >= K_c ("unstable"), at the threshold ("arrested") or at
    ``failure_depth_m`` (default: the section width; "end_depth").
    """
    w = _check_life_inputs(a0_m, delta_sigma_pa, r_ratio, section_width_m, law)
    if not (_is_number(cycles) and cycles >= 0.0):
        _fail("cycles", cycles, "must be a number >= 0")
    a_limit = w * (1.0 - 1e-9) if failure_depth_m is None else failure_depth_m
    if not a0_m < a_limit:
        _fail("failure_depth_m", a_limit, f"must exceed a0_m {a0_m!r}")
    _a_over_w(a_limit, w)
    a_stop, reason = _stop_depth(a0_m, a_limit, delta_sigma_pa, r_ratio, material, w, law, geometry)
    if a_stop == a0_m:
        return GrowthResult(0.0, a0_m, reason)
    if cycles == 0.0:
        return GrowthResult(0.0, a0_m, "cycles")
    rate = _rate_of_depth(delta_sigma_pa, r_ratio, material, w, law, geometry)
    # Stop just short of an arrest depth: dN/da is infinite exactly there.
    a_end = a_stop * (1.0 - 1e-9) if reason == "arrested" else a_stop
    used, a_final, ran_all_cycles = _integrate_cycles(a0_m, a_end, rate, cycles_limit=float(cycles))
    if ran_all_cycles:
        return GrowthResult(used, a_final, "cycles")
    return GrowthResult(used, a_stop, reason)
