"""Involute geometry of the planetary stage (PHYSICS.md sections 2 and 5).

Conventions (SI):

- Every tooth is described in its own frame: ``x`` along the tooth centreline from the gear
  centre, ``h`` the half-thickness across it. A point of the involute flank is labelled by its
  roll parameter ``u = tan(alpha_r) = rho / r_b``: ``rho`` is the distance along the line of
  action from the base-circle tangency point (the flank's radius of curvature) and
  ``alpha_r = arccos(r_b / r)`` the profile pressure angle at radius ``r``.
- ``beta`` is the angle between the contact force (along the line of action) and the normal to
  the tooth centreline; the thesis calls it alpha_m (eq. 4.19-4.20). For an external tooth
  ``beta = u - theta_b`` with the half base angle ``theta_b = pi/(2z) + inv(alpha)``; for an
  internal (ring) tooth ``beta = u + pi/(2z) - inv(alpha)``.
- A mesh is described by the contact position ``rho_1`` on the first gear (sun for the
  sun-planet mesh, planet for the planet-ring mesh), from the start of contact ``rho_1_start``
  to its end ``rho_1_end``. The mesh-cycle coordinate ``xi = (rho_1 - rho_1_start) / p_b`` runs
  from 0 to the contact ratio for one tooth pair.

Validity: the path of contact must lie on the usable involute of both gears. A rack-generated
external gear's involute starts at its form circle (undercut when the rack's straight flank
reaches below the interference point); a contact point below a gear's form circle (or base
circle) is involute interference. Both are errors for a gear set (``check_gear_set``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import brentq

if TYPE_CHECKING:  # pragma: no cover
    from simulator.params import GearSet

__all__ = [
    "involute",
    "GearGeometry",
    "MeshGeometry",
    "gear_geometry",
    "sun_planet_mesh",
    "planet_ring_mesh",
    "check_gear_set",
    "profile_angle_at_centreline_distance",
    "max_valid_ring_addendum_coefficient",
]


def involute(angle_rad):
    """inv(a) = tan(a) - a."""
    return np.tan(angle_rad) - angle_rad


@dataclass(frozen=True)
class GearGeometry:
    """Radii and tooth profile of one gear (external or internal), x = 0, standard rack."""

    name: str
    teeth: int
    internal: bool
    module_m: float
    pressure_angle_rad: float
    pitch_radius_m: float
    base_radius_m: float
    tip_radius_m: float
    root_radius_m: float
    form_radius_m: float
    """Lowest (external) / highest (internal) radius of the usable involute."""
    undercut: bool

    @property
    def base_pitch_m(self) -> float:
        """p_b = 2 pi r_b / z = pi m cos(alpha)."""
        return 2.0 * math.pi * self.base_radius_m / self.teeth

    @property
    def half_base_angle_rad(self) -> float:
        """theta_b = pi/(2z) + inv(alpha): half angular thickness of an external tooth at the
        base circle; for the internal gear, pi/(2z) - inv(alpha) is the offset used in beta."""
        sign = -1.0 if self.internal else 1.0
        return math.pi / (2 * self.teeth) + sign * float(involute(self.pressure_angle_rad))

    # --- tooth profile in the tooth frame --------------------------------------------------
    def roll_parameter(self, radius_m):
        """u = tan(alpha_r) = sqrt((r / r_b)^2 - 1) of the flank point at ``radius_m``."""
        r = np.asarray(radius_m, dtype=float)
        return np.sqrt(np.maximum((r / self.base_radius_m) ** 2 - 1.0, 0.0))

    def half_angle(self, u):
        """Polar angle psi of the flank point from the tooth centreline."""
        u = np.asarray(u, dtype=float)
        inv_r = u - np.arctan(u)
        if self.internal:
            return math.pi / (2 * self.teeth) - float(involute(self.pressure_angle_rad)) + inv_r
        return self.half_base_angle_rad - inv_r

    def flank_point(self, u):
        """(x, h): centreline coordinate and half-thickness of the flank point (eq. 4.19-4.20)."""
        u = np.asarray(u, dtype=float)
        r = self.base_radius_m * np.sqrt(1.0 + u * u)
        psi = self.half_angle(u)
        return r * np.cos(psi), r * np.sin(psi)

    def flank_point_derivative(self, u):
        """(dx/du, dh/du) of ``flank_point``."""
        u = np.asarray(u, dtype=float)
        s = np.sqrt(1.0 + u * u)
        r = self.base_radius_m * s
        dr = self.base_radius_m * u / s
        dpsi = u * u / (1.0 + u * u) * (1.0 if self.internal else -1.0)
        psi = self.half_angle(u)
        return dr * np.cos(psi) - r * np.sin(psi) * dpsi, dr * np.sin(psi) + r * np.cos(psi) * dpsi

    def load_angle(self, u):
        """beta: angle of the contact force to the normal of the centreline."""
        u = np.asarray(u, dtype=float)
        return u + self.half_base_angle_rad if self.internal else u - self.half_base_angle_rad

    def thesis_profile(self, beta):
        """The thesis's parametrisation x(alpha_m), h(alpha_m) (eq. 4.19-4.20, external gears):
        x = r_b[(a + theta_b) sin a + cos a], h = r_b[(a + theta_b) cos a - sin a]."""
        b = np.asarray(beta, dtype=float)
        tb = self.half_base_angle_rad
        return (self.base_radius_m * ((b + tb) * np.sin(b) + np.cos(b)),
                self.base_radius_m * ((b + tb) * np.cos(b) - np.sin(b)))


def profile_angle_at_centreline_distance(gear: GearGeometry, x_m: float) -> float:
    """Solve r_b[(a + theta_b) sin a + cos a] = x for a (eq. 4.21-4.23) with Brent's method.

    The left side is increasing for a > -theta_b (its minimum, r_b cos theta_b, is the base
    circle), so the bracket [-theta_b, pi/2] holds exactly one root for reachable ``x``.
    """
    if gear.internal:
        raise ValueError("profile_angle_at_centreline_distance: defined for external gears only")
    tb = gear.half_base_angle_rad
    x_min = gear.base_radius_m * math.cos(tb)

    def f(a: float) -> float:
        return float(gear.thesis_profile(a)[0]) - x_m

    if x_m < x_min:
        raise ValueError(
            f"x_m: value {x_m!r} m lies below the involute's start at the base circle "
            f"({x_min!r} m along the centreline)"
        )
    if x_m == x_min:
        return -tb
    return brentq(f, -tb, math.pi / 2, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def _rack_form_roll(gs: "GearSet", z: int) -> float:
    """Signed distance rho_F of the form point from the interference point T, along the line of
    action of generation: rho_F = r sin(alpha) - h_FfP / sin(alpha), with the straight part of
    the rack flank ending h_FfP = h_fP - rho_fP (1 - sin alpha) below the datum line.
    Negative means undercut (ISO 21771 rack generation)."""
    m = gs.module_m
    a = gs.pressure_angle_rad
    r = 0.5 * m * z
    h_ffp = gs.dedendum_coefficient * m - gs.rack_tip_radius_coefficient * m * (1.0 - math.sin(a))
    return r * math.sin(a) - h_ffp / math.sin(a)


def gear_geometry(gs: "GearSet", gear: str) -> GearGeometry:
    """Radii of ``gear`` ('sun', 'planet', 'ring') of the gear set."""
    z = gs.teeth(gear)
    m, a = gs.module_m, gs.pressure_angle_rad
    r = 0.5 * m * z
    rb = r * math.cos(a)
    if gear == "ring":
        tip = r - gs.ring_addendum_coefficient * m
        root = r + gs.dedendum_coefficient * m
        # internal gear cut by a pinion-type cutter: the involute is taken up to the root circle
        return GearGeometry(gear, z, True, m, a, r, rb, tip, root, root, False)
    tip = r + gs.addendum_coefficient * m
    root = r - gs.dedendum_coefficient * m
    rho_f = _rack_form_roll(gs, z)
    form = math.hypot(rb, max(rho_f, 0.0))
    return GearGeometry(gear, z, False, m, a, r, rb, tip, root, form, rho_f < 0.0)


@dataclass(frozen=True)
class MeshGeometry:
    """Path of contact of one mesh: gear 1 (sun or planet) with gear 2 (planet or ring)."""

    name: str
    gear1: GearGeometry
    gear2: GearGeometry
    centre_distance_m: float
    line_of_action_m: float
    """T1T2: distance between the base-circle tangency points."""
    rho1_start_m: float
    rho1_end_m: float
    rho1_pitch_m: float

    @property
    def internal(self) -> bool:
        return self.gear2.internal

    @property
    def base_pitch_m(self) -> float:
        return self.gear1.base_pitch_m

    @property
    def contact_length_m(self) -> float:
        return self.rho1_end_m - self.rho1_start_m

    @property
    def contact_ratio(self) -> float:
        """Transverse contact ratio eps_alpha = contact length / base pitch."""
        return self.contact_length_m / self.base_pitch_m

    @property
    def approach_length_m(self) -> float:
        """Start of contact to pitch point."""
        return self.rho1_pitch_m - self.rho1_start_m

    @property
    def recess_length_m(self) -> float:
        """Pitch point to end of contact."""
        return self.rho1_end_m - self.rho1_pitch_m

    def rho2(self, rho1):
        """Radius of curvature of gear 2 at the contact point: T1T2 - rho1 (external) or
        rho1 + T1T2 (internal, both tangency points on the same side)."""
        rho1 = np.asarray(rho1, dtype=float)
        return rho1 + self.line_of_action_m if self.internal else self.line_of_action_m - rho1

    def rho1_at(self, xi):
        """Contact position on gear 1 for the mesh-cycle coordinate xi (0 = start of contact)."""
        return self.rho1_start_m + np.asarray(xi, dtype=float) * self.base_pitch_m

    def contact_radii(self, xi):
        """Radii of the contact point on gear 1 and on gear 2."""
        rho1 = self.rho1_at(xi)
        return (np.hypot(self.gear1.base_radius_m, rho1),
                np.hypot(self.gear2.base_radius_m, self.rho2(rho1)))

    def reduced_radius_of_curvature(self, xi):
        """R' = 1/(1/rho1 + 1/rho2) (external); 1/(1/rho1 - 1/rho2) for the concave ring flank."""
        rho1 = self.rho1_at(xi)
        rho2 = self.rho2(rho1)
        return 1.0 / (1.0 / rho1 - 1.0 / rho2) if self.internal else 1.0 / (1.0 / rho1 + 1.0 / rho2)

    def interference(self) -> list[str]:
        """Reasons the path of contact leaves a usable involute (empty list: valid)."""
        problems = []
        g1, g2 = self.gear1, self.gear2
        rho1_form = math.sqrt(max(g1.form_radius_m**2 - g1.base_radius_m**2, 0.0))
        if self.rho1_start_m < 0.0:
            problems.append(
                f"{self.name}: the {g2.name} tip reaches {g1.name} below its base circle "
                f"(contact starts {-self.rho1_start_m * 1e3:.3f} mm beyond the interference point)"
            )
        elif self.rho1_start_m < rho1_form - 1e-12:
            problems.append(
                f"{self.name}: contact starts on {g1.name} below its form circle "
                f"(radius {math.hypot(g1.base_radius_m, self.rho1_start_m) * 1e3:.4f} mm < form "
                f"{g1.form_radius_m * 1e3:.4f} mm)"
            )
        if not self.internal:
            rho2_end = self.rho2(self.rho1_end_m)
            rho2_form = math.sqrt(max(g2.form_radius_m**2 - g2.base_radius_m**2, 0.0))
            if rho2_end < 0.0:
                problems.append(
                    f"{self.name}: the {g1.name} tip reaches {g2.name} below its base circle"
                )
            elif rho2_end < rho2_form - 1e-12:
                problems.append(f"{self.name}: contact ends on {g2.name} below its form circle")
        else:
            if g2.tip_radius_m <= g2.base_radius_m:
                problems.append(f"{self.name}: the ring tip circle lies inside its base circle")
        if self.contact_ratio < 1.0:
            problems.append(f"{self.name}: contact ratio {self.contact_ratio:.3f} < 1")
        return problems


def _external_mesh(name: str, g1: GearGeometry, g2: GearGeometry) -> MeshGeometry:
    a = g1.pitch_radius_m + g2.pitch_radius_m
    t1t2 = a * math.sin(g1.pressure_angle_rad)
    start = t1t2 - math.sqrt(g2.tip_radius_m**2 - g2.base_radius_m**2)
    end = math.sqrt(g1.tip_radius_m**2 - g1.base_radius_m**2)
    pitch = g1.pitch_radius_m * math.sin(g1.pressure_angle_rad)
    return MeshGeometry(name, g1, g2, a, t1t2, start, end, pitch)


def _internal_mesh(name: str, g1: GearGeometry, g2: GearGeometry) -> MeshGeometry:
    a = g2.pitch_radius_m - g1.pitch_radius_m
    t1t2 = a * math.sin(g1.pressure_angle_rad)
    # contact from the ring tip circle (inside) to the planet tip circle
    start = math.sqrt(max(g2.tip_radius_m**2 - g2.base_radius_m**2, 0.0)) - t1t2
    end = math.sqrt(g1.tip_radius_m**2 - g1.base_radius_m**2)
    pitch = g1.pitch_radius_m * math.sin(g1.pressure_angle_rad)
    return MeshGeometry(name, g1, g2, a, t1t2, start, end, pitch)


def sun_planet_mesh(gs: "GearSet") -> MeshGeometry:
    """External mesh, sun (gear 1, driving) with a planet (gear 2)."""
    return _external_mesh("sun-planet", gear_geometry(gs, "sun"), gear_geometry(gs, "planet"))


def planet_ring_mesh(gs: "GearSet") -> MeshGeometry:
    """Internal mesh, planet (gear 1) with the ring (gear 2)."""
    return _internal_mesh("planet-ring", gear_geometry(gs, "planet"), gear_geometry(gs, "ring"))


def check_gear_set(gs: "GearSet") -> None:
    """Raise ValueError if a gear is undercut or a mesh interferes (PHYSICS.md section 2)."""
    for gear in ("sun", "planet"):
        g = gear_geometry(gs, gear)
        if g.undercut:
            raise ValueError(
                f"GearSet.{gear}_teeth: value {g.teeth} is undercut by the basic rack "
                f"(rack tip radius {gs.rack_tip_radius_coefficient} m, dedendum "
                f"{gs.dedendum_coefficient} m): the rack's straight flank reaches "
                f"{-_rack_form_roll(gs, g.teeth) * 1e3:.4f} mm below the interference point; "
                "use more teeth, a larger rack tip radius or a positive profile shift"
            )
    for mesh, fieldname in ((sun_planet_mesh(gs), "addendum_coefficient"),
                            (planet_ring_mesh(gs), "ring_addendum_coefficient")):
        problems = mesh.interference()
        if problems:
            value = getattr(gs, fieldname)
            raise ValueError(
                f"GearSet.{fieldname}: value {value} gives an invalid {mesh.name} mesh: "
                + "; ".join(problems)
            )


def max_valid_ring_addendum_coefficient(gs: "GearSet") -> float:
    """Largest ring addendum coefficient whose tip circle keeps the contact on the planet's
    usable involute (at or above its form circle)."""
    planet = gear_geometry(gs, "planet")
    ring_r = gs.pitch_radius_m("ring")
    rb_r = ring_r * math.cos(gs.pressure_angle_rad)
    t1t2 = (ring_r - planet.pitch_radius_m) * math.sin(gs.pressure_angle_rad)
    rho1_form = math.sqrt(max(planet.form_radius_m**2 - planet.base_radius_m**2, 0.0))
    tip_min = math.hypot(rb_r, rho1_form + t1t2)
    return (ring_r - tip_min) / gs.module_m
