"""Gearbox dynamics against independent facts (PHYSICS.md sections 3, 4, 6, 9)."""

import math

import numpy as np
import pytest

from simulator.gearbox import GearboxCase, GearboxModel, n_channels, simulate_gearbox, simulate_gearbox_batch
from simulator.gearbox.kernels import integrate_states
from simulator.losses import stage_efficiency
from simulator.params import preset


@pytest.fixture(scope="module")
def thesis():
    return GearboxModel(preset("thesis"))


@pytest.fixture(scope="module")
def ema():
    return GearboxModel(preset("ema"))


def _line_amplitude(x, fs, f0, bins=2):
    """Peak amplitude (Hann window, amplitude-scaled) within +-bins of f0, and its frequency."""
    w = np.hanning(len(x))
    spec = np.abs(np.fft.rfft((x - x.mean()) * w)) * 2 / w.sum()
    f = np.fft.rfftfreq(len(x), 1 / fs)
    i0 = int(round(f0 / f[1]))
    sl = slice(max(i0 - bins, 0), i0 + bins + 1)
    k = np.argmax(spec[sl]) + sl.start
    return spec[k], f[k], f[1]


# --- energy ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_energy_is_conserved_to_integrator_accuracy(name):
    """No damping, friction, backlash; constant mesh stiffness; free running at 1000 rpm with a
    perturbed deflection state. The energy error of RK4 must shrink like h^5 per unit time
    (ratio ~32 for a halved step) and be small at the finer step, over 50 mesh cycles."""
    m = GearboxModel(preset(name), stiffness="constant", include_losses=False, backlash=False, damping=False)
    case = GearboxCase(sun_speed_rpm=1000.0, input_torque_nm=0.0, load="torque", load_torque_nm=0.0)
    duration = 50 / m.frequencies_hz(1000.0)["f_mesh_hz"]
    drift = []
    for frac in (1 / 8, 1 / 16):
        h = m.max_stable_step_s() * frac
        _, q, qd = _perturbed_states(m, case, int(duration / h), h)
        e = m.energy_j(q, qd)
        e_rigid = 0.5 * qd[0, 0] ** 2 * m.mass_matrix[0, 0]
        drift.append(abs(e[-1] - e[0]) / (e[0] - e_rigid))
    assert drift[1] < 5e-3, drift
    assert 16 < drift[0] / drift[1] < 48, drift


def _perturbed_states(m, case, n_steps, h):
    p, q0, qd0, tab, _ = m.case_vector(case)
    q0 = q0.copy()
    q0[1] += 1e-4  # output shaft twist
    q0[2] += 1e-6  # sun deviation (m)
    q0[3] += 1e-4  # input shaft twist
    q0[4] -= 0.5e-6  # planet 1
    psi = np.asarray(m.params.gear_set.planet_angles_rad)
    n_aux = n_channels(m.params.gear_set.n_planets)
    q, qd = integrate_states(m.kind, q0, qd0, h, n_steps, p, psi, m.minv_for(case), tab, n_aux)
    return None, q, qd


def test_mass_matrix_includes_orbital_inertia_and_frame_coupling(thesis):
    """Rigid rotation: kinetic energy 1/2 J_eff w_c^2 with J_eff from the physical bodies."""
    gs, mat, dl = thesis.params.gear_set, thesis.params.material, thesis.params.drive_line
    i = gs.ratio
    w_q = gs.ring_teeth / gs.planet_teeth  # planet relative rotation per carrier rotation
    i_p = gs.inertia_kg_m2("planet", mat)
    j_eff = (dl.load_inertia_kg_m2 + gs.carrier_inertia_kg_m2 + gs.planet_orbital_inertia_kg_m2(mat)
             + gs.n_planets * i_p * (1 - w_q) ** 2 + (gs.inertia_kg_m2("sun", mat) + dl.motor_inertia_kg_m2) * i**2)
    assert thesis.mass_matrix[0, 0] == pytest.approx(j_eff, rel=1e-12)
    # PHYSICS.md: with the orbital inertia the top mode of the thesis set is ~6.8 kHz, not 24 kHz
    f_top_gearbox = thesis.natural_frequencies_hz("torque").max()
    assert f_top_gearbox < 12e3


# --- kinematics and statics --------------------------------------------------------------------


def test_kinematics_willis(ema):
    r = ema.simulate(GearboxCase(sun_speed_rpm=490.0, input_torque_nm=2.1), 0.3, 5000.0)
    s = r.signals
    gs = ema.params.gear_set
    w_s, w_c = s["sun_speed_rad_s"].mean(), s["carrier_speed_rad_s"].mean()
    assert w_s / w_c == pytest.approx(gs.ratio, rel=1e-5)  # window means of the speed ripple
    assert w_s == pytest.approx(490 * 2 * math.pi / 60, rel=1e-4)  # window mean of the ripple
    for n in range(1, 4):  # planet spin relative to the carrier (Willis), opposite to the sun
        w_p = s[f"planet_speed_rel_rad_s_{n}"].mean()
        assert w_p == pytest.approx((w_s - w_c) * gs.sun_teeth / gs.planet_teeth, rel=1e-5)


def test_free_running_kinematics_with_a_torque_load():
    m = GearboxModel(preset("thesis"), include_losses=False)
    case = GearboxCase(sun_speed_rpm=600.0, input_torque_nm=10.0, load="torque")  # T_L = i T_in
    r = m.simulate(case, 0.3, 5000.0)
    s = r.signals
    assert s["sun_speed_rad_s"].mean() / s["carrier_speed_rad_s"].mean() == pytest.approx(4.0, rel=1e-6)
    assert s["carrier_speed_rad_s"].mean() == pytest.approx(600 * 2 * math.pi / 60 / 4, rel=1e-3)


@pytest.mark.parametrize("name", ["thesis", "ema"])
def test_lossless_output_torque_is_ratio_times_input(name):
    m = GearboxModel(preset(name), include_losses=False)
    r = m.simulate(GearboxCase(sun_speed_rpm=1000.0, input_torque_nm=2.0), 0.3, 5000.0)
    ratio = m.params.gear_set.ratio
    assert r.signals["output_torque_nm"].mean() == pytest.approx(ratio * 2.0, rel=1e-3)
    assert r.efficiency == pytest.approx(1.0, abs=1e-3)


def test_efficiency_with_losses_matches_the_quasi_static_loss_model(thesis):
    """The dynamic power balance and the quasi-static stage efficiency (simulator.losses,
    independent of the integrator) agree; efficiency falls in the cold (thesis Table 3.5)."""
    eff = {}
    for t_c in (40.0, 0.0, -54.0):
        r = thesis.simulate(GearboxCase(sun_speed_rpm=100.0, input_torque_nm=20.0, temperature_c=t_c), 0.4, 2000.0)
        eff[t_c] = r.efficiency
        qs = stage_efficiency(thesis.params, 20.0, 100.0, t_c).efficiency
        assert eff[t_c] == pytest.approx(qs, abs=2e-3), (t_c, eff[t_c], qs)
        assert r.signals["output_torque_nm"].mean() == pytest.approx(4 * 20 * eff[t_c], rel=1e-3)
    assert eff[40.0] > eff[0.0] > eff[-54.0]
    assert eff[40.0] - eff[-54.0] > 0.05, f"ours {eff}, thesis 0.8395 / 0.8336 / 0.7071"


# --- spectra ------------------------------------------------------------------------------------


def test_healthy_thesis_torque_has_mesh_harmonics_and_no_fault_comb(thesis):
    r = thesis.simulate(GearboxCase(sun_speed_rpm=3000.0, input_torque_nm=20.0), 1.0, 10000.0)
    x = r.signals["output_torque_nm"]
    f_mesh, f_sp = r.f_mesh_hz, r.f_sp_hz
    assert (f_mesh, f_sp) == (675.0, 112.5)  # PHYSICS.md section 3 at 3000 rpm
    mesh = [_line_amplitude(x, 1e4, k * f_mesh) for k in (1, 2, 3)]
    for amp, f, df in mesh:
        assert amp > 1e-3
    for k in (1, 2, 3):
        assert abs(mesh[k - 1][1] - k * f_mesh) <= mesh[k - 1][2]
    assert max(_line_amplitude(x, 1e4, f_sp)[0], _line_amplitude(x, 1e4, 2 * f_sp)[0]) < 0.05 * mesh[0][0]


def test_crack_comb_at_f_sp_grows_with_depth(thesis):
    q_crit = thesis.tables.critical_crack_depth_m
    amps = []
    for depth in (0.0, 0.3 * q_crit, 0.6 * q_crit):
        r = thesis.simulate(GearboxCase(sun_speed_rpm=3000.0, input_torque_nm=20.0, crack_depth_m=depth), 1.0, 10000.0)
        x = r.signals["output_torque_nm"]
        lines = [_line_amplitude(x, 1e4, k * r.f_sp_hz) for k in (1, 2)]
        for amp, f, df in lines[:1]:
            if depth:
                assert abs(f - r.f_sp_hz) <= df  # located within one bin
        amps.append(sum(a for a, _, _ in lines))
    assert amps[0] < amps[1] < amps[2]
    assert amps[1] > 10 * amps[0]


def test_sequential_phasing_cancels_the_first_mesh_harmonics_in_the_ema_torque(ema):
    """20/19/58 (z_s mod 3 = 2): in the net torque the planets' mesh excitations cancel except
    at multiples of N f_mesh (PHYSICS.md section 9 / FEATURES-REFERENCE 1.4)."""
    r = ema.simulate(GearboxCase(sun_speed_rpm=490.0, input_torque_nm=2.1), 2.0, 5000.0)
    x = r.signals["output_torque_nm"]
    a1 = _line_amplitude(x, 5e3, r.f_mesh_hz)[0]
    a2 = _line_amplitude(x, 5e3, 2 * r.f_mesh_hz)[0]
    a3, f3, df = _line_amplitude(x, 5e3, 3 * r.f_mesh_hz)
    assert a3 > 50 * max(a1, a2)
    assert abs(f3 - 3 * r.f_mesh_hz) <= df


# --- numerics -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name, rpm, torque, depth", [("thesis", 3000.0, 20.0, 5e-3), ("ema", 490.0, 2.1, 7e-4)])
def test_halving_the_step_changes_the_output_torque_by_under_half_a_percent_of_its_ripple(name, rpm, torque, depth):
    m = GearboxModel(preset(name))
    case = GearboxCase(sun_speed_rpm=rpm, input_torque_nm=torque, crack_depth_m=depth)
    coarse = m.simulate(case, 0.2, 10000.0)
    fine = m.simulate(case, 0.2, 10000.0, step_s=coarse.solver_step_s / 2)
    assert fine.solver_step_s == pytest.approx(coarse.solver_step_s / 2)
    a, b = coarse.signals["output_torque_nm"], fine.signals["output_torque_nm"]
    assert np.max(np.abs(a - b)) < 5e-3 * (b.max() - b.min())


def test_step_is_chosen_from_the_highest_natural_frequency(ema):
    f_top = max(ema.natural_frequencies_hz("speed").max(), ema.natural_frequencies_hz("torque").max())
    # EMA-PARAMETERS.md section 9: gram-scale gears put local modes at ~27-37 kHz and above
    assert f_top > 25e3
    r = ema.simulate(GearboxCase(sun_speed_rpm=490.0, input_torque_nm=2.1), 0.01, 8000.0)
    assert 2 * math.pi * f_top * r.solver_step_s <= 1.0 + 1e-9


def _event_located_reference(model, case, t_grid):
    """Independent reference: scipy DOP853 (rtol 1e-10) on the same right-hand side, stopped and
    restarted exactly at every entry into / exit from a backlash dead zone (terminal events), so
    no step straddles a kink. Returns the state at ``t_grid``."""
    from scipy.integrate import solve_ivp

    f, y0 = model.first_order_rhs(case)
    n_q = len(y0) // 2
    n_pl = model.params.gear_set.n_planets
    b = 0.5 * model.params.gear_set.backlash_m

    def gap(k):
        def ev(t, y):
            d = y[2] - y[4 + k] if k < n_pl else y[4 + k - n_pl]
            return abs(d) - b

        ev.terminal = True
        return ev

    events = [gap(k) for k in range(2 * n_pl)]
    ref = np.full((len(t_grid), 2 * n_q), np.nan)
    t_now, y, n_events = 0.0, y0.copy(), 0
    while t_now < t_grid[-1]:
        sol = solve_ivp(f, (t_now, t_grid[-1]), y, method="DOP853", rtol=1e-10, atol=1e-14,
                        events=events, dense_output=True)
        seg = (t_grid >= t_now) & (t_grid <= sol.t[-1])
        if seg.any():
            ref[seg] = sol.sol(t_grid[seg]).T
        if sol.status != 1:
            break
        n_events += 1
        t_now = sol.t[-1] + 1e-12
        y = sol.y[:, -1] + 1e-12 * f(sol.t[-1], sol.y[:, -1])
    return ref, n_events


def test_backlash_separation_and_reengagement_match_an_event_located_reference():
    """Torque reversing through zero (speed-held output): the sun side crosses the backlash and
    re-engages on the other flank, with bounces, every half period. Our fixed-step RK4 with
    sub-stepping at contact changes must follow the event-located reference."""
    params = preset("thesis")
    params = params.replace(gear_set=params.gear_set.replace(backlash_m=40e-6))
    m = GearboxModel(params)
    case = GearboxCase(sun_speed_rpm=100.0, input_torque_nm=0.0, input_torque_amplitude_nm=5.0,
                       input_torque_frequency_hz=10.0)
    h = m.max_stable_step_s()
    t, q, qd = m.integrate_states(case, int(0.08 / h), h)
    ref, n_events = _event_located_reference(m, case, t)
    assert n_events > 20  # many separations and re-engagements
    u_s = q[:, 2]
    assert u_s.max() > 0.5 * params.gear_set.backlash_m and u_s.min() < -0.5 * params.gear_set.backlash_m
    span = u_s.max() - u_s.min()
    assert np.nanmax(np.abs(u_s - ref[:, 2])) < 0.02 * span
    assert np.nanmax(np.abs(q[:, 4] - ref[:, 4])) < 0.02 * span


# --- batch ---------------------------------------------------------------------------------------


def test_batch_is_bit_identical_to_serial(ema):
    cases = [GearboxCase(sun_speed_rpm=rpm, input_torque_nm=t, crack_depth_m=d, initial_carrier_angle_rad=a)
             for rpm, t, d, a in [(327, 1.2, 0.0, 0.0), (490, 2.1, 4e-4, 0.3), (980, 1.9, 8e-4, 1.1)]]
    par = simulate_gearbox_batch(ema, cases, 0.05, 8000.0, parallel=True)
    ser = simulate_gearbox_batch(ema, cases, 0.05, 8000.0, parallel=False)
    single = ema.simulate(cases[1], 0.05, 8000.0)
    for p_, s_ in zip(par, ser):
        for k in p_.signals:
            np.testing.assert_array_equal(p_.signals[k], s_.signals[k])
    np.testing.assert_array_equal(par[1].signals["output_torque_nm"], single.signals["output_torque_nm"])


def test_result_carries_parameters_and_rates():
    r = simulate_gearbox(preset("ema"), GearboxCase(sun_speed_rpm=490.0, input_torque_nm=2.1), 0.05, 8000.0)
    assert r.sample_rate_hz == 8000.0 and len(r.time_s) == 400
    assert r.params.name == "ema"
    df = r.to_frame()
    assert list(df.columns[:2]) == ["time_s", "motor_speed_rad_s"]
    assert {"output_torque_nm", "sun_planet_stiffness_n_per_m_1", "planet_ring_force_n_3"} <= set(df.columns)


def test_bad_cases_are_rejected(ema):
    with pytest.raises(ValueError, match="GearboxCase.load: value 'brake'"):
        GearboxCase(sun_speed_rpm=100.0, input_torque_nm=1.0, load="brake")
    with pytest.raises(ValueError, match="GearboxCase.crack_depth_m: value 0.01 m must lie in \\[0, "):
        ema.simulate(GearboxCase(sun_speed_rpm=100.0, input_torque_nm=1.0, crack_depth_m=0.01), 0.01, 8000.0)
    with pytest.raises(ValueError, match="duration_s: value -1"):
        ema.simulate(GearboxCase(sun_speed_rpm=100.0, input_torque_nm=1.0), -1, 8000.0)
