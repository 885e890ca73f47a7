"""Tests of phm.features (issue 6, "Features"): every metric against a synthetic signal with a
known answer, the sun-fault line families of both gear trains against an independent
per-planet model, speed invariance under order tracking, windowing, the dq transform, the
table contract, and a realistic check on two short simulated recordings."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from sklearn.base import clone

from phm.features import (CurrentSignatureFeatures, FeatureExtractor, GearMetricsFeatures, GearTrain,
                          LoadNormalizedFeatures, OrderFeatures, Signals, SpectralFeatures, extract_features,
                          feature_columns, label_columns, window_bounds)
from phm.features.aggregate import average_rows, load_gate
from phm.features.transformers import MIN_LOAD_IQ_A
from phm.features import metrics as M
from phm.features.mcsa import clarke, dq_currents, park
from phm.features.orders import order_spectrum
from phm.features.spectra import power_spectrum, welch_psd
from phm.features.tsa import band_envelope, decompose_tsa

GEARS = {"ema": GearTrain.ema(), "thesis": GearTrain.thesis()}


# --------------------------------------------------------------------------------------
# helpers: synthetic recordings defined in the angle domain
# --------------------------------------------------------------------------------------

def synthetic_recording(gear, profile, fs=8000.0, n_rel_revs=12.0, channel="output_torque_nm", name=None,
                        labels=None, phi0=0.3):
    """A recording whose ``channel`` is profile(phi) with phi the sun-relative angle, at the
    motor speed history given by ``profile.speed(t)`` [rad/s] (a callable) - a rigid gear train,
    so phi = theta_m z_r / (z_s + z_r)."""
    w_mean = profile.w_mean
    f_rel = w_mean / (2 * np.pi) / gear.motor_revs_per_relative_rev
    n = int(round(n_rel_revs / f_rel * fs))
    t = np.arange(n) / fs
    w = profile.speed(t)
    theta = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) / fs)))
    phi = theta / gear.motor_revs_per_relative_rev + phi0
    chans = {channel: profile.signal(phi), "motor_angle_rad": np.mod(theta, 2 * np.pi), "motor_speed_rad_s": w}
    return Signals(fs, chans, labels=dict(labels or {}), name=name)


class Profile:
    def __init__(self, rpm, signal, modulation=0.0, mod_hz=0.7):
        self.w_mean = rpm * 2 * np.pi / 60
        self.signal = signal
        self.modulation = modulation
        self.mod_hz = mod_hz

    def speed(self, t):
        return self.w_mean * (1.0 + self.modulation * np.sin(2 * np.pi * self.mod_hz * t))


def crack_signal(gear, mesh_amp=0.3, dip=0.2, width=0.05, sb=(0.05, 0.04)):
    """Mesh tone, two allowed sidebands and one narrow dip per planet (the cracked tooth
    meeting each of the N planets once per sun-relative revolution)."""
    z, n = gear.sun_teeth, gear.n_planets
    ks = gear.sideband_orders(1, 2 * n)
    k_lo = max(k for k in ks if k < 0)
    k_hi = min(k for k in ks if k > 0)

    def f(phi):
        x = 2.0 + mesh_amp * np.cos(z * phi) + sb[0] * np.cos((z + k_lo) * phi + 0.4) + sb[1] * np.cos((z + k_hi) * phi)
        for i in range(n):
            d = np.angle(np.exp(1j * (phi - 2 * np.pi * i / n)))
            x = x - dip * np.exp(-0.5 * (d / width) ** 2)
        return x

    return f


# --------------------------------------------------------------------------------------
# metrics against known answers
# --------------------------------------------------------------------------------------

def _double_factorial(k):
    return math.prod(range(k - 1, 0, -2)) if k > 0 else 1


def gaussian_moment_sd(k, n):
    """Delta-method standard deviation of m_k / m_2^(k/2) for n Gaussian samples:
    n Var = (mu_2k - mu_k^2) - k mu_k (mu_(k+2) - mu_k) + (k^2/2) mu_k^2 (unit variance,
    mu_j = (j-1)!!). k = 4 gives the classic 24/n."""
    mu = _double_factorial
    v = (mu(2 * k) - mu(k) ** 2) - k * mu(k) * (mu(k + 2) - mu(k)) + 0.5 * k * k * mu(k) ** 2
    return math.sqrt(v / n)


def test_gaussian_moment_sd_reproduces_the_classic_kurtosis_variance():
    assert gaussian_moment_sd(4, 1000) == pytest.approx(math.sqrt(24 / 1000))


def test_gaussian_noise_kurtosis_fm4_m6a_m8a():
    n = 2**18
    x = np.random.default_rng(20240601).normal(3.0, 2.0, n)
    # 4 standard deviations of the sampling distribution at this n
    assert M.kurtosis(x) == pytest.approx(3.0, abs=4 * gaussian_moment_sd(4, n))   # +/- 0.038
    assert M.fm4(x) == pytest.approx(3.0, abs=4 * gaussian_moment_sd(4, n))
    assert M.m6a(x) == pytest.approx(15.0, abs=4 * gaussian_moment_sd(6, n))       # +/- 0.61
    assert M.m8a(x) == pytest.approx(105.0, abs=4 * gaussian_moment_sd(8, n))      # +/- 10.1


def test_moment_definitions_match_their_sum_forms():
    d = np.random.default_rng(1).standard_normal(1000) ** 3
    a = d - d.mean()
    n = d.size
    assert M.fm4(d) == pytest.approx(n * np.sum(a**4) / np.sum(a**2) ** 2)
    assert M.m6a(d) == pytest.approx(n**2 * np.sum(a**6) / np.sum(a**2) ** 3)
    assert M.m8a(d) == pytest.approx(n**3 * np.sum(a**8) / np.sum(a**2) ** 4)


@pytest.mark.parametrize("period", [10, 37, 100])
def test_impulse_train_kurtosis_and_crest_factor(period):
    x = np.zeros(period * 50)
    x[::period] = 5.0
    p = 1.0 / period
    pq = p * (1 - p)
    assert M.kurtosis(x) == pytest.approx((1 - 3 * pq) / pq, rel=1e-10)  # Bernoulli: 98.01 for P = 100
    assert M.crest_factor(x) == pytest.approx(math.sqrt((1 - p) / p), rel=1e-10)


def test_pure_tone_fm0_is_two_and_its_kurtosis_is_one_and_a_half():
    s, z = 512, 20
    phi = 2 * np.pi * np.arange(s) / s
    dec = decompose_tsa(1.7 * np.cos(z * phi + 0.2), z)
    assert M.fm0(dec.tsa, dec.amplitudes[dec.mesh_orders]) == pytest.approx(2.0, rel=1e-3)
    assert M.kurtosis(dec.tsa) == pytest.approx(1.5, rel=1e-9)
    assert M.crest_factor(dec.tsa) == pytest.approx(math.sqrt(2), rel=1e-3)
    assert M.rms(dec.tsa) == pytest.approx(1.7 / math.sqrt(2), rel=1e-9)


def test_tsa_decomposition_and_energy_ratio():
    s, z = 512, 18
    phi = 2 * np.pi * np.arange(s) / s
    regular = 1.0 * np.cos(z * phi) + 0.2 * np.cos((z + 1) * phi) + 0.1 * np.cos(phi)
    fault = 0.3 * np.cos(3 * phi) + 0.05 * np.cos((z + 3) * phi)
    dec = decompose_tsa(5.0 + regular + fault, z)
    np.testing.assert_allclose(dec.regular, regular, atol=1e-12)
    np.testing.assert_allclose(dec.difference, fault, atol=1e-12)
    np.testing.assert_allclose(dec.residual, 0.2 * np.cos((z + 1) * phi) + fault, atol=1e-12)
    assert M.energy_ratio(dec.difference, dec.regular) == pytest.approx(M.rms(fault) / M.rms(regular))


def test_sideband_index_and_level_factor_of_a_tone_with_known_sidebands():
    a, b = 1.0, 0.1
    s, z = 512, 20
    phi = 2 * np.pi * np.arange(s) / s
    x = a * np.cos(z * phi) + b * np.cos((z - 2) * phi) + b * np.cos((z + 1) * phi)
    dec = decompose_tsa(x, z)
    lo, hi = dec.amplitudes[z - 2], dec.amplitudes[z + 1]
    assert M.sideband_index(lo, hi) == pytest.approx(b)
    assert M.sideband_level_factor(lo, hi, dec.tsa) == pytest.approx(2 * b / math.sqrt(a**2 / 2 + b**2))


def test_na4_run_average_and_na4_star():
    r = np.random.default_rng(3).standard_normal(4096)
    assert M.na4(r) == pytest.approx(M.kurtosis(r))
    v1 = np.var(r)
    r2 = 2 * r
    # run of two records: denominator = mean of the two variances
    assert M.na4(r2, [v1, 4 * v1]) == pytest.approx(16 * np.mean((r - r.mean()) ** 4) / (2.5 * v1) ** 2)
    assert M.na4_star(r2, v1) == pytest.approx(16 * M.kurtosis(r))


def test_sideband_energy_ratio_of_a_tone_with_known_sidebands():
    """SER = sum of the six sidebands per side over the mesh amplitude (Hanson et al. 2007);
    lines beyond +/- 6 orders, another mesh harmonic and DC do not count."""
    s, q = 512, 60
    phi = 2 * np.pi * np.arange(s) / s
    b = {k: 0.01 * (abs(k) + (k > 0)) for k in range(-6, 7) if k}
    x = 3.0 + 2.0 * np.cos(q * phi) + 0.7 * np.cos(20 * phi) + 0.5 * np.cos((q - 7) * phi) + 0.5 * np.cos((q + 7) * phi)
    for k, a in b.items():
        x = x + a * np.cos((q + k) * phi + 0.3 * k)
    amp = decompose_tsa(x, 20).amplitudes
    assert M.sideband_energy_ratio(amp, q) == pytest.approx(sum(b.values()) / 2.0, rel=1e-9)
    assert M.sideband_energy_ratio(amp, q, 1) == pytest.approx((b[-1] + b[1]) / 2.0, rel=1e-9)
    assert math.isnan(M.sideband_energy_ratio(amp, 3)) and math.isnan(M.sideband_energy_ratio(amp, amp.size - 3))
    assert math.isnan(M.sideband_energy_ratio(np.zeros(100), 50))  # no mesh line


def test_nb4_of_an_amplitude_modulated_mesh_tone_and_of_band_noise():
    """The envelope of the band-passed TSA: a mesh tone modulated by a sinusoid has the envelope
    1 + m cos, NB4 = 1.5 (lines outside the band removed); Gaussian band noise has a Rayleigh
    envelope, kurtosis 3 - (6 pi^2 - 24 pi + 16) / (4 - pi)^2 = 3.245."""
    s, q = 512, 60
    phi = 2 * np.pi * np.arange(s) / s
    x = 1.0 + 0.8 * np.cos(2 * phi) + 0.3 * np.cos(20 * phi) + (1 + 0.5 * np.cos(3 * phi)) * np.cos(q * phi)
    env = band_envelope(x, q - 6, q + 6)
    np.testing.assert_allclose(env, 1 + 0.5 * np.cos(3 * phi), atol=1e-12)
    assert M.nb4(env) == pytest.approx(1.5, rel=1e-9)
    v = np.var(env)
    assert M.nb4(2 * env, [v, 4 * v]) == pytest.approx(16 * 1.5 * v**2 / (2.5 * v) ** 2, rel=1e-9)  # run of two
    rng = np.random.default_rng(8)
    n, lo, hi = 2**20, 1000, 100999
    spec = np.zeros(n // 2 + 1, complex)
    spec[lo:hi + 1] = rng.standard_normal(hi - lo + 1) + 1j * rng.standard_normal(hi - lo + 1)
    rayleigh = 3 - (6 * math.pi**2 - 24 * math.pi + 16) / (4 - math.pi) ** 2
    assert M.nb4(band_envelope(np.fft.irfft(spec, n=n), lo, hi)) == pytest.approx(rayleigh, abs=0.04)  # sd 0.008
    with pytest.raises(ValueError, match="band"):
        band_envelope(x, 0, 10)


@pytest.mark.parametrize("gear", GEARS.values(), ids=GEARS.keys())
def test_nb4_and_ser_through_the_pipeline(gear):
    """A 20 % AM of the first mesh harmonic present in healthy torque (18 for 18/18/54, 60 for
    20/19/58) at the sun-fault order N: sidebands of 0.1 x the mesh line, SER = 0.2, NB4 = 1.5."""
    q = gear.sun_teeth * (3 if gear.sun_teeth % 3 else 1)
    n = gear.n_planets
    prof = Profile(500, lambda phi: 1.0 + 0.25 * (1 + 0.2 * np.cos(n * phi)) * np.cos(q * phi))
    df = GearMetricsFeatures(gear=gear, channels=("output_torque_nm",)).fit_transform([synthetic_recording(gear, prof)])
    assert df["output_torque_nm__sideband_energy_ratio__1"].iloc[0] == pytest.approx(0.2, rel=0.01)
    assert df["output_torque_nm__nb4__1"].iloc[0] == pytest.approx(1.5, rel=0.01)


# --------------------------------------------------------------------------------------
# kinematics and the sun-fault line families
# --------------------------------------------------------------------------------------

def test_characteristic_frequencies_of_the_reference_case():
    f = GearTrain.thesis().frequencies(50.0)  # 3000 rpm, FEATURES-REFERENCE.md 1.1
    assert (f.f_carrier_hz, f.f_mesh_hz, f.f_rel_hz, f.f_sp_hz, f.f_e_hz) == pytest.approx((12.5, 675, 37.5, 112.5, 200))
    g = GearTrain.ema()
    f = g.frequencies(10.0)
    assert f.f_sp_hz / f.f_carrier_hz == pytest.approx(8.7)  # PHYSICS.md section 2
    assert g.ratio == pytest.approx(3.9)
    assert not g.in_phase and GearTrain.thesis().in_phase


def test_allowed_sideband_family_both_gear_trains():
    th, ema = GearTrain.thesis(), GearTrain.ema()
    for m in (1, 2, 3):  # 18/18/54: symmetric f_mesh +/- j f_sp, mesh line present
        assert th.sideband_orders(m, 6) == [-6, -3, 0, 3, 6]
    # 20/19/58: k = -20 m (mod 3): shifted, asymmetric, mesh line only at m = 3
    assert ema.sideband_orders(1, 6) == [-5, -2, 1, 4]
    assert ema.sideband_orders(2, 6) == [-4, -1, 2, 5]
    assert ema.sideband_orders(3, 6) == [-6, -3, 0, 3, 6]


@pytest.mark.parametrize("gear", GEARS.values(), ids=GEARS.keys())
def test_sideband_family_against_an_independent_per_planet_model(gear):
    """Torque = sum over planets i of mesh stiffness x crack dip, each in planet i's phase
    (sun mesh phase z_s (phi - psi_i), crack at phi = psi_i): the lines that survive the sum
    must be exactly the family given by GearTrain.sideband_orders."""
    s = 2048
    phi = 2 * np.pi * np.arange(s) / s
    z, n = gear.sun_teeth, gear.n_planets
    x = np.zeros(s)
    for i in range(n):
        psi = 2 * np.pi * i / n
        mesh = 1 + 0.3 * np.cos(z * (phi - psi)) + 0.1 * np.cos(2 * z * (phi - psi) + 0.5)
        d = np.angle(np.exp(1j * (phi - psi)))
        x += mesh * (1 - 0.2 * np.exp(-0.5 * (d / 0.1) ** 2))
    amp = np.abs(np.fft.rfft(x)) / s
    present = set(np.nonzero(amp > 1e-9 * amp.max())[0])
    for m in (1, 2):
        near = {q - m * z for q in present if abs(q - m * z) <= 6}
        assert near == set(gear.sideband_orders(m, 6))
    assert {q for q in present if q < z - 6} == set(range(0, z - 6, n))  # baseband j N = j f_sp


# --------------------------------------------------------------------------------------
# spectra, order tracking and speed invariance
# --------------------------------------------------------------------------------------

def test_power_spectrum_parseval_and_line_amplitude():
    fs, n = 1000.0, 3000
    t = np.arange(n) / fs
    x = 0.7 * np.cos(2 * np.pi * 123.4567 * t) + 0.01 * np.random.default_rng(0).standard_normal(n)
    ps = power_spectrum(x, fs)
    assert ps.df_hz == pytest.approx(fs / n)
    assert np.sum(ps.power) == pytest.approx(np.var(x), rel=1e-3)
    assert ps.line_amplitude(123.4567, 1.5 * ps.df_hz)[0] == pytest.approx(0.7, rel=5e-3)
    f, p, res = welch_psd(x, fs, segment_s=1.0)
    assert res == pytest.approx(1.0)
    assert np.trapezoid(p, f) == pytest.approx(np.var(x), rel=0.02)


def test_order_spectrum_of_a_variable_speed_record():
    fs = 5000.0
    t = np.arange(int(4 * fs)) / fs
    theta = 2 * np.pi * (10 * t + 2 * t**2)  # 10 -> 26 rev/s
    x = 0.5 * np.cos(7 * theta) + 0.2 * np.cos(23 * theta)
    orders, amp, revs = order_spectrum(x, np.mod(theta, 2 * np.pi), fs, max_order=40)
    assert revs == 71  # 10 t + 2 t^2 < 72 revolutions at the last sample
    for q, a in ((7, 0.5), (23, 0.2)):
        assert amp[np.argmin(np.abs(orders - q))] == pytest.approx(a, rel=0.01)


ORDER_FEATURES = ("ord_fsp1_amp", "ord_fsp2_amp", "ord_mesh1_amp", "ord_mesh_sb_rms", "tsa_rms", "tsa_kurtosis",
                  "fm0", "fm4", "m6a", "m8a", "na4", "energy_ratio", "sideband_index", "sideband_level_factor")


@pytest.mark.parametrize("gear", GEARS.values(), ids=GEARS.keys())
def test_order_domain_features_are_invariant_to_speed(gear):
    """The same angle-domain signal at 300 rpm, 900 rpm and 600 rpm +/- 15 % gives the same
    order-domain features; the time-domain line amplitudes do not survive the speed variation."""
    sig = crack_signal(gear)
    recs = [synthetic_recording(gear, Profile(rpm, sig, mod), name=f"{rpm}-{mod}")
            for rpm, mod in ((300, 0.0), (900, 0.0), (600, 0.15))]
    fx = FeatureExtractor(gear=gear, channels=("output_torque_nm",), families=("spectral", "order", "metrics"))
    df = fx.fit_transform(recs)
    assert (df["tsa_n_averages"] >= 10).all()
    for feat in ORDER_FEATURES:
        col = next(c for c in feature_columns(df) if c.split("__")[1] == feat)
        v = df[col].to_numpy()
        assert np.all(np.isfinite(v)), col
        assert np.ptp(v) <= 0.01 * np.max(np.abs(v)) + 1e-9, (col, v)
    # known answers through the whole chain: the ideal TSA is the signal on an exact angle grid
    s = 512
    ideal = np.abs(np.fft.rfft(sig(2 * np.pi * np.arange(s) / s))) * 2 / s
    z, n = gear.sun_teeth, gear.n_planets
    k_lo, k_hi = max(k for k in gear.sideband_orders(1, 6) if k < 0), min(k for k in gear.sideband_orders(1, 6) if k > 0)
    r = df.iloc[0]
    assert r["output_torque_nm__ord_fsp1_amp__nm"] == pytest.approx(ideal[n], rel=0.01)
    assert r["output_torque_nm__ord_mesh1_amp__nm"] == pytest.approx(ideal[z], rel=0.01)
    assert r["output_torque_nm__sideband_index__nm"] == pytest.approx((ideal[z + k_lo] + ideal[z + k_hi]) / 2, rel=0.01)
    # the time-domain line at f_mesh is smeared by the +/- 15 % speed modulation
    t_mesh = df["output_torque_nm__mesh1_amp__nm"].to_numpy()
    assert t_mesh[:2] == pytest.approx([ideal[z], ideal[z]], rel=0.01)
    assert t_mesh[2] < 0.6 * ideal[z]


def test_reverse_rotation_and_standstill():
    gear = GearTrain.ema()
    fwd = synthetic_recording(gear, Profile(600, crack_signal(gear)))
    ch = dict(fwd.channels)
    ch["motor_angle_rad"] = np.mod(-np.unwrap(ch["motor_angle_rad"]), 2 * np.pi)
    ch["motor_speed_rad_s"] = -ch["motor_speed_rad_s"]
    rev = Signals(fwd.sample_rate_hz, ch)
    n = fwd.n_samples
    still = Signals(fwd.sample_rate_hz, {"output_torque_nm": np.ones(n), "motor_angle_rad": np.full(n, 1.0),
                                         "motor_speed_rad_s": np.zeros(n)})
    fx = FeatureExtractor(gear=gear, channels=("output_torque_nm",))
    df = fx.fit_transform([fwd, rev, still])
    assert list(df["direction"]) == [1, -1, 0]
    cols = [c for c in feature_columns(df) if "__ord_" in c or c.split("__")[1] in ("fm4", "m6a", "tsa_kurtosis", "fm0")]
    np.testing.assert_allclose(df.loc[1, cols].astype(float), df.loc[0, cols].astype(float), rtol=1e-6, atol=1e-9)
    assert df.loc[2, cols].isna().all() and df.loc[2, "tsa_n_averages"] == 0


@pytest.mark.parametrize("gear", GEARS.values(), ids=GEARS.keys())
def test_fm0_of_a_mesh_tone_through_the_pipeline(gear):
    prof = Profile(500, lambda phi: 1.0 + 0.25 * np.cos(gear.sun_teeth * phi))
    df = GearMetricsFeatures(gear=gear, channels=("output_torque_nm",)).fit_transform(
        [synthetic_recording(gear, prof)])
    assert df["output_torque_nm__fm0__1"].iloc[0] == pytest.approx(2.0, rel=0.005)
    assert df["output_torque_nm__tsa_kurtosis__1"].iloc[0] == pytest.approx(1.5, rel=0.005)


@pytest.mark.parametrize("gear", GEARS.values(), ids=GEARS.keys())
def test_load_normalized_lines_of_a_known_ripple(gear):
    """Speed ripple a cos(2 N phi) and i_q ripple b cos(3 N phi) on a mean i_q of I0 at constant
    speed: accel_per_iq at j = 2 is a 2 pi 2 f_sp / I0, per_iq at j = 3 is b / I0, the others
    about 0; below MIN_LOAD_IQ_A no value."""
    fs, rpm, n = 8000.0, 600.0, gear.n_planets
    w = rpm * 2 * np.pi / 60
    t = np.arange(int(2.0 * fs)) / fs
    theta = w * t
    phi = theta / gear.motor_revs_per_relative_rev
    a, b, i0 = 0.05, 0.02, -2.5
    chans = {"motor_angle_rad": np.mod(theta, 2 * np.pi), "motor_speed_rad_s": w + a * np.cos(2 * n * phi),
             "iq_a": i0 + b * np.cos(3 * n * phi)}
    df = LoadNormalizedFeatures(gear=gear).fit_transform([Signals(fs, chans)])
    f_sp = gear.frequencies(rpm / 60).f_sp_hz
    assert df["motor_speed_rad_s__ord_fsp2_accel_per_iq__rad_s2_a"].iloc[0] == pytest.approx(
        a * 2 * np.pi * 2 * f_sp / abs(i0), rel=1e-3)
    assert df["iq_a__ord_fsp3_per_iq__1"].iloc[0] == pytest.approx(b / abs(i0), rel=1e-3)
    assert df["iq_a__ord_fsp2_per_iq__1"].iloc[0] < 1e-3 * b / abs(i0)
    chans["iq_a"] = np.full(t.size, 0.5 * MIN_LOAD_IQ_A)
    assert LoadNormalizedFeatures(gear=gear).fit_transform([Signals(fs, chans)]).filter(like="per_iq").isna().to_numpy().all()


def test_line_snr_of_noise_is_one_and_a_tone_does_not_leak_into_the_floor():
    """White noise: the power in an integer-order bin equals, on average, the power in the
    off-line bins, so mean(SNR^2) = 1; a tone 30x the noise at 2 N leaves the floor unchanged."""
    gear = GearTrain.ema()
    fs, rpm = 8000.0, 600.0
    w = rpm * 2 * np.pi / 60
    t = np.arange(int(40 * fs)) / fs
    theta = w * t
    phi = theta / gear.motor_revs_per_relative_rev
    noise = 0.01 * np.random.default_rng(4).standard_normal(t.size)
    iq = np.full(t.size, 2.0)

    def table(speed):
        chans = {"motor_angle_rad": np.mod(theta, 2 * np.pi), "motor_speed_rad_s": speed, "iq_a": iq}
        return LoadNormalizedFeatures(gear=gear, window_s=2.0).fit_transform([Signals(fs, chans)])

    quiet = table(w + noise)
    snr = quiet[[f"motor_speed_rad_s__ord_fsp{j}_snr__1" for j in (1, 2, 3)]].to_numpy()
    assert snr.size == 60 and np.mean(snr**2) == pytest.approx(1.0, abs=0.4)  # exponential: sd 1/sqrt(60)
    loud = table(w + noise + 0.3 * np.cos(2 * gear.n_planets * phi))
    # amplitude / SNR = the floor (times the same 2 pi f / |i_q| in both tables)
    floor_q, floor_l = (d["motor_speed_rad_s__ord_fsp2_accel_per_iq__rad_s2_a"] / d["motor_speed_rad_s__ord_fsp2_snr__1"]
                        for d in (quiet, loud))
    np.testing.assert_allclose(floor_l, floor_q, rtol=0.01)
    assert (loud["motor_speed_rad_s__ord_fsp2_snr__1"] > 10).all()


def test_load_gate_and_averaging_of_inspection_rows():
    """The gate keeps |mean i_q| >= the limit; averaging gives the group means (in chunks of n),
    keeps agreeing columns, joins differing ones and refuses to mix crack depths."""
    t = pd.DataFrame({"recording_id": list("abcdef"), "unit_id": [0, 0, 0, 0, 1, 1],
                      "label_crack_depth_m": [0.0, 0.0, 0.0, 0.0, 5e-4, 5e-4],
                      "cond_window": ["glide", "bench", "glide", "bench", "glide", "bench"],
                      "iq_a__mean__a": [2.0, -3.0, 0.5, 4.0, 1.0, 2.0], "x__amp__a": [1.0, 3.0, 5.0, 7.0, 2.0, 4.0]})
    gated = load_gate(t, 1.0)
    assert list(gated["recording_id"]) == ["a", "b", "d", "e", "f"]
    avg = average_rows(t, "unit_id")
    assert list(avg["x__amp__a"]) == [4.0, 3.0] and list(avg["meta_rows_averaged"]) == [4, 2]
    assert list(avg["cond_window"]) == ["bench+glide", "bench+glide"] and list(avg["recording_id"]) == ["unit_id=0", "unit_id=1"]
    chunks = average_rows(t.iloc[:5], "unit_id", n=2)  # unit 1 has one row left: no complete chunk
    assert list(chunks["x__amp__a"]) == [2.0, 6.0] and list(chunks["recording_id"]) == ["unit_id=0#0", "unit_id=0#1"]
    with pytest.raises(ValueError, match="mixes crack depths"):
        average_rows(t, "cond_window")
    with pytest.raises(ValueError, match="iq_a__mean__a"):
        load_gate(t.drop(columns="iq_a__mean__a"), 1.0)


def test_fm4_of_noise_through_the_pipeline():
    """TSA of white noise (any speed) is Gaussian: FM4 about 3 on average over windows."""
    gear = GearTrain.ema()
    fs = 8000.0
    t = np.arange(int(40 * fs)) / fs
    theta = 2 * np.pi * 8.0 * t
    x = np.random.default_rng(11).standard_normal(t.size)
    rec = Signals(fs, {"output_torque_nm": x, "motor_angle_rad": np.mod(theta, 2 * np.pi)})
    df = GearMetricsFeatures(gear=gear, channels=("output_torque_nm",), window_s=2.0).fit_transform([rec])
    fm4 = df["output_torque_nm__fm4__1"].to_numpy()
    assert fm4.size == 20
    # per window sd ~ sqrt(24/512) = 0.22 (fewer independent samples after the anti-alias filter)
    assert np.mean(fm4) == pytest.approx(3.0, abs=0.25)


# --------------------------------------------------------------------------------------
# motor current signature
# --------------------------------------------------------------------------------------

def test_park_inverts_the_motor_convention():
    rng = np.random.default_rng(5)
    th_m = np.cumsum(rng.uniform(0, 0.01, 1000))
    p = 4
    i_d, i_q = rng.normal(0, 0.3, 1000), rng.normal(2, 0.3, 1000)
    th = p * th_m
    # i_a = i_d cos(th) - i_q sin(th) (phases b, c shifted by -/+ 2 pi / 3)
    ia = np.cos(th) * i_d - np.sin(th) * i_q
    ib = np.cos(th - 2 * np.pi / 3) * i_d - np.sin(th - 2 * np.pi / 3) * i_q
    ic = np.cos(th + 2 * np.pi / 3) * i_d - np.sin(th + 2 * np.pi / 3) * i_q
    d, q = dq_currents(ia, ib, ic, np.mod(th_m, 2 * np.pi), p)
    np.testing.assert_allclose(d, i_d, atol=1e-12)
    np.testing.assert_allclose(q, i_q, atol=1e-12)
    a, b = clarke(ia, ib)  # two phases: ic = -(ia + ib)
    np.testing.assert_allclose(park(a, b, th)[1], i_q, atol=1e-12)


def test_current_signature_of_an_amplitude_modulated_current():
    gear = GearTrain.ema()
    fs, f_s, amp, mu = 8000.0, 10.0, 2.0, 0.05
    t = np.arange(int(4 * fs)) / fs
    f = gear.frequencies(f_s)
    th_m = 2 * np.pi * f_s * t
    th = gear.pole_pairs * th_m
    i_q = amp * (1 + mu * np.cos(2 * np.pi * f.f_sp_hz * t))
    chans = {"ia_a": -np.sin(th) * i_q, "ib_a": -np.sin(th - 2 * np.pi / 3) * i_q,
             "ic_a": -np.sin(th + 2 * np.pi / 3) * i_q, "motor_angle_rad": np.mod(th_m, 2 * np.pi)}
    df = CurrentSignatureFeatures(gear=gear).fit_transform([Signals(fs, chans)])
    r = df.iloc[0]
    assert r["est_f_e_hz"] == pytest.approx(40.0, rel=1e-6)
    assert r["iq_a__fsp1_amp__a"] == pytest.approx(mu * amp, rel=0.01)
    assert r["iq_a__fsp2_amp__a"] < 1e-6
    assert r["ia_a__fe_amp__a"] == pytest.approx(amp, rel=0.01)
    assert r["ia_a__femfsp1_amp__a"] == pytest.approx(mu * amp / 2, rel=0.01)
    assert r["ia_a__fepfsp1_amp__a"] == pytest.approx(mu * amp / 2, rel=0.01)
    assert r["ia_a__fe_fsp_sb_rel__1"] == pytest.approx(mu / math.sqrt(2), rel=0.02)


# --------------------------------------------------------------------------------------
# windows, table contract, API
# --------------------------------------------------------------------------------------

@settings(max_examples=30, deadline=None)
@given(lengths=st.lists(st.integers(50, 1500), min_size=1, max_size=4), window=st.floats(0.05, 1.2),
       overlap=st.sampled_from([0.0, 0.25, 0.5, 0.9]))
def test_windows_never_span_two_recordings(lengths, window, overlap):
    fs = 1000.0
    recs = []
    for i, n in enumerate(lengths):
        theta = 2 * np.pi * 8.0 * np.arange(n) / fs
        recs.append(Signals(fs, {"marker_u": np.full(n, float(i)), "motor_angle_rad": np.mod(theta, 2 * np.pi)},
                            name=f"r{i}", labels={"unit": i}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        df = SpectralFeatures(channels=("marker_u",), window_s=window, overlap=overlap, n_fsp_harmonics=0,
                              n_mesh_harmonics=0).fit_transform(recs)
    length = int(round(window * fs))
    hop = max(1, int(round(length * (1 - overlap))))
    expected = sum(0 if n < length else (n - length) // hop + 1 for n in lengths)
    assert len(df) == expected
    if len(df):
        # each window's samples come from one recording only
        assert (df["marker_u__std__u"] == 0).all()
        assert (df["marker_u__mean__u"] == df["label_unit"]).all()
        assert (df["recording_id"] == "r" + df["label_unit"].astype(int).astype(str)).all()
        ends = df["window_start_s"] + df["window_duration_s"]
        assert (ends <= df["label_unit"].map(lambda i: lengths[int(i)] / fs) + 1e-9).all()


def test_window_bounds_and_short_recordings():
    assert window_bounds(10, 1.0, None, 0.0) == [(0, 10)]
    assert window_bounds(100, 10.0, 2.0, 0.5) == [(s, s + 20) for s in range(0, 81, 10)]
    rec = synthetic_recording(GearTrain.ema(), Profile(500, lambda p: np.cos(p)), n_rel_revs=3)
    with pytest.warns(RuntimeWarning, match="shorter than window_s"):
        df = FeatureExtractor(window_s=100.0).fit_transform([rec])
    assert len(df) == 0 and "output_torque_nm__fm4__1" in df.columns
    with pytest.raises(ValueError, match="overlap"):
        FeatureExtractor(overlap=1.0).fit_transform([rec])


def test_feature_table_contract_and_definitions():
    gear = GearTrain.thesis()
    rec = synthetic_recording(gear, Profile(600, crack_signal(gear)), labels={"crack_depth_m": 1e-3, "cracked": True})
    rec.conditions.update({"temperature_c": 20.0, "mission_phase": "bench", "skip": [1, 2]})
    fx = FeatureExtractor(gear=gear, window_s=1.0, overlap=0.5)
    df = fx.fit_transform([rec])
    defs = fx.feature_definitions()
    assert list(defs["column"]) == feature_columns(df)
    assert defs["column"].is_unique and (defs["definition"].str.len() > 10).all()
    for _, d in defs.iterrows():
        assert d["column"].endswith("__" + d["unit"]) and d["column"].startswith(d["channel"] + "__")
    assert set(label_columns(df)) == {"label_crack_depth_m", "label_cracked"}
    assert {"cond_temperature_c", "cond_mission_phase"} <= set(df.columns) and "cond_skip" not in df.columns
    assert {"tsa_n_averages", "est_f_sp_hz", "window_index"} <= set(df.columns)
    # missing channels (no currents, no speed) give NaN, not an error
    assert df["iq_a__fm4__1"].isna().all() and df["ia_a__fe_amp__a"].isna().all()
    assert df["output_torque_nm__fm4__1"].notna().all()
    f = gear.frequencies(10.0)
    assert df["est_f_sp_hz"].to_numpy() == pytest.approx(f.f_sp_hz, rel=1e-6)


def test_sklearn_api():
    fx = FeatureExtractor(gear=GearTrain.thesis(), window_s=0.5, families=("order",))
    c = clone(fx)
    assert c.get_params()["gear"] == GearTrain.thesis() and c.get_params()["window_s"] == 0.5
    rec = synthetic_recording(GearTrain.thesis(), Profile(600, np.cos))
    assert fx.fit([rec]) is fx
    assert list(fx.transform(rec).columns) == list(fx.transform([rec]).columns)
    with pytest.raises(TypeError):
        fx.transform([np.zeros(10)])
    with pytest.raises(ValueError, match="families"):
        FeatureExtractor(families=("bogus",)).fit([rec])
    # the single-family transformers give the same values as the combined one
    both = FeatureExtractor(gear=GearTrain.thesis(), channels=("output_torque_nm",)).fit_transform([rec])
    one = OrderFeatures(gear=GearTrain.thesis(), channels=("output_torque_nm",)).fit_transform([rec])
    cols = feature_columns(one)
    pd.testing.assert_frame_equal(both[cols], one[cols])


def test_na4_star_baseline_is_learned_from_healthy_recordings_only():
    gear = GearTrain.ema()
    base = lambda phi: np.cos(gear.sun_teeth * phi) + 0.1 * np.cos(4 * phi) + 0.05 * np.cos(7 * phi)
    healthy = synthetic_recording(gear, Profile(500, base), labels={"cracked": False}, name="h")
    worse = synthetic_recording(gear, Profile(500, lambda p: base(p) + 0.1 * np.cos(4 * p) + 0.05 * np.cos(7 * p)),
                                labels={"cracked": True}, name="c")
    fx = GearMetricsFeatures(gear=gear, channels=("output_torque_nm",), na4_baseline=True)
    with pytest.raises(Exception, match="fit"):
        fx.transform([healthy])
    df = fx.fit([healthy, worse]).transform([healthy, worse])
    star = df["output_torque_nm__na4_star__1"].to_numpy()
    na4 = df["output_torque_nm__na4__1"].to_numpy()
    assert star[0] == pytest.approx(na4[0], rel=1e-6)
    assert star[1] == pytest.approx(16 * na4[1], rel=0.01)  # residual doubled, baseline frozen


def test_signals_from_frame():
    fs = 1000.0
    n = 500
    t = 10.0 + np.arange(n) / fs
    df = pd.DataFrame({"time_s": t, "ia_a": np.sin(t), "motor_angle_rad": np.mod(30 * t, 2 * np.pi),
                       "truth_crack_depth_m": np.full(n, 2e-4), "note": ["x"] * n})
    s = Signals.from_frame(df)
    assert s.sample_rate_hz == pytest.approx(fs) and s.t0_s == pytest.approx(10.0)
    assert set(s.channels) == {"ia_a", "motor_angle_rad"} and set(s.truth) == {"truth_crack_depth_m"}
    assert s.labels == {}  # labels are never rebuilt from truth channels
    np.testing.assert_allclose(np.diff(s.unwrapped_angle()), 30 / fs, rtol=1e-6)
    with pytest.raises(ValueError, match="uniform"):
        Signals.from_frame(df.assign(time_s=t**2))
    with pytest.raises(ValueError, match="length"):
        Signals(fs, {"a": np.zeros(3), "b": np.zeros(4)})
    with pytest.raises(ValueError, match="ring_teeth"):
        GearTrain(20, 19, 57, 3)


# --------------------------------------------------------------------------------------
# realistic check on simulated recordings (default sensor noise)
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def simulated_pair():
    from simulator.api import Scenario, simulate

    out = []
    for depth, seed in ((0.0, 1), (1.0e-3, 2)):
        rec = simulate(Scenario(t_start_s=3361.0, duration_s=1.0, crack_depth_m=depth, seed=seed))
        out.append(Signals.from_frame(rec.to_frame(), rec.sample_rate_hz, conditions=rec.conditions,
                                      labels=rec.labels, name=f"depth{depth:g}"))
    return out


def test_features_on_simulated_recordings(simulated_pair):
    healthy, cracked = simulated_pair
    df = extract_features([healthy, cracked], GearTrain.ema(), progress=False)
    assert len(df) == 2 and df["tsa_n_averages"].min() >= 5
    # speed-derived frequencies agree with the simulator's own (truth) values
    np.testing.assert_allclose(df["est_f_sp_hz"], df["cond_f_sp_hz"], rtol=2e-3)
    np.testing.assert_allclose(df["est_f_mesh_hz"], df["cond_f_mesh_hz"], rtol=2e-3)
    # i_q from the Park transform carries the load (i_d ~ 0 under field orientation)
    assert (df["iq_a__mean__a"] > 0.5).all()
    np.testing.assert_allclose(df["iq_a__mean__a"], df["ia_a__fe_amp__a"], rtol=0.05)
    assert df[feature_columns(df)].notna().all().all()
    # a 1 mm crack (critical depth 1.4 mm) raises the sun-fault lines 2 f_sp and 3 f_sp of the
    # measured motor speed, in the time-domain spectrum and in the synchronous average. (The
    # i_q and torque lines are below the sensor noise in 1 s records: see the report.)
    h, c = df.iloc[0], df.iloc[1]
    for feat in ("fsp2_amp", "fsp3_amp", "ord_fsp2_amp", "ord_fsp3_amp"):
        col = f"motor_speed_rad_s__{feat}__rad_s"
        assert c[col] > 1.2 * h[col], (col, h[col], c[col])
