"""The headline numbers of a pipeline's steps, in plain words with their units: one source for
the index page (``phm.steps.report_step``), the ``headline`` key of ``phm run --json`` and the
lines ``phm run`` prints at the end."""

from __future__ import annotations

__all__ = ["HEADLINE_KEYS", "headline_numbers", "headline_rows"]

#: The step outputs that are headline numbers (or are needed to state one), in display order.
HEADLINE_KEYS = ("roc_auc", "false_alarm_rate", "false_alarm_rate_upper95", "n_healthy", "detection_rate",
                 "n_cracked", "a90_95_m", "a90_95_note", "largest_depth_tested_m", "n_recordings",
                 "alpha_lambda_pass_fraction", "alpha", "lambda", "prognostic_horizon_median_fraction", "coverage",
                 "credible_level", "n_units")


def headline_numbers(outputs: dict) -> dict:
    """The headline numbers among a step's outputs (empty for a step that has none)."""
    return {k: outputs[k] for k in HEADLINE_KEYS if k in outputs}


def _percent(v: float | None) -> str:
    return "not defined" if v is None else f"{100 * v:.1f} %"


def _of(n) -> str:
    return "" if n is None else f" of {n}"


def _a90_95(n: dict) -> str:
    if n["a90_95_m"] is not None:
        return f"{n['a90_95_m'] * 1e3:.3g} mm"
    note = n.get("a90_95_note") or ""
    deepest = n.get("largest_depth_tested_m")
    if note.startswith("not reached") and deepest is not None:
        return f"not reached: beyond the deepest crack tested ({deepest * 1e3:.3g} mm)"
    return f"no estimate ({note.split(';')[0]})" if note else "no estimate"


def _false_alarms(n: dict) -> str:
    text = _percent(n["false_alarm_rate"]) + _of(n.get("n_healthy")) + " healthy windows"
    upper = n.get("false_alarm_rate_upper95")
    return text + ("" if upper is None else f" (95 % upper bound {_percent(upper)})")


def _alpha_lambda_name(n: dict) -> str:
    alpha, lam = n.get("alpha"), n.get("lambda")
    when = f"at {lam:g} of its life" if lam is not None else "at lambda"
    within = f"within +/-{100 * alpha:g} %" if alpha is not None else "within the alpha bounds"
    return f"units whose RUL prediction {when} lies {within} of the true RUL (alpha-lambda pass)"


def _horizon_name(n: dict) -> str:
    alpha = n.get("alpha")
    within = f"+/-{100 * alpha:g} %" if alpha is not None else "the alpha bounds"
    return (f"prognostic horizon: share of the prediction span, up to failure, with RUL predictions within {within} "
            "of the truth")


def _horizon(n: dict) -> str:
    ph = n["prognostic_horizon_median_fraction"]
    return "not reached" if ph is None else f"{ph:.2f} (median over units)"


def _coverage_name(n: dict) -> str:
    level = n.get("credible_level")
    interval = f"{100 * level:g} % credible interval" if level is not None else "credible interval"
    return f"predictions whose {interval} holds the true RUL (coverage)"


#: output key -> (plain-language name, or a function of the numbers giving it; the value as text)
_ROWS = {
    "roc_auc": ("area under the ROC curve (1 = perfect ranking, 0.5 = chance)",
                lambda n: "not defined (one class only)" if n["roc_auc"] is None else f"{n['roc_auc']:.3f}"),
    "false_alarm_rate": ("false alarms among healthy windows at the model's threshold", _false_alarms),
    "detection_rate": ("detected cracked windows at the model's threshold",
                       lambda n: _percent(n["detection_rate"]) + _of(n.get("n_cracked")) + " cracked windows"),
    "a90_95_m": ("crack depth detected 90 % of the time with 95 % confidence (a90/95)", _a90_95),
    "n_recordings": ("held-out recordings evaluated", lambda n: str(n["n_recordings"])),
    "alpha_lambda_pass_fraction": (_alpha_lambda_name, lambda n: _percent(n["alpha_lambda_pass_fraction"])
                                   + _of(n.get("n_units")) + " units"),
    "prognostic_horizon_median_fraction": (_horizon_name, _horizon),
    "coverage": (_coverage_name, lambda n: _percent(n["coverage"]) + " of the predictions"),
}


def headline_rows(numbers: dict) -> list[dict]:
    """One row per headline number present: {"what it measures": plain words, "value": with units}."""
    rows = []
    for key, (name, value) in _ROWS.items():
        if key in numbers:
            rows.append({"what it measures": name(numbers) if callable(name) else name, "value": value(numbers)})
    return rows
