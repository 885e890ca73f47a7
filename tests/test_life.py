"""Run-to-failure life (simulator/life.py; PHYSICS.md section 7, EMA-PARAMETERS.md sections 6, 8).

References are independent of the life integrator: ``crack.cycles_to_grow`` (adaptive RK45 of
dN/da, tested in tests/test_crack.py), scipy ``quad`` of 1/(da/dN) with the rate written out
here, ``crack.critical_crack_depth_m`` / ``threshold_crack_depth_m`` (brentq), the Paris
relation N ~ 1/C, the sheet's worked ISO 6336-3 example, ``missions.engagement_loads`` for the
spectrum, and a quasi-static load share computed here from the stiffness tables.

The integrator grows the crack one engagement (= one cycle) at a time, a_{k+1} = a_k + da/dN(a_k).
That discrete map and the continuous integral differ by about (1/2) ln(rate_end/rate_start)
cycles (the Euler error summed over the life): a few cycles, so comparisons use lives of
thousands of cycles, where a few cycles are < 0.2 %, inside the 0.5 % tolerance.
"""

import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad

from simulator import crack
from simulator.crack import CrackGrowthMaterial
from simulator.life import (
    LifeScenario,
    _geometry_factor,
    _MissionSpectra,
    crack_grow_summary,
    draw_flight_spectra,
    dynamic_load_table,
    life_summary,
    root_stress_model,
    scenario_dynamic_load,
    simulate_life,
)
from simulator.gearbox import GearboxCase, GearboxModel
from simulator.missions import engagement_loads
from simulator.params import preset
from simulator.stiffness import ligament_depth_m

EMA = CrackGrowthMaterial.ema()
A_CHECK_FH = 750.0  # EMA-PARAMETERS.md section 6
NO_SCATTER = dict(initial_flaw_scatter=0.0, log10_c_scatter=0.0, delta_k0_scatter=0.0, snapshot_points=())


def bench(stress_pa, a0_m, **kw):
    """Constant-amplitude scenario: one stress level, no scatter."""
    return LifeScenario(**{**NO_SCATTER, "constant_stress_range_pa": stress_pa, "initial_flaw_m": a0_m,
                           "constant_cycles_per_flight": 1000, **kw})


@pytest.fixture(scope="module")
def width_m():
    return root_stress_model("ema").section_width_m


@pytest.fixture(scope="module")
def ligament_m():
    return ligament_depth_m(preset("ema"))


@pytest.fixture(scope="module")
def ema_model():
    return GearboxModel(preset("ema"))


def tada(x):
    """Tada-Paris-Irwin single edge crack, written out here (handbook form)."""
    h = math.pi * x / 2
    return math.sqrt(math.tan(h) / h) * (0.752 + 2.02 * x + 0.37 * (1 - math.sin(h)) ** 3) / math.cos(h)


# --------------------------------------------------------------------------------------
# Stress chain and spectrum
# --------------------------------------------------------------------------------------


def test_root_stress_matches_the_sheet_worked_example():
    """EMA-PARAMETERS.md section 8 steps 5, 9-12: s_Fn 1.556 mm, Y_F Y_S 3.053, and at the rated
    T_sun = 2.104 N m sigma_F0 = 87.6 N / (6 x 0.8 mm^2) x 3.053 = 55.8 MPa (3 digits)."""
    m = root_stress_model("ema")
    assert m.section_width_m == pytest.approx(1.556e-3, abs=0.5e-6)
    assert m.y_f * m.y_s == pytest.approx(3.053, abs=5e-4)
    assert float(m.nominal_stress_pa(2.104)) == pytest.approx(55.8e6, rel=1e-3)
    assert float(m.nominal_stress_pa(-1.0)) == 0.0  # the other flank: no tension at the cracked root


def test_geometry_factor_kernel_matches_crack_module():
    x = np.linspace(1e-6, 0.95, 301)
    ours = np.array([_geometry_factor(v, 0) for v in x])
    np.testing.assert_allclose(ours, crack.edge_crack_factor_tada(x), rtol=1e-12)
    np.testing.assert_allclose(ours, [tada(v) for v in x], rtol=1e-12)
    cubic = np.array([_geometry_factor(v, 1) for v in x])
    np.testing.assert_allclose(cubic, crack.edge_crack_factor(x), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("level", ["light", "moderate", "severe"])
def test_fast_gust_spectrum_is_engagement_loads(level):
    """The life model's cached gust filters give exactly missions.engagement_loads(rng=...)."""
    spectra = _MissionSpectra(LifeScenario(), root_stress_model("ema"))
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    ours, _ = spectra.carrier_torque_nm(level, 0.37, r1)
    ref = engagement_loads(spectra.profiles[level], 3.9, 3, phase=0.37, rng=r2)
    np.testing.assert_array_equal(ours, ref.carrier_torque_nm)
    assert r1.random() == r2.random()  # same number of draws consumed
    calm = engagement_loads(spectra.profiles[level], 3.9, 3, phase=0.37)
    assert np.abs(ours - calm.carrier_torque_nm).max() > 0.05  # the gusts reach the moves


def test_public_flight_spectra_are_the_flights_the_life_grows_with():
    """draw_flight_spectra with the life's flight stream (the second child of SeedSequence(seed),
    module docstring) gives the flights simulate_life grew: with a fixed K_dyn its recorded peak
    stress of flight k is K_dyn x the peak root stress of the k-th drawn flight; and
    scenario_dynamic_load is the table the life used."""
    sc = LifeScenario(dynamic_load_factor=0.8, max_flights=25, snapshot_points=(), seed=5)
    life = simulate_life(sc)
    flights = draw_flight_spectra(sc, 25, np.random.default_rng(np.random.SeedSequence(5).spawn(3)[1]))
    n = int(life.flight_index[-1])
    peaks = np.array([0.8 * f.stress_pa.max() for f in flights[:n]])
    np.testing.assert_allclose(life.peak_stress_pa[1:n + 1], peaks, rtol=1e-12)
    assert all(f.stress_pa.size == f.sun_torque_nm.size == 911 for f in flights)
    np.testing.assert_array_equal(scenario_dynamic_load(sc).factors, life.dynamic_load.factors)
    np.testing.assert_array_equal(scenario_dynamic_load(LifeScenario(snapshot_points=())).factors,
                                  dynamic_load_table().factors)
    with pytest.raises(ValueError, match="n_flights"):
        draw_flight_spectra(sc, -1, np.random.default_rng(0))


# --------------------------------------------------------------------------------------
# Constant amplitude against independent integrations
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["nasgro", "paris"])
@pytest.mark.parametrize("stress_pa, a0_m, critical_m, reason", [
    (120e6, 0.3e-3, None, "k_c"),  # K_c (1.208 mm) before the 1.403 mm ligament
    (30e6, 0.8e-3, None, "ligament"),  # K_max at the ligament 1.403 mm is 71.0 < K_c = 74.72
    (60e6, 0.5e-3, 1.0e-3, "ligament"),  # a prescribed critical depth
])
def test_constant_amplitude_reproduces_cycles_to_grow(law, stress_pa, a0_m, critical_m, reason, width_m, ligament_m):
    res = simulate_life(bench(stress_pa, a0_m, law=law, critical_depth_m=critical_m))
    ref = crack.cycles_to_grow(a0_m, critical_m or ligament_m, stress_pa, 0.0, EMA, width_m, law,
                               crack.edge_crack_factor_tada)
    assert res.failure_reason == reason
    assert res.cycles_to_failure > 3000  # a few cycles of discrete-map difference stay < 0.2 %
    assert res.cycles_to_failure == pytest.approx(ref.cycles, rel=5e-3)
    assert res.critical_depth_m == pytest.approx(ref.a_final_m, rel=1e-9)
    assert res.flights_to_failure == pytest.approx(res.cycles_to_failure / 1000.0, rel=1e-12)
    assert res.hours_to_failure == pytest.approx(res.flights_to_failure * 1.0, rel=1e-12)


def test_paris_life_against_quad(width_m):
    """Paris: N = int da / (C (Y dS sqrt(pi a))^n) up to the K_c depth Y dS sqrt(pi a) = K_c
    (both with Y written out here; scipy quad and brentq)."""
    from scipy.optimize import brentq

    stress, a0 = 60e6, 0.5e-3
    res = simulate_life(bench(stress, a0, law="paris"))

    def k_max(a):
        return tada(a / width_m) * stress * 1e-6 * math.sqrt(math.pi * a)

    a_kc = brentq(lambda a: k_max(a) - EMA.k_c_mpa_sqrt_m, a0, 0.99 * width_m, xtol=1e-15)
    ref, _ = quad(lambda a: 1.0 / (EMA.paris_c * k_max(a) ** EMA.paris_n), a0, a_kc, epsabs=0.0, epsrel=1e-10,
                  limit=200)
    assert res.failure_reason == "k_c"
    assert res.critical_depth_m == pytest.approx(a_kc, rel=1e-9)
    assert res.cycles_to_failure == pytest.approx(ref, rel=5e-3)


def test_below_threshold_spectrum_does_not_grow(width_m):
    stress, a0 = 20e6, 0.3e-3
    assert crack.threshold_crack_depth_m(stress, 0.0, EMA, width_m, crack.edge_crack_factor_tada) > a0
    res = simulate_life(bench(stress, a0, max_flights=50))
    assert res.failure_reason == "runout"
    assert np.all(res.depth_m == a0)
    assert res.growing_engagements.sum() == 0
    assert math.isinf(res.cycles_to_failure)
    summary = life_summary(res)
    assert summary["cycles_to_failure"] is None and summary["flights_to_failure"] is None
    assert summary["below_threshold_fraction"] == 1.0


def test_failure_cycles_are_interpolated_not_quantised():
    """Halving the cycles per flight leaves the cycles to failure unchanged (< 0.5 %; in fact
    to the cycle), doubles the flights, and the failure falls inside a flight."""
    full = simulate_life(bench(60e6, 0.5e-3, constant_cycles_per_flight=1000))
    half = simulate_life(bench(60e6, 0.5e-3, constant_cycles_per_flight=500))
    assert half.cycles_to_failure == pytest.approx(full.cycles_to_failure, rel=5e-3)
    assert abs(half.cycles_to_failure - full.cycles_to_failure) < 1.0
    assert half.flights_to_failure == pytest.approx(2.0 * full.flights_to_failure, rel=1e-6)
    frac = full.cycles_to_failure / 1000.0 % 1.0
    assert 1e-6 < frac < 1.0 - 1e-6


def test_k_c_failure_at_the_k_c_depth(width_m):
    """At 300 MPa K_c comes first; the failure depth is crack.critical_crack_depth_m (brentq)."""
    res = simulate_life(bench(300e6, 0.3e-3, max_flights=2))
    a_kc = crack.critical_crack_depth_m(300e6, 0.0, EMA, width_m, crack.edge_crack_factor_tada)
    assert res.failure_reason == "k_c"
    assert res.critical_depth_m == pytest.approx(a_kc, rel=1e-9)
    assert res.critical_depth_m < res.ligament_depth_m


# --------------------------------------------------------------------------------------
# Scatter and determinism
# --------------------------------------------------------------------------------------


def test_same_seed_identical_different_seed_different():
    sc = LifeScenario(seed=11, dynamic_load_factor=0.9)
    a, b = simulate_life(sc), simulate_life(sc)
    for name in ("cycles", "depth_m", "peak_stress_pa", "k_max_mpa_sqrt_m", "growing_engagements"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.cycles_to_failure == b.cycles_to_failure
    other = simulate_life(sc.replace(seed=12))
    assert other.cycles_to_failure != a.cycles_to_failure


def test_c_scatter_gives_lognormal_lives():
    """Paris: N = (1/C) int da / (Y dS sqrt(pi a))^n, so log10 N = const - log10 C and the std
    of log10 N equals sigma_log10C. Per unit: N = K / C + delta, delta the discrete-map offset of
    a few cycles (module docstring), the same for all units because it does not depend on C;
    a straight-line fit of N on 1/C must leave relative residuals < 1e-3 and 0 < delta < 10.
    The sample std of 30 lives must lie in the chi distribution's 99.9 % band (0.59-1.45
    sigma for 29 degrees of freedom), well inside the factor 2."""
    sigma = 0.2
    lives, cs = [], []
    for seed in range(30):
        r = simulate_life(bench(60e6, 0.5e-3, law="paris", log10_c_scatter=sigma, seed=seed))
        lives.append(r.cycles_to_failure)
        cs.append(r.unit_c)
    lives, cs = np.array(lives), np.array(cs)
    k, delta = np.polyfit(1.0 / cs, lives, 1)
    assert np.abs(lives - (k / cs + delta)).max() < 1e-3 * lives.min()
    assert 0.0 < delta < 10.0
    s = np.std(np.log10(lives), ddof=1)
    lo, hi = (math.sqrt(stats.chi2.ppf(q, 29) / 29) for q in (0.0005, 0.9995))
    assert lo * sigma < s < hi * sigma
    assert 0.5 * sigma < s < 2.0 * sigma


# --------------------------------------------------------------------------------------
# The calibrated ema scenario
# --------------------------------------------------------------------------------------


def test_calibrated_ema_life_spans_an_a_check():
    """docs/validation.md "Crack life calibration": the median over units of the flights from
    the 0.55 mm flaw to failure lies within 0.5-2 A-checks (375-1500 FH at 1 FH per flight)."""
    results = [simulate_life(LifeScenario(seed=s)) for s in range(12)]
    hours = np.array([r.hours_to_failure for r in results])
    assert np.all(np.isfinite(hours))
    assert 0.5 * A_CHECK_FH <= np.median(hours) <= 2.0 * A_CHECK_FH
    for r in results:
        assert r.failure_reason in ("ligament", "k_c")
        assert np.all(np.diff(r.depth_m) >= 0.0)  # monotone trajectory
        assert np.all(np.diff(r.cycles) > 0.0)
        assert r.depth_m[-1] == r.critical_depth_m <= r.ligament_depth_m
        assert 0.5 < r.below_threshold_fraction < 1.0  # most of the spectrum does not grow the crack


def test_dynamic_load_factor_against_quasi_static_share(ema_model):
    """K_dyn from the gearbox runs against the quasi-static share computed here from the
    stiffness tables: planet n carries F_n = (T / r_b) k_n / sum k_m with k_n the series
    stiffness of its sun-planet and planet-ring meshes (torsional model, common sun), and the
    cracked tooth its pair's share k_pair / k_mesh of F_n; the peak over a relative revolution.

    Observed (ema, 490 rpm): K_dyn < 1 and falling with depth (0.92 healthy, 0.86, 0.69, 0.43,
    0.11 at 0, 0.3, 0.55, 0.75, 0.9 of the ligament depth, 2 N m), because a softer mesh sheds
    load to the other planets: in single-pair contact the healthy tooth's mesh is at its
    softest, and the crack softens it further. Tolerance 0.05: losses (mesh friction, tare;
    ~3 % at 2 N m, the dynamic run's nominal is the input torque) and the dynamic/filtered peak.
    """
    table = dynamic_load_table()
    k = table.factors
    assert np.all(np.isfinite(k)) and np.all(k > 0.0) and np.all(k <= 1.05)
    assert np.all(np.diff(k, axis=0) < 0.0)  # falls with depth at both torques
    assert np.all(k[:, -1] >= k[:, 0])  # relatively smaller losses at the higher torque

    t, gs = ema_model.tables, ema_model.params.gear_set
    phi = np.linspace(0.0, 2.0 * math.pi, 100001)  # sun relative to carrier
    theta_c = phi / (gs.ratio - 1.0)
    for d, k_dyn in zip(table.depths_m, k[:, -1]):
        k_eff, share = [], []
        for n in range(gs.n_planets):
            k_sp = t.sun_planet_mesh(phi, n, d)
            k_rp = t.planet_ring_mesh(theta_c, n)
            k_eff.append(k_sp * k_rp / (k_sp + k_rp))
            pos = np.mod(gs.sun_teeth * (phi - t.planet_angles_rad[n]) / (2 * math.pi), gs.sun_teeth)
            xi = np.where(pos < gs.sun_teeth - 2, pos, pos - gs.sun_teeth)  # tooth 0's mesh position
            share.append(t.sun_planet_pair(xi, d) / k_sp)
        k_eff, share = np.array(k_eff), np.array(share)
        k_static = float((gs.n_planets * share * k_eff / k_eff.sum(axis=0)).max())
        assert k_dyn == pytest.approx(k_static, abs=0.05)


def test_snapshots_at_life_fractions(ema_model):
    """20 snapshots with a cheap dynamic run each (0.1 s at the snapshot depth); the snapshot
    draws do not change the life."""
    calls = []

    def snap(depth_m, flight_index, rng):
        assert isinstance(rng, np.random.Generator)
        rng.random(100)  # consuming draws must not perturb the life
        calls.append((depth_m, flight_index))
        res = ema_model.simulate(GearboxCase(490.0, 1.5, crack_depth_m=depth_m), 0.1, 8000.0)
        return float(res.signals["output_torque_nm"].mean())

    sc = LifeScenario(seed=2)
    with_snaps = simulate_life(sc, snapshot_fn=snap)
    plain = simulate_life(sc)
    np.testing.assert_array_equal(with_snaps.depth_m, plain.depth_m)
    snaps = with_snaps.snapshots
    assert len(snaps) == len(calls) == 20
    depths = np.array([s.depth_m for s in snaps])
    assert depths[0] == with_snaps.initial_depth_m and np.all(np.diff(depths) >= 0.0)
    assert np.all(np.diff([s.flight_index for s in snaps]) >= 0)
    for s in snaps:
        assert s.cycles == pytest.approx(s.point * with_snaps.cycles_to_failure, rel=1e-12)
        # mean output torque ~ i eta T_in (7.8 N m at 2 N m in the gearbox tests)
        assert 0.9 * 3.9 * 1.5 < s.value < 3.9 * 1.5
    summary = life_summary(with_snaps)
    assert summary["snapshot_count"] == 20
    for key in ("cycles_to_failure", "flights_to_failure", "critical_depth_m", "hours_to_failure",
                "seed", "failure_reason"):
        assert key in summary
    assert summary["critical_depth_m"] == with_snaps.critical_depth_m


def test_depth_snapshots():
    sc = LifeScenario(seed=4, dynamic_load_factor=0.9, snapshot_mode="depth",
                      snapshot_points=(0.6e-3, 0.9e-3, 1.2e-3, 5e-3))
    res = simulate_life(sc)
    got = [s.depth_m for s in res.snapshots]
    np.testing.assert_allclose(got, [0.6e-3, 0.9e-3, 1.2e-3], rtol=1e-9)  # 5 mm is never reached


# --------------------------------------------------------------------------------------
# crack_grow_summary and validation
# --------------------------------------------------------------------------------------


def nasgro_dn_da(a, stress, r, m, width):
    """1/(da/dN), NASGRO eq. 4.40-4.43 written out here (PHYSICS.md section 7)."""
    alpha, s0 = m.constraint_alpha, m.smax_over_sigma0
    a0 = (0.825 - 0.34 * alpha + 0.05 * alpha**2) * math.cos(math.pi * s0 / 2) ** (1 / alpha)
    a1 = (0.415 - 0.071 * alpha) * s0
    a3 = 2 * a0 + a1 - 1
    a2 = 1 - a0 - a1 - a3
    f = max(r, a0 + a1 * r + a2 * r**2 + a3 * r**3)
    dk = tada(a / width) * stress * 1e-6 * math.sqrt(math.pi * a)
    dk_th = (m.delta_k0_mpa_sqrt_m * math.sqrt(a / (a + m.intrinsic_crack_m))
             / ((1 - f) / ((1 - a0) * (1 - r))) ** (1 + m.c_th * r))
    k_max = dk / (1 - r)
    rate = (m.nasgro_c * ((1 - f) / (1 - r) * dk) ** m.nasgro_n * (1 - dk_th / dk) ** m.nasgro_p
            / (1 - k_max / m.k_c_mpa_sqrt_m) ** m.nasgro_q)
    return 1.0 / rate


def test_crack_grow_summary_against_quad(width_m):
    out = crack_grow_summary("nasgro", 0.5e-3, 1.0e-3, 80.0, 0.1)
    ref, _ = quad(nasgro_dn_da, 0.5e-3, 1.0e-3, args=(80e6, 0.1, EMA, width_m), epsabs=0.0, epsrel=1e-10)
    assert out["cycles"] == pytest.approx(ref, rel=5e-3)
    assert out["reason"] == "end_depth" and out["a_final_m"] == 1.0e-3
    assert out["section_width_m"] == pytest.approx(width_m)
    assert out["geometry_factor"] == "tada" and out["law"] == "nasgro" and out["preset"] == "ema"
    assert out["material"]["intrinsic_crack_m"] == EMA.intrinsic_crack_m
    paris = crack_grow_summary("paris", 0.5e-3, 1.0e-3, 80.0, 0.0, section_width_m=2e-3)
    ref_p, _ = quad(lambda a: 1 / (EMA.paris_c * (tada(a / 2e-3) * 80 * math.sqrt(math.pi * a)) ** EMA.paris_n),
                    0.5e-3, 1.0e-3, epsabs=0.0, epsrel=1e-10)
    assert paris["cycles"] == pytest.approx(ref_p, rel=5e-3)
    arrested = crack_grow_summary("nasgro", 0.1e-3, 0.5e-3, 10.0, 0.0)
    assert arrested["reason"] == "arrested" and arrested["cycles"] is None
    thesis = crack_grow_summary("nasgro", 1e-3, 8e-3, 60.0, 0.0, preset="thesis")
    assert 1e4 < thesis["cycles"] < 1e6  # PHYSICS.md section 7 scale check: "of the order of 1e5"


@pytest.mark.parametrize("kwargs, field", [
    (dict(law="forman"), "law"),
    (dict(initial_depth_m=-1e-3), "initial_depth_m"),
    (dict(final_depth_m=0.4e-3), "final_depth_m"),
    (dict(final_depth_m=2e-3), "final_depth_m"),  # beyond the 1.556 mm root chord
    (dict(stress_range_mpa=-5.0), "stress_range_mpa"),
    (dict(stress_range_mpa=float("nan")), "stress_range_mpa"),
    (dict(r_ratio=1.2), "r_ratio"),
    (dict(section_width_m=0.0), "section_width_m"),
    (dict(preset="big"), "preset"),
])
def test_crack_grow_summary_rejects_bad_input(kwargs, field):
    args = dict(law="nasgro", initial_depth_m=0.5e-3, final_depth_m=1.0e-3, stress_range_mpa=80.0, r_ratio=0.0)
    with pytest.raises(ValueError, match=field):
        crack_grow_summary(**{**args, **kwargs})


@pytest.mark.parametrize("kwargs, field", [
    (dict(law="forman"), "law"),
    (dict(geometry="quartic"), "geometry"),
    (dict(preset="big"), "preset"),
    (dict(mission="nowhere"), "mission"),
    (dict(initial_flaw_m=-1e-3), "initial_flaw_m"),
    (dict(initial_flaw_m=2e-3), "initial_flaw_m"),  # beyond the ligament: raised by simulate_life
    (dict(log10_c_scatter=-0.1), "log10_c_scatter"),
    (dict(turbulence_probabilities=(0.5, 0.5, 0.5, 0.0)), "turbulence_probabilities"),
    (dict(turbulence_levels=("calm",), turbulence_probabilities=(1.0,)), "turbulence_levels"),
    (dict(snapshot_points=(0.5, 1.5)), "snapshot_points"),
    (dict(snapshot_mode="random"), "snapshot_mode"),
    (dict(max_flights=0), "max_flights"),
    (dict(seed=1.5), "seed"),
    (dict(dynamic_depth_fractions=(0.5, 0.2)), "dynamic_depth_fractions"),
    (dict(r_ratio=0.3), "r_ratio"),  # a mission spectrum is R = 0 by construction
])
def test_life_scenario_rejects_bad_input(kwargs, field):
    with pytest.raises(ValueError, match=field):
        simulate_life(LifeScenario(**{"max_flights": 1, **kwargs}))
