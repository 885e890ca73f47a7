"""Time the prognosis filters: particle-filter update and RUL prediction, UKF, vectorised vs loop.

Measured in one process on the same crack model (ema material, 1.556 mm root chord, 1.0 mm
critical depth, a 4-bin per-flight spectrum of 911 cycles) and the same synthetic unit
(observations every 10 flights, sigma 0.02 mm):

- PF ``update`` (propagate over 10 flights + weight + ESS-triggered resampling) per
  observation, for 1000 and 5000 particles, with the spectrum's damage table cached (the
  normal case: the same mission spectrum) and rebuilt every time (a new spectrum per block);
- PF ``predict_rul`` (Gamma first passage with the bridge refinement) per observation;
- the same PF with the threshold parameter (prior ``log_dk0_sd`` 0.05: three static
  parameters, the interpolated threshold-node tables, as ``phm rul`` runs it);
- UKF ``update`` and ``predict_rul`` (1000 posterior samples);
- the vectorised PF update against the same update written as a per-particle Python loop
  (one ``propagate`` and one likelihood call per particle): the ratio is the point of the
  vectorisation;
- the compiled block maps of ``CrackStateSpace.propagate`` (``phm.prognosis.lookup``)
  against the previous numpy implementation (``_NumpyModel``, a copy kept here as the
  baseline: np.interp on the damage table, threshold nodes through one np.interp over
  offset-stacked tables), both PFs from the same seed: times, ratio and the largest relative
  difference of the posterior particles (0 for two parameters; the offsets' rounding, ~1e-10,
  with the threshold parameter).

Usage: python benchmarks/bench_prognosis.py [--repeats N]
"""

import argparse
import math
import statistics
import time

import numpy as np

from phm.prognosis import (CrackPrior, CrackStateSpace, CrackUKF, LoadSpectrum, MeasurementModel,
                           ParticleFilter)
from phm.prognosis.model import THRESHOLD_NODE_STEP, Propagation, _blend

BINS = [(20e6, 700), (38e6, 150), (46e6, 55), (58e6, 6)]
SIGMA_M = 0.02e-3
OBS_EVERY_FLIGHTS = 10


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _observations(model, spectrum, n_obs=30, seed=0):
    """Depth observations of one unit (truth from the model's exact deterministic growth)."""
    rng = np.random.default_rng(seed)
    cycles = OBS_EVERY_FLIGHTS * spectrum.cycles_per_flight
    truth = model.grow(0.5e-3, model.reference_log10_c + 0.1, cycles * np.arange(n_obs), spectrum)
    return truth + SIGMA_M * rng.standard_normal(n_obs), cycles


def _pf(model, spectrum, n, seed=0, log_dk0_sd=0.0):
    prior = CrackPrior(0.5e-3, 0.05, model.reference_log10_c, 0.2, log_dk0_sd)
    return ParticleFilter(model, prior, n_particles=n, spectrum=spectrum, seed=seed)


def bench_pf(model, spectrum, n, repeats, fresh_table=False, log_dk0_sd=0.0):
    z, cycles = _observations(model, spectrum)
    per_update, per_predict = [], []
    for r in range(repeats):
        pf = _pf(model, spectrum, n, seed=r, log_dk0_sd=log_dk0_sd)
        pf.update(float(z[0]), 0.0)
        for zi in z[1:]:
            if fresh_table:
                model._cache.clear()
            t0 = time.perf_counter()
            pf.update(float(zi), cycles)
            t1 = time.perf_counter()
            pf.predict_rul()
            t2 = time.perf_counter()
            per_update.append(t1 - t0)
            per_predict.append(t2 - t1)
    return statistics.median(per_update), statistics.median(per_predict)


def bench_ukf(model, spectrum, repeats):
    z, cycles = _observations(model, spectrum)
    per_update, per_predict = [], []
    for r in range(repeats):
        ukf = CrackUKF(model, CrackPrior(0.5e-3, 0.05, model.reference_log10_c, 0.2), spectrum,
                       n_rul_samples=1000, seed=r)
        ukf.update(float(z[0]), 0.0)
        for zi in z[1:]:
            t0 = time.perf_counter()
            ukf.update(float(zi), cycles)
            t1 = time.perf_counter()
            ukf.predict_rul()
            t2 = time.perf_counter()
            per_update.append(t1 - t0)
            per_predict.append(t2 - t1)
    return statistics.median(per_update), statistics.median(per_predict)


def _loop_update(model, pf, z, cycles, spectrum):
    """The PF update of ``ParticleFilter.update`` written particle by particle."""
    n = pf.n_particles
    a = np.empty(n)
    for i in range(n):
        res = model.propagate(pf.a[i:i + 1], pf.log10_c[i:i + 1], cycles, spectrum, pf.rng)
        a[i] = res.a_m[0]
    logw = np.empty(n)
    for i in range(n):
        logw[i] = pf.log_w[i] + float(model.measurement_log_likelihood(z, a[i]))
    top = max(logw)
    w = [math.exp(v - top) for v in logw]
    s = sum(w)
    return a, [v / s for v in w]


def bench_vectorised_vs_loop(model, spectrum, n=1000, repeats=3):
    z, cycles = _observations(model, spectrum)
    pf = _pf(model, spectrum, n)
    pf.update(float(z[0]), 0.0)
    vec = _median_time(lambda: _pf_copy_update(pf, float(z[1]), cycles), repeats * 5)
    loop = _median_time(lambda: _loop_update(model, pf, float(z[1]), cycles, spectrum), repeats)
    return vec, loop


class _OffsetStack:
    """The previous threshold-node stack: tables concatenated with offsets (depth + i D,
    damage + i G_D) so that one np.interp evaluates table i for every particle."""

    def __init__(self, tables, k0):
        self.k0, self.n, self.a_failure = int(k0), len(tables), tables[0].a_failure
        rows = [(t.a_nodes, t.g_nodes, t.a_lo, t.arrest, t.g_failure) if t.grows else
                (np.array([t.a_failure * (1 - 1e-12), t.a_failure]), np.array([0.0, 1.0]), t.a_failure, True, 1.0)
                for t in tables]
        self.a_lo = np.array([r[2] for r in rows])
        self.arrest = np.array([r[3] for r in rows])
        self.g_failure = np.array([r[4] for r in rows])
        self.a_off, self.g_off = 1.0, 2.0 * float(self.g_failure.max()) + 1.0
        self.a_nodes = np.concatenate([r[0] + i * self.a_off for i, r in enumerate(rows)])
        self.g_nodes = np.concatenate([r[1] + i * self.g_off for i, r in enumerate(rows)])

    def covers(self, k):
        return bool(k.min() >= self.k0 and k.max() + 1 < self.k0 + self.n)

    def damage(self, a, i):
        x = np.clip(a, self.a_lo[i], self.a_failure) + i * self.a_off
        g = np.interp(x, self.a_nodes, self.g_nodes) - i * self.g_off
        return np.where(self.arrest[i] & (a < self.a_lo[i]), -np.inf, g)

    def depth(self, g, i):
        x = np.clip(g, 0.0, self.g_failure[i]) + i * self.g_off
        return np.interp(x, self.g_nodes, self.a_nodes) - i * self.a_off


class _NumpyModel(CrackStateSpace):
    """``CrackStateSpace`` with the previous numpy ``propagate`` (and threshold-node levels for
    ``cycles_to_failure``): the baseline of the compiled block maps."""

    def _offset_stack(self, log_dk0, spectrum):
        u = np.asarray(log_dk0, dtype=float) / THRESHOLD_NODE_STEP
        k = np.floor(u).astype(int)
        stacks = self.__dict__.setdefault("_offset_stacks", {})
        stack = stacks.get(spectrum.key)
        if stack is None or not stack.covers(k):
            lo, hi = int(k.min()) - 2, int(k.max()) + 3
            if stack is not None:
                lo, hi = min(lo, stack.k0), max(hi, stack.k0 + stack.n - 1)
            stack = _OffsetStack([self.threshold_variant(j).damage_table(spectrum) for j in range(lo, hi + 1)], lo)
            stacks[spectrum.key] = stack
        return stack, k - stack.k0, u - k

    def _threshold_levels(self, a, log_dk0, spectrum):
        stack, i, w = self._offset_stack(log_dk0, spectrum)
        out = []
        for j in (i, i + 1):
            g0 = stack.damage(a, j)
            out.append((g0, np.where(a >= stack.a_failure, 0.0, stack.g_failure[j] - g0)))
        return stack, i, w, out

    def propagate(self, a_m, log10_c, cycles, spectrum, rng=None, log_dk0=None):
        a, th = np.broadcast_arrays(np.asarray(a_m, dtype=float), np.asarray(log10_c, dtype=float))
        a, th = a.copy(), th.copy()
        dg = self._damage_increment(th, float(cycles), spectrum, rng)
        if log_dk0 is not None:
            return self._propagate_nodes(a, np.broadcast_to(np.asarray(log_dk0, dtype=float), a.shape), dg, spectrum)
        table = self.damage_table(spectrum)
        g0 = table.damage(np.maximum(a, table.a_lo) if not table.arrest else a)
        g1 = g0 + dg
        already = a >= table.a_failure
        failed = already | (g1 >= table.g_failure)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            frac = np.where(already | ~(dg > 0.0), 0.0, np.clip((table.g_failure - g0) / dg, 0.0, 1.0))
        frac = np.where(failed, frac, np.nan)
        arrested = np.isneginf(g0)
        g1 = np.where(arrested, 0.0, g1)
        order = np.argsort(g1, axis=None, kind="stable")
        a_new = np.empty(g1.size)
        a_new[order] = table.depth(g1.ravel()[order])
        a_new = a_new.reshape(g1.shape)
        a_new = np.where(arrested | ~(dg > 0.0), a, np.maximum(a_new, a))
        a_new = np.where(failed, table.a_failure, a_new)
        return Propagation(a_new, failed, frac, np.where(arrested, 0.0, dg))

    def _propagate_nodes(self, a, q, dg, spectrum):
        stack, i, w, levels = self._threshold_levels(a, q, spectrum)
        grows = dg > 0.0
        depths = [np.where(np.isneginf(g0) | ~grows, a, np.maximum(stack.depth(g0 + dg, j), a))
                  for j, (g0, _) in zip((i, i + 1), levels)]
        rem = _blend(levels[0][1], levels[1][1], w)
        already = a >= stack.a_failure
        failed = already | (grows & (dg >= rem))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            frac = np.where(already, 0.0, np.clip(rem / dg, 0.0, 1.0))
        a_new = np.where(failed, stack.a_failure, np.minimum(_blend(depths[0], depths[1], w), stack.a_failure))
        arrested = np.isinf(rem)
        return Propagation(a_new, failed, np.where(failed, frac, np.nan), np.where(arrested, 0.0, dg))


def _max_rel_diff(x, y):
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(np.max(np.where(x == y, 0.0, np.abs(x - y) / np.abs(y))))


def bench_compiled_vs_numpy(spectrum, n, repeats, log_dk0_sd=0.0):
    """(numpy update, compiled update, numpy predict_rul, compiled predict_rul, posterior
    difference): the same filter and seed on ``_NumpyModel`` and on ``CrackStateSpace``."""
    kw = dict(critical_depth_m=1.0e-3, measurement=MeasurementModel(SIGMA_M), flight_cv=0.1)
    old, new = _NumpyModel(**kw), CrackStateSpace(**kw)
    times = [[], [], [], []]
    diff = 0.0
    z, cycles = _observations(new, spectrum)
    for r in range(repeats):
        pfs = [_pf(m, spectrum, n, seed=r, log_dk0_sd=log_dk0_sd) for m in (old, new)]
        for pf in pfs:
            pf.update(float(z[0]), 0.0)
        for zi in z[1:]:
            for k, pf in enumerate(pfs):  # alternate: both paths see the same machine load
                t0 = time.process_time()
                pf.update(float(zi), cycles)
                t1 = time.process_time()
                pf.predict_rul()
                times[k].append(t1 - t0)
                times[2 + k].append(time.process_time() - t1)
        diff = max(diff, _max_rel_diff(pfs[1].a, pfs[0].a), _max_rel_diff(pfs[1].log10_c, pfs[0].log10_c))
    return [statistics.median(t) for t in times] + [diff]


def _pf_copy_update(pf, z, cycles):
    a, th, lw, failed = pf.a.copy(), pf.log10_c.copy(), pf.log_w.copy(), pf.failed.copy()
    pf.update(z, cycles)
    pf.a, pf.log10_c, pf.log_w, pf.failed = a, th, lw, failed


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    spectrum = LoadSpectrum.from_bins(BINS)
    model = CrackStateSpace(critical_depth_m=1.0e-3, measurement=MeasurementModel(SIGMA_M), flight_cv=0.1)
    model.damage_table(spectrum)  # warm-up
    t_table = _median_time(lambda: model._build_table(spectrum), 10)
    print(f"damage table build ({len(BINS)} bins): {t_table * 1e3:.2f} ms")
    for n in (1000, 5000):
        up, pr = bench_pf(model, spectrum, n, args.repeats)
        upf, _ = bench_pf(model, spectrum, n, 1, fresh_table=True)
        print(f"PF {n:5d} particles: update {up * 1e3:6.3f} ms (table rebuilt each block: {upf * 1e3:6.2f} ms)"
              f"   predict_rul {pr * 1e3:6.2f} ms   per observation {(up + pr) * 1e3:6.2f} ms")
    up, pr = bench_pf(model, spectrum, 1000, args.repeats, log_dk0_sd=0.05)
    print(f"PF  1000 particles with the threshold parameter: update {up * 1e3:6.3f} ms   predict_rul {pr * 1e3:6.2f} ms")
    up, pr = bench_ukf(model, spectrum, args.repeats)
    print(f"UKF: update {up * 1e3:6.3f} ms   predict_rul (1000 samples) {pr * 1e3:6.2f} ms")
    vec, loop = bench_vectorised_vs_loop(model, spectrum)
    print(f"PF update 1000 particles: vectorised {vec * 1e3:.3f} ms, per-particle loop {loop * 1e3:.1f} ms, "
          f"ratio {loop / vec:.0f}x")
    print("PF compiled block maps against the previous numpy propagate (process time, same seeds, alternated):")
    for n in (1000, 5000):
        for sd, label in ((0.0, "2 params"), (0.05, "3 params")):
            up0, up1, pr0, pr1, diff = bench_compiled_vs_numpy(spectrum, n, args.repeats, sd)
            print(f"  {n:5d} particles, {label}: update {up0 * 1e3:6.3f} -> {up1 * 1e3:6.3f} ms ({up0 / up1:4.1f}x)"
                  f"   predict_rul {pr0 * 1e3:6.2f} -> {pr1 * 1e3:6.2f} ms   posterior max rel diff {diff:.1e}")


if __name__ == "__main__":
    main()
