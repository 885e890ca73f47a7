"""The actuator around the gearbox (PHYSICS.md section 8, EMA-PARAMETERS.md sections 1-4)."""

import math

import numpy as np
import pytest

from simulator.ema import ActuatorParameters, ControlParameters, actuator_gearbox_model, ema_actuator, simulate_ema
from simulator.losses import stage_efficiency
from simulator.missions import mission


@pytest.fixture(scope="module")
def act():
    return ema_actuator()


@pytest.fixture(scope="module", params=["quasi_static", "full"])
def model(act, request):
    """Both gearbox fidelities: every actuator check holds for each."""
    return actuator_gearbox_model(act, request.param)


def test_motor_constants_match_the_datasheet(act):
    """Sheet section 1: K_t = 0.368 N m/A_pk (0.52 N m/A_rms); K_e = 31.4 V_rms,ll per krpm."""
    m = act.motor
    assert m.torque_constant_nm_per_a_peak == pytest.approx(0.368, rel=3e-3)
    assert m.torque_constant_nm_per_a_peak * math.sqrt(2) == pytest.approx(0.52, rel=3e-3)
    k_e = m.pole_pairs * (1000 * 2 * math.pi / 60) * m.flux_linkage_wb * math.sqrt(3) / math.sqrt(2)
    assert k_e == pytest.approx(31.4, rel=5e-3)
    # screw compliance at the carrier: 160 N/um x (5 mm / 2 pi)^2
    assert act.screw_torsional_stiffness_n_m_per_rad == pytest.approx(160e6 * (5e-3 / (2 * math.pi)) ** 2)


def test_back_emf_and_power_balance_at_constant_speed(act, model):
    """Speed loop at 1000 rpm against the bench's constant 5 kN: v_q = R i_q + w_e psi (steady
    state, i_d = 0), and electrical power = copper loss + motor shaft power to 1 %; the shaft
    power reaching the screw agrees with the quasi-static gearbox efficiency to 1 %."""
    bench = mission("bench_constant_speed")
    w = 1000 * 2 * math.pi / 60
    r = simulate_ema(act, bench, t_start_s=5.0, duration_s=0.5, model=model, mode="speed",
                     speed_ref_rad_s=lambda t: np.where(t < 0.05, w * t / 0.05, w), settle_s=0.3)
    s = r.signals
    assert s["motor_speed_rad_s"].mean() == pytest.approx(w, rel=2e-3)
    r_ohm = act.motor.resistance_ohm(20.0)
    w_e = act.motor.pole_pairs * s["motor_speed_rad_s"]
    np.testing.assert_allclose(s["vq_v"].mean(), (r_ohm * s["iq_a"] + w_e * act.motor.flux_linkage_wb).mean(),
                               rtol=2e-3)
    assert abs(s["id_a"].mean()) < 0.01
    p_el = 1.5 * (s["vd_v"] * s["id_a"] + s["vq_v"] * s["iq_a"])
    p_cu = 1.5 * r_ohm * (s["id_a"] ** 2 + s["iq_a"] ** 2)
    p_shaft = s["motor_torque_nm"] * s["motor_speed_rad_s"]
    assert p_el.mean() == pytest.approx(p_cu.mean() + p_shaft.mean(), rel=1e-2)
    # gearbox: mechanical power out of the carrier vs motor power through the stage efficiency
    p_out = s["output_torque_nm"] * s["load_speed_rad_s"]
    t_in = s["motor_torque_nm"].mean()
    eta = stage_efficiency(model.params, t_in, 1000.0, 20.0).efficiency
    assert p_out.mean() == pytest.approx(eta * p_shaft.mean(), rel=1e-2)


def _closed_loop_current_gain(act, f_hz):
    """Design model of the current loop: plant 1/(L s + R), PI with its zero on the plant pole
    (K_p = w_bw L), and the computation delay plus the ZOH as a pure delay of 1.5 samples."""
    ctrl, mot = act.control, act.motor
    s = 2j * math.pi * f_hz
    kp = 2 * math.pi * ctrl.current_bandwidth_hz * mot.inductance_h
    t_d = 1.5 / ctrl.current_rate_hz
    loop = kp / (mot.inductance_h * s) * np.exp(-s * t_d)
    return abs(loop / (1 + loop))


def test_current_loop_bandwidth_matches_its_design(act, model):
    """Sinusoidal i_q references around 1 A on the bench (rotor nearly still): the measured
    gain follows the design model with the 1.5-sample delay within 1 dB, up to its -3 dB
    point (2.4 kHz: the 1 kHz design target plus the delay's peaking, sheet section 2)."""
    from scipy.optimize import brentq

    f3 = brentq(lambda f: _closed_loop_current_gain(act, f) - 1 / math.sqrt(2), 500.0, 3900.0)
    bench = mission("bench_constant_speed")
    gains = {}
    for f in (200.0, 600.0, 1000.0, f3):
        r = simulate_ema(act, bench, t_start_s=1.0, duration_s=0.05, model=model, mode="current",
                         iq_ref_a=lambda t, f=f: 1.0 + 0.3 * np.sin(2 * math.pi * f * t), settle_s=0.02)
        s = r.signals
        t = r.time_s - r.time_s[0] + 0.02
        ref = 0.3 * np.exp(1j * 2 * math.pi * f * t)
        meas = 2 * np.vdot(ref, s["iq_a"] - s["iq_a"].mean()) / np.vdot(ref, ref)  # real sine: 2x
        gains[f] = abs(meas)
    for f, g in gains.items():
        assert 20 * math.log10(g / _closed_loop_current_gain(act, f)) == pytest.approx(0.0, abs=1.0), (f, g)
    # the delay adds peaking: the -3 dB point of the designed loop lies above its 1 kHz target
    assert 1000.0 < f3 < 3000.0
    assert 20 * math.log10(gains[f3]) == pytest.approx(-3.0, abs=1.0)


def test_speed_loop_step_response(act, model):
    """Speed step 20 -> 40 rad/s on the bench: rise time near 0.35 / f_c of the 50 Hz design
    crossover, no steady-state error (PI), overshoot bounded."""
    bench = mission("bench_constant_speed")
    r = simulate_ema(act, bench, t_start_s=2.0, duration_s=0.25, model=model, mode="speed",
                     speed_ref_rad_s=lambda t: np.where(t < 0.15, 20.0, 40.0), settle_s=0.15)
    s = r.signals
    t = r.time_s - r.time_s[0]
    w = s["motor_speed_rad_s"]
    after = t >= 0.0
    w10, w90 = 22.0, 38.0
    t10 = t[np.argmax(w > w10)]
    t90 = t[np.argmax(w > w90)]
    rise = t90 - t10
    assert 0.5 * 0.35 / 50 < rise < 2.0 * 0.35 / 50, rise
    assert w[t > 0.2].mean() == pytest.approx(40.0, rel=5e-3)
    assert w[after].max() < 40.0 * 1.4


def test_bench_profile_reaches_and_holds_the_commanded_speed(act, model):
    bench = mission("bench_constant_speed")
    # the 3 deg/s sweep: 490 rpm at the motor (sheet section 4)
    r = simulate_ema(act, bench, t_start_s=55.0, duration_s=1.0, model=model)
    s = r.signals
    w_cmd = math.radians(3.0) / act.linkage.flap_per_carrier_rad * act.gearbox.gear_set.ratio
    assert w_cmd * 60 / (2 * math.pi) == pytest.approx(490, rel=2e-3)
    assert s["motor_speed_rad_s"].mean() == pytest.approx(w_cmd, rel=2e-3)
    assert np.max(np.abs(s["flap_angle_rad"] - s["flap_angle_command_rad"])) < math.radians(0.05)
    # 5 kN opposing extension: T_sun = F lead / (2 pi eta_s) / (i eta_g), sheet 0.234 N m per kN
    assert s["motor_torque_nm"].mean() == pytest.approx(5 * 0.234, rel=0.1)


def test_air_load_keeps_the_loaded_flank_in_retraction_and_extension(act, model):
    """Sheet section 0: the air load always pushes toward retraction, so the carrier torque
    keeps its sign whether the flap extends (approach) or retracts (climb)."""
    flight = mission("ema_flight")
    ext = simulate_ema(act, flight, t_start_s=56 * 60 + 1.0, duration_s=0.3, model=model)
    ret = simulate_ema(act, flight, t_start_s=690.5, duration_s=0.3, model=model)
    assert ext.signals["motor_speed_rad_s"].mean() > 0 > ret.signals["motor_speed_rad_s"].mean()
    assert ext.signals["output_torque_nm"].mean() > 0 and ret.signals["output_torque_nm"].mean() > 0
    assert ext.signals["actuator_force_n"].mean() > 0 and ret.signals["actuator_force_n"].mean() > 0


def test_truth_channels_follow_the_cracked_tooth(act, model):
    flight = mission("ema_flight")
    r = simulate_ema(act, flight, t_start_s=56 * 60 + 1.0, duration_s=0.5, model=model, crack_depth_m=6e-4)
    s = r.signals
    assert np.all(s["truth_crack_depth_m"] == 6e-4)
    frac = s["truth_cracked_tooth_in_contact"].mean()
    gs = act.gearbox.gear_set
    # the cracked tooth is in mesh with one of the N planets for N eps / z_s of the time
    assert frac == pytest.approx(gs.n_planets * 1.55 / gs.sun_teeth, rel=0.15)


def test_bad_inputs(act, model):
    bench = mission("bench_constant_speed")
    with pytest.raises(ValueError, match="sample_rate_hz: value 10000.0 must be a multiple of current_rate_hz / 4"):
        simulate_ema(act, bench, 1.0, 0.1, sample_rate_hz=10000.0, model=model)
    with pytest.raises(ValueError, match="mode: value 'torque'"):
        simulate_ema(act, bench, 1.0, 0.1, mode="torque", model=model)
    with pytest.raises(ValueError, match="ControlParameters.speed_rate_hz: value 3000.0 Hz must divide"):
        ControlParameters(speed_rate_hz=3000.0)
    assert isinstance(ActuatorParameters().motor.pole_pairs, int)
