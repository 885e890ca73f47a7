"""The quasi-static gearbox model (sun and planet local deviations algebraic) against the full
torsional model it reduces (simulator/gearbox.py, "quasi-static model")."""

import math

import numpy as np
import pytest
from scipy import signal

from simulator.ema import actuator_gearbox_model, ema_actuator, simulate_ema
from simulator.gearbox import GearboxCase, GearboxModel, block_decimation_filter
from simulator.missions import mission


@pytest.fixture(scope="module")
def act():
    return ema_actuator()


@pytest.fixture(scope="module")
def models(act):
    return {fid: actuator_gearbox_model(act, fid) for fid in ("full", "quasi_static")}


def test_retained_modes_match_the_full_models_lowest_modes(models):
    """Linearised (all meshes in contact, mean and maximum stiffness): the reduced model keeps
    the load mode and the input-shaft mode of the full model; the dropped local modes of the
    full model lie above 27 kHz."""
    full, qs = models["full"], models["quasi_static"]
    for load in ("torque", "speed"):
        for stiffest in (True, False):
            f_full = full.natural_frequencies_hz(load, stiffest)
            f_qs = qs.natural_frequencies_hz(load, stiffest)
            assert f_qs.size == 2
            np.testing.assert_allclose(f_qs, f_full[:2], rtol=0.03)
            assert f_full[2] > 4 * f_qs[-1]
    # the step the accuracy criterion allows grows with the top retained mode
    assert qs.max_stable_step_s() > 8 * full.max_stable_step_s()


def test_static_load_share_and_torque_ratio_equal_the_full_model(act):
    """Lossless, constant torque, bench at constant speed: mean output torque = i x input torque
    (Willis) and the mean mesh forces of each planet equal the full model's."""
    params = act.drive_line_gearbox()
    case = GearboxCase(sun_speed_rpm=490.0, input_torque_nm=1.5, crack_depth_m=6e-4)
    out = {}
    for fid in ("full", "quasi_static"):
        m = GearboxModel(params, include_losses=False, fidelity=fid)
        out[fid] = m.simulate(case, 0.4, 10000.0)
    ratio = params.gear_set.ratio
    qs, full = out["quasi_static"].signals, out["full"].signals
    assert qs["output_torque_nm"].mean() == pytest.approx(ratio * 1.5, rel=2e-4)
    for j in (1, 2, 3):
        for ch in ("sun_planet_force_n", "planet_ring_force_n"):
            assert qs[f"{ch}_{j}"].mean() == pytest.approx(full[f"{ch}_{j}"].mean(), rel=2e-3)


def _line_amplitudes(x, fs, f0, harmonics):
    """Peak amplitudes near k f0 of a Hann-windowed spectrum of the detrended signal."""
    x = signal.detrend(x)
    win = np.hanning(x.size)
    spec = np.abs(np.fft.rfft(x * win)) * 2 / win.sum()
    f = np.fft.rfftfreq(x.size, 1 / fs)
    df = f[1]
    out = []
    for k in harmonics:
        i = int(round(k * f0 / df))
        out.append(spec[i - 2:i + 3].max())
    return np.array(out)


def test_actuator_crack_signature_matches_the_full_model(act, models):
    """Approach move with a 0.8 mm crack, recorded at 16 kHz: the f_sp lines k = 2..6 that carry
    the crack in motor speed and q-axis current, and the cracked-tooth force, agree with the
    full model to 3 %, and the in-band (10 Hz - 3 kHz) rms of motor speed and current to 5 %."""
    fs = 16000.0
    runs = {fid: simulate_ema(act, mission("ema_flight"), 3361.0, 1.0, sample_rate_hz=fs, crack_depth_m=8e-4,
                              model=m) for fid, m in models.items()}
    a, b = runs["full"].signals, runs["quasi_static"].signals
    ratio = act.gearbox.gear_set.ratio
    f_sp = 3 * a["motor_speed_rad_s"].mean() / (2 * math.pi) * (1 - 1 / ratio)
    for ch in ("motor_speed_rad_s", "iq_a", "truth_cracked_tooth_force_n"):
        lines_full = _line_amplitudes(a[ch], fs, f_sp, range(2, 7))
        lines_qs = _line_amplitudes(b[ch], fs, f_sp, range(2, 7))
        np.testing.assert_allclose(lines_qs, lines_full, rtol=0.03, err_msg=ch)
    sos = signal.butter(4, [10.0, 3000.0], btype="bandpass", fs=fs, output="sos")
    for ch in ("motor_speed_rad_s", "iq_a"):
        assert np.std(signal.sosfiltfilt(sos, b[ch])) == pytest.approx(np.std(signal.sosfiltfilt(sos, a[ch])), rel=0.05)
    assert runs["quasi_static"].solver_step_s > 5 * runs["full"].solver_step_s


def test_default_step_reproduces_the_converged_actuator_output(act, models):
    """The quasi-static model's default step (31.25 us at a 16 kHz simulation rate, its top
    mode at omega dt = 1.23) against the same model at a sixth of it (converged): the f_sp
    lines k = 1..6 agree to 1 %, the in-band (10 Hz - 3 kHz) rms to 1 % and the 1-3 kHz band
    to 5 %, far below the reduction's own difference from the full model there (25-40 %)."""
    fs = 16000.0
    qs = models["quasi_static"]
    runs = [simulate_ema(act, mission("ema_flight"), 3361.0, 1.0, sample_rate_hz=fs, crack_depth_m=8e-4, model=qs,
                         step_s=s) for s in (None, 5.3e-6)]
    default, ref = (r.signals for r in runs)
    assert runs[0].solver_step_s == pytest.approx(1 / 32000)  # one step per block: the fast path
    assert runs[1].solver_step_s == pytest.approx(runs[0].solver_step_s / 6)
    f_sp = 3 * ref["motor_speed_rad_s"].mean() / (2 * math.pi) * (1 - 1 / act.gearbox.gear_set.ratio)
    band = signal.butter(4, [10.0, 3000.0], btype="bandpass", fs=fs, output="sos")
    high = signal.butter(4, [1000.0, 3000.0], btype="bandpass", fs=fs, output="sos")
    for ch in ("motor_speed_rad_s", "iq_a", "output_torque_nm", "truth_cracked_tooth_force_n"):
        np.testing.assert_allclose(_line_amplitudes(default[ch], fs, f_sp, range(1, 7)),
                                   _line_amplitudes(ref[ch], fs, f_sp, range(1, 7)), rtol=0.01, err_msg=ch)
        for sos, tol in ((band, 0.01), (high, 0.05)):
            x, y = signal.sosfiltfilt(sos, default[ch]), signal.sosfiltfilt(sos, ref[ch])
            assert np.std(x) == pytest.approx(np.std(y), rel=tol), ch


def test_recorded_sinusoid_keeps_its_amplitude_through_the_block_averages(act):
    """A known input-torque sinusoid, recorded at 8 kHz by either model: its amplitude is kept
    to 0.5 % at 1 and 2 kHz (the block averages' droop, 3.6 % at 2 kHz for the quasi-static
    model's two-step blocks, is equalised by the decimation filter) and its phase is the
    sinusoid's at the samples' time stamps (to 2 % of a block: 0.6 us)."""
    for fid in ("quasi_static", "full"):
        m = GearboxModel(act.drive_line_gearbox(), fidelity=fid)
        t_block = 1.0 / (8000.0 * m.decimation)
        for f in (1000.0, 2000.0):
            case = GearboxCase(sun_speed_rpm=490.0, input_torque_nm=1.0, input_torque_amplitude_nm=0.1,
                               input_torque_frequency_hz=f)
            r = m.simulate(case, 0.25, 8000.0, settle_s=0.0)
            t = r.time_s
            basis = np.c_[np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)]
            s, c = np.linalg.lstsq(basis, r.signals["input_torque_nm"] - 1.0, rcond=None)[0]
            assert math.hypot(s, c) == pytest.approx(0.1, rel=0.005), (fid, f)
            lag_s = math.atan2(-c, s) / (2 * math.pi * f)
            assert lag_s == pytest.approx(0.0, abs=0.02 * t_block), (fid, f)


def test_block_decimation_filter_has_unit_gain_and_is_symmetric():
    for factor, spb in ((2, 1), (2, 2), (4, 6)):
        h = block_decimation_filter(factor, spb)
        assert h.size == 20 * factor + 3
        assert h.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(h, h[::-1], atol=1e-15)


def test_halving_the_step_changes_the_quasi_static_output_little(models):
    """Step convergence of the reduced model: halving its step changes the in-band output
    torque and mesh force by under 1 % of their ripple."""
    qs = models["quasi_static"]
    case = GearboxCase(sun_speed_rpm=490.0, input_torque_nm=1.0, crack_depth_m=6e-4)
    r1 = qs.simulate(case, 0.2, 8000.0, settle_s=0.0)
    r2 = qs.simulate(case, 0.2, 8000.0, settle_s=0.0, step_s=r1.solver_step_s / 2)
    assert r2.solver_step_s == pytest.approx(r1.solver_step_s / 2)
    for ch in ("output_torque_nm", "sun_planet_force_n_1", "motor_speed_rad_s"):
        x, y = r1.signals[ch], r2.signals[ch]
        assert np.std(x - y) < 0.01 * np.std(x), ch


def test_fidelity_is_validated(act):
    with pytest.raises(ValueError, match="fidelity"):
        GearboxModel(act.drive_line_gearbox(), fidelity="coarse")
    with pytest.raises(ValueError, match="first_order_rhs"):
        GearboxModel(act.drive_line_gearbox(), fidelity="quasi_static").first_order_rhs(GearboxCase(490.0, 1.0))
