"""Prognostic performance metrics on RUL distributions (Saxena et al. 2008, 2010).

References: A. Saxena, J. Celaya, E. Balaban, K. Goebel, B. Saha, S. Saha, M. Schwabacher,
"Metrics for evaluating performance of prognostic techniques", Int. Conf. on Prognostics and
Health Management (PHM 2008); A. Saxena, J. Celaya, B. Saha, S. Saha, K. Goebel, "Metrics for
offline evaluation of prognostic performance", Int. J. of Prognostics and Health Management
1(1), 2010. The definitions below follow the 2010 paper; the convergence centroid is
cross-checked against NASA's PrognosticsMetricsLibrary (``convergence.m``), and the ProgPy
comparisons against ``progpy/metrics/toe_profile_metrics.py`` and ``uncertain_data_metrics.py``.

Notation: predictions at times t_i (ascending, measured from the start of the unit's life),
true RUL r*_i = t_EoL - t_i, predicted RUL distribution pi_i (a ``RulDistribution``, an array
of samples, a (samples, weights) pair or a number for a point prediction), t_P = t_0 the
first prediction, lambda_i = (t_i - t_P)/(t_EoL - t_P) the fraction of the prediction window.
Every function takes plain arrays of times and true RUL in one time unit and the
distributions (``unit`` selects the view of ``RulDistribution`` objects: "cycles",
"flights" or "flight_hours"; raw samples must already be in the time unit). Predictions at
or after EoL (r*_i <= 0) are dropped: RUL accuracy is undefined there.

Definitions (and where ProgPy's ``progpy.metrics`` differs; ProgPy works on time of event
ToE = t + RUL):

- Relative accuracy (Saxena eq. RA): RA_i = 1 - |r*_i - c(pi_i)| / r*_i, c the central
  tendency (``estimator``: "median", default, robust to the infinite-RUL mass of an arrested
  crack, or "mean"). Not clipped (it is negative when the error exceeds the true RUL).
  ProgPy's ``UncertainData.relative_accuracy`` and ``calc_metrics`` compute 1 - |ToE* -
  mean ToE| / ToE*: on the time of event, whose denominator includes the elapsed life, so
  the same error scores much better late in life (e.g. 20 % RUL error at 80 % of life is
  RA 0.8 here, 0.96 in ProgPy).
- Cumulative relative accuracy: CRA_lambda = sum_i w_i RA_i / sum_i w_i over the predictions
  with t_i <= t_lambda. Saxena writes (1/|p_lambda|) sum w(r_i) RA_i; with uniform weights
  (the default) the two are identical, and normalising by sum w keeps CRA on RA's scale for
  any weights (e.g. ``weights="late"``, w_i = 1/r*_i, weighting predictions near EoL). ProgPy's
  ``cumulative_relative_accuracy`` is the unweighted mean of its ToE-based RA over the whole
  profile.
- Alpha-lambda accuracy: pass at lambda when the probability mass of pi inside the cone
  [(1 - alpha) r*, (1 + alpha) r*] is >= beta, evaluated at the first prediction with
  t_i >= t_lambda = t_P + lambda (t_EoL - t_P). ``alpha_lambda_curve`` returns the mass at
  every prediction (the full curve, not one yes/no); ``alpha_lambda(..., onward=True)``
  requires the pass at every prediction from t_lambda on. ProgPy's ``alpha_lambda`` uses the
  same cone (alpha (ToE* - t) around ToE*) but takes lambda as an absolute time, returns one
  boolean and has no curve.
- Prognostic horizon: PH = t_EoL - t_i*, i* the first prediction whose mass inside the
  alpha-bounds is >= beta. Saxena's alpha-bounds are r*_i +/- alpha t_EoL (a band of constant
  width, ``bounds="eol"``, default); ``bounds="rul"`` uses the alpha-lambda cone instead.
  ``stay_within=True``: i* is the first prediction from which the criterion holds at every
  later prediction (the horizon from which the predictions can be trusted). PH = 0 when the
  criterion is never met; ``prognostic_horizon_fraction`` = PH / (t_EoL - t_P) (1 = the whole
  prediction window). ProgPy's ``prognostic_horizon`` takes a user criterion, the first time
  it is met, no "stays within", and returns None when never met.
- Convergence (Saxena): for a non-negative metric M_i (default |c(pi_i) - r*_i|, the error
  of the central estimate), the centroid of the area under M(t) from t_P to EoP,
  x_c = (1/2) sum (t_{i+1}^2 - t_i^2) M_i / sum (t_{i+1} - t_i) M_i,
  y_c = (1/2) sum (t_{i+1} - t_i) M_i^2 / sum (t_{i+1} - t_i) M_i, and
  C_M = sqrt((x_c - t_P)^2 + y_c^2): smaller is faster convergence. ``normalise=True``
  scales time and error by (t_EoL - t_P) so units can be pooled; 0 when M is identically 0.
  Not in ProgPy (it offers monotonicity instead).
- Credible-interval coverage: the fraction of predictions whose central ``level`` interval
  holds r*_i (a calibration check: about ``level`` for a calibrated predictor). Not in ProgPy
  (its ``calc_metrics`` reports the ground-truth percentile per prediction).

``evaluate_units`` applies all of them over a fleet of run-to-failure units;
``rul_summary`` returns the JSON-ready fleet numbers with the stable keys of ``SUMMARY_KEYS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from phm.errors import fail

from phm.prognosis.filters import RulDistribution

__all__ = [
    "SUMMARY_KEYS",
    "UnitPredictions",
    "AlphaLambdaCurve",
    "lambda_fractions",
    "relative_accuracy",
    "relative_accuracy_at",
    "cumulative_relative_accuracy",
    "alpha_lambda_curve",
    "alpha_lambda",
    "prognostic_horizon",
    "prognostic_horizon_fraction",
    "convergence",
    "error_convergence",
    "interval_coverage",
    "evaluate_unit",
    "evaluate_units",
    "rul_summary",
    "evaluate_fleet",
]

#: Keys of ``rul_summary`` (stable; the ``phm rul --json`` output).
SUMMARY_KEYS = {
    "n_units": "number of run-to-failure units evaluated",
    "alpha": "alpha of the alpha-lambda cone and of the PH bounds",
    "beta": "probability mass required inside the bounds",
    "lambda": "lambda of the alpha-lambda test and of the relative accuracy",
    "credible_level": "level of the credible interval of the coverage",
    "alpha_lambda_pass_fraction": "fraction of units passing alpha-lambda at lambda",
    "alpha_lambda_onward_pass_fraction": "fraction of units passing at every prediction from lambda on",
    "alpha_lambda_mass_median": "median over units of the probability mass in the cone at lambda",
    "prognostic_horizon_median_fraction": "median over units of PH / (t_EoL - t_P), Saxena bounds r* +/- alpha t_EoL",
    "prognostic_horizon_stay_median_fraction": "the same with the criterion holding at every later prediction",
    "prognostic_horizon_cone_stay_median_fraction": "PH fraction with the alpha-lambda cone as bounds, stays within",
    "relative_accuracy_median": "median over units of RA at lambda (central tendency: the RUL median)",
    "relative_accuracy_mean": "mean over units of RA at lambda",
    "cumulative_relative_accuracy_median": "median over units of CRA over all predictions (uniform weights)",
    "convergence_median": "median over units of the normalised error-convergence distance (0 best)",
    "coverage": "fraction of all predictions whose credible interval holds the true RUL",
    "coverage_unit_median": "median over units of the per-unit coverage",
}


# --------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------


def _as_distribution(p) -> tuple[RulDistribution, bool]:
    """(distribution, is_rul_distribution): wraps samples, (samples, weights) or a number."""
    if isinstance(p, RulDistribution):
        return p, True
    if isinstance(p, tuple) and len(p) == 2:
        return RulDistribution(p[0], p[1]), False
    return RulDistribution(np.atleast_1d(np.asarray(p, dtype=float))), False


class _Prepared:
    """Validated times, true RUL and distributions of one unit (after EoL dropped)."""

    def __init__(self, times, true_rul, predictions, unit: str = "cycles", rtol: float = 1e-6):
        t = np.asarray(times, dtype=float).ravel()
        r = np.asarray(true_rul, dtype=float).ravel()
        preds = list(predictions)  # a 2-D array of samples gives one row per time
        if t.size == 0:
            fail("times", times, "must hold at least one prediction time")
        if r.shape != t.shape or len(preds) != t.size:
            fail("true_rul", true_rul, f"and predictions must have one entry per time ({t.size})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
            fail("times", times, "and true_rul must be finite")
        if np.any(np.diff(t) <= 0.0):
            fail("times", times, "must be strictly increasing")
        eol = t + r
        t_eol = float(np.median(eol))
        if np.max(np.abs(eol - t_eol)) > rtol * max(abs(t_eol), 1.0):
            fail("true_rul", true_rul, "must equal t_EoL - t at every time (one end of life; same unit as times)")
        keep = r > 0.0
        if not keep.any():
            fail("true_rul", true_rul, "has no prediction before the end of life")
        self.t = t[keep]
        self.r = r[keep]
        self.t_eol = t_eol
        self.t_p = float(self.t[0])
        self.unit = unit
        self.dists = []
        self.units = []
        for p, k in zip(preds, keep):
            if k:
                d, is_rd = _as_distribution(p)
                self.dists.append(d)
                self.units.append(unit if is_rd else "cycles")
        span = self.t_eol - self.t_p
        self.lam = (self.t - self.t_p) / span if span > 0.0 else np.zeros_like(self.t)

    def central(self, estimator: str) -> np.ndarray:
        return np.array([_central(d, True, estimator, u) for d, u in zip(self.dists, self.units)])

    def mass(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return np.array([d.prob_between(a, b, u) for d, u, a, b in zip(self.dists, self.units, lo, hi)])

    def index_at(self, lam: float) -> int | None:
        """First prediction with lambda_i >= lam (None if none)."""
        hits = np.flatnonzero(self.lam >= lam - 1e-12)
        return int(hits[0]) if hits.size else None


def _check_alpha_beta(alpha: float, beta: float) -> None:
    if not 0.0 < alpha < 1.0:
        fail("alpha", alpha, "must be in (0, 1)")
    if not 0.0 < beta <= 1.0:
        fail("beta", beta, "must be in (0, 1]")


def _check_lambda(lam: float) -> None:
    if not 0.0 <= lam <= 1.0:
        fail("lam", lam, "must be in [0, 1]")


def lambda_fractions(times, t_eol: float) -> np.ndarray:
    """lambda_i = (t_i - t_P)/(t_EoL - t_P) for prediction times ``times``."""
    t = np.asarray(times, dtype=float)
    return (t - t[0]) / (t_eol - t[0])


# --------------------------------------------------------------------------------------
# Accuracy
# --------------------------------------------------------------------------------------


def _central(dist: RulDistribution, is_rd: bool, estimator: str, unit: str) -> float:
    u = unit if is_rd else "cycles"
    if estimator == "median":
        return dist.median(u)
    if estimator == "mean":
        return dist.mean(u)
    fail("estimator", estimator, "must be 'median' or 'mean'")


def relative_accuracy(true_rul, predictions, estimator: str = "median", unit: str = "cycles") -> np.ndarray:
    """RA_i = 1 - |r*_i - c(pi_i)| / r*_i at each prediction (r*_i > 0 required)."""
    r = np.asarray(true_rul, dtype=float).ravel()
    if r.size == 0 or np.any(~(r > 0.0)) or not np.all(np.isfinite(r)):
        fail("true_rul", true_rul, "must be finite and > 0 (RA is undefined at or after the end of life)")
    dists = [_as_distribution(p) for p in predictions]
    if len(dists) != r.size:
        fail("predictions", predictions, f"must have one entry per true RUL ({r.size})")
    c = np.array([_central(d, rd, estimator, unit) for d, rd in dists])
    return 1.0 - np.abs(r - c) / r


def relative_accuracy_at(times, true_rul, predictions, lam: float = 0.5, estimator: str = "median",
                         unit: str = "cycles") -> float:
    """RA at t_lambda (the first prediction at or after it); NaN if there is none."""
    _check_lambda(lam)
    p = _Prepared(times, true_rul, predictions, unit)
    i = p.index_at(lam)
    if i is None:
        return math.nan
    c = p.central(estimator)[i]
    return float(1.0 - abs(p.r[i] - c) / p.r[i])


def cumulative_relative_accuracy(times, true_rul, predictions, lam: float = 1.0, weights=None,
                                 estimator: str = "median", unit: str = "cycles") -> float:
    """CRA_lambda = sum w_i RA_i / sum w_i over predictions with t_i <= t_lambda.

    ``weights``: None (uniform: Saxena's 1/|p_lambda| mean), "late" (w_i = 1/r*_i), an array
    (one weight per time, after the EoL filter) or a callable of the true RUL array.
    """
    _check_lambda(lam)
    p = _Prepared(times, true_rul, predictions, unit)
    sel = p.lam <= lam + 1e-12
    ra = 1.0 - np.abs(p.r - p.central(estimator)) / p.r
    if weights is None:
        w = np.ones_like(p.r)
    elif isinstance(weights, str):
        if weights != "late":
            fail("weights", weights, "must be None, 'late', an array or a callable")
        w = 1.0 / p.r
    elif callable(weights):
        w = np.asarray(weights(p.r), dtype=float)
    else:
        w = np.asarray(weights, dtype=float).ravel()
    if w.shape != p.r.shape or np.any(~np.isfinite(w)) or np.any(w < 0.0):
        fail("weights", weights, f"must give {p.r.size} finite weights >= 0")
    w = w[sel]
    if not w.sum() > 0.0:
        fail("weights", weights, "are all 0 over the selected predictions")
    return float(np.dot(w, ra[sel]) / w.sum())


# --------------------------------------------------------------------------------------
# Alpha-lambda and prognostic horizon
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AlphaLambdaCurve:
    """Mass of each prediction inside [(1 - alpha) r*, (1 + alpha) r*] and its pass/fail."""

    times: np.ndarray
    lambdas: np.ndarray
    true_rul: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    mass: np.ndarray
    passed: np.ndarray
    alpha: float
    beta: float

    def at(self, lam: float) -> tuple[float, bool]:
        """(mass, pass) at the first prediction with lambda_i >= lam; (NaN, False) if none."""
        hits = np.flatnonzero(self.lambdas >= lam - 1e-12)
        if not hits.size:
            return math.nan, False
        return float(self.mass[hits[0]]), bool(self.passed[hits[0]])

    def to_dict(self) -> dict:
        return {"lambda": self.lambdas.tolist(), "mass": self.mass.tolist(), "passed": self.passed.tolist(),
                "alpha": self.alpha, "beta": self.beta}


def alpha_lambda_curve(times, true_rul, predictions, alpha: float = 0.2, beta: float = 0.5,
                       unit: str = "cycles") -> AlphaLambdaCurve:
    """The full alpha-lambda curve: for every prediction, the mass inside the alpha cone."""
    _check_alpha_beta(alpha, beta)
    p = _Prepared(times, true_rul, predictions, unit)
    lo, hi = (1.0 - alpha) * p.r, (1.0 + alpha) * p.r
    mass = p.mass(lo, hi)
    return AlphaLambdaCurve(p.t, p.lam, p.r, lo, hi, mass, mass >= beta, float(alpha), float(beta))


def alpha_lambda(times, true_rul, predictions, lam: float = 0.5, alpha: float = 0.2, beta: float = 0.5,
                 onward: bool = False, unit: str = "cycles") -> bool:
    """Alpha-lambda pass at ``lam`` (``onward``: at every prediction from t_lambda on)."""
    _check_lambda(lam)
    curve = alpha_lambda_curve(times, true_rul, predictions, alpha, beta, unit)
    if not onward:
        return curve.at(lam)[1]
    sel = curve.lambdas >= lam - 1e-12
    return bool(sel.any() and np.all(curve.passed[sel]))


def _horizon(p: _Prepared, alpha: float, beta: float, stay_within: bool, bounds: str) -> float:
    if bounds == "eol":
        half = alpha * p.t_eol
        lo, hi = p.r - half, p.r + half
    elif bounds == "rul":
        lo, hi = (1.0 - alpha) * p.r, (1.0 + alpha) * p.r
    else:
        fail("bounds", bounds, "must be 'eol' (Saxena: r* +/- alpha t_EoL) or 'rul' (the alpha cone)")
    ok = p.mass(lo, hi) >= beta
    if stay_within:
        ok = np.flip(np.logical_and.accumulate(np.flip(ok)))
    hits = np.flatnonzero(ok)
    return 0.0 if hits.size == 0 else float(p.t_eol - p.t[hits[0]])


def prognostic_horizon(times, true_rul, predictions, alpha: float = 0.2, beta: float = 0.5,
                       stay_within: bool = False, bounds: str = "eol", unit: str = "cycles") -> float:
    """PH = t_EoL - t_i* (time unit of ``times``); 0 if the criterion is never met."""
    _check_alpha_beta(alpha, beta)
    return _horizon(_Prepared(times, true_rul, predictions, unit), alpha, beta, stay_within, bounds)


def prognostic_horizon_fraction(times, true_rul, predictions, alpha: float = 0.2, beta: float = 0.5,
                                stay_within: bool = False, bounds: str = "eol", unit: str = "cycles") -> float:
    """PH / (t_EoL - t_P): 1 when the first prediction already meets the criterion."""
    _check_alpha_beta(alpha, beta)
    p = _Prepared(times, true_rul, predictions, unit)
    return _horizon(p, alpha, beta, stay_within, bounds) / (p.t_eol - p.t_p)


# --------------------------------------------------------------------------------------
# Convergence and coverage
# --------------------------------------------------------------------------------------


def convergence(times, values, t_p: float | None = None) -> float:
    """Saxena's convergence C_M of a metric M(t_i) >= 0 (centroid distance; 0 if M == 0)."""
    t = np.asarray(times, dtype=float).ravel()
    m = np.asarray(values, dtype=float).ravel()
    if t.size != m.size or t.size < 2:
        fail("values", values, "need at least two (time, metric) pairs of equal length")
    if np.any(np.diff(t) <= 0.0) or not np.all(np.isfinite(t)):
        fail("times", times, "must be finite and strictly increasing")
    if np.any(~(m >= 0.0)) or not np.all(np.isfinite(m)):
        fail("values", values, "must be finite and >= 0")
    t_p = float(t[0]) if t_p is None else float(t_p)
    dt = np.diff(t)
    mi = m[:-1]
    area = float(np.dot(dt, mi))
    if area == 0.0:
        return 0.0
    xc = 0.5 * float(np.dot(t[1:] ** 2 - t[:-1] ** 2, mi)) / area
    yc = 0.5 * float(np.dot(dt, mi**2)) / area
    return math.hypot(xc - t_p, yc)


def error_convergence(times, true_rul, predictions, estimator: str = "median", relative: bool = False,
                      normalise: bool = True, unit: str = "cycles") -> float:
    """Convergence of M_i = |c(pi_i) - r*_i| (``relative``: divided by r*_i).

    ``normalise``: time and (absolute) error in units of the prediction window t_EoL - t_P.
    NaN with fewer than two predictions; inf if an estimate is infinite.
    """
    p = _Prepared(times, true_rul, predictions, unit)
    if p.t.size < 2:
        return math.nan
    err = np.abs(p.central(estimator) - p.r)
    if not np.all(np.isfinite(err)):
        return math.inf
    if relative:
        err = err / p.r
    span = p.t_eol - p.t_p
    if normalise:
        return convergence((p.t - p.t_p) / span, err if relative else err / span, 0.0)
    return convergence(p.t, err, p.t_p)


def interval_coverage(true_rul, predictions, level: float = 0.9, unit: str = "cycles",
                      per_prediction: bool = False):
    """Fraction of predictions whose central ``level`` credible interval holds r*_i."""
    r = np.asarray(true_rul, dtype=float).ravel()
    dists = [_as_distribution(p) for p in predictions]
    if len(dists) != r.size or r.size == 0:
        fail("predictions", predictions, f"must have one entry per true RUL ({r.size}), at least one")
    inside = np.empty(r.size, dtype=bool)
    for i, ((d, rd), ri) in enumerate(zip(dists, r)):
        lo, hi = d.interval(level, unit if rd else "cycles")
        inside[i] = lo <= ri <= hi
    return inside if per_prediction else float(inside.mean())


# --------------------------------------------------------------------------------------
# Fleet evaluation
# --------------------------------------------------------------------------------------


@dataclass
class UnitPredictions:
    """One run-to-failure unit: prediction times, true RUL and the RUL distributions."""

    times: np.ndarray
    true_rul: np.ndarray
    predictions: Sequence
    name: str = ""
    unit: str = "cycles"
    extra: dict = field(default_factory=dict)


def _as_unit(u, k: int) -> UnitPredictions:
    if isinstance(u, UnitPredictions):
        return u
    if isinstance(u, dict):
        return UnitPredictions(u["times"], u["true_rul"], u["predictions"], u.get("name", f"unit{k}"),
                               u.get("unit", "cycles"))
    if isinstance(u, (tuple, list)) and len(u) in (3, 4):
        return UnitPredictions(*u) if len(u) == 4 else UnitPredictions(u[0], u[1], u[2], f"unit{k}")
    fail("units", u, "must be UnitPredictions, dicts or (times, true_rul, predictions[, name]) tuples")


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def evaluate_unit(unit, alpha: float = 0.2, lam: float = 0.5, beta: float = 0.5, level: float = 0.9,
                  estimator: str = "median", cra_weights=None) -> dict:
    """All metrics of one unit (see the module docstring), as plain numbers."""
    u = _as_unit(unit, 0)
    _check_alpha_beta(alpha, beta)
    _check_lambda(lam)
    p = _Prepared(u.times, u.true_rul, u.predictions, u.unit)
    central = p.central(estimator)
    ra = 1.0 - np.abs(p.r - central) / p.r
    i = p.index_at(lam)
    lo, hi = (1.0 - alpha) * p.r, (1.0 + alpha) * p.r
    mass = p.mass(lo, hi)
    passed = mass >= beta
    onward = p.lam >= lam - 1e-12
    span = p.t_eol - p.t_p
    ph = _horizon(p, alpha, beta, False, "eol")
    ph_stay = _horizon(p, alpha, beta, True, "eol")
    ph_cone = _horizon(p, alpha, beta, True, "rul")
    intervals = [d.interval(level, un) for d, un in zip(p.dists, p.units)]
    cov = np.array([lo_i <= r <= hi_i for (lo_i, hi_i), r in zip(intervals, p.r)])
    w = np.ones_like(p.r) if cra_weights is None else (1.0 / p.r if cra_weights == "late" else
                                                        np.asarray(cra_weights(p.r) if callable(cra_weights)
                                                                   else cra_weights, dtype=float))
    conv = error_convergence(u.times, u.true_rul, u.predictions, estimator, False, True, u.unit)
    return {
        "name": u.name,
        "n_predictions": int(p.t.size),
        "t_eol": p.t_eol,
        "t_p": p.t_p,
        "relative_accuracy": _num(ra[i]) if i is not None else None,
        "cumulative_relative_accuracy": _num(np.dot(w, ra) / w.sum()),
        "alpha_lambda_mass": _num(mass[i]) if i is not None else None,
        "alpha_lambda_pass": bool(passed[i]) if i is not None else False,
        "alpha_lambda_onward_pass": bool(onward.any() and np.all(passed[onward])),
        "prognostic_horizon": ph,
        "prognostic_horizon_fraction": ph / span if span > 0 else 0.0,
        "prognostic_horizon_stay_fraction": ph_stay / span if span > 0 else 0.0,
        "prognostic_horizon_cone_stay_fraction": ph_cone / span if span > 0 else 0.0,
        "convergence": _num(conv),
        "coverage": float(cov.mean()),
        "curve": {"lambda": p.lam.tolist(), "mass": mass.tolist(), "relative_accuracy": ra.tolist(),
                  "covered": cov.tolist()},
    }


def evaluate_units(units, alpha: float = 0.2, lam: float = 0.5, beta: float = 0.5, level: float = 0.9,
                   estimator: str = "median", cra_weights=None) -> dict:
    """Evaluate every unit and pool them: {"units": [per-unit dicts], "fleet": summary}."""
    units = list(units)
    if not units:
        fail("units", units, "must hold at least one unit")
    per = [evaluate_unit(_as_unit(u, k), alpha, lam, beta, level, estimator, cra_weights)
           for k, u in enumerate(units)]

    def med(key):
        vals = [r[key] for r in per if r[key] is not None]
        return _num(np.median(vals)) if vals else None

    ra = [r["relative_accuracy"] for r in per if r["relative_accuracy"] is not None]
    covered = np.concatenate([np.asarray(r["curve"]["covered"], dtype=bool) for r in per])
    fleet = {
        "n_units": len(per),
        "alpha": float(alpha),
        "beta": float(beta),
        "lambda": float(lam),
        "credible_level": float(level),
        "alpha_lambda_pass_fraction": float(np.mean([r["alpha_lambda_pass"] for r in per])),
        "alpha_lambda_onward_pass_fraction": float(np.mean([r["alpha_lambda_onward_pass"] for r in per])),
        "alpha_lambda_mass_median": med("alpha_lambda_mass"),
        "prognostic_horizon_median_fraction": med("prognostic_horizon_fraction"),
        "prognostic_horizon_stay_median_fraction": med("prognostic_horizon_stay_fraction"),
        "prognostic_horizon_cone_stay_median_fraction": med("prognostic_horizon_cone_stay_fraction"),
        "relative_accuracy_median": med("relative_accuracy"),
        "relative_accuracy_mean": _num(np.mean(ra)) if ra else None,
        "cumulative_relative_accuracy_median": med("cumulative_relative_accuracy"),
        "convergence_median": med("convergence"),
        "coverage": float(covered.mean()),
        "coverage_unit_median": med("coverage"),
    }
    return {"units": per, "fleet": fleet}


def rul_summary(units, filter_name: str | None = None, alpha: float = 0.2, lam: float = 0.5,
                beta: float = 0.5, level: float = 0.9, estimator: str = "median") -> dict:
    """JSON-ready fleet summary with the keys of ``SUMMARY_KEYS`` (plus ``filter``).

    ``units``: the run-to-failure units (as for ``evaluate_units``) or the dict
    ``evaluate_units`` returned. None stands for an undefined value (e.g. no prediction
    at or after t_lambda in any unit).
    """
    ev = units if isinstance(units, dict) and "fleet" in units else evaluate_units(units, alpha, lam, beta,
                                                                                   level, estimator)
    out = {k: ev["fleet"][k] for k in SUMMARY_KEYS}
    out["filter"] = filter_name
    return out


# --------------------------------------------------------------------------------------
# Evaluation over the fleet
# --------------------------------------------------------------------------------------


def evaluate_fleet(predictions: Sequence[UnitPredictions], filter_name: str | None = None, alpha: float = 0.2,
                   lam: float = 0.5, beta: float = 0.5, level: float = 0.9) -> dict:
    """Saxena metrics over the units with a known end of life.

    Returns {"evaluation": ``evaluate_units`` result or None, "summary": ``rul_summary``
    (keys of ``SUMMARY_KEYS`` plus ``filter``; undefined values None when no unit has a
    truth), "evaluated": names of the evaluated units, "excluded": {name: reason}}.
    """
    preds = list(predictions)
    if not preds:
        fail("predictions", preds, "must hold at least one unit")
    ok, excluded = [], {}
    for p in preds:
        r = np.asarray(p.true_rul, dtype=float)
        if not np.all(np.isfinite(r)):
            excluded[p.name] = "end of life unknown (runout or no truth)"
        elif not np.any(r > 0.0):
            excluded[p.name] = "no observation before the end of life"
        else:
            ok.append(p)
    if ok:
        ev = evaluate_units(ok, alpha=alpha, lam=lam, beta=beta, level=level)
        summary = rul_summary(ev, filter_name)
    else:
        ev = None
        summary = {k: None for k in SUMMARY_KEYS}
        summary.update(n_units=0, alpha=float(alpha), beta=float(beta), credible_level=float(level),
                       filter=filter_name)
        summary["lambda"] = float(lam)
    return {"evaluation": ev, "summary": summary, "evaluated": [p.name for p in ok], "excluded": excluded}
