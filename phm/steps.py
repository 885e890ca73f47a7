"""The step kinds of ``phm.pipeline``: thin adapters from a step's settings to the library and
the studies (``register_step`` adds one)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from phm.data.generate import generate
from phm.diagnosis import TrainedModel, evaluate, held_out_conditions, split_by_group, train
from phm.diagnosis.models import MODEL_SUFFIX
from phm.features.dataset import dataset_features, read_feature_table, write_feature_table
from phm.report.evaluation import write_evaluation_report
from phm.report.html import HtmlReport
from phm.studies.rul import run_rul


__all__ = ["STEP_KINDS", "register_step"]

#: kind -> (function(step, inputs: dict[name, dict], out_dir: Path) -> dict of outputs,
#:          allowed setting keys, keys naming input steps, keys naming files)
STEP_KINDS: dict[str, tuple[Callable, set[str], set[str], set[str]]] = {}


def register_step(kind: str, settings: set[str], input_keys: set[str] = frozenset({"input"}),
                  file_keys: set[str] = frozenset()):
    """Decorator adding a step kind (its allowed keys besides name/kind, which of them name
    other steps and which name files whose content is part of the cache key)."""

    def deco(fn):
        STEP_KINDS[kind] = (fn, set(settings) | set(input_keys) | set(file_keys), set(input_keys), set(file_keys))
        return fn

    return deco


def _table(path: str):
    return read_feature_table(path)


@register_step("generate", {"workers", "scheduler"}, input_keys=set(), file_keys={"recipe"})
def generate_step(step, inputs, out: Path) -> dict:
    """Generate (or complete) the recipe's dataset in the step's folder (the step's own: the
    dataset of an edited recipe replaces the old one)."""
    s = step.settings
    summary = generate(step.files["recipe"], out / "dataset", workers=s.get("workers"), scheduler=s.get("scheduler"),
                       overwrite=True)
    if summary["failed"]:
        raise RuntimeError(f"step {step.name!r}: {summary['failed']} recording(s) failed: "
                           f"{[f['error'] for f in summary['failures']][:3]}")
    return {"dataset": str(out / "dataset"), "recordings": summary["recordings"]}


@register_step("table", set(), input_keys=set(), file_keys={"path"})
def table_step(step, inputs, out: Path) -> dict:
    """An existing feature table (.parquet or .csv) brought into the pipeline."""
    return {"table": str(step.files["path"].resolve())}


@register_step("features", {"window_s", "overlap", "channels", "families"})
def features_step(step, inputs, out: Path) -> dict:
    """The feature table of the input dataset (one row per window)."""
    s = step.settings
    extra = {k: tuple(s[k]) for k in ("channels", "families") if k in s}
    table = dataset_features(inputs["input"]["dataset"], window_s=s.get("window_s"), overlap=s.get("overlap", 0.0),
                             progress=None, **extra)
    path = write_feature_table(table, out / "features.parquet")
    return {"table": str(path), "rows": len(table), "recordings": int(table["recording_id"].nunique())}


@register_step("rul", {"source", "filter", "units", "seed", "measurement_sigma_m", "particles", "observe_every",
                       "trust_model_file"},
               input_keys={"input", "depth_model"})
def rul_step(step, inputs, out: Path) -> dict:
    """Run-to-failure units — simulated lives (``source = "simulate"``) or the run-to-failure
    dataset of an ``input`` generate step, with depth estimates from a ``depth_model`` train
    step — through the NASGRO-based filter, the prognostic metrics and the RUL reports
    (``trust_model_file = true``: the depth model may be an old pickle file, see ``evaluate``)."""
    s = step.settings
    kw = {k: s[k] for k in ("units", "seed", "measurement_sigma_m", "particles", "observe_every", "trust_model_file")
          if k in s}
    if "depth_model" in inputs:
        kw["depth_model"] = inputs["depth_model"]["model"]
    source = inputs["input"]["dataset"] if "input" in inputs else s.get("source", "simulate")
    summary = run_rul(source, s.get("filter", "pf"), out, **kw)
    return {"rul_report": summary["report"], **{k: summary.get(k) for k in (
        "alpha_lambda_pass_fraction", "prognostic_horizon_median_fraction", "n_units")}}


@register_step("report", {"title"}, input_keys={"evaluation", "rul"})
def report_step(step, inputs, out: Path) -> dict:
    """An index page linking the pipeline's reports, with their headline numbers."""
    rep = HtmlReport(step.settings.get("title", "Pipeline reports"))
    rows = []
    for key, label in (("evaluation", "Detector evaluation"), ("rul", "Remaining useful life")):
        if key in inputs:
            res = inputs[key]
            link = res.get("evaluation_report") or res.get("rul_report")
            rel = os.path.relpath(link, out)
            rows.append({"report": label, "file": rel,
                         **{k: v for k, v in res.items() if not str(k).endswith(("report", "json"))}})
            rep.link(label, rel)
    rep.heading("Headline numbers")
    rep.table(rows)
    path = rep.write(out / "index.html")
    return {"index_report": str(path)}


@register_step("split", {"by", "test_fraction", "seed", "held_out_column", "held_out_values"})
def split_step(step, inputs, out: Path) -> dict:
    """Train/test split of a feature table by recording (or unit), or by held-out conditions."""
    s = step.settings
    table = _table(inputs["input"]["table"])
    if "held_out_column" in s:
        train, test = held_out_conditions(table, s["held_out_column"], s.get("held_out_values", []))
    else:
        train, test = split_by_group(table, s.get("by", "recording_id"), s.get("test_fraction", 0.3), s.get("seed", 0))
    train.to_parquet(out / "train.parquet")
    test.to_parquet(out / "test.parquet")
    return {"train_table": str(out / "train.parquet"), "test_table": str(out / "test.parquet"),
            "n_train": len(train), "n_test": len(test)}


@register_step("train", {"task", "model", "target_false_alarm_rate"})
def train_step(step, inputs, out: Path) -> dict:
    s = step.settings
    src = inputs["input"]
    table = _table(src.get("train_table", src.get("table")))
    model = train(table, s.get("task", "detection"), s.get("model"), target_false_alarm_rate=s.get(
        "target_false_alarm_rate", 0.01))
    path = model.save(out / f"model{MODEL_SUFFIX}")
    return {"model": str(path), "test_table": src.get("test_table", src.get("table"))}


@register_step("evaluate", {"table", "trust_model_file"}, input_keys={"input"}, file_keys={"model"})
def evaluate_step(step, inputs, out: Path) -> dict:
    """Evaluate the input train step's model on its held-out table, or a ``model`` file on a
    ``table``, and write the report. ``trust_model_file = true`` loads a model file in the old
    pickle format, which runs any code it holds: only for a file whose origin you trust."""
    s, src = step.settings, inputs.get("input", {})
    model_file, table = step.files.get("model", src.get("model")), s.get("table", src.get("test_table"))
    if ("model" in step.files) == ("input" in inputs) or model_file is None or table is None:
        raise ValueError(f"step {step.name!r}: needs either 'input' (a train step) or 'model' (a model file) with "
                         "'table' (a feature table)")
    model = TrainedModel.load(model_file, trust_model_file=s.get("trust_model_file", False))
    result = evaluate(model, _table(table))
    paths = write_evaluation_report(result, model, out / "evaluation.html")
    return {"evaluation_report": str(paths["html"]), "evaluation_json": str(paths["json"]), **{
        k: v for k, v in result.to_dict().items() if k in ("roc_auc", "false_alarm_rate", "detection_rate",
                                                              "a90_95_m", "n_recordings")}}
