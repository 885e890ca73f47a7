"""Power losses of the planetary stage (PHYSICS.md section 6, thesis chapter 3).

Load-dependent, per mesh and along the path of contact:

- the mean friction coefficient of ISO/TR 14179-2 (thesis eq. 3.4-3.5), the form the thesis
  attributes to ISO/TS 6336-4 (eq. 3.6-3.7), or a constant;
- the sliding velocity v_s = w1 rho1 - w2 rho2 (eq. 3.16-3.17) and the sliding friction force
  mu |F| sign(v_s) acting with the arms rho1, rho2 on the two gears (eq. 3.2-3.3, 3.22-3.23).

Load-independent, referred to the sun shaft: windage T = c_s w^2 (eq. 3.39-3.40), the running
tare torque (eq. 3.41) and the breakout (TLPIF) torque, scaled by the temperature factors of
Tables 3.2-3.4.

Conventions. A mesh is a ``MeshGeometry`` (``simulator.geometry``): gear 1 is the sun or the
planet, gear 2 the planet or the ring, and ``xi`` is the mesh-cycle coordinate of one tooth pair
(0 at the start of contact, the contact ratio at its end). Angular velocities are relative to
the carrier and positive in the *mesh sense*: the sense that carries the contact point from the
start to the end of contact. This is the sense of the line-of-action displacement
d = r_b1 theta1 - r_b2 theta2 of the dynamics (PHYSICS.md section 4), so rolling without
sliding means r_b1 w1 = r_b2 w2. Friction torques are positive in the same senses.

The optional mixed-lubrication friction (``friction_model="mixed"``, eq. 3.29-3.38, see
``mixed_lubrication_contact``): Hamrock-Dowson film, Greenwood-Tripp asperities with the exact
F_n integrals (the thesis's polynomial fits 3.33-3.34 are poor), load sharing between film and
asperities, limiting shear tau_0 + 0.047 p_m on the asperities and an isothermal Eyring film
traction capped by the limiting shear in place of eq. 3.37-3.38, which is dimensionally
inconsistent as printed (the logarithm's argument (2 K eta_0)^(1/2) / (tau_0 h) carries units of
K^-1/2; a temperature-viscosity coefficient is missing) and whose script constants (oil
conductivity 2000 W/(m K), steel specific heat 0.012) are not physical. It is integrated along
the path of contact and returned as the power-equivalent constant mu.

Limitation of the mixed model with the thesis's asperity constants (zeta beta sigma = 0.03,
sigma/beta = 1e-4): at zero separation the asperities carry only
(16 sqrt 2/15) pi 0.03^2 sqrt(1e-4) E' F_5/2(0) = 6.0 MPa, against mean Hertz pressures of
98-138 MPa (thesis sun-planet) and 366-522 MPa (ema sun-planet). They never take more than a few
per cent of the load (<= 6 % and <= 2 %), the model has no boundary branch, and in a mesh
mu rises with speed everywhere (no Stribeck minimum). Stiffer
asperities (larger sigma/beta) restore the boundary branch, but no elastic Greenwood-Tripp
layer with zeta beta sigma in the usual 0.03-0.05 carries a gear's Hertz pressure at
lambda >= 0 with tip pressures below the steel hardness: W_a/A = p_m A_a/A
<= p_m pi^2 (zeta beta sigma)^2 / 2 = 0.012 p_m at most, so p_mean = 135 MPa needs p_m > 11 GPa.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq
from scipy.special import gamma, pbdv

from simulator.geometry import MeshGeometry, planet_ring_mesh, sun_planet_mesh
from simulator.params import GearboxParameters, GearSet, Lubricant, Material
from simulator.validation import Validated, field_spec

__all__ = [
    "FRICTION_MODELS",
    "LossParameters",
    "StageEfficiency",
    "friction_coefficient_iso_tr_14179_2",
    "friction_coefficient_iso_ts_6336_4",
    "mesh_friction_coefficient",
    "pitch_point_xi",
    "sliding_velocity_m_s",
    "sum_velocity_m_s",
    "load_share",
    "friction_torques",
    "mean_mesh_friction_power_w",
    "loss_temperature_factor",
    "windage_torque_nm",
    "tare_torque_nm",
    "breakout_torque_nm",
    "stage_efficiency",
    "greenwood_tripp_function",
    "reduced_modulus_pa",
    "hamrock_dowson_film_thickness_m",
    "hertz_line_contact",
    "limiting_shear_stress_pa",
    "eyring_shear_stress_pa",
    "flash_temperature_rise_k",
    "MixedContact",
    "mixed_lubrication_contact",
    "mixed_mesh_contacts",
    "mixed_friction_coefficient",
]

FRICTION_MODELS = ("iso_tr_14179_2", "iso_ts_6336_4", "constant", "mixed")
TEMPERATURE_COLUMNS = ("min", "max")

# Thesis Tables 3.2-3.4: growth factors relative to 20 C, "minimo" and "massimo" columns.
_FACTOR_TEMPERATURES_C = (-62.0, -54.0, -40.0, -30.0, -20.0, 0.0, 20.0)
_FACTOR_TABLES = {
    "windage": {  # Table 3.2, speed-loss parameter k_s
        "min": (2.85, 2.25, 1.50, 1.23, 1.13, 1.05, 1.00),
        "max": (5.00, 3.50, 1.85, 1.37, 1.20, 1.10, 1.00),
    },
    "tare": {  # Table 3.3, running tare parameter k_TL
        "min": (3.90, 3.00, 1.50, 1.30, 1.20, 1.08, 1.00),
        "max": (16.00, 8.00, 3.50, 2.00, 1.30, 1.12, 1.00),
    },
    "breakout": {  # Table 3.4, breakout product k_TL TLPIF
        "min": (8.00, 6.00, 2.20, 1.70, 1.50, 1.15, 1.00),
        "max": (19.00, 10.00, 4.50, 2.50, 1.60, 1.25, 1.00),
    },
}

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LossParameters(Validated):
    """Loss model settings (thesis chapter 3). k_s and k_TL are in the thesis's units: the
    formulas take diameters and module in mm. Thesis ranges at 20 C: k_s 2e-10..5e-10
    N m s2/(mm2 rad2), k_TL 5e-4..2e-3 N m/mm; the defaults are the script's values
    (``ktl0 = 0.001``; ``ks0 = 3.5E-9`` annotated "-10", read as 3.5e-10, inside the range)."""

    friction_model: str = "iso_tr_14179_2"
    constant_friction_coefficient: float = field(
        default=0.05, metadata=field_spec(0.0, 1.0, "-", "friction coefficient of the 'constant' model")
    )
    mean_roughness_ra_m: float = field(
        default=0.5e-6,
        metadata=field_spec(0.0, 1e-5, "m", "mean flank roughness Ra = (Ra1 + Ra2)/2 (thesis value "
                                       "not given; 0.5 um is a ground flank)", lo_open=True),
    )
    lubricant_factor: float = field(
        default=1.0,
        metadata=field_spec(0.0, 2.0, "-", "ISO/TR 14179-2 lubricant factor X_L (thesis: 1)", lo_open=True),
    )
    windage_coefficient_n_m_s2_per_mm2: float = field(
        default=3.5e-10,
        metadata=field_spec(0.0, 1e-8, "N m s2/(mm2 rad2)", "speed-loss parameter k_s at 20 C", lo_open=True),
    )
    tare_coefficient_n_m_per_mm: float = field(
        default=1e-3, metadata=field_spec(0.0, 1e-2, "N m/mm", "tare-loss parameter k_TL at 20 C", lo_open=True)
    )
    breakout_factor: float = field(
        default=2.15, metadata=field_spec(1.0, 10.0, "-", "tare-loss increase factor TLPIF at breakout, 20 C")
    )
    temperature_column: str = "max"
    """Column of Tables 3.2-3.4. 'max' by default: the thesis's 40 -> -54 C efficiency drop
    (13 points, Table 3.5) matches the max-column tare factor (x8), not the min one (x3)."""
    include_mesh_friction: bool = True
    include_windage: bool = True
    include_tare: bool = True

    # --- 'mixed' friction model only (thesis eq. 3.29-3.38, see ``mixed_lubrication_contact``)
    composite_rms_roughness_m: float | None = field(
        default=None,
        metadata=field_spec(0.0, 1e-5, "m", "composite rms roughness sigma = sqrt(Rq1^2 + Rq2^2) "
                                        "of the lambda ratio; None: sqrt(pi) Ra, i.e. two "
                                        "Gaussian flanks of roughness Ra each (Rq = sqrt(pi/2) Ra)",
                            lo_open=True, optional=True),
    )
    asperity_roughness_parameter: float = field(
        default=0.03,
        metadata=field_spec(0.0, 0.2, "-", "Greenwood-Tripp roughness parameter zeta beta sigma "
                                      "(asperity density x radius x sigma; thesis 0.03)", lo_open=True),
    )
    asperity_slope: float = field(
        default=1e-4,
        metadata=field_spec(0.0, 1.0, "-", "Greenwood-Tripp asperity slope sigma/beta (thesis 1e-4)",
                       lo_open=True),
    )
    eyring_stress_pa: float = field(
        default=5e6,
        metadata=field_spec(0.0, 1e8, "Pa", "Eyring stress tau_0 of the film's sinh law (gear oils "
                                       "~2-20 MPa; the thesis script's 0.2 MPa is below that)",
                       lo_open=True),
    )
    limiting_shear_intercept_pa: float = field(
        default=5e6,
        metadata=field_spec(0.0, 1e8, "Pa", "tau_0 of the limiting shear stress tau_L = tau_0 + "
                                       "eps p (eq. 3.35; the thesis uses the Eyring stress)"),
    )
    limiting_shear_pressure_coefficient: float = field(
        default=0.047,
        metadata=field_spec(0.0, 0.5, "-", "pressure coefficient eps of the limiting shear stress "
                                      "(eq. 3.35; thesis 0.047)"),
    )

    @property
    def rms_roughness_m(self) -> float:
        """Composite rms roughness sigma of the mixed model: the field, or sqrt(pi) Ra (two
        flanks of Gaussian profile with the mean Ra: Rq = sqrt(pi/2) Ra each, sigma = sqrt(2) Rq)."""
        if self.composite_rms_roughness_m is not None:
            return self.composite_rms_roughness_m
        return math.sqrt(math.pi) * self.mean_roughness_ra_m

    def check_rules(self) -> None:
        if self.friction_model not in FRICTION_MODELS:
            raise ValueError(f"LossParameters.friction_model: value {self.friction_model!r} must be "
                             f"one of {list(FRICTION_MODELS)}")
        if self.temperature_column not in TEMPERATURE_COLUMNS:
            raise ValueError(f"LossParameters.temperature_column: value {self.temperature_column!r} "
                             f"must be one of {list(TEMPERATURE_COLUMNS)}")
        for name in ("include_mesh_friction", "include_windage", "include_tare"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise ValueError(f"LossParameters.{name}: value {value!r} must be True or False")


def _require(name: str, value, rule: str, ok) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or not np.all(ok(arr)):
        raise ValueError(f"{name}: value {value!r} must be finite and {rule}")
    return arr


# --------------------------------------------------------------------------------------
# Friction coefficient
# --------------------------------------------------------------------------------------


def friction_coefficient_iso_tr_14179_2(load_per_width_n_per_m, sum_velocity_m_s, reduced_radius_m,
                                        dynamic_viscosity_pa_s, roughness_ra_m, lubricant_factor=1.0):
    """Mean mesh friction coefficient of ISO/TR 14179-2 (Schlenk's formula; thesis eq. 3.4-3.5):

        mu = 0.048 (w / (v_sum rho_red))^0.2 eta^-0.05 Ra^0.25 X_L

    in the report's units, w = F_bt/b [N/mm], v_sum [m/s], rho_red [mm], eta [mPa s], Ra [um];
    the inputs here are SI and converted. The report evaluates it at the pitch point."""
    w = _require("load_per_width_n_per_m", load_per_width_n_per_m, ">= 0", lambda a: a >= 0) * 1e-3
    v = _require("sum_velocity_m_s", sum_velocity_m_s, "> 0", lambda a: a > 0)
    rho = _require("reduced_radius_m", reduced_radius_m, "> 0", lambda a: a > 0) * 1e3
    eta = _require("dynamic_viscosity_pa_s", dynamic_viscosity_pa_s, "> 0", lambda a: a > 0) * 1e3
    ra = _require("roughness_ra_m", roughness_ra_m, "> 0", lambda a: a > 0) * 1e6
    return 0.048 * (w / (v * rho)) ** 0.2 * eta**-0.05 * ra**0.25 * lubricant_factor


def friction_coefficient_iso_ts_6336_4(load_per_width_n_per_m, sum_velocity_m_s, reduced_radius_m,
                                       dynamic_viscosity_pa_s, roughness_m):
    """Thesis eq. 3.6-3.7, attributed there to ISO/TS 6336-4 (not checked against the document):

        mu = 0.143 (sigma w / (v_sum rho_red eta))^0.25

    The group is dimensionless in SI (N / N), which is how it is evaluated; sigma is the mean
    roughness. It falls as eta^-0.25, far faster than ISO/TR 14179-2's eta^-0.05."""
    w = _require("load_per_width_n_per_m", load_per_width_n_per_m, ">= 0", lambda a: a >= 0)
    v = _require("sum_velocity_m_s", sum_velocity_m_s, "> 0", lambda a: a > 0)
    rho = _require("reduced_radius_m", reduced_radius_m, "> 0", lambda a: a > 0)
    eta = _require("dynamic_viscosity_pa_s", dynamic_viscosity_pa_s, "> 0", lambda a: a > 0)
    sigma = _require("roughness_m", roughness_m, "> 0", lambda a: a > 0)
    return 0.143 * (sigma * w / (v * rho * eta)) ** 0.25


# --------------------------------------------------------------------------------------
# Mixed lubrication (thesis 3.1.2.4-3.1.2.5, eq. 3.29-3.38)
# --------------------------------------------------------------------------------------

# Steel thermal properties for the flash-temperature check (typical through-hardened and
# case-hardening gear steels, e.g. AISI 4340 / 18CrNiMo7-6: k 40-46 W/(m K), c 460-475 J/(kg K)).
# The thesis script's values (oil conductivity 2000 W/(m K), specific heat 0.012) are not physical.
STEEL_THERMAL_CONDUCTIVITY_W_PER_M_K = 46.0
STEEL_SPECIFIC_HEAT_J_PER_KG_K = 460.0

_HERTZ_NODES, _HERTZ_WEIGHTS = np.polynomial.legendre.leggauss(24)
_HERTZ_THETA = 0.5 * math.pi * _HERTZ_NODES            # x = a sin(theta), p = p0 cos(theta)
_FILM_EXPONENT = -0.128                                 # h_min ~ W'^-0.128 (eq. 3.29)


def greenwood_tripp_function(n: float, lam):
    """Greenwood-Tripp statistical integral of a Gaussian summit-height distribution,

        F_n(lambda) = (1/sqrt(2 pi)) int_lambda^inf (s - lambda)^n exp(-s^2/2) ds,

    evaluated exactly through the parabolic cylinder function (DLMF 12.5.1 with t = s - lambda):

        F_n(x) = Gamma(n + 1) / sqrt(2 pi) exp(-x^2/4) D_{-n-1}(x)   (scipy.special.pbdv).

    F_0 is the Gaussian tail probability, F_0(0) = 1/2. Used for n = 2 (contact area, eq. 3.32)
    and n = 5/2 (asperity load, eq. 3.31) instead of the thesis's fifth-order fits (eq. 3.33-3.34),
    which are poor: the F_2 fit turns negative for lambda > ~1.9 (-0.067 at 3) and the F_5/2 fit
    rises again above lambda ~2 (0.092 at 3 against the exact 1.7e-4). Accurate to a few 1e-9
    relative for n <= 5/2 and -5 <= lambda <= 12 (checked against quadrature in the tests);
    0 above lambda = 37, where it is below 1e-297."""
    x = np.asarray(lam, dtype=float)
    if not (n >= 0 and math.isfinite(n)):
        raise ValueError(f"n: value {n!r} must be finite and >= 0")
    far = x > 37.0                        # F_n < 1e-297 there; pbdv would return nan
    xc = np.where(far, 37.0, x)
    d_fn, _ = pbdv(-n - 1.0, xc)
    value = gamma(n + 1.0) / math.sqrt(2.0 * math.pi) * np.exp(-0.25 * xc * xc) * d_fn
    return np.where(far, 0.0, value)


def reduced_modulus_pa(youngs_modulus_pa: float, poisson_ratio: float) -> float:
    """E' = E / (1 - nu^2) for two bodies of the same material, i.e. 2 / sum((1 - nu_i^2)/E_i):
    the convention of Hamrock-Dowson (eq. 3.29, the thesis's E_eq) and of the Hertz formulas
    below. (Johnson's and Greenwood-Williamson's E* is E'/2.)"""
    return youngs_modulus_pa / (1.0 - poisson_ratio**2)


def hamrock_dowson_film_thickness_m(load_per_width_n_per_m, mean_velocity_m_s, reduced_radius_m,
                                    dynamic_viscosity_pa_s, pressure_viscosity_m2_per_n,
                                    e_reduced_pa):
    """Minimum film thickness of an isothermal, fully flooded EHL line contact (thesis eq. 3.29;
    Pan & Hamrock 1989, J. Tribol. 111:246, quoted in Hamrock, Schmid & Jacobson, Fundamentals
    of Fluid Film Lubrication, 2nd ed.):

        h_min = 1.714 R' W'^-0.128 U^0.694 G^0.568,
        W' = w / (E' R'),  U = eta_0 u / (E' R'),  G = alpha E',

    with w the normal load per unit face width, u = (u1 + u2)/2 the mean entraining velocity and
    R' = 1/(1/rho1 + 1/rho2) the *reduced* radius (PHYSICS.md: the thesis prints the sum of
    inverses, an erratum). SI inputs; vectorised."""
    w = _require("load_per_width_n_per_m", load_per_width_n_per_m, "> 0", lambda a: a > 0)
    u = _require("mean_velocity_m_s", mean_velocity_m_s, "> 0", lambda a: a > 0)
    r = _require("reduced_radius_m", reduced_radius_m, "> 0", lambda a: a > 0)
    eta = _require("dynamic_viscosity_pa_s", dynamic_viscosity_pa_s, "> 0", lambda a: a > 0)
    alpha = _require("pressure_viscosity_m2_per_n", pressure_viscosity_m2_per_n, "> 0", lambda a: a > 0)
    e = e_reduced_pa
    return 1.714 * r * (w / (e * r)) ** -0.128 * (eta * u / (e * r)) ** 0.694 * (alpha * e) ** 0.568


def hertz_line_contact(load_per_width_n_per_m, reduced_radius_m, e_reduced_pa):
    """Hertz line contact (Johnson, Contact Mechanics, 1985, sec. 4.2, with E* = E'/2):
    half-width a = sqrt(8 w R' / (pi E')), peak p0 = 2 w / (pi a), mean p_mean = w / (2 a).
    Returns (a, p0, p_mean)."""
    w = np.asarray(load_per_width_n_per_m, dtype=float)
    a = np.sqrt(8.0 * w * reduced_radius_m / (math.pi * e_reduced_pa))
    return a, 2.0 * w / (math.pi * a), w / (2.0 * a)


def limiting_shear_stress_pa(pressure_pa, intercept_pa: float, pressure_coefficient: float):
    """tau_L = tau_0 + eps p (thesis eq. 3.35; the linear law of Bair & Winer 1979)."""
    return intercept_pa + pressure_coefficient * np.asarray(pressure_pa, dtype=float)


def eyring_shear_stress_pa(viscosity_pa_s, sliding_velocity_m_s, film_thickness_m, eyring_stress):
    """Isothermal Eyring (Ree-Eyring) film shear stress, tau = tau_0 asinh(eta |u_s| / (tau_0 h)):
    Newtonian, eta u_s / h, while that is small against tau_0, logarithmic in the shear rate
    above it (Johnson & Tevaarwerk 1977, Proc. R. Soc. A 356:215; the 'isothermal Eyring' regime
    of Evans & Johnson 1986, Proc. IMechE C 200:313)."""
    rate = np.abs(np.asarray(sliding_velocity_m_s, dtype=float)) / film_thickness_m
    return eyring_stress * np.arcsinh(np.asarray(viscosity_pa_s) * rate / eyring_stress)


@dataclass(frozen=True)
class MixedContact:
    """State of one lubricated line contact by the mixed model (all per unit face width)."""

    friction_coefficient: float
    """(F_asperity + F_viscous) / W."""
    film_thickness_m: float
    """h: eq. 3.29 evaluated with the film's share of the load (the separation of the surfaces)."""
    smooth_film_thickness_m: float
    """h_min of eq. 3.29 with the whole load (smooth surfaces)."""
    lambda_ratio: float
    """h / sigma."""
    smooth_lambda_ratio: float
    """smooth-surface h_min / sigma: the usual specific film thickness."""
    asperity_load_share: float
    """W_a / W."""
    asperity_area_fraction: float
    """A_a / A (A: the Hertzian band 2a)."""
    asperity_pressure_pa: float
    """p_m = W_a / A_a, mean pressure on the asperity tips (eq. 3.35)."""
    boundary_shear_stress_pa: float
    """tau_L(p_m) acting on A_a (eq. 3.36)."""
    film_shear_stress_pa: float
    """Film shear stress averaged over the Hertzian band, acting on A - A_a."""
    hertz_half_width_m: float
    mean_pressure_pa: float
    """w / (2a)."""
    boundary_friction_share: float
    """F_asperity / (F_asperity + F_viscous)."""
    flash_temperature_k: float
    """Blok flash temperature of the contact (0 without sliding), see ``flash_temperature_rise_k``."""


def flash_temperature_rise_k(mu, load_per_width_n_per_m, sliding_velocity_m_s, hertz_half_width_m,
                             surface_velocity1_m_s, surface_velocity2_m_s, density_kg_per_m3=7850.0,
                             conductivity_w_per_m_k=STEEL_THERMAL_CONDUCTIVITY_W_PER_M_K,
                             specific_heat_j_per_kg_k=STEEL_SPECIFIC_HEAT_J_PER_KG_K):
    """Blok's flash temperature of a line contact between two steel surfaces (Blok 1937,
    Proc. General Discussion on Lubrication, IMechE; the flash-temperature method of
    ISO/TR 13989-1 builds on it):

        dT = 1.11 mu w |u_s| / (sqrt(k rho c a) (sqrt(|v1|) + sqrt(|v2|))),

    the frictional heat mu p |u_s| shared between the surfaces so that both reach the same
    temperature (1-D conduction into each moving half-space, valid at Peclet numbers v a/(2 kappa)
    above ~5). It checks the isothermal assumption of the viscous traction."""
    bulk = math.sqrt(conductivity_w_per_m_k * density_kg_per_m3 * specific_heat_j_per_kg_k)
    speeds = np.sqrt(np.abs(surface_velocity1_m_s)) + np.sqrt(np.abs(surface_velocity2_m_s))
    return (1.11 * np.asarray(mu) * load_per_width_n_per_m * np.abs(sliding_velocity_m_s)
            / (bulk * np.sqrt(hertz_half_width_m) * speeds))


def _asperity_constants(losses: LossParameters, reduced_modulus: float) -> tuple[float, float]:
    """(pressure scale, area scale) of eq. 3.31-3.32 per unit apparent area:
    W_a / A = (16 sqrt(2)/15) pi (zeta beta sigma)^2 sqrt(sigma/beta) E' F_5/2,
    A_a / A = pi^2 (zeta beta sigma)^2 F_2."""
    zbs2 = losses.asperity_roughness_parameter**2
    pressure = (16.0 * math.sqrt(2.0) / 15.0 * math.pi * zbs2 * math.sqrt(losses.asperity_slope)
                * reduced_modulus)
    return pressure, math.pi**2 * zbs2


def mixed_lubrication_contact(losses: LossParameters, load_per_width_n_per_m: float,
                              mean_velocity_m_s: float, sliding_velocity_m_s: float,
                              reduced_radius_m: float, dynamic_viscosity_pa_s: float,
                              pressure_viscosity_m2_per_n: float, e_reduced_pa: float,
                              surface_velocities_m_s: tuple[float, float] | None = None,
                              density_kg_per_m3: float = 7850.0) -> MixedContact:
    """Friction of one lubricated line contact in mixed lubrication (thesis 3.1.2.5).

    1. Film: minimum film thickness of Hamrock-Dowson (eq. 3.29, ``hamrock_dowson_film_thickness_m``).
    2. Asperities: Greenwood-Tripp (1970-71, Proc. IMechE 185:625) over the Hertzian band
       A = 2a (``hertz_line_contact``) at the separation h, lambda = h / sigma:
       W_a = (16 sqrt 2/15) pi (zeta beta sigma)^2 sqrt(sigma/beta) E' A F_5/2(lambda) (eq. 3.31),
       A_a = pi^2 (zeta beta sigma)^2 A F_2(lambda) (eq. 3.32), with the exact F_n
       (``greenwood_tripp_function``) in place of the fits 3.33-3.34. E' is the Hamrock E'
       (the thesis's single E'; Greenwood-Tripp may mean Johnson's E* = E'/2, i.e. half the
       asperity load: the source does not say).
    3. Load split (the load-sharing idea of Johnson, Greenwood & Poon 1972, Wear 19:91): film
       and asperities carry W = W_f + W_a at one separation h, the film at the thickness that
       eq. 3.29 gives for *its* load, h = h_min(W) (W_f/W)^-0.128. Solved for W_f. (The thesis
       takes h = h_min(W) and W_a from it, which can exceed W; with the thesis constants h
       differs by < 1 %.) For lambda > 3 the asperity share vanishes (F_5/2(3) = 1.7e-4).
       With the thesis constants the share stays below (16 sqrt 2/15) pi (zeta beta sigma)^2
       sqrt(sigma/beta) E' F_5/2(0) / p_mean = 6.0 MPa / p_mean: <= 6 % on the thesis
       sun-planet path, <= 2 % on the ema one (see the module docstring). In a mesh, where the
       sliding speed scales with the rolling speed, mu then falls toward ~0.003 at standstill:
       the film's shear rate u_s/h ~ u^0.306 vanishes and the asperities add only
       share x (eps + tau_0L/p_m) ~ 0.002. (At a fixed sliding speed and vanishing entrainment
       the film instead reaches its limiting shear, mu -> eps + tau_0L/p_mean.)
    4. Boundary friction: F_b = tau_L A_a with tau_L = tau_0L + eps p_m, p_m = W_a / A_a
       (eq. 3.35-3.36).
    5. Viscous traction: the film's shear stress on A - A_a, averaged over the Hertzian band
       with the film's share of the Hertz pressure p_f(x) and Barus viscosity
       eta = eta_0 exp(alpha p_f) (alpha from the lubricant), by the *isothermal Eyring* law
       tau = tau_0 asinh(eta |u_s| / (tau_0 h)) (``eyring_shear_stress_pa``) capped by the local
       limiting shear stress tau_L(p_f).
    6. mu = (F_b + F_viscous) / W.

    Why not eq. 3.37-3.38 (Evans & Johnson): as printed the logarithm's argument
    (1.2/(tau_0 h)) (2 K eta_0/(1 + 9.6 zeta))^(1/2) carries units of K^-1/2 (a temperature-
    viscosity coefficient is missing), and the thesis script's thermal constants are not physical
    (oil conductivity 2000 W/(m K) instead of ~0.13, steel specific heat 0.012 instead of
    ~460 J/(kg K)). The published Evans & Johnson 1986 expression could not be checked against
    the paper here, so its isothermal content is used: the Eyring sinh law capped by the limiting
    shear stress, the isothermal branches of their regime map. Their leading 0.87 alpha tau_0 has
    the form of this law's pressure term in its logarithmic range, where
    tau ~ tau_0 (alpha p + ln(2 eta_0 |u_s| / (tau_0 h))), i.e. mu ~ alpha tau_0 + ...
    Shear heating, which their thermal branch adds, is left out; the Blok flash
    temperature in the result (``flash_temperature_k``, steel k = 46 W/(m K), c = 460 J/(kg K))
    shows how far that is justified: a few kelvin at the thesis and ema operating points.

    Per unit face width; ``load_per_width_n_per_m`` > 0 and ``mean_velocity_m_s`` > 0 (a film
    needs entrainment; at standstill use another model). ``surface_velocities_m_s`` (the two
    flank velocities) only enter the flash temperature; by default both are the mean velocity."""
    w = float(_require("load_per_width_n_per_m", load_per_width_n_per_m, "> 0", lambda a: a > 0))
    e = e_reduced_pa
    alpha = pressure_viscosity_m2_per_n
    sigma = losses.rms_roughness_m
    h_smooth = float(hamrock_dowson_film_thickness_m(w, mean_velocity_m_s, reduced_radius_m,
                                                     dynamic_viscosity_pa_s, alpha, e))
    a, p0, p_mean = (float(v) for v in hertz_line_contact(w, reduced_radius_m, e))
    k_pressure, k_area = _asperity_constants(losses, e)

    def asperity_share(log_film_share: float) -> float:
        lam = h_smooth * math.exp(_FILM_EXPONENT * log_film_share) / sigma
        return k_pressure * float(greenwood_tripp_function(2.5, lam)) / p_mean

    # residual of W_f/W + W_a/W = 1 in x = ln(W_f/W): increasing in x, > 0 at x = 0
    residual = lambda x: math.exp(x) + asperity_share(x) - 1.0  # noqa: E731
    x_min = -700.0                                              # W_f/W = 1e-304: film gone
    if residual(0.0) <= 1e-15:
        x = 0.0
    elif residual(x_min) >= 0.0:
        x = x_min
    else:
        x = brentq(residual, x_min, 0.0, xtol=1e-12, rtol=1e-12)
    film_share = math.exp(x)
    h = h_smooth * math.exp(_FILM_EXPONENT * x)
    lam = h / sigma
    share = min(1.0, max(0.0, 1.0 - film_share))
    area_fraction = min(1.0, k_area * float(greenwood_tripp_function(2.0, lam)))

    eps, tau_l0 = losses.limiting_shear_pressure_coefficient, losses.limiting_shear_intercept_pa
    p_asperity = share * p_mean / area_fraction if area_fraction > 0.0 else 0.0
    tau_boundary = float(limiting_shear_stress_pa(p_asperity, tau_l0, eps)) if share > 0.0 else 0.0

    # film shear over the Hertzian band, x = a sin(theta): (1/2a) int tau dx
    p_film = film_share * p0 * np.cos(_HERTZ_THETA)
    viscosity = dynamic_viscosity_pa_s * np.exp(np.minimum(alpha * p_film, 700.0))
    tau = np.minimum(eyring_shear_stress_pa(viscosity, sliding_velocity_m_s, h, losses.eyring_stress_pa),
                     limiting_shear_stress_pa(p_film, tau_l0, eps))
    tau_film = float(0.25 * math.pi * np.sum(_HERTZ_WEIGHTS * tau * np.cos(_HERTZ_THETA)))

    f_boundary = tau_boundary * area_fraction            # per unit apparent area
    f_viscous = tau_film * (1.0 - area_fraction)
    mu = (f_boundary + f_viscous) / p_mean
    v1, v2 = surface_velocities_m_s if surface_velocities_m_s is not None else (mean_velocity_m_s,) * 2
    flash = float(flash_temperature_rise_k(mu, w, sliding_velocity_m_s, a, v1, v2, density_kg_per_m3))
    total = f_boundary + f_viscous
    return MixedContact(
        friction_coefficient=mu, film_thickness_m=h, smooth_film_thickness_m=h_smooth,
        lambda_ratio=lam, smooth_lambda_ratio=h_smooth / sigma, asperity_load_share=share,
        asperity_area_fraction=area_fraction, asperity_pressure_pa=p_asperity,
        boundary_shear_stress_pa=tau_boundary, film_shear_stress_pa=tau_film,
        hertz_half_width_m=a, mean_pressure_pa=p_mean,
        boundary_friction_share=f_boundary / total if total > 0.0 else 0.0,
        flash_temperature_k=flash,
    )


def _path_nodes(mesh: MeshGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, eps], piecewise between the kinks (as in
    ``mean_mesh_friction_power_w``)."""
    breaks = _segment_breaks(mesh)
    lo, hi = breaks[:-1], breaks[1:]
    xi = 0.5 * (hi + lo)[:, None] + 0.5 * (hi - lo)[:, None] * _GAUSS_NODES
    weights = 0.5 * (hi - lo)[:, None] * _GAUSS_WEIGHTS
    return xi.ravel(), weights.ravel()


def mixed_mesh_contacts(losses: LossParameters, mesh: MeshGeometry, normal_force_n: float,
                        face_width_m: float, omega1_rad_s: float, omega2_rad_s: float,
                        dynamic_viscosity_pa_s: float, lubricant: Lubricant | None = None,
                        material: Material | None = None):
    """The mixed model at the quadrature nodes of the path of contact: (xi, weights, sliding
    speeds, per-pair loads, [MixedContact]). Each pair carries load_share(xi) of the mesh force;
    radii, entraining and sliding velocities are the local ones."""
    lubricant = Lubricant() if lubricant is None else lubricant
    material = Material() if material is None else material
    e = reduced_modulus_pa(material.youngs_modulus_pa, material.poisson_ratio)
    xi, weights = _path_nodes(mesh)
    rho1, rho2 = _radii(mesh, xi)
    v1, v2 = omega1_rad_s * rho1, omega2_rad_s * rho2
    v_s = v1 - v2
    force = load_share(mesh, xi) * abs(normal_force_n)
    radius = mesh.reduced_radius_of_curvature(xi)
    contacts = [
        mixed_lubrication_contact(losses, f / face_width_m, 0.5 * abs(a + b), s, r,
                                  dynamic_viscosity_pa_s, lubricant.pressure_viscosity_m2_per_n, e,
                                  (a, b), material.density_kg_per_m3)
        for f, a, b, s, r in zip(force, v1, v2, v_s, radius)
    ]
    return xi, weights, v_s, force, contacts


def mixed_friction_coefficient(losses: LossParameters, mesh: MeshGeometry, normal_force_n: float,
                               face_width_m: float, omega1_rad_s: float, omega2_rad_s: float,
                               dynamic_viscosity_pa_s: float, lubricant: Lubricant | None = None,
                               material: Material | None = None) -> float:
    """Power-equivalent mean friction coefficient of one mesh by the mixed model.

    mu varies along the path of contact (load, radii, film, sliding speed); the constant that
    gives the same mesh-cycle friction power (``mean_mesh_friction_power_w``) is the
    sliding-power-weighted mean

        mu_eq = int mu(xi) F(xi) |v_s(xi)| dxi / int F(xi) |v_s(xi)| dxi,

    computed on the same Gauss nodes, so mean_mesh_friction_power_w(mesh, mu_eq, ...) equals the
    integral of the local friction power to round-off. The lubricant defaults to ``Lubricant()``
    (pressure-viscosity coefficient) and the material to ``Material()`` (E, nu, density)."""
    _, weights, v_s, force, contacts = mixed_mesh_contacts(
        losses, mesh, normal_force_n, face_width_m, omega1_rad_s, omega2_rad_s,
        dynamic_viscosity_pa_s, lubricant, material)
    mu = np.array([c.friction_coefficient for c in contacts])
    power = weights * force * np.abs(v_s)
    if np.sum(power) <= 0.0:
        return float(np.sum(weights * force * mu) / np.sum(weights * force))
    return float(np.sum(power * mu) / np.sum(power))


def mesh_friction_coefficient(losses: LossParameters, mesh: MeshGeometry, normal_force_n: float,
                              face_width_m: float, omega1_rad_s: float, omega2_rad_s: float,
                              dynamic_viscosity_pa_s: float, *, lubricant: Lubricant | None = None,
                              material: Material | None = None) -> float:
    """Mean friction coefficient of one mesh by the selected model (0 with mesh friction off).

    As in ISO/TR 14179-2 and the thesis (mu constant along the mesh, eq. 3.3), the formula
    models are evaluated once, at the pitch point: F/b from the mesh's total normal force, the
    sum velocity and the reduced radius of curvature there. Both formulas need a sum velocity
    > 0 (they diverge at rest); at standstill use the value at the nominal speed or the
    'constant' model. 'mixed' integrates along the path of contact instead and returns the
    power-equivalent mean (``mixed_friction_coefficient``); it also needs a normal force > 0
    and takes alpha from ``lubricant`` and E, nu from ``material`` (defaults: ``Lubricant()``,
    ``Material()``, those of both presets)."""
    if not losses.include_mesh_friction:
        return 0.0
    if losses.friction_model == "constant":
        return losses.constant_friction_coefficient
    if losses.friction_model == "mixed":
        _require("normal_force_n", normal_force_n, "!= 0 for the 'mixed' model", lambda a: a != 0)
        return mixed_friction_coefficient(losses, mesh, normal_force_n, face_width_m, omega1_rad_s,
                                          omega2_rad_s, dynamic_viscosity_pa_s, lubricant, material)
    xi_p = pitch_point_xi(mesh)
    w = abs(normal_force_n) / face_width_m
    v_sum = abs(float(sum_velocity_m_s(mesh, xi_p, omega1_rad_s, omega2_rad_s)))
    rho = float(mesh.reduced_radius_of_curvature(xi_p))
    if losses.friction_model == "iso_tr_14179_2":
        mu = friction_coefficient_iso_tr_14179_2(w, v_sum, rho, dynamic_viscosity_pa_s,
                                                 losses.mean_roughness_ra_m, losses.lubricant_factor)
    else:
        mu = friction_coefficient_iso_ts_6336_4(w, v_sum, rho, dynamic_viscosity_pa_s,
                                                losses.mean_roughness_ra_m)
    return float(mu)


# --------------------------------------------------------------------------------------
# Sliding and friction torques along the path of contact
# --------------------------------------------------------------------------------------


def pitch_point_xi(mesh: MeshGeometry) -> float:
    """Mesh-cycle coordinate of the pitch point (approach length / base pitch)."""
    return mesh.approach_length_m / mesh.base_pitch_m


def _radii(mesh: MeshGeometry, xi):
    rho1 = mesh.rho1_at(xi)
    return rho1, mesh.rho2(rho1)


def sliding_velocity_m_s(mesh: MeshGeometry, xi, omega1_rad_s, omega2_rad_s):
    """v_s = w1 rho1 - w2 rho2 (eq. 3.16-3.17): velocity of gear 1's flank relative to gear 2's,
    along the common tangent. Zero at the pitch point, opposite signs in approach and recess."""
    rho1, rho2 = _radii(mesh, xi)
    return omega1_rad_s * rho1 - omega2_rad_s * rho2


def sum_velocity_m_s(mesh: MeshGeometry, xi, omega1_rad_s, omega2_rad_s):
    """v_sum = w1 rho1 + w2 rho2: sum of the flank velocities along the common tangent."""
    rho1, rho2 = _radii(mesh, xi)
    return omega1_rad_s * rho1 + omega2_rad_s * rho2


def load_share(mesh: MeshGeometry, xi):
    """Share of the mesh load carried by the tooth pair at ``xi``, assuming equal sharing between
    the pairs in contact (1/2 in the double-pair zones for 1 < eps < 2); 0 outside contact."""
    xi = np.asarray(xi, dtype=float)
    eps = mesh.contact_ratio
    pairs = np.ceil(eps - xi) + np.floor(xi)
    in_contact = (xi >= 0.0) & (xi < eps)
    return np.where(in_contact, 1.0 / np.where(in_contact, pairs, 1.0), 0.0)


def friction_torques(mesh: MeshGeometry, xi, normal_force_n, omega1_rad_s, omega2_rad_s, mu,
                     smoothing_velocity_m_s: float = 0.0):
    """Friction torques (T1, T2) on gear 1 and gear 2 from tooth pairs at ``xi`` (eq. 3.22-3.23).

    Each pair carries the friction force mu |F| (eq. 3.2) along the common tangent, opposing the
    sliding of each flank on the other (eq. 3.3); its arms about the gear centres are the radii
    of curvature rho1, rho2. In the mesh senses:

        T1 = -mu |F| sign(v_s) rho1,   T2 = +mu |F| sign(v_s) rho2,

    so T1 w1 + T2 w2 = -mu |F| |v_s| (dissipation). Vectorised over xi and F (one entry per pair;
    sum over the pairs in contact). ``smoothing_velocity_m_s`` > 0 replaces sign(v) by
    tanh(v / v0) for integrators that need a continuous law across the pitch point. A sliding
    speed below 1e-12 of the rolling speeds counts as zero (no friction at the pitch point)."""
    v0 = _require("smoothing_velocity_m_s", smoothing_velocity_m_s, ">= 0", lambda a: a >= 0)
    rho1, rho2 = _radii(mesh, xi)
    v_s = omega1_rad_s * rho1 - omega2_rad_s * rho2
    rolling = np.abs(omega1_rad_s * rho1) + np.abs(omega2_rad_s * rho2)
    v_s = np.where(np.abs(v_s) > 1e-12 * rolling, v_s, 0.0)   # round-off at the pitch point
    direction = np.tanh(v_s / v0) if v0 > 0 else np.sign(v_s)
    force = mu * np.abs(np.asarray(normal_force_n, dtype=float)) * direction
    return -force * rho1, force * rho2


def _segment_breaks(mesh: MeshGeometry) -> np.ndarray:
    """[0, eps] split where the integrand has kinks or jumps: the pitch point and the ends of the
    double-pair zones (integers k and eps - k)."""
    eps = mesh.contact_ratio
    ks = range(1, math.ceil(eps))
    points = [0.0, eps, pitch_point_xi(mesh), *ks, *(eps - k for k in ks)]
    return np.unique(np.clip(points, 0.0, eps))


def mean_mesh_friction_power_w(mesh: MeshGeometry, mu: float, mesh_normal_force_n: float,
                               omega1_rad_s: float, omega2_rad_s: float) -> float:
    """Mesh-cycle mean friction power of one mesh, sum over pairs of mu F_pair |v_s|.

    Over one mesh period the pairs in contact together sweep the whole path once, so the mean is
    the integral over xi in [0, eps] of mu s(xi) F |v_s(xi)| (s = ``load_share``), computed by
    Gauss-Legendre on the pieces between kinks (exact for constant mu)."""
    xi, weights = _path_nodes(mesh)
    v_s = sliding_velocity_m_s(mesh, xi, omega1_rad_s, omega2_rad_s)
    integrand = mu * load_share(mesh, xi) * abs(mesh_normal_force_n) * np.abs(v_s)
    return float(np.sum(weights * integrand))


# --------------------------------------------------------------------------------------
# Load-independent losses (ch. 3.2), referred to the sun shaft
# --------------------------------------------------------------------------------------


def loss_temperature_factor(quantity: str, temperature_c: float, column: str = "max") -> float:
    """Growth factor relative to 20 C of k_s ('windage', Table 3.2), k_TL ('tare', Table 3.3) or
    k_TL TLPIF ('breakout', Table 3.4), linearly interpolated. Above 20 C it is 1 (thesis 3.2.3:
    the change is small and neglected); below -62 C, the end of the tables, it is an error."""
    try:
        table = _FACTOR_TABLES[quantity][column]
    except KeyError:
        raise ValueError(f"loss_temperature_factor: quantity {quantity!r} / column {column!r} must be "
                         f"one of {sorted(_FACTOR_TABLES)} / {list(TEMPERATURE_COLUMNS)}") from None
    t = float(_require("temperature_c", temperature_c, f">= {_FACTOR_TEMPERATURES_C[0]} C "
                       "(Tables 3.2-3.4 end there)", lambda a: a >= _FACTOR_TEMPERATURES_C[0]))
    return float(np.interp(t, _FACTOR_TEMPERATURES_C, table))


def _pitch_diameters_mm(gs: GearSet) -> tuple[float, float]:
    return 2e3 * gs.pitch_radius_m("sun"), 2e3 * gs.pitch_radius_m("planet")


def windage_torque_nm(losses: LossParameters, gear_set: GearSet, sun_speed_rad_s, temperature_c: float):
    """Speed-dependent drag on the sun shaft, T = c_s w |w| (eq. 3.39; same sign as w, subtract
    it from the drive), with pitch diameters d in mm (eq. 3.40 and the thesis script),

        c_s = k_s(T) [d_s^2 + N (z_s/z_p)^3 d_p^2].

    The planet term carries the number of planets N, as in the script (``3*(z_s/z_p)^3``):
    every planet churns; eq. 3.40 as printed counts one. (z_s/z_p)^3 refers a planet's drag
    (~w_p^2, power ~w_p^3) to the sun speed with w_p/w_s = z_s/z_p, the thesis's ratio."""
    w = np.asarray(sun_speed_rad_s, dtype=float)
    if not losses.include_windage:
        return np.zeros_like(w)
    k_s = losses.windage_coefficient_n_m_s2_per_mm2 * loss_temperature_factor(
        "windage", temperature_c, losses.temperature_column)
    d_s, d_p = _pitch_diameters_mm(gear_set)
    ratio = gear_set.sun_teeth / gear_set.planet_teeth
    c_s = k_s * (d_s**2 + gear_set.n_planets * ratio**3 * d_p**2)
    return c_s * w * np.abs(w)


def _tare_length_mm(gear_set: GearSet) -> float:
    """m z_s + N (z_s/z_p) m z_p in mm (eq. 3.41 with the script's N and exponent, see below)."""
    m_mm = 1e3 * gear_set.module_m
    ratio = gear_set.sun_teeth / gear_set.planet_teeth
    return m_mm * (gear_set.sun_teeth + gear_set.n_planets * ratio * gear_set.planet_teeth)


def tare_torque_nm(losses: LossParameters, gear_set: GearSet, sun_speed_rad_s, temperature_c: float):
    """Running tare (constant mechanical) drag on the sun shaft, k_TL(T) [m z_s + N (z_s/z_p) m z_p]
    times sign(w) (0 at rest; use ``breakout_torque_nm`` there).

    Eq. 3.41 prints (z_s/z_p)^3 and one planet; we use the script's form
    ``ktl*(d_s + 3*(z_s/z_p)*d_p)``: a constant drag T_p on a planet turning at w_p dissipates
    T_p w_p, i.e. T_p (z_s/z_p) at the sun shaft, and every planet contributes. (For the thesis
    set z_s = z_p, so the exponent does not matter there.)"""
    w = np.asarray(sun_speed_rad_s, dtype=float)
    if not losses.include_tare:
        return np.zeros_like(w)
    k_tl = losses.tare_coefficient_n_m_per_mm * loss_temperature_factor(
        "tare", temperature_c, losses.temperature_column)
    return k_tl * _tare_length_mm(gear_set) * np.sign(w)


def breakout_torque_nm(losses: LossParameters, gear_set: GearSet, temperature_c: float) -> float:
    """Static (breakout) tare torque to start the stage from rest: the tare torque with
    k_TL TLPIF, TLPIF = 2.15 at 20 C scaled by Table 3.4 (thesis 3.2.2-3.2.3)."""
    if not losses.include_tare:
        return 0.0
    factor = losses.breakout_factor * loss_temperature_factor(
        "breakout", temperature_c, losses.temperature_column)
    return losses.tare_coefficient_n_m_per_mm * factor * _tare_length_mm(gear_set)


# --------------------------------------------------------------------------------------
# Quasi-static stage efficiency
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageEfficiency:
    """Power balance of the stage at one operating point (all planets, mesh-cycle means)."""

    efficiency: float
    """P_out / P_in."""
    mesh_efficiency: float
    """Load-dependent part alone: 1 - mesh friction power / power reaching the sun teeth."""
    input_power_w: float
    output_power_w: float
    sun_planet_loss_w: float
    planet_ring_loss_w: float
    windage_loss_w: float
    tare_loss_w: float
    friction_coefficients: tuple[float, float]
    """(sun-planet, planet-ring)."""


def stage_efficiency(params: GearboxParameters, input_torque_nm: float, sun_speed_rpm: float,
                     temperature_c: float, losses: LossParameters | None = None) -> StageEfficiency:
    """Quasi-static efficiency of the stage (ring fixed, sun driving, carrier output).

    The windage and tare torques act on the sun shaft; the rest, T_teeth, is shared equally by
    the N planets: per planet the sun-planet normal force is T_teeth / (N r_bs) and, the planet
    being a frictionless idler to first order in mu, the planet-ring force is the same. Within a
    mesh the pairs in contact share the load equally (``load_share``). The mesh friction power
    is frame-independent and is computed with the carrier-relative speeds; the result is
    P_out / P_in with P_out = P_in - windage - tare - mesh friction. Loads being the
    frictionless ones, the error is of order mu^2 (Ohlendorf's H_V makes the same step)."""
    losses = LossParameters() if losses is None else losses
    _require("input_torque_nm", input_torque_nm, "> 0 (sun driving)", lambda a: a > 0)
    _require("sun_speed_rpm", sun_speed_rpm, "> 0 (sun driving)", lambda a: a > 0)
    gs = params.gear_set
    w_s = sun_speed_rpm * 2.0 * math.pi / 60.0
    t_windage = float(windage_torque_nm(losses, gs, w_s, temperature_c))
    t_tare = float(tare_torque_nm(losses, gs, w_s, temperature_c))
    t_teeth = input_torque_nm - t_windage - t_tare
    if t_teeth <= 0.0:
        raise ValueError(f"input_torque_nm: value {input_torque_nm!r} N m does not overcome the "
                         f"windage and tare drag ({t_windage + t_tare:.4g} N m) at {temperature_c} C")

    sp, pr = sun_planet_mesh(gs), planet_ring_mesh(gs)
    w_rel = w_s * (1.0 - 1.0 / gs.ratio)                      # sun relative to the carrier
    w_planet = w_rel * sp.gear1.base_radius_m / sp.gear2.base_radius_m
    w_ring = w_planet * pr.gear1.base_radius_m / pr.gear2.base_radius_m   # equals w_carrier
    force = t_teeth / (gs.n_planets * sp.gear1.base_radius_m)
    eta_oil = float(params.lubricant.dynamic_viscosity_pa_s(temperature_c))

    mesh_losses, mus = [], []
    for mesh, w1, w2 in ((sp, w_rel, w_planet), (pr, w_planet, w_ring)):
        mu = mesh_friction_coefficient(losses, mesh, force, gs.face_width_m, w1, w2, eta_oil,
                                       lubricant=params.lubricant, material=params.material)
        mus.append(mu)
        mesh_losses.append(gs.n_planets * mean_mesh_friction_power_w(mesh, mu, force, w1, w2))

    p_in = input_torque_nm * w_s
    p_windage, p_tare = t_windage * w_s, t_tare * w_s
    p_out = p_in - p_windage - p_tare - sum(mesh_losses)
    return StageEfficiency(
        efficiency=p_out / p_in,
        mesh_efficiency=1.0 - sum(mesh_losses) / (t_teeth * w_s),
        input_power_w=p_in,
        output_power_w=p_out,
        sun_planet_loss_w=mesh_losses[0],
        planet_ring_loss_w=mesh_losses[1],
        windage_loss_w=p_windage,
        tare_loss_w=p_tare,
        friction_coefficients=(mus[0], mus[1]),
    )
