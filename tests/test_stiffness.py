"""Mesh stiffness against independent references (PHYSICS.md section 5)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from simulator.gearbox import GearboxModel
from simulator.geometry import gear_geometry, planet_ring_mesh, sun_planet_mesh
from simulator.params import preset
from simulator.stiffness import (
    ToothBeam,
    build_stiffness_tables,
    constant_mesh_stiffness,
    fourier_mesh_stiffness,
    iso6336_mesh_stiffness,
    iso6336_single_pair_stiffness,
    kuang_yang_pair_stiffness,
    ligament_depth_m,
    pair_stiffness,
    tooth_compliance,
)


@pytest.fixture(scope="module")
def tables():
    return {name: build_stiffness_tables(preset(name)) for name in ("thesis", "ema")}


# --- an independent implementation of eq. 4.8-4.10 with eq. 4.19-4.20 and scipy's quad -------


def _reference_compliances(name, contact_radius_m, crack_depth_m=0.0):
    """Thesis parametrisation: x(a) = r_b[(a + tb) sin a + cos a], h(a) = r_b[(a + tb) cos a - sin a],
    the straight segment from the root circle to the base circle with h = h(-tb), load at the
    involute point of the given radius with its force angle beta = tan(arccos(r_b/r)) - tb."""
    p = preset(name)
    gs, mat = p.gear_set, p.material
    e, g, w = mat.youngs_modulus_pa, mat.shear_modulus_pa, gs.face_width_m
    z, m, alpha = gs.sun_teeth, gs.module_m, gs.pressure_angle_rad
    rb = z * m / 2 * math.cos(alpha)
    rd = z * m / 2 - 1.25 * m
    tb = math.pi / (2 * z) + math.tan(alpha) - alpha
    x = lambda a: rb * ((a + tb) * math.sin(a) + math.cos(a))  # noqa: E731
    h = lambda a: rb * ((a + tb) * math.cos(a) - math.sin(a))  # noqa: E731
    dxda = lambda a: rb * (a + tb) * math.cos(a)  # noqa: E731
    beta = math.tan(math.acos(rb / contact_radius_m)) - tb
    d, hp = x(beta), h(beta)
    hc = h(-tb)
    hq = hc - crack_depth_m if crack_depth_m else math.inf  # crack across the tooth (90 deg)
    t = lambda hx: hx + min(hx, hq)  # noqa: E731

    def terms(xs, hx):
        area, inertia = t(hx) * w, t(hx) ** 3 * w / 12
        bend = ((d - xs) * math.cos(beta) - hp * math.sin(beta)) ** 2 / (e * inertia)
        return bend, 1.2 * math.cos(beta) ** 2 / (g * area), math.sin(beta) ** 2 / (e * area)

    out = []
    for k in range(3):
        straight = quad(lambda xs: terms(xs, hc)[k], rd, x(-tb), epsabs=0, epsrel=1e-12)[0]
        inv = quad(lambda a: terms(x(a), h(a))[k] * dxda(a), -tb, beta, epsabs=0, epsrel=1e-12,
                   limit=200)[0]
        out.append(straight + inv)
    return dict(zip(("bending", "shear", "axial"), out))


@pytest.mark.parametrize("name", ["thesis", "ema"])
@pytest.mark.parametrize("crack", [0.0, 0.4])
def test_tooth_compliance_matches_an_independent_quadrature(name, crack):
    p = preset(name)
    gs = p.gear_set
    sun = gear_geometry(gs, "sun")
    beam = ToothBeam.of(sun, gs.sun_bore_radius_m)
    crack_m = crack * beam.root_half_thickness_m  # 40 % of the root half-thickness
    radii = np.linspace(sun.base_radius_m * 1.03, sun.tip_radius_m, 4)
    ours = tooth_compliance(beam, sun.roll_parameter(radii), p.material, gs.face_width_m, crack_m)
    for i, r in enumerate(radii):
        ref = _reference_compliances(name, r, crack_m)
        for key in ("bending", "shear", "axial"):
            assert ours[key][i] == pytest.approx(ref[key], rel=1e-8), (key, r)


def test_gauss_quadrature_converges_with_refinement():
    p = preset("thesis")
    sp = sun_planet_mesh(p.gear_set)
    xi = np.linspace(0.0, sp.contact_ratio, 7)[:-1]
    for depth in (0.0, 3e-3, 6e-3):  # healthy, crack below and past the centreline
        k = {n: pair_stiffness(p, sp, xi, depth, gauss_order=n) for n in (6, 12, 24, 48)}
        err = [np.max(np.abs(k[n] / k[48] - 1)) for n in (6, 12, 24)]
        assert err[0] > err[2] and err[2] < 1e-9, (depth, err)


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_healthy_stiffness_is_in_the_iso_6336_method_b_order(name, tables):
    """ISO 6336-1 method B is an empirical estimate (C_M = 0.8, C_R = 1); the potential-energy
    model is expected to land within +-25 % of c' (single pair) and c_gamma (mesh)."""
    gs = preset(name).gear_set
    sp, rp = sun_planet_mesh(gs), planet_ring_mesh(gs)
    t = tables[name]
    assert t.mean_mesh_sun_planet() / iso6336_mesh_stiffness(gs, sp) == pytest.approx(1.0, abs=0.25)
    assert t.mean_mesh_planet_ring() / iso6336_mesh_stiffness(gs, rp) == pytest.approx(1.0, abs=0.25)
    single_max = t.sun_planet_pair_n_per_m[0].max()
    assert single_max / iso6336_single_pair_stiffness(gs, sp) == pytest.approx(1.0, abs=0.25)


def test_iso_reference_values_of_physics_md():
    gs = preset("thesis").gear_set
    sp = sun_planet_mesh(gs)
    assert iso6336_single_pair_stiffness(gs, sp) == pytest.approx(2.78e8, rel=2e-3)
    assert iso6336_mesh_stiffness(gs, sp) == pytest.approx(3.88e8, rel=2e-3)
    ema = preset("ema").gear_set
    assert iso6336_mesh_stiffness(ema, sun_planet_mesh(ema)) == pytest.approx(9.6e7, rel=5e-3)
    assert iso6336_mesh_stiffness(ema, planet_ring_mesh(ema)) == pytest.approx(1.27e8, rel=5e-3)


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_cracked_pair_decreases_monotonically_to_zero_at_the_critical_depth(name, tables):
    t = tables[name]
    rows = t.sun_planet_pair_n_per_m
    assert np.all(np.diff(rows, axis=0) <= 1e-9 * rows[0].max())  # every xi, every depth step
    means = [t.mean_pair(d) for d in t.crack_depths_m]
    assert np.all(np.diff(means) < 0)
    assert means[-1] == 0.0 and np.all(rows[-1] == 0.0)
    # sanity (PHYSICS.md): a crack through half the root thickness cuts tens of percent
    half = t.mean_pair(0.5 * t.critical_crack_depth_m) / means[0]
    assert 0.5 < half < 0.9


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_ligament_depth_is_the_gearbox_tables_critical_depth(name):
    """The cheap beam-only ligament depth equals the stiffness tables' critical depth bit for bit."""
    p = preset(name)
    assert ligament_depth_m(p) == GearboxModel(p).tables.critical_crack_depth_m
    p60 = p.replace(crack_angle_deg=60.0)
    assert ligament_depth_m(p60) == build_stiffness_tables(p60, crack_depths_m=[0.0]).critical_crack_depth_m


def test_critical_depth_from_the_ligament():
    p = preset("thesis")
    beam = ToothBeam.of(gear_geometry(p.gear_set, "sun"), p.gear_set.sun_bore_radius_m)
    # PHYSICS.md: h_c = r_b theta_b = 4.32 mm, critical depth about 8.6 mm at 90 deg
    assert beam.root_half_thickness_m == pytest.approx(4.32e-3, rel=3e-3)
    t = build_stiffness_tables(p, crack_depths_m=[0.0])
    assert t.critical_crack_depth_m == pytest.approx(8.6e-3, rel=5e-3)
    p60 = p.replace(crack_angle_deg=60.0)
    t60 = build_stiffness_tables(p60, crack_depths_m=[0.0])
    assert t60.critical_crack_depth_m == pytest.approx(t.critical_crack_depth_m / math.sin(math.radians(60)))


def test_sections_of_zero_thickness_carry_nothing():
    """Past q0 = h_c + h_tip the straight-line rule leaves no material near the tip."""
    p = preset("thesis")
    sp = sun_planet_mesh(p.gear_set)
    xi = np.linspace(0, sp.contact_ratio, 200)
    k = pair_stiffness(p, sp, xi, crack_depth_m=7.5e-3)
    assert np.all(np.isfinite(k)) and np.all(k >= 0)
    assert k[0] > 0 and k[-1] == 0.0  # contact near the root still carried, near the tip not


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_healthy_mesh_is_periodic_with_the_mesh_period(name, tables):
    t = tables[name]
    # random sample points: a regular grid can land exactly on a contact start, where the
    # stiffness jumps and round-off decides the side
    phi = np.random.default_rng(1).uniform(0, 2 * math.pi, 4001)
    period = 2 * math.pi / t.z_sun
    for n in range(t.n_planets):
        np.testing.assert_allclose(t.sun_planet_mesh(phi + period, n), t.sun_planet_mesh(phi, n), rtol=1e-9)
    theta = np.random.default_rng(2).uniform(0, 2 * math.pi / 3, 4001)
    np.testing.assert_allclose(t.planet_ring_mesh(theta + 2 * math.pi / t.z_ring),
                               t.planet_ring_mesh(theta), rtol=1e-9)


def test_planet_curves_are_the_same_curve_shifted_by_the_phasing(tables):
    t = tables["ema"]  # 20/19/58: sequentially phased, shifts of 1/3 and 2/3 of a mesh cycle
    phi = np.linspace(0, 2 * math.pi / t.z_sun, 3001)
    k0 = t.sun_planet_mesh(phi, 0)
    for n, psi in enumerate(t.planet_angles_rad):
        shift_cycles = (t.z_sun * psi / (2 * math.pi)) % 1.0
        assert shift_cycles == pytest.approx([0, 2 / 3, 1 / 3][n])
        np.testing.assert_allclose(t.sun_planet_mesh(phi + psi, n), k0, rtol=1e-9)
        if n:
            assert np.max(np.abs(t.sun_planet_mesh(phi, n) - k0)) > 0.1 * k0.max()
    th = np.linspace(0, 2 * math.pi / t.z_ring, 3001)
    r0 = t.planet_ring_mesh(th, 0)
    for n, psi in enumerate(t.planet_angles_rad):
        np.testing.assert_allclose(t.planet_ring_mesh(th - psi, n), r0, rtol=1e-9)
    thesis = tables["thesis"]  # 18/18/54: all planets in phase
    np.testing.assert_allclose(thesis.sun_planet_mesh(phi, 1), thesis.sun_planet_mesh(phi, 0), rtol=1e-9)


def test_cracked_tooth_meets_each_planet_once_per_relative_revolution(tables):
    t = tables["ema"]
    depth = t.crack_depths_m[25]
    phi = np.linspace(0, 2 * math.pi, 200001)[:-1]
    healthy_min = t.sun_planet_mesh(phi, 0).min()
    for n, psi in enumerate(t.planet_angles_rad):
        low = t.sun_planet_mesh(phi, n, depth) < healthy_min - 1e-6 * healthy_min
        starts = np.count_nonzero(low & ~np.roll(low, 1))
        assert starts == 1
        # the event begins when tooth 0 enters planet n's mesh, at phi = psi_n
        first = phi[np.argmax(low)]
        assert (first - psi) % (2 * math.pi) < 2 * math.pi / t.z_sun * t.contact_ratio_sun_planet


def test_mesh_mean_equals_the_pair_integral(tables):
    t = tables["ema"]
    phi = np.linspace(0, 2 * math.pi / t.z_sun, 200001)[:-1]
    assert t.sun_planet_mesh(phi, 0).mean() == pytest.approx(t.mean_mesh_sun_planet(), rel=1e-4)
    th = np.linspace(0, 2 * math.pi / t.z_ring, 200001)[:-1]
    assert t.planet_ring_mesh(th, 2).mean() == pytest.approx(t.mean_mesh_planet_ring(), rel=1e-4)


def test_table_interpolation_is_exact_at_the_nodes():
    p = preset("ema")
    depths = [0.0, 2e-4, 5e-4]
    t = build_stiffness_tables(p, crack_depths_m=depths, n_xi=65)
    sp = sun_planet_mesh(p.gear_set)
    xi = np.linspace(0, sp.contact_ratio, 65)
    for d in depths:
        np.testing.assert_allclose(t.sun_planet_pair(xi, d), pair_stiffness(p, sp, xi, d), rtol=1e-12)
    mid = t.sun_planet_pair(xi, 3.5e-4)
    assert np.all(mid <= t.sun_planet_pair(xi, 2e-4) + 1) and np.all(mid >= t.sun_planet_pair(xi, 5e-4) - 1)
    with pytest.raises(ValueError, match=r"crack_depth_m: value 0.001 m outside the table range"):
        t.sun_planet_pair(xi, 1e-3)


def test_kuang_yang_fit_agrees_with_potential_energy_within_the_fits_scatter():
    for name in ("thesis", "ema"):
        p = preset(name)
        sp = sun_planet_mesh(p.gear_set)
        xi_pitch = sp.approach_length_m / sp.base_pitch_m
        ky = float(kuang_yang_pair_stiffness(p, sp, xi_pitch))
        pe = float(pair_stiffness(p, sp, xi_pitch)[0])
        assert ky / pe == pytest.approx(1.0, abs=0.2), name
    with pytest.raises(ValueError, match="kuang_yang"):
        build_stiffness_tables(preset("ema"), crack_depths_m=[0.0, 1e-4], method="kuang_yang")


def test_constant_and_fourier_forms():
    gs = preset("ema").gear_set
    sp = sun_planet_mesh(gs)
    xi = np.linspace(0, 1, 20001)[:-1]
    k_const = constant_mesh_stiffness(gs, sp)
    assert fourier_mesh_stiffness(gs, sp, xi).mean() == pytest.approx(k_const, rel=1e-9)
    # the series converges (in L2) to the single/double-pair rectangle about the same mean
    step = iso6336_single_pair_stiffness(gs, sp)
    duty = sp.contact_ratio - 1
    rect = k_const - step * duty + step * (xi < duty)
    errs = [np.sqrt(np.mean((fourier_mesh_stiffness(gs, sp, xi, h) - rect) ** 2)) for h in (1, 5, 50)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.05 * step


def test_friction_variant_lowers_the_sun_planet_stiffness():
    """Thesis Fig. 4.14-4.15: the sun-planet pair stiffness falls as mu grows."""
    p = preset("thesis")
    sp = sun_planet_mesh(p.gear_set)
    xi = np.linspace(0, sp.contact_ratio, 101)
    means = [pair_stiffness(p, sp, xi, friction_coefficient=mu).mean() for mu in (0.0, 0.1, 0.2, 0.3)]
    assert np.all(np.diff(means) < 0)
    with pytest.raises(ValueError, match="approach"):
        tooth_compliance(ToothBeam.of(sp.gear1, 1e-2), [1.0], p.material, 0.025, friction_coefficient=0.1)
