"""Reports that keep their promises: the POD curve or a plain statement of why there is none,
a90/95 never beyond the deepest crack tested, and every headline number on the index page and
at the end of ``phm run``."""

import dataclasses
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import special

from phm.diagnosis import evaluate, pod_hit_miss, split_by_group, train
from phm.report.evaluation import write_evaluation_report
from phm.report.headline import headline_rows

CHROMIUM = "/usr/bin/chromium"
POD_CAPTION = "POD versus crack depth"


def _hit_miss(depths_m, b0, b1, seed=0):
    """Hits drawn from logit P = b0 + b1 ln a at the given depths."""
    a = np.asarray(depths_m, dtype=float)
    return a, np.random.default_rng(seed).random(a.size) < special.expit(b0 + b1 * np.log(a))


# a50 = exp(-b0 / b1) = 0.5 mm, a90 = 0.81 mm
B0, B1 = 34.2, 4.5


def test_a90_95_inside_the_data_is_reported_with_the_curve():
    a, hit = _hit_miss(np.repeat(np.linspace(0.1e-3, 2.5e-3, 25), 12), B0, B1)
    r = pod_hit_miss(a, hit)
    assert r.fitted and r.largest_depth_tested_m == pytest.approx(2.5e-3)
    assert r.a90_m == pytest.approx(math.exp((math.log(9) - B0) / B1), rel=0.2)
    assert r.a90_m < r.a90_95_m <= r.largest_depth_tested_m
    assert f"a90/95 = {r.a90_95_m * 1e3:.3g} mm" in r.note
    assert r.depth_grid_m.min() == pytest.approx(a.min()) and r.depth_grid_m.max() == pytest.approx(a.max())


def test_a90_95_beyond_the_deepest_crack_is_not_reached_never_extrapolated():
    a, hit = _hit_miss(np.repeat(np.linspace(0.1e-3, 0.7e-3, 7), 10), B0, B1, seed=1)
    r = pod_hit_miss(a, hit)
    assert r.fitted and r.a90_95_m is None and r.a90_m is None
    assert r.largest_depth_tested_m == pytest.approx(0.7e-3)
    assert r.note.startswith("not reached: the 95 % bound of a90 lies beyond the deepest crack tested (0.7 mm)")
    assert r.pod.size and r.depth_grid_m.max() == pytest.approx(0.7e-3)  # the curve stops at the data


def test_separated_hits_and_misses_say_so_instead_of_a_curve():
    a = np.repeat([0.1e-3, 0.2e-3, 0.4e-3, 0.8e-3], 5)
    complete = pod_hit_miss(a, a >= 0.4e-3)
    assert not complete.fitted and complete.a90_95_m is None
    assert complete.note.startswith("perfect separation: every crack of 0.4 mm and deeper was detected and every "
                                    "crack of 0.2 mm and shallower was missed")
    hit = (a > 0.2e-3) | ((a == 0.2e-3) & (np.arange(a.size) % 2 == 0))
    quasi = pod_hit_miss(a, hit)
    assert not quasi.fitted and quasi.largest_depth_tested_m == pytest.approx(0.8e-3)
    assert quasi.note.startswith("quasi-complete separation: every crack deeper than 0.2 mm was detected")
    assert "(2 of 5 detected there)" in quasi.note and "b1" not in quasi.note


def _table(n_rec=40, windows=6, seed=0):
    """Recordings with a crack depth each and a feature that grows with it."""
    rng = np.random.default_rng(seed)
    depths = np.where(np.arange(n_rec) % 3 == 0, 0.0, rng.uniform(0.1e-3, 1.2e-3, n_rec))
    return pd.DataFrame([{"recording_id": f"r{r:03d}", "label_crack_depth_m": depths[r],
                          "iq__fsp_amp__a": 1e3 * depths[r] + rng.normal(0, 0.15),
                          "torque__rms__nm": rng.normal(1, 0.1)}
                         for r in range(n_rec) for _ in range(windows)])


@pytest.fixture(scope="module")
def detector():
    tr, te = split_by_group(_table(), test_fraction=0.4, seed=2)
    model = train(tr, "detection", "logistic")
    return model, evaluate(model, te)


def _chromium(args):
    user_dir = tempfile.mkdtemp(prefix="chromium-")
    try:
        return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                               "--disable-background-networking", "--disable-component-update", "--disable-sync",
                               f"--user-data-dir={user_dir}", *args], capture_output=True, text=True, timeout=90)
    finally:
        shutil.rmtree(user_dir, ignore_errors=True)


@pytest.mark.parametrize("case", ["fitted", "not reached", "separated"])
def test_evaluation_report_shows_the_pod_curve_or_says_why_not(detector, case, tmp_path):
    model, result = detector
    a = np.repeat(np.linspace(0.1e-3, 2.5e-3 if case == "fitted" else 0.7e-3, 12), 10)
    hit = a >= 0.4e-3 if case == "separated" else _hit_miss(a, B0, B1, seed=3)[1]
    pod = pod_hit_miss(a, hit)
    paths = write_evaluation_report(dataclasses.replace(result, pod=pod), model, tmp_path / "eval.html")
    html = paths["html"].read_text()
    assert "<h2>Probability of detection</h2>" in html and pod.note in html
    assert "<h2>Headline numbers</h2>" in html and "area under the ROC curve" in html
    assert (POD_CAPTION in html) == (case != "separated")
    if case == "not reached":
        assert "not reached: the 95 % bound of a90 lies beyond the deepest crack tested (0.7 mm)" in html
    if case == "separated":
        assert "perfect separation" in html
    if Path(CHROMIUM).exists():
        dom = _chromium(["--dump-dom", paths["html"].resolve().as_uri()])
        assert dom.returncode == 0 and "<h2>Probability of detection</h2>" in dom.stdout, dom.stderr[-2000:]
        shot = tmp_path / "page.png"
        res = _chromium([f"--screenshot={shot}", "--window-size=1000,3000", paths["html"].resolve().as_uri()])
        assert res.returncode == 0 and shot.stat().st_size > 10_000, res.stderr[-2000:]


def test_evaluate_json_carries_the_largest_depth_tested(detector):
    _, result = detector
    d = result.to_dict()
    assert d["largest_depth_tested_m"] == pytest.approx(result.pod.largest_depth_tested_m)
    assert d["a90_95_m"] is None or d["a90_95_m"] <= d["largest_depth_tested_m"]


def test_headline_rows_state_every_number_in_words_and_units():
    ev = {"roc_auc": 0.931, "false_alarm_rate": 0.0, "false_alarm_rate_upper95": 0.0315, "n_healthy": 94,
          "detection_rate": 0.64, "n_cracked": 146, "a90_95_m": None, "largest_depth_tested_m": 1.4e-3,
          "a90_95_note": "not reached: the 95 % bound of a90 lies beyond the deepest crack tested (1.4 mm); ...",
          "n_recordings": 20}
    values = {r["what it measures"]: r["value"] for r in headline_rows(ev)}
    assert values == {
        "area under the ROC curve (1 = perfect ranking, 0.5 = chance)": "0.931",
        "false alarms among healthy windows at the model's threshold":
            "0.0 % of 94 healthy windows (95 % upper bound 3.1 %)",
        "detected cracked windows at the model's threshold": "64.0 % of 146 cracked windows",
        "crack depth detected 90 % of the time with 95 % confidence (a90/95)":
            "not reached: beyond the deepest crack tested (1.4 mm)",
        "held-out recordings evaluated": "20"}
    rul = {"alpha_lambda_pass_fraction": 0.75, "alpha": 0.2, "lambda": 0.5, "n_units": 4,
           "prognostic_horizon_median_fraction": 0.62, "coverage": 0.88, "credible_level": 0.9}
    values = {r["what it measures"]: r["value"] for r in headline_rows(rul)}
    assert values["units whose RUL prediction at 0.5 of its life lies within +/-20 % of the true RUL "
                  "(alpha-lambda pass)"] == "75.0 % of 4 units"
    assert values["predictions whose 90 % credible interval holds the true RUL (coverage)"] == \
        "88.0 % of the predictions"
    assert values["prognostic horizon: share of the prediction span, up to failure, with RUL predictions within "
                  "+/-20 % of the truth"] == "0.62 (median over units)"


def test_phm_run_prints_the_headline_numbers_and_the_index_shows_them(tmp_path):
    """A real pipeline (table -> split -> train -> evaluate -> report) in a subprocess."""
    _table(30, 4, seed=5).to_parquet(tmp_path / "features.parquet")
    (tmp_path / "p.toml").write_text(f"""name = "t"
output = "{(tmp_path / 'out').as_posix()}"
[[step]]
name = "features"
kind = "table"
path = "features.parquet"
[[step]]
name = "split"
kind = "split"
input = "features"
test_fraction = 0.4
[[step]]
name = "detector"
kind = "train"
input = "split"
model = "logistic"
[[step]]
name = "evaluation"
kind = "evaluate"
input = "detector"
[[step]]
name = "reports"
kind = "report"
evaluation = "evaluation"
""")
    def run(*args):
        return subprocess.run([sys.executable, "-m", "phm.cli", "run", str(tmp_path / "p.toml"), *args],
                              capture_output=True, text=True, timeout=300)

    out = run("--json")
    assert out.returncode == 0, out.stderr[-3000:]
    headline = json.loads(out.stdout)["headline"]
    assert set(headline) == {"evaluation"}
    ev = headline["evaluation"]
    assert {"roc_auc", "false_alarm_rate", "false_alarm_rate_upper95", "detection_rate", "a90_95_m",
            "largest_depth_tested_m", "n_recordings"} <= set(ev)
    index = (tmp_path / "out" / "reports" / "index.html").read_text()
    assert "<h2>Headline numbers</h2>" in index
    assert "<caption>Detector evaluation: step &#x27;evaluation&#x27;</caption>" in index
    assert "<td></td>" not in index
    for row in headline_rows(ev):
        assert row["what it measures"].replace("'", "&#x27;") in index
    text = run().stdout  # cached: prints the same numbers
    assert "Headline numbers of step 'evaluation':" in text
    assert f"area under the ROC curve (1 = perfect ranking, 0.5 = chance): {ev['roc_auc']:.3f}" in text
    assert "false alarms among healthy windows at the model's threshold: " in text
