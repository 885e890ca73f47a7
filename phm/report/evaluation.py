"""The detector evaluation report: ROC, confusion matrix, POD curve, and the numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from phm.report.headline import headline_rows
from phm.report.html import HtmlReport, pyplot


def write_evaluation_report(result, model, path: str | Path, title: str | None = None) -> dict[str, Path]:
    """Write ``path`` (HTML) and ``path.with_suffix('.json')`` (the numbers)."""
    plt = pyplot()
    path = Path(path)
    rep = HtmlReport(title or f"Detector evaluation: {model.task} ({model.model_name})")
    rep.paragraph(f"Model trained on {model.n_training_rows} windows of {model.n_training_recordings} recordings "
                  f"(training table {model.training_hash}, package {model.package_version}); evaluated on "
                  f"{result.n_rows} windows of {result.n_recordings} recordings not used in training.")
    numbers = result.to_dict()
    if headline_rows(numbers):
        rep.heading("Headline numbers")
        rep.table(headline_rows(numbers))
    rep.heading("Numbers")
    by_condition = numbers.pop("by_condition", None)
    rep.table(numbers)
    if by_condition:
        rep.heading("By operating condition")
        rep.table([{"condition": k, **v} for k, v in by_condition.items()],
                  "False alarms among the healthy and detections among the cracked rows of each condition")
    if result.roc and result.roc["fpr"]:
        rep.heading("ROC")
        fig, ax = plt.subplots(figsize=(5, 5), constrained_layout=True)
        ax.plot(result.roc["fpr"], result.roc["tpr"], lw=1.5, label=f"AUC {result.metrics['roc_auc']:.3f}")
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        far = result.metrics.get("false_alarm_rate")
        if far is not None:
            ax.plot([far], [result.metrics["detection_rate"]], "o", color="C3", label="model threshold")
        ax.set_xlabel("false-alarm rate")
        ax.set_ylabel("detection rate")
        ax.legend()
        rep.figure(fig, "Receiver operating characteristic on the held-out recordings")
    if result.confusion is not None:
        rep.heading("Confusion matrix")
        cm = np.asarray(result.confusion)
        fig, ax = plt.subplots(figsize=(4.5, 4), constrained_layout=True)
        ax.imshow(cm, cmap="Blues")
        for (i, j), v in np.ndenumerate(cm):
            ax.text(j, i, str(v), ha="center", va="center", color="white" if v > cm.max() / 2 else "black")
        names = (["healthy", "cracked"] if model.task == "detection"
                 else [str(c) for c in result.metrics.get("classes", range(cm.shape[0]))])
        ax.set_xticks(range(cm.shape[1]), names[: cm.shape[1]])
        ax.set_yticks(range(cm.shape[0]), names[: cm.shape[0]])
        ax.set_xlabel("predicted class")
        ax.set_ylabel("true class")
        rep.figure(fig, "Confusion matrix (rows: truth, columns: prediction)")
    if result.pod is not None:
        rep.heading("Probability of detection")
        if result.pod.fitted:
            rep.figure(_pod_figure(plt, result.pod), "POD versus crack depth over the depths tested, "
                       "MIL-HDBK-1823A hit/miss analysis (points: the held-out windows, hit = 1, miss = 0)")
        rep.paragraph(result.pod.note, note=True)
    html_path = rep.write(path)
    json_path = path.with_suffix(".json")
    json_path.write_text(json.dumps(result.to_dict(), indent=2, default=str))
    return {"html": html_path, "json": json_path}


def _pod_figure(plt, pod):
    """The fitted POD curve and its 95 % lower bound over the depths tested, the hits and misses,
    the 90 % line, and a90/95 where it was reached."""
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    ax.semilogx(pod.depth_grid_m * 1e3, pod.pod, label="POD (hit/miss fit)")
    ax.semilogx(pod.depth_grid_m * 1e3, pod.pod_lower95, "--", label="95 % lower bound")
    ax.plot(pod.depth_m * 1e3, pod.hit, "|", color="0.4", ms=8, label="hits (1) and misses (0)")
    ax.axhline(0.9, color="k", lw=0.5)
    if pod.a90_95_m is not None:
        ax.axvline(pod.a90_95_m * 1e3, color="C3", lw=0.8, label=f"a90/95 = {pod.a90_95_m * 1e3:.3f} mm")
    else:
        ax.set_title(f"a90/95 not reached within the deepest crack tested ({pod.largest_depth_tested_m * 1e3:.3g} mm)",
                     fontsize=9)
    ax.set_xlabel("crack depth [mm]")
    ax.set_ylabel("probability of detection")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    return fig
