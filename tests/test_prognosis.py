"""Prognosis: crack state-space model, particle filter, UKF and the prognostic metrics.

References come from outside the code under test: ``simulator.crack.cycles_to_grow`` and
``grow_crack`` (adaptive RK45, rtol 1e-10), a scipy ``solve_ivp`` integration of the
bin-averaged NASGRO rate written out here, the Paris closed form with constant Y, the exact
moments of the Gamma process, filterpy's resampling functions, and metric values computed by
hand from Saxena et al. (2010). The synthetic run-to-failure fleet is made with
``simulator.crack.crack_growth_rate`` and ``solve_ivp`` (unit-to-unit scatter in log10 C and
in the initial flaw, Gaussian depth observations), not with the model under test.
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from filterpy.monte_carlo import stratified_resample as fp_stratified
from filterpy.monte_carlo import systematic_resample as fp_systematic
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from phm.prognosis import CrackPrior, CrackStateSpace, CrackUKF, LoadSpectrum, MeasurementModel, ParticleFilter, RulDistribution
from phm.prognosis.filters import effective_sample_size, stratified_resample, systematic_resample
from phm.prognosis.model import calibrate_measurement_noise
from phm.prognosis.metrics import (
    SUMMARY_KEYS,
    UnitPredictions,
    alpha_lambda,
    alpha_lambda_curve,
    convergence,
    cumulative_relative_accuracy,
    error_convergence,
    evaluate_units,
    interval_coverage,
    prognostic_horizon,
    prognostic_horizon_fraction,
    relative_accuracy,
    relative_accuracy_at,
    rul_summary,
)
from phm.prognosis.model import THRESHOLD_NODE_STEP
from simulator.crack import (
    CrackGrowthMaterial,
    constant_factor,
    crack_growth_rate,
    critical_crack_depth_m,
    cycles_to_grow,
    edge_crack_factor_tada,
    grow_crack,
)

EMA = CrackGrowthMaterial.ema()
W = 1.556e-3  # ema root chord s_Fn (EMA-PARAMETERS.md section 8)
A_CRIT = 1.0e-3  # 64 % of the root chord (sheet section 8: 65-70 %)
TADA = edge_crack_factor_tada
# per-flight spectrum (911 cycles, EMA-PARAMETERS.md section 6): most engagements below the
# threshold of a 0.5 mm crack, a few loaded ones; median life of the fleet ~ 400 flights
BINS = [(20e6, 700), (38e6, 150), (46e6, 55), (58e6, 6)]
SPECTRUM = LoadSpectrum.from_bins(BINS)
NF = SPECTRUM.cycles_per_flight
REF = math.log10(EMA.nasgro_c)
SIGMA_M = 0.02e-3  # depth-estimate noise of the synthetic fleet
OBS_EVERY = 10  # flights between observations


def model(**kw):
    kw.setdefault("critical_depth_m", A_CRIT)
    kw.setdefault("measurement", MeasurementModel(SIGMA_M))
    return CrackStateSpace(EMA, W, **kw)


# --------------------------------------------------------------------------------------
# 1. Block integration against simulator.crack
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("stress_pa", [45e6, 60e6, 90e6])
@pytest.mark.parametrize("a0_m", [0.5e-3, 0.8e-3])
def test_cycles_to_failure_matches_cycles_to_grow(stress_pa, a0_m):
    m = model(flight_cv=0.0)
    ref = cycles_to_grow(a0_m, A_CRIT, stress_pa, 0.0, EMA, W, "nasgro", TADA)
    got = float(m.cycles_to_failure(a0_m, REF, LoadSpectrum.constant(stress_pa)))
    assert ref.reason == "end_depth"
    assert got == pytest.approx(ref.cycles, rel=5e-3)  # brief: 0.5 %; observed ~1e-5


@pytest.mark.parametrize("stress_pa,cycles", [(45e6, 1e4), (60e6, 1e4), (90e6, 1e3), (90e6, 2e3)])
def test_block_growth_matches_grow_crack(stress_pa, cycles):
    """The depth *increment* of one block agrees with grow_crack to 0.5 % (stricter than the
    depth itself, which barely changes in a short block)."""
    m = model(flight_cv=0.0)
    a0 = 0.5e-3
    ref = grow_crack(a0, cycles, stress_pa, 0.0, EMA, W, "nasgro", TADA, failure_depth_m=A_CRIT)
    res = m.propagate(np.array([a0]), np.array([REF]), cycles, LoadSpectrum.constant(stress_pa))
    assert ref.reason == "cycles" and not res.failed[0]
    assert res.a_m[0] - a0 == pytest.approx(ref.a_final_m - a0, rel=5e-3)


def test_k_c_failure_depth_and_life_match_simulator():
    m = CrackStateSpace(EMA, W, flight_cv=0.0)  # no critical depth: K_max >= K_c governs
    sp = LoadSpectrum.constant(90e6)
    table = m.damage_table(sp)
    assert table.failure_mode == "k_c"
    assert table.a_failure == pytest.approx(critical_crack_depth_m(90e6, 0.0, EMA, W, TADA), rel=1e-9)
    ref = cycles_to_grow(0.5e-3, 1.5e-3, 90e6, 0.0, EMA, W, "nasgro", TADA)
    assert ref.reason == "unstable"
    assert float(m.cycles_to_failure(0.5e-3, REF, sp)) == pytest.approx(ref.cycles, rel=5e-3)


def test_paris_constant_y_closed_form():
    """Paris with constant Y: N = (a1^(1-n/2) - a0^(1-n/2)) / ((1 - n/2) C (Y dS sqrt(pi))^n)."""
    y, ds, a0, a1 = 1.12, 60e6, 0.3e-3, 1.0e-3
    m = CrackStateSpace(EMA, W, law="paris", geometry=constant_factor(y), critical_depth_m=a1, flight_cv=0.0)
    n, c = EMA.paris_n, EMA.paris_c
    k = y * ds * 1e-6 * math.sqrt(math.pi)
    exact = (a1 ** (1 - n / 2) - a0 ** (1 - n / 2)) / ((1 - n / 2) * c * k**n)
    got = float(m.cycles_to_failure(a0, math.log10(c), LoadSpectrum.constant(ds)))
    assert got == pytest.approx(exact, rel=1e-4)


def test_multi_bin_spectrum_matches_independent_integration():
    """Cycle-averaged NASGRO rate of the 4-bin spectrum, integrated here with solve_ivp."""
    s = np.array([b[0] for b in BINS])
    n = np.array([b[1] for b in BINS], float)

    def rate(cycle, y):
        return [np.dot(n, crack_growth_rate(min(y[0], A_CRIT), s, 0.0, EMA, W, "nasgro", TADA)) / n.sum()]

    hit = lambda cycle, y: y[0] - A_CRIT  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rate, (0.0, 1e9), [0.5e-3], events=hit, rtol=1e-10, atol=1e-14, dense_output=True)
    life = sol.t_events[0][0]
    m = model(flight_cv=0.0)
    assert float(m.cycles_to_failure(0.5e-3, REF, SPECTRUM)) == pytest.approx(life, rel=5e-3)
    a_half = m.grow(0.5e-3, REF, 0.5 * life, SPECTRUM)
    assert float(a_half) - 0.5e-3 == pytest.approx(float(sol.sol(0.5 * life)[0]) - 0.5e-3, rel=5e-3)


_DETERMINISTIC = model(flight_cv=0.0)


@settings(max_examples=40, deadline=None)
@given(a0=st.floats(0.42e-3, 0.9e-3), dtheta=st.floats(-0.4, 0.4),
       f1=st.floats(0.0, 1.0), f2=st.floats(0.0, 1.0))
def test_blocks_compose_exactly(a0, dtheta, f1, f2):
    """Growing N1 then N2 cycles equals growing N1 + N2 (the damage coordinate is additive)."""
    m = _DETERMINISTIC
    life = float(m.cycles_to_failure(a0, REF + dtheta, SPECTRUM))
    n1, n2 = 0.5 * f1 * life, 0.45 * f2 * life
    one = m.propagate(np.array([a0]), np.array([REF + dtheta]), n1 + n2, SPECTRUM).a_m[0]
    mid = m.propagate(np.array([a0]), np.array([REF + dtheta]), n1, SPECTRUM).a_m
    two = m.propagate(mid, np.array([REF + dtheta]), n2, SPECTRUM).a_m[0]
    assert two == pytest.approx(one, rel=1e-6, abs=1e-12)
    assert one >= a0


def test_stress_factor_equals_scaled_spectrum():
    """A constant stress factor on the model is the same as the spectrum scaled by it."""
    scaled = model(flight_cv=0.0)
    factored = model(flight_cv=0.0, stress_factor=lambda a, s: np.full(np.broadcast_shapes(np.shape(a), np.shape(s)), 1.1))
    a = np.array([0.5e-3, 0.7e-3])
    assert factored.cycles_to_failure(a, REF, SPECTRUM) == pytest.approx(
        scaled.cycles_to_failure(a, REF, SPECTRUM.scaled(1.1)), rel=1e-9)


def test_arrested_crack_never_fails():
    """Below the NASGRO threshold of every bin the crack does not grow: RUL inf."""
    m = model(flight_cv=0.1)
    sp = LoadSpectrum.constant(30e6)  # threshold depth 0.62 mm at 30 MPa
    res = m.propagate(np.array([0.5e-3]), np.array([REF]), 1e6, sp, np.random.default_rng(0))
    assert res.a_m[0] == 0.5e-3 and not res.failed[0]
    assert np.isinf(m.cycles_to_failure(np.array([0.5e-3]), REF, sp, np.random.default_rng(0))[0])


def test_spectrum_helpers():
    """Histogram of engagement stresses keeps the cycles per flight and the Paris damage
    sum n dS^m; the mean of two flights' spectra grows a crack at the mean of their rates."""
    rng = np.random.default_rng(4)
    stresses = rng.uniform(0.0, 60e6, 3 * 911)
    sp = LoadSpectrum.from_stress_samples(stresses, n_flights=3, n_bins=12, exponent=3.35)
    assert sp.cycles_per_flight == pytest.approx(911.0)
    assert np.dot(sp.cycles, sp.stress_range_pa**3.35) == pytest.approx(np.sum(stresses**3.35) / 3, rel=1e-9)
    m = model(flight_cv=0.0)
    s1, s2 = LoadSpectrum.constant(45e6), LoadSpectrum.constant(60e6)
    a = np.array([0.55e-3, 0.8e-3])
    mean_rate = 0.5 * (m.rate(a, REF, s1) + m.rate(a, REF, s2))
    assert m.rate(a, REF, LoadSpectrum.mean_of([s1, s2])) == pytest.approx(mean_rate, rel=1e-12)
    prior = CrackPrior.from_observation(0.52e-3, MeasurementModel(0.02e-3, bias=0.02e-3), REF, 0.2)
    assert prior.depth_m == pytest.approx(0.5e-3) and prior.depth_log_sd == pytest.approx(0.04)
    with pytest.raises(ValueError, match="cycles"):
        LoadSpectrum([40e6], [-1.0])


# --------------------------------------------------------------------------------------
# 2. Threshold crossing inside a block
# --------------------------------------------------------------------------------------


def _failure_by_blocks(m, a0, theta, block):
    a, t = np.array([a0]), 0.0
    while True:
        res = m.propagate(a, np.array([theta]), block, SPECTRUM)
        if res.failed[0]:
            return t + res.failure_fraction[0] * block, t + block
        a, t = res.a_m, t + block


def test_failure_time_not_quantised_to_block():
    m = model(flight_cv=0.0)
    exact = float(m.cycles_to_failure(0.5e-3, REF, SPECTRUM))
    block = 0.04 * exact  # 25 blocks per life: a block-end time would be off by up to 4 %
    t1, end1 = _failure_by_blocks(m, 0.5e-3, REF, block)
    t2, _ = _failure_by_blocks(m, 0.5e-3, REF, 0.5 * block)
    assert t2 == pytest.approx(t1, rel=5e-3)  # halving the block: < 0.5 %
    assert t1 == pytest.approx(exact, rel=5e-3)
    assert abs(end1 - exact) > 5e-3 * exact or end1 == pytest.approx(exact)  # the test can tell


def test_stochastic_failure_time_independent_of_block():
    """Mean first-passage time with prediction blocks of 20 and 10 flights agree to 0.5 %
    (20000 samples: the sampling sd of the mean is ~0.02 % of the life)."""
    m = model(flight_cv=0.2)
    a = np.full(20000, 0.55e-3)
    th = np.full(a.size, REF)
    t_a = m.cycles_to_failure(a, th, SPECTRUM, np.random.default_rng(1), block_cycles=20 * NF)
    t_b = m.cycles_to_failure(a, th, SPECTRUM, np.random.default_rng(2), block_cycles=10 * NF)
    det = float(m.cycles_to_failure(0.55e-3, REF, SPECTRUM))
    assert t_b.mean() == pytest.approx(t_a.mean(), rel=5e-3)
    assert t_a.mean() == pytest.approx(det, rel=5e-3)
    # first passage of a Gamma process with unit mean rate: sd = sqrt(kv L), kv = N_f cv^2
    assert t_a.std() == pytest.approx(math.sqrt(NF * 0.2**2 * det), rel=0.05)


# --------------------------------------------------------------------------------------
# 3. Process noise scales with block length
# --------------------------------------------------------------------------------------


def test_damage_variance_linear_in_cycles():
    """200000 Gamma draws per block length: sampling sd of a variance ~0.3 %; tolerance 3 %."""
    m = model(flight_cv=0.15)
    a = np.full(200000, 0.6e-3)
    th = np.full(a.size, REF + 0.1)
    var = {}
    for flights in (5, 10, 20):
        res = m.propagate(a, th, flights * NF, SPECTRUM, np.random.default_rng(flights))
        var[flights] = res.damage_increment.var()
        assert var[flights] == pytest.approx(float(m.damage_variance(REF + 0.1, flights * NF, SPECTRUM)), rel=0.03)
    assert var[10] / var[5] == pytest.approx(2.0, rel=0.03)
    assert var[20] / var[10] == pytest.approx(2.0, rel=0.03)


def test_depth_variance_of_one_block_linear_in_length():
    """For blocks short against the life the depth variance of a one-block prediction doubles
    with the block length (the growth rate changes by < 0.5 % across the block)."""
    m = model(flight_cv=0.3)
    a = np.full(200000, 0.6e-3)
    th = np.full(a.size, REF)
    v1 = m.propagate(a, th, 2 * NF, SPECTRUM, np.random.default_rng(3)).a_m.var()
    v2 = m.propagate(a, th, 4 * NF, SPECTRUM, np.random.default_rng(4)).a_m.var()
    assert v2 / v1 == pytest.approx(2.0, rel=0.04)


def test_two_half_blocks_equal_one_block_in_distribution():
    m = model(flight_cv=0.3)
    a = np.full(100000, 0.6e-3)
    th = np.full(a.size, REF)
    one = m.propagate(a, th, 20 * NF, SPECTRUM, np.random.default_rng(5)).a_m
    half = m.propagate(a, th, 10 * NF, SPECTRUM, np.random.default_rng(6)).a_m
    two = m.propagate(half, th, 10 * NF, SPECTRUM, np.random.default_rng(7)).a_m
    growth_one, growth_two = one - 0.6e-3, two - 0.6e-3
    assert growth_two.mean() == pytest.approx(growth_one.mean(), rel=0.01)
    assert growth_two.var() == pytest.approx(growth_one.var(), rel=0.04)


def test_zero_flight_cv_is_deterministic():
    m = model(flight_cv=0.0)
    a = np.full(1000, 0.6e-3)
    res = m.propagate(a, np.full(a.size, REF), 10 * NF, SPECTRUM, np.random.default_rng(0))
    assert np.ptp(res.a_m) == 0.0 and res.a_m[0] > 0.6e-3


# --------------------------------------------------------------------------------------
# 4. Measurement model
# --------------------------------------------------------------------------------------


def test_calibrate_measurement_noise_recovers_sigma_and_bias():
    """20000 pairs: sd of the sigma estimate = sigma/sqrt(2n) = 0.5 %; tolerance 3 %."""
    rng = np.random.default_rng(11)
    truth = rng.uniform(0.3e-3, 1.0e-3, 20000)
    est = truth + 5e-6 + 30e-6 * rng.standard_normal(truth.size)
    cal = calibrate_measurement_noise(est, truth)
    assert cal.sigma == pytest.approx(30e-6, rel=0.03)
    assert cal.bias == pytest.approx(5e-6, abs=3 * 30e-6 / math.sqrt(truth.size))
    est_log = truth * np.exp(0.08 * rng.standard_normal(truth.size))
    cal_log = calibrate_measurement_noise(est_log, truth, kind="lognormal")
    assert cal_log.kind == "lognormal" and cal_log.sigma == pytest.approx(0.08, rel=0.03)


def test_calibrate_measurement_noise_rejects_bad_input():
    with pytest.raises(ValueError, match="finite"):
        calibrate_measurement_noise([1e-4, np.nan, 2e-4], [1e-4, 1e-4, 2e-4])
    with pytest.raises(ValueError, match="one true depth per estimate"):
        calibrate_measurement_noise([1e-4, 2e-4, 3e-4], [1e-4, 2e-4])


# --------------------------------------------------------------------------------------
# 5. Resampling
# --------------------------------------------------------------------------------------


class _GlobalUniform:
    """Feeds our resamplers the draws filterpy takes from numpy's global state."""

    def random(self, size=None):
        return np.random.random(size)


@pytest.mark.parametrize("ours,theirs", [(systematic_resample, fp_systematic),
                                         (stratified_resample, fp_stratified)])
def test_resampling_matches_filterpy(ours, theirs):
    w = np.random.default_rng(3).gamma(0.5, size=500)
    w /= w.sum()
    for seed in range(5):
        np.random.seed(seed)
        ref = theirs(w)
        np.random.seed(seed)
        assert np.array_equal(ours(w, _GlobalUniform()), ref)


@pytest.mark.parametrize("resample", [systematic_resample, stratified_resample])
def test_resampling_preserves_expected_weights(resample):
    """E[count_i] = N w_i: mean counts over 4000 resamplings (count sd <= 1 per draw, so the
    mean's sd <= 0.016); tolerance 0.08."""
    rng = np.random.default_rng(0)
    w = rng.gamma(1.0, size=50)
    w /= w.sum()
    counts = np.zeros(w.size)
    for _ in range(4000):
        counts += np.bincount(resample(w, rng), minlength=w.size)
    assert np.max(np.abs(counts / 4000 - w.size * w)) < 0.08


def test_systematic_counts_are_floor_or_ceil():
    rng = np.random.default_rng(1)
    w = rng.gamma(1.0, size=200)
    w /= w.sum()
    c = np.bincount(systematic_resample(w, rng), minlength=w.size)
    assert np.all((c >= np.floor(w.size * w) - 1e-9) & (c <= np.ceil(w.size * w) + 1e-9))
    assert effective_sample_size(np.ones(10)) == pytest.approx(10.0)


# --------------------------------------------------------------------------------------
# 6. RUL distribution
# --------------------------------------------------------------------------------------


def test_rul_distribution_units_and_statistics():
    d = RulDistribution([911.0 * k for k in range(1, 101)], cycles_per_flight=911.0, flight_hours_per_flight=1.2)
    assert d.mean("flights") == pytest.approx(50.5)
    assert d.mean("flight_hours") == pytest.approx(50.5 * 1.2)
    assert d.median("cycles") == pytest.approx(50.5 * 911.0)
    lo, hi = d.interval(0.9, "flights")
    assert lo == pytest.approx(5.5) and hi == pytest.approx(95.5)  # Hazen positions (k - 0.5)/100
    assert d.prob_between(10, 20, "flights") == pytest.approx(0.11)
    w = RulDistribution([1.0, 2.0, 3.0], weights=[0.1, 0.8, 0.1])
    assert w.median() == pytest.approx(2.0) and w.mean() == pytest.approx(2.0)
    with pytest.raises(ValueError, match="unit"):
        d.mean("days")


def test_rul_distribution_infinite_mass():
    d = RulDistribution([10.0, 20.0, np.inf, np.inf])
    assert d.finite_fraction == 0.5 and math.isinf(d.mean())
    # Hazen positions 0.125, 0.375 (finite) then the infinite half
    assert d.quantile(0.25) == pytest.approx(15.0) and d.quantile(0.45) == 20.0
    assert math.isinf(d.quantile(0.6)) and d.cdf(20.0) == 0.5
    assert d.to_dict("cycles")["mean"] is None


# --------------------------------------------------------------------------------------
# 7. Filters on a synthetic run-to-failure fleet
# --------------------------------------------------------------------------------------

N_UNITS = 24
N_PARTICLES = 1000


def _true_growth(a0_m, mat):
    """Independent truth: solve_ivp of the bin-averaged NASGRO rate of ``mat`` from ``a0_m`` to
    A_CRIT (cycles as time); returns (dense solution, cycles to A_CRIT)."""
    s = np.array([b[0] for b in BINS])
    n = np.array([b[1] for b in BINS], float)

    def rate(cycle, y):
        return [np.dot(n, crack_growth_rate(min(y[0], A_CRIT), s, 0.0, mat, W, "nasgro", TADA)) / NF]

    hit = lambda cycle, y: y[0] - A_CRIT  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rate, (0.0, 1e9), [a0_m], events=hit, rtol=1e-8, atol=1e-13, dense_output=True)
    return sol, sol.t_events[0][0]


def _truth_unit(seed):
    """One unit: log10 C ~ N(ref, 0.15), a0 ~ 0.5 mm exp(N(0, 0.03)); truth by solve_ivp of the
    bin-averaged rate; observations every 10 flights until failure."""
    rng = np.random.default_rng(seed)
    theta = REF + 0.15 * rng.standard_normal()
    a0 = 0.5e-3 * math.exp(0.03 * rng.standard_normal())
    sol, eol = _true_growth(a0, dataclasses.replace(EMA, nasgro_c=10**theta))
    times = np.arange(0.0, eol, OBS_EVERY * NF)
    depths = sol.sol(times)[0]
    return {"theta": theta, "times": times, "depths": depths, "eol": eol,
            "z": depths + SIGMA_M * rng.standard_normal(times.size)}


def _prior():
    return CrackPrior(0.5e-3, 0.05, REF, 0.2)


def _run(units, make):
    out = []
    for k, u in enumerate(units):
        est = make(k)
        preds, theta_mid, depth_in, prev = [], None, [], 0.0
        for i, (t, z, a) in enumerate(zip(u["times"], u["z"], u["depths"])):
            est.update(float(z), t - prev)
            prev = t
            preds.append(est.predict_rul())
            s = est.state_summary()
            depth_in.append(s["depth_m"]["q05"] <= a <= s["depth_m"]["q95"])
            if theta_mid is None and t >= 0.5 * u["eol"]:
                theta_mid = s["log10_c"]["q05"] <= u["theta"] <= s["log10_c"]["q95"]
        out.append({"est": est, "unit": UnitPredictions(u["times"], u["eol"] - u["times"], preds, f"u{k}"),
                    "theta_mid": theta_mid, "depth_in": depth_in})
    return out


@pytest.fixture(scope="module")
def fleet():
    return [_truth_unit(100 + k) for k in range(N_UNITS)]


@pytest.fixture(scope="module")
def pf_runs(fleet):
    m = model(flight_cv=0.1)
    return _run(fleet, lambda k: ParticleFilter(m, _prior(), N_PARTICLES, SPECTRUM, seed=k))


@pytest.fixture(scope="module")
def ukf_runs(fleet):
    m = model(flight_cv=0.1)
    return _run(fleet, lambda k: CrackUKF(m, _prior(), SPECTRUM, n_rul_samples=1000, seed=k))


def _coverage_checks(runs):
    ev = evaluate_units([r["unit"] for r in runs])
    per_unit = np.array([u["coverage"] for u in ev["units"]])
    # A calibrated posterior covers 90 % on average; the predictions of one unit are strongly
    # correlated, so per-unit coverage scatters widely (observed 0.55-1.0 over 24 units).
    assert 0.8 <= ev["fleet"]["coverage"] <= 0.98
    assert np.mean(per_unit >= 0.7) >= 0.75  # "most observation times, most units"
    depth_cov = np.mean(np.concatenate([r["depth_in"] for r in runs]))
    assert 0.8 <= depth_cov <= 0.98  # the depth posterior is calibrated too
    theta_cov = np.mean([r["theta_mid"] for r in runs])
    assert theta_cov >= 0.7  # nominal 0.9; binomial sd over 24 units 0.06
    return ev


def test_particle_filter_covers_true_rul(pf_runs):
    ev = _coverage_checks(pf_runs)
    assert ev["fleet"]["prognostic_horizon_median_fraction"] > 0.3


def test_particle_filter_resamples_on_ess_not_every_step(pf_runs):
    for r in pf_runs:
        pf = r["est"]
        assert 0 < pf.n_resamples < pf.n_updates
        # resampled exactly at the steps where the ESS fell below N/2
        assert all(h.resampled == (h.ess < 0.5 * N_PARTICLES) for h in pf.history)
    frac = np.mean([r["est"].n_resamples / r["est"].n_updates for r in pf_runs])
    assert frac < 0.5  # observed ~0.2


def test_liu_west_keeps_parameter_spread(fleet, pf_runs):
    """With Liu-West the log10 C cloud keeps (nearly) N distinct values and a non-zero spread at
    every step; without it (discount 1) resampling leaves only duplicates of a few parents."""
    for r in pf_runs:
        hist = r["est"].history
        assert all(h.log10_c_sd > 0.0 for h in hist)
        assert min(h.unique_log10_c for h in hist) > 0.9 * N_PARTICLES
    m = model(flight_cv=0.1)
    plain = _run(fleet[:4], lambda k: ParticleFilter(m, _prior(), N_PARTICLES, SPECTRUM, seed=k,
                                                     liu_west_discount=1.0))
    assert max(r["est"].history[-1].unique_log10_c for r in plain) < 0.5 * N_PARTICLES


def test_ukf_covariance_stays_positive_definite(ukf_runs):
    for r in ukf_runs:
        ukf = r["est"]
        assert all(h.min_eigenvalue > 0.0 for h in ukf.history)
        np.linalg.cholesky(ukf.P)
        assert ukf.pd_repairs <= 0.02 * ukf.n_updates  # repairs are a fallback, not the rule


def test_ukf_covers_and_agrees_with_particle_filter(pf_runs, ukf_runs):
    _coverage_checks(ukf_runs)
    rel = [abs(p.median() - q.median()) / r
           for a, b in zip(pf_runs, ukf_runs)
           for p, q, r in zip(a["unit"].predictions, b["unit"].predictions, a["unit"].true_rul)]
    assert np.median(rel) < 0.1  # observed 0.06: same model, different posterior approximation


def test_ukf_repairs_a_broken_covariance():
    m = model(flight_cv=0.1)
    ukf = CrackUKF(m, _prior(), SPECTRUM, seed=0)
    ukf.ukf.P = np.array([[1e-3, 2e-3], [2e-3, 1e-3]])  # eigenvalues 3e-3 and -1e-3
    ukf.update(0.5e-3, 10 * NF)
    assert ukf.pd_repairs >= 1
    assert np.linalg.eigvalsh(ukf.P).min() > 0.0


def test_rul_summary_keys_and_values(pf_runs):
    s = rul_summary([r["unit"] for r in pf_runs], filter_name="pf")
    assert set(SUMMARY_KEYS) <= set(s)
    assert s["n_units"] == N_UNITS and s["filter"] == "pf"
    for key in ("alpha_lambda_pass_fraction", "prognostic_horizon_median_fraction", "relative_accuracy_median"):
        assert s[key] is not None and (0.0 <= s[key] <= 1.0 or key == "relative_accuracy_median")
    assert s["alpha"] == 0.2 and s["lambda"] == 0.5


# --------------------------------------------------------------------------------------
# 8. Degenerate inputs and documented behaviour
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("make", ["pf", "ukf"])
def test_degenerate_inputs(make):
    m = model(flight_cv=0.1)
    est = (ParticleFilter(m, _prior(), 500, SPECTRUM, seed=0) if make == "pf"
           else CrackUKF(m, _prior(), SPECTRUM, seed=0))
    with pytest.raises(ValueError, match="observation"):
        est.update(float("nan"), 10 * NF)
    with pytest.raises(ValueError, match="cycles_since_last"):
        est.update(0.5e-3, -1.0)
    # no observation yet: the prior's RUL distribution, finite and positive
    prior_rul = est.predict_rul()
    assert 0.0 < prior_rul.median("flights") < math.inf
    # missing observation: propagate only
    est.update(None, 50 * NF)
    assert est.time_cycles == 50 * NF
    # an observation > 3 sigma beyond the failure depth: a detected failure, RUL 0
    with pytest.warns(RuntimeWarning, match="beyond the failure depth"):
        est.update(1.3e-3, 10 * NF)
    assert est.failure_observed and est.predict_rul().quantile(0.95) == 0.0


def test_spectrum_required():
    m = model()
    pf = ParticleFilter(m, _prior(), 100, seed=0)
    with pytest.raises(ValueError, match="spectrum"):
        pf.update(0.5e-3, 100.0)


# --------------------------------------------------------------------------------------
# 9. Metrics against hand-computed values
# --------------------------------------------------------------------------------------

T = np.arange(10.0)  # predictions at t = 0..9, end of life at 10
R = 10.0 - T


def test_metrics_perfect_predictor():
    preds = [np.array([r]) for r in R]
    assert np.allclose(relative_accuracy(R, preds), 1.0)
    assert cumulative_relative_accuracy(T, R, preds) == 1.0
    curve = alpha_lambda_curve(T, R, preds, alpha=0.2, beta=0.5)
    assert np.all(curve.mass == 1.0) and np.all(curve.passed)
    assert alpha_lambda(T, R, preds, lam=0.5) and alpha_lambda(T, R, preds, lam=0.5, onward=True)
    for bounds in ("eol", "rul"):
        assert prognostic_horizon(T, R, preds, stay_within=True, bounds=bounds) == 10.0  # whole life
    assert prognostic_horizon_fraction(T, R, preds) == 1.0
    assert error_convergence(T, R, preds) == 0.0
    assert interval_coverage(R, preds, 0.9) == 1.0


def test_metrics_biased_predictor():
    """Every prediction 10 % long: RA = 0.9; passes alpha 0.2, fails alpha 0.05; with Saxena's
    bounds r* +/- alpha t_EoL, alpha 0.05 is met once 0.1 r* <= 0.5, i.e. from t = 5."""
    preds = [np.array([1.1 * r]) for r in R]
    assert np.allclose(relative_accuracy(R, preds), 0.9)
    assert cumulative_relative_accuracy(T, R, preds, weights="late") == pytest.approx(0.9)
    assert relative_accuracy_at(T, R, preds, lam=0.5) == pytest.approx(0.9)
    assert alpha_lambda(T, R, preds, alpha=0.2) and not alpha_lambda(T, R, preds, alpha=0.05)
    assert np.all(alpha_lambda_curve(T, R, preds, alpha=0.05).mass == 0.0)
    assert prognostic_horizon(T, R, preds, alpha=0.05) == pytest.approx(5.0)
    assert prognostic_horizon(T, R, preds, alpha=0.05, bounds="rul") == 0.0  # never in the 5 % cone
    assert prognostic_horizon_fraction(T, R, preds, alpha=0.05) == pytest.approx(0.5)
    # convergence of M_i = 0.1 (10 - t_i), i = 0..8 (the last M is not used):
    # area 5.4, x_c = 18.3/5.4 = 61/18, y_c = 1.92/5.4 = 16/45
    assert error_convergence(T, R, preds, normalise=False) == pytest.approx(math.hypot(61 / 18, 16 / 45))
    assert interval_coverage(R, preds, 0.9) == 0.0


def test_convergence_hand_example():
    assert convergence([0.0, 1.0, 2.0], [2.0, 1.0, 0.0]) == pytest.approx(5.0 * math.sqrt(2.0) / 6.0)


def test_alpha_lambda_mass_of_a_distribution():
    r = 8.0
    samples = r * np.array([0.7, 0.9, 1.0, 1.1, 1.3])
    t, rr = np.array([2.0]), np.array([r])
    assert alpha_lambda_curve(t, rr, [samples]).mass[0] == pytest.approx(0.6)
    assert alpha_lambda(t, rr, [samples], lam=0.0, beta=0.5)
    assert not alpha_lambda(t, rr, [samples], lam=0.0, beta=0.7)
    weighted = (samples, [0.1, 0.2, 0.4, 0.2, 0.1])
    assert alpha_lambda_curve(t, rr, [weighted]).mass[0] == pytest.approx(0.8)
    assert relative_accuracy(rr, [weighted], estimator="mean")[0] == pytest.approx(1.0)


def test_prognostic_horizon_stays_within():
    """In the 20 % cone at t = 2, out at t = 4, in from t = 6: PH 8 (first) vs 4 (stays)."""
    factor = {0: 2.0, 1: 2.0, 2: 1.0, 3: 1.0, 4: 2.0, 5: 2.0}
    preds = [np.array([factor.get(int(t), 1.0) * r]) for t, r in zip(T, R)]
    assert prognostic_horizon(T, R, preds, bounds="rul") == 8.0
    assert prognostic_horizon(T, R, preds, bounds="rul", stay_within=True) == 4.0


def test_relative_accuracy_on_rul_not_time_of_event():
    """ProgPy's ToE-based RA scores a 20 % RUL error at t = 8 of 10 as 1 - 0.4/10 = 0.96; on the
    RUL (Saxena) it is 0.8."""
    assert relative_accuracy([2.0], [np.array([2.4])])[0] == pytest.approx(0.8)


def test_metrics_reject_inconsistent_truth():
    with pytest.raises(ValueError, match="t_EoL - t"):
        evaluate_units([UnitPredictions(T, R * 2.0, [np.array([r]) for r in R])])


def test_evaluate_units_pools_units():
    good = UnitPredictions(T, R, [np.array([r]) for r in R], "good")
    bad = UnitPredictions(T, R, [np.array([1.5 * r]) for r in R], "bad")
    fleet = evaluate_units([good, bad])["fleet"]
    assert fleet["n_units"] == 2
    assert fleet["alpha_lambda_pass_fraction"] == 0.5
    assert fleet["relative_accuracy_median"] == pytest.approx(0.75)  # median of 1.0 and 0.5
    assert fleet["coverage"] == 0.5


# --------------------------------------------------------------------------------------
# 10. Determinism
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["pf", "ukf"])
def test_seeded_filters_are_deterministic(kind, fleet):
    u = fleet[0]
    m = model(flight_cv=0.1)

    def run(seed):
        est = (ParticleFilter(m, _prior(), 500, SPECTRUM, seed=seed) if kind == "pf"
               else CrackUKF(m, _prior(), SPECTRUM, seed=seed, n_rul_samples=500))
        prev = 0.0
        for t, z in list(zip(u["times"], u["z"]))[:8]:
            est.update(float(z), t - prev)
            prev = t
        return est.predict_rul().samples()

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_unused_warning_filters_do_not_leak():
    """Normal observations raise no warning."""
    m = model(flight_cv=0.1)
    pf = ParticleFilter(m, _prior(), 200, SPECTRUM, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pf.update(0.5e-3, 10 * NF)


# --------------------------------------------------------------------------------------
# 11. The grid-posterior reference (phm.prognosis.oracle) and the filters against it
# --------------------------------------------------------------------------------------
# Paris with constant Y has the closed-form trajectory a(N)^(1-n/2) = a0^(1-n/2) + (1-n/2) C k^n N,
# k = Y dS sqrt(pi), so the exact posterior of (ln a0, log10 C) and its RUL can be computed here
# by brute force (a dense fixed grid) without the damage tables, and units drawn from the prior
# make every credible interval of the exact posterior cover the truth at its nominal rate.

PARIS_Y, PARIS_DS, PARIS_A0, PARIS_CRIT = 1.12, 60e6, 0.3e-3, 1.0e-3
PARIS_REF = math.log10(EMA.paris_c)
PARIS_PRIOR = CrackPrior(PARIS_A0, 0.05, PARIS_REF, 0.2)
PARIS_SPECTRUM = LoadSpectrum.constant(PARIS_DS)
PARIS_SIGMA = 0.02e-3


def _paris_model(flight_cv=0.0):
    return CrackStateSpace(EMA, W, law="paris", geometry=constant_factor(PARIS_Y), critical_depth_m=PARIS_CRIT,
                           measurement=MeasurementModel(PARIS_SIGMA), flight_cv=flight_cv)


def _paris_closed_form(a0, log10_c, cycles):
    """(depth after ``cycles``, cycles to the critical depth) for arrays a0, log10 C."""
    e = 1.0 - EMA.paris_n / 2.0
    rate = e * 10.0**log10_c * (PARIS_Y * PARIS_DS * 1e-6 * math.sqrt(math.pi)) ** EMA.paris_n
    life = (PARIS_CRIT**e - a0**e) / rate
    depth = np.where(cycles < life, np.abs(a0**e + rate * cycles) ** (1.0 / e), PARIS_CRIT)
    return depth, life


def _paris_unit(rng, every=5, upto=0.5):
    """A unit drawn from the prior, observed every ``every`` flights up to ``upto`` of its life."""
    a0, th = PARIS_PRIOR.sample(1, rng)
    life = float(_paris_closed_form(a0, th, 0.0)[1][0])
    t = np.arange(0.0, upto * life, every * NF)
    depth = _paris_closed_form(a0[0], th[0], t)[0]
    return {"a0": a0[0], "theta": th[0], "times": t, "life": life, "z": depth + PARIS_SIGMA * rng.standard_normal(t.size)}


def _feed(est, unit):
    prev = 0.0
    for t, z in zip(unit["times"], unit["z"]):
        est.update(float(z), t - prev)
        prev = t
    return est


def _weighted_quantiles(x, w, qs):
    o = np.argsort(x)
    c = np.cumsum(w[o]) - 0.5 * w[o]
    return np.interp(qs, c, x[o])


def test_grid_posterior_matches_brute_force_posterior():
    """GridPosterior (adaptive 81 x 81 grid through the damage tables) against the posterior on a
    fixed 801 x 801 grid over +-7 prior sd with the closed-form trajectories."""
    from phm.prognosis.oracle import GridPosterior

    rng = np.random.default_rng(3)
    for _ in range(3):
        u = _paris_unit(rng)
        g = _feed(GridPosterior(_paris_model(), PARIS_PRIOR, PARIS_SPECTRUM, seed=0), u)
        la = math.log(PARIS_A0) + np.linspace(-7, 7, 801) * PARIS_PRIOR.depth_log_sd
        th = PARIS_REF + np.linspace(-7, 7, 801) * PARIS_PRIOR.log10_c_sd
        a0, tt = (v.ravel() for v in np.meshgrid(np.exp(la), th, indexing="ij"))
        logp = (-0.5 * ((np.log(a0) - math.log(PARIS_A0)) / PARIS_PRIOR.depth_log_sd) ** 2
                - 0.5 * ((tt - PARIS_REF) / PARIS_PRIOR.log10_c_sd) ** 2)
        for t, z in zip(u["times"], u["z"]):
            logp -= 0.5 * ((z - _paris_closed_form(a0, tt, t)[0]) / PARIS_SIGMA) ** 2
        w = np.exp(logp - logp.max())
        w /= w.sum()
        rul = np.maximum(_paris_closed_form(a0, tt, 0.0)[1] - u["times"][-1], 0.0)
        ref_q = _weighted_quantiles(rul, w, [0.05, 0.5, 0.95])
        got = g.predict_rul()
        np.testing.assert_allclose(got.quantile([0.05, 0.5, 0.95]), ref_q, rtol=5e-3)
        m = float(np.dot(w, tt))
        sd = math.sqrt(float(np.dot(w, (tt - m) ** 2)))
        s = g.state_summary()["log10_c"]
        assert s["mean"] == pytest.approx(m, abs=0.02 * sd)
        assert s["sd"] == pytest.approx(sd, rel=0.02)
        assert g.n_regrids >= 1  # the grid followed the posterior


def _interval_hits(est, unit):
    s = est.state_summary()["log10_c"]
    lo, hi = est.predict_rul().interval(0.9)
    true_rul = unit["life"] - unit["times"][-1]
    return s["q05"] <= unit["theta"] <= s["q95"], lo <= true_rul <= hi


@pytest.fixture(scope="module")
def prior_units():
    rng = np.random.default_rng(11)
    return [_paris_unit(rng, every=10) for _ in range(200)]


@pytest.mark.parametrize("kind", ["oracle", "pf"])
def test_credible_intervals_are_calibrated_on_units_from_the_prior(kind, prior_units):
    """Units drawn from the prior, the exact model: the 90 % intervals of log10 C and of the RUL
    at half-life cover the truth in 90 % of 200 units (binomial sd 0.021; band +-2.5 sd)."""
    from phm.prognosis.oracle import GridPosterior

    m = _paris_model()
    hits = []
    for k, u in enumerate(prior_units):
        est = (GridPosterior(m, PARIS_PRIOR, PARIS_SPECTRUM, seed=k) if kind == "oracle"
               else ParticleFilter(m, PARIS_PRIOR, 1000, PARIS_SPECTRUM, seed=k))
        hits.append(_interval_hits(_feed(est, u), u))
    cov = np.mean(hits, axis=0)
    assert np.all((cov >= 0.85) & (cov <= 0.95)), cov


def test_particle_filter_and_ukf_agree_with_the_grid_posterior(prior_units):
    """Same prior, model and observations, 8 units at half-life: the particle filter's RUL 5/50/95 %
    quantiles match the exact posterior's within 0.1 of its 90 % width (observed <= 0.07 with
    4000 particles: Monte Carlo error); the UKF's Gaussian posterior is a coarser approximation
    (median off by up to 0.2 widths, observed; mean 0.09)."""
    from phm.prognosis.oracle import GridPosterior

    m = _paris_model()
    ukf_dev = []
    for k, u in enumerate(prior_units[:8]):
        ref = _feed(GridPosterior(m, PARIS_PRIOR, PARIS_SPECTRUM, seed=k), u).predict_rul()
        pf = _feed(ParticleFilter(m, PARIS_PRIOR, 4000, PARIS_SPECTRUM, seed=k), u).predict_rul()
        ukf = _feed(CrackUKF(m, PARIS_PRIOR, PARIS_SPECTRUM, seed=k, n_rul_samples=4000), u).predict_rul()
        q_ref = np.array(ref.quantile([0.05, 0.5, 0.95]))
        width = q_ref[2] - q_ref[0]
        assert np.all(np.abs(np.array(pf.quantile([0.05, 0.5, 0.95])) - q_ref) < 0.1 * width)
        ukf_dev.append(abs(ukf.median() - q_ref[1]) / width)
    assert max(ukf_dev) < 0.3 and np.mean(ukf_dev) < 0.15


def test_grid_posterior_interface_and_degenerate_inputs():
    from phm.prognosis.oracle import GridPosterior

    m = _paris_model(flight_cv=0.1)
    g = GridPosterior(m, PARIS_PRIOR, PARIS_SPECTRUM, seed=0, n_rul_samples=500)
    prior_rul = g.predict_rul()  # no observation: the prior's RUL, with the future Gamma noise
    assert prior_rul.n == 500 and math.isfinite(prior_rul.median())
    with pytest.raises(ValueError, match="observation"):
        g.update(float("nan"), 10 * NF)
    with pytest.raises(ValueError, match="cycles_since_last"):
        g.update(0.3e-3, -1.0)
    g.update(None, 10 * NF)  # propagation only
    assert g.n_observations == 0 and g.time_cycles == 10 * NF
    with pytest.warns(RuntimeWarning, match="beyond the failure depth"):
        g.update(2.0 * PARIS_CRIT, 0.0)
    assert g.failure_observed and g.predict_rul().median() == 0.0
    with pytest.raises(ValueError, match="n_nodes"):
        GridPosterior(m, PARIS_PRIOR, PARIS_SPECTRUM, n_nodes=3)


# --------------------------------------------------------------------------------------
# 12. The threshold parameter ln(dK_0 / dK_0,material)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.0, 0.02, 0.0123, -0.071, 0.118])
def test_threshold_nodes_match_the_scaled_material(q):
    """On a node (q = k h) and between nodes, the interpolated tables against RK45 with dK_0
    scaled by exp(q) (``cycles_to_grow``): life within 1e-3, one block's increment within 0.5 %;
    the life integrated in 100 blocks within 1e-3 of the one-step value (the blend is between
    block maps, so block composition is exact only on the nodes)."""
    mat = dataclasses.replace(EMA, delta_k0_mpa_sqrt_m=EMA.delta_k0_mpa_sqrt_m * math.exp(q))
    m = model(flight_cv=0.0)
    sp = LoadSpectrum.constant(60e6)
    ref = cycles_to_grow(0.5e-3, A_CRIT, 60e6, 0.0, mat, W, "nasgro", TADA)
    life = float(m.cycles_to_failure(0.5e-3, REF, sp, log_dk0=q))
    assert ref.reason == "end_depth" and life == pytest.approx(ref.cycles, rel=1e-3)
    step = grow_crack(0.5e-3, 1e4, 60e6, 0.0, mat, W, "nasgro", TADA, failure_depth_m=A_CRIT)
    got = m.propagate(np.array([0.5e-3]), np.array([REF]), 1e4, sp, log_dk0=np.array([q]))
    assert got.a_m[0] - 0.5e-3 == pytest.approx(step.a_final_m - 0.5e-3, rel=5e-3)
    depth, failed = m.trajectory(np.array([0.5e-3]), np.array([REF]), np.array([1e4, 2 * ref.cycles]), sp,
                                 log_dk0=np.array([q]))
    assert depth[0, 0] == pytest.approx(got.a_m[0], rel=1e-12) and failed[0].tolist() == [False, True]
    a, n, block = np.array([0.5e-3]), 0.0, life / 100
    while True:
        res = m.propagate(a, np.array([REF]), block, sp, log_dk0=np.array([q]))
        if res.failed[0]:
            n += res.failure_fraction[0] * block
            break
        a, n = res.a_m, n + block
    assert n == pytest.approx(life, rel=1e-3)


THRESHOLD_PRIOR = CrackPrior(0.5e-3, 0.03, REF, 0.15, log_dk0_sd=0.05)


def _threshold_unit(seed):
    """A unit from THRESHOLD_PRIOR (log10 C, a0 and dK_0 drawn), truth by solve_ivp of the
    bin-averaged NASGRO rate with the unit's dK_0; observed every 10 flights up to half-life."""
    rng = np.random.default_rng(seed)
    a0, th = THRESHOLD_PRIOR.sample(1, rng)
    q = float(THRESHOLD_PRIOR.sample_log_dk0(1, rng)[0])
    mat = dataclasses.replace(EMA, nasgro_c=10 ** th[0], delta_k0_mpa_sqrt_m=EMA.delta_k0_mpa_sqrt_m * math.exp(q))
    sol, eol = _true_growth(a0[0], mat)
    times = np.arange(0.0, 0.5 * eol, OBS_EVERY * NF)
    depths = sol.sol(times)[0]
    return {"theta": th[0], "times": times, "life": eol, "z": depths + SIGMA_M * rng.standard_normal(times.size)}


@pytest.mark.parametrize("kind", ["oracle", "pf"])
def test_threshold_filters_are_calibrated_on_units_from_the_prior(kind):
    """(a0, log10 C, dK_0) from the prior, truth integrated independently: the 90 % intervals of
    log10 C and of the RUL at half-life cover the truth in 90 % of 120 units (binomial sd
    0.027; band +-2.2 sd)."""
    from phm.prognosis.oracle import GridPosterior

    m = model(flight_cv=0.0)
    hits = []
    for k in range(120):
        u = _threshold_unit(500 + k)
        est = (GridPosterior(m, THRESHOLD_PRIOR, SPECTRUM, seed=k) if kind == "oracle"
               else ParticleFilter(m, THRESHOLD_PRIOR, 1000, SPECTRUM, seed=k))
        hits.append(_interval_hits(_feed(est, u), u))
    cov = np.mean(hits, axis=0)
    assert np.all((cov >= 0.84) & (cov <= 0.96)), cov


# --------------------------------------------------------------------------------------
# 13. One observation per inspection: the mean of its estimates
# --------------------------------------------------------------------------------------


def _inspection_table(rng, n_units=6, n_insp=8, per=4, common_sd=0.05e-3, own_sd=0.2e-3):
    rows = []
    for u in range(n_units):
        for i in range(n_insp):
            truth = 0.55e-3 + 0.02e-3 * i
            common = common_sd * rng.standard_normal()
            for _ in range(per):
                rows.append({"unit_id": u, "flight": 10.0 * i, "cycles": 10.0 * i * NF, "flight_hours": 10.0 * i,
                             "depth_estimate_m": truth + common + own_sd * rng.standard_normal(),
                             "truth_depth_m": truth, "truth_flights_to_failure": 500.0})
    return rows


def test_averaged_inspections_calibrate_the_sigma_of_the_mean():
    """Estimates with an error shared by the inspection (sd 0.05 mm) plus their own (0.2 mm), 4 per
    inspection: the calibrated sigma of the means is sqrt(0.05^2 + 0.2^2 / 4) = 0.112 mm (not
    0.2 / 2 = 0.1 mm as for independent errors); chi-square 99 % band for 48 means."""
    import pandas as pd

    from phm.studies.fleet import FleetObservations, run_filters

    rng = np.random.default_rng(5)
    obs = FleetObservations(pd.DataFrame(_inspection_table(rng, n_units=6, n_insp=8)), depth_source="depth_model")
    avg = obs.averaged()
    assert len(avg) == 48 and set(avg.table["n_estimates"]) == {4} and avg.measurement_sigma_m is None
    first = obs.table.groupby(["unit_id", "cycles"])["depth_estimate_m"].mean().to_numpy()
    np.testing.assert_allclose(avg.table["depth_estimate_m"].to_numpy(), first, rtol=1e-15)
    preds = run_filters(avg, "ukf", n_rul_samples=50, units=[0])
    sigma = preds[0].extra["measurement"]["sigma_m"]
    expected, n = math.hypot(0.05e-3, 0.2e-3 / 2), 40  # calibrated on the 5 other units' 40 means
    from scipy.stats import chi2
    lo, hi = expected * math.sqrt(chi2.ppf(0.005, n - 1) / (n - 1)), expected * math.sqrt(chi2.ppf(0.995, n - 1) / (n - 1))
    assert lo <= sigma <= hi


def test_averaged_known_noise_is_the_same_posterior():
    """Independent Gaussian noise: ``averaged`` gives sigma / sqrt(n), and n estimates at once or
    their mean with sigma / sqrt(n) are the same likelihood up to a constant, so the exact
    posterior (GridPosterior) is the same."""
    import pandas as pd

    from phm.studies.fleet import FleetObservations
    from phm.prognosis.oracle import GridPosterior

    rng = np.random.default_rng(2)
    table = pd.DataFrame(_inspection_table(rng, n_units=2, n_insp=3, per=4))
    assert FleetObservations(table, "synthetic", 0.2e-3).averaged().measurement_sigma_m == pytest.approx(0.1e-3)
    with pytest.raises(ValueError, match="same number of estimates"):
        FleetObservations(table.iloc[1:], "synthetic", 0.2e-3).averaged()
    u = _paris_unit(rng, every=10)
    z4 = np.array([_paris_closed_form(np.array([PARIS_A0]), np.array([u["theta"]]), t)[0][0] for t in u["times"]])
    z4 = z4[:, None] + PARIS_SIGMA * rng.standard_normal((z4.size, 4))
    m1, m2 = _paris_model(), _paris_model()
    m2.measurement = MeasurementModel(PARIS_SIGMA / 2.0)
    one, mean = GridPosterior(m1, PARIS_PRIOR, PARIS_SPECTRUM), GridPosterior(m2, PARIS_PRIOR, PARIS_SPECTRUM)
    prev = 0.0
    for t, zs in zip(u["times"], z4):
        for k, z in enumerate(zs):
            one.update(float(z), t - prev if k == 0 else 0.0)
        mean.update(float(zs.mean()), t - prev)
        prev = t
    np.testing.assert_allclose(one.predict_rul().quantile([0.05, 0.5, 0.95]),
                               mean.predict_rul().quantile([0.05, 0.5, 0.95]), rtol=3e-3)


# --------------------------------------------------------------------------------------
# 13. Compiled block maps (phm.prognosis.lookup) against np.interp on the same tables
# --------------------------------------------------------------------------------------


def _interp_reference(table, a, dg):
    """One node's block by np.interp on its own damage table: (G(a) with -inf below an arrest
    depth, remaining damage, depth after the block before the failure clamp)."""
    g0 = np.where(table.arrest & (a < table.a_lo), -np.inf, np.interp(a, table.a_nodes, table.g_nodes))
    rem = np.where(a >= table.a_failure, 0.0, table.g_failure - g0)
    with np.errstate(invalid="ignore"):
        moved = np.maximum(np.interp(np.clip(g0 + dg, 0.0, table.g_failure), table.g_nodes, table.a_nodes), a)
    return g0, rem, np.where(np.isneginf(g0) | ~(dg > 0.0), a, moved)


@pytest.mark.parametrize("log_dk0_sd", [0.0, 0.05])
def test_compiled_propagate_equals_np_interp_reference(log_dk0_sd):
    """``propagate`` (and the threshold nodes' levels, depths and deterministic lives) against an
    independent reference, np.interp on each particle's own damage tables (those of
    ``threshold_variant`` for the threshold nodes, blended (1 - w) x_k + w x_k+1), for random
    particles and the table ends (below and at a_lo, a table row, at and beyond a_f), with the
    same Gamma draws: within 1e-12 (the same arithmetic: in practice bit for bit)."""
    m = model(flight_cv=0.1)
    t = m.damage_table(SPECTRUM)
    rng = np.random.default_rng(11)
    ends = [0.5 * t.a_lo, t.a_lo, t.a_nodes[7], np.nextafter(t.a_failure, 0.0), t.a_failure, 1.01 * t.a_failure]
    a = np.concatenate([rng.uniform(0.8 * t.a_lo, t.a_failure, 3000), ends])
    th = REF + 0.2 * rng.standard_normal(a.size)
    cycles = OBS_EVERY * NF
    dg = m._damage_increment(th, cycles, SPECTRUM, np.random.default_rng(5))
    if log_dk0_sd == 0.0:
        q = None
        g0, rem, moved = _interp_reference(t, a, dg)
        failed = (a >= t.a_failure) | (g0 + dg >= t.g_failure)
        frac = np.where(a >= t.a_failure, 0.0, np.clip(rem / dg, 0.0, 1.0))
    else:
        q = log_dk0_sd * rng.standard_normal(a.size)
        q[:3] = [0.0, THRESHOLD_NODE_STEP, -3 * THRESHOLD_NODE_STEP]  # on a node: w = 0
        u = q / THRESHOLD_NODE_STEP
        k, w = np.floor(u).astype(int), u - np.floor(u)
        per_node = np.empty((2, 3, a.size))
        for side in (0, 1):
            for j in np.unique(k + side):
                sel = k + side == j
                per_node[side][:, sel] = _interp_reference(m.threshold_variant(j).damage_table(SPECTRUM),
                                                           a[sel], dg[sel])
        rem = np.where(w > 0.0, (1.0 - w) * per_node[0, 1] + w * per_node[1, 1], per_node[0, 1])
        moved = np.where(w > 0.0, (1.0 - w) * per_node[0, 2] + w * per_node[1, 2], per_node[0, 2])
        failed = (a >= t.a_failure) | ((dg > 0.0) & (dg >= rem))
        frac = np.where(a >= t.a_failure, 0.0, np.clip(rem / dg, 0.0, 1.0))
        stack, i, _ = m._stack(q, SPECTRUM)
        for side in (0, 1):
            g_node, rem_node = stack.levels(a, i + side)
            np.testing.assert_allclose(g_node, per_node[side, 0], rtol=1e-12, atol=0.0)
            np.testing.assert_allclose(rem_node, per_node[side, 1], rtol=1e-12, atol=0.0)
        g_query = np.clip(per_node[0, 0], 0.0, None) + dg
        ref_depth = np.array([np.interp(g, tb.g_nodes, tb.a_nodes) for g, tb in
                              zip(g_query, (m.threshold_variant(j).damage_table(SPECTRUM) for j in k))])
        np.testing.assert_allclose(stack.depth(g_query, i), ref_depth, rtol=1e-12, atol=0.0)
        life = m.cycles_to_failure(a, th, SPECTRUM, log_dk0=q)
        ref_life = np.where(a >= t.a_failure, 0.0, np.maximum(rem, 0.0) / m.damage_rate(th))
        np.testing.assert_allclose(life, ref_life, rtol=1e-12, atol=0.0)
    res = m.propagate(a, th, cycles, SPECTRUM, np.random.default_rng(5), log_dk0=q)
    np.testing.assert_array_equal(res.failed, failed)
    np.testing.assert_allclose(res.a_m, np.where(failed, t.a_failure, np.minimum(moved, t.a_failure)),
                               rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(res.failure_fraction, np.where(failed, frac, np.nan), rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(res.damage_increment, np.where(np.isinf(rem), 0.0, dg))
    assert res.failed[-2:].all() and not res.failed[-6:-4].any()  # at/beyond a_f failed, at/below a_lo not
