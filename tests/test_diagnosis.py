"""Detectors and their evaluation on synthetic feature tables with known answers."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import special

from phm.diagnosis import (TrainedModel, evaluate, false_alarm_upper_bound, feature_columns, held_out_conditions,
                           pod_hit_miss, split_by_group, train)
from phm.diagnosis.models import targets


def synthetic_table(n_rec=60, windows=8, seed=0, offset_sd=0.0, fingerprint=False):
    """Recordings with a crack depth each; a feature that grows with depth plus noise, a
    per-recording offset (the recording's own conditions), and an uninformative feature;
    ``fingerprint`` adds a feature constant within a recording (e.g. a slowly varying
    condition) that lets a model recognise recordings without learning the fault."""
    rng = np.random.default_rng(seed)
    depths = np.where(np.arange(n_rec) % 3 == 0, 0.0, rng.uniform(0.1e-3, 1.2e-3, n_rec))
    speed = rng.choice([327.0, 490.0, 980.0], n_rec)
    rows = []
    for r in range(n_rec):
        off = rng.normal(0, offset_sd)
        tag = rng.uniform(0, 1)
        for w in range(windows):
            row = {"recording_id": f"r{r:03d}", "label_crack_depth_m": depths[r], "cond_speed_rpm": speed[r],
                   # a recipe's severity classes: healthy, <= 0.45 mm, <= 0.9 mm, above
                   "label_severity_index": int(np.searchsorted([0.0, 0.45e-3, 0.9e-3], depths[r], side="left")),
                   "iq__fsp_amp__a": 1e3 * depths[r] + off + rng.normal(0, 0.15),
                   "torque__rms__nm": rng.normal(1, 0.1)}
            if fingerprint:
                row["temperature__mean__c"] = tag + rng.normal(0, 1e-4)
            rows.append(row)
    return pd.DataFrame(rows)


def test_feature_columns_exclude_labels_conditions_and_ids():
    t = synthetic_table(6, 2)
    assert feature_columns(t) == ["iq__fsp_amp__a", "torque__rms__nm"]
    np.testing.assert_array_equal(targets(t, "detection"), (t.label_crack_depth_m > 0).astype(int))
    sev = targets(t, "severity")
    np.testing.assert_array_equal(sev, t.label_severity_index)  # the recipe's classes, as carried
    assert set(sev[t.label_crack_depth_m == 0]) == {0}
    with pytest.raises(ValueError, match="labels.severity"):
        targets(t.drop(columns="label_severity_index"), "severity")


def test_group_split_never_leaks_a_recording():
    t = synthetic_table()
    tr, te = split_by_group(t, test_fraction=0.3, seed=3)
    assert set(tr.recording_id).isdisjoint(te.recording_id)
    assert len(tr) + len(te) == len(t)
    a, b = held_out_conditions(t, "cond_speed_rpm", [980.0])
    assert set(b.cond_speed_rpm) == {980.0} and 980.0 not in set(a.cond_speed_rpm)
    with pytest.raises(ValueError, match="column: value 'cond_temp'"):
        held_out_conditions(t, "cond_temp", [1])


def test_window_level_split_flatters_group_split_does_not():
    """With recording-specific offsets, splitting windows at random puts windows of the same
    recording on both sides and inflates the score; the group split does not."""
    t = synthetic_table(offset_sd=0.6, seed=1, fingerprint=True)
    rng = np.random.default_rng(0)
    leak = rng.random(len(t)) < 0.3
    m_leak = train(t[~leak], "depth", "forest")
    r2_leak = evaluate(m_leak, t[leak]).metrics["r2"]
    tr, te = split_by_group(t, test_fraction=0.3, seed=0)
    r2_honest = evaluate(train(tr, "depth", "forest"), te).metrics["r2"]
    assert r2_leak > r2_honest + 0.05, (r2_leak, r2_honest)


def test_detection_threshold_holds_the_false_alarm_rate_on_held_out_recordings():
    t = synthetic_table(n_rec=150, windows=6, seed=2)
    tr, te = split_by_group(t, test_fraction=0.4, seed=1)
    model = train(tr, "detection", "logistic", target_false_alarm_rate=0.01)
    res = evaluate(model, te)
    m = res.metrics
    assert m["roc_auc"] > 0.95
    # the held-out FAR scatters around the 1 % target: with ~180 healthy windows, 0-4 %
    assert m["false_alarm_rate"] <= 0.04
    assert m["detection_rate"] > 0.6
    assert res.n_recordings == te.recording_id.nunique()
    # severity and depth on the same table
    sev = evaluate(train(tr, "severity", "forest"), te)
    assert sev.metrics["accuracy"] > 0.6
    dep = evaluate(train(tr, "depth", "linear"), te)
    assert dep.metrics["r2"] > 0.8 and dep.metrics["mae_m"] < 0.2e-3


def test_pod_recovers_a_known_curve_and_its_bound_covers():
    """Hit/miss drawn from logit P = b0 + b1 ln a: the fitted a90 is near the truth and the
    one-sided 95 % bound covers the true a90 about 95 % of the time."""
    b0, b1 = 30.0, 4.5  # a50 = exp(-b0/b1) = 1.27 mm
    a90_true = math.exp((math.log(9) - b0) / b1)
    rng = np.random.default_rng(5)
    covered, est = 0, []
    reps = 200
    for _ in range(reps):
        a = np.exp(rng.uniform(np.log(0.2e-3), np.log(4e-3), 150))
        hit = rng.random(a.size) < special.expit(b0 + b1 * np.log(a))
        r = pod_hit_miss(a, hit)
        est.append(r.a90_m)
        covered += r.a90_95_m >= a90_true
    assert np.median(est) == pytest.approx(a90_true, rel=0.1)
    assert 0.88 <= covered / reps <= 0.99, covered / reps
    assert np.all(np.diff(r.pod) > 0) and np.all(r.pod_lower95 <= r.pod + 1e-12)


def test_pod_reports_why_it_cannot_fit():
    a = np.array([1e-4, 2e-4, 3e-4, 5e-4, 8e-4])
    assert pod_hit_miss(a, np.zeros(5)).a90_95_m is None
    r = pod_hit_miss(a, [0, 0, 1, 1, 1])
    assert r.a90_95_m is None and "perfect separation" in r.note
    assert "all hits" in pod_hit_miss(a, np.ones(5)).note


def test_false_alarm_upper_bound():
    """Zero alarms in n: 1 - 0.05^(1/n) (the "rule of three" about 3/n); 299 records are the
    fewest that show <= 1 %; with alarms, the Clopper-Pearson bound covers at about 95 %."""
    assert false_alarm_upper_bound(0, 45) == pytest.approx(1 - 0.05 ** (1 / 45), rel=1e-9)   # 6.4 %
    assert false_alarm_upper_bound(0, 299) < 0.01 < false_alarm_upper_bound(0, 298)
    assert false_alarm_upper_bound(3, 3) == 1.0 and false_alarm_upper_bound(0, 0) is None
    rng = np.random.default_rng(2)
    k = rng.binomial(200, 0.02, size=4000)
    cover = np.mean([false_alarm_upper_bound(int(x), 200) >= 0.02 for x in k])
    assert 0.95 <= cover <= 0.995  # exact (conservative) interval of a discrete binomial


def test_alarms_and_hits_by_condition_add_up():
    train_t, test_t = split_by_group(synthetic_table(seed=4), test_fraction=0.5, seed=1)
    model = train(train_t, "detection", "forest")
    res = evaluate(model, test_t, by="cond_speed_rpm").metrics
    pred, y = model.predict(test_t), (test_t["label_crack_depth_m"] > 0).to_numpy()
    for speed, c in res["by_condition"].items():
        m = test_t["cond_speed_rpm"].astype(str).to_numpy() == speed
        assert (c["n_healthy"], c["false_alarms"]) == (np.sum(m & ~y), np.sum(m & ~y & (pred == 1)))
        assert (c["n_cracked"], c["detected"]) == (np.sum(m & y), np.sum(m & y & (pred == 1)))
    assert sum(c["n_healthy"] for c in res["by_condition"].values()) == res["n_healthy"]
    assert "by_condition" not in evaluate(model, test_t, by=None).metrics


def test_model_persistence_and_feature_check(tmp_path):
    t = synthetic_table(30, 4)
    m = train(t, "detection", "forest")
    path = m.save(tmp_path / "det.joblib")
    again = TrainedModel.load(path)
    np.testing.assert_array_equal(again.score(t), m.score(t))
    assert again.feature_names == m.feature_names and again.training_hash == m.training_hash
    assert (tmp_path / "det.joblib.json").exists()
    with pytest.raises(ValueError, match=r"lacks 1 feature\(s\) the model was trained on: \['torque__rms__nm'\]"):
        again.score(t.drop(columns=["torque__rms__nm"]))
    (tmp_path / "junk.joblib").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a readable model file"):
        TrainedModel.load(tmp_path / "junk.joblib")


def test_bad_training_input():
    t = synthetic_table(9, 2)
    with pytest.raises(ValueError, match="task: value 'classify'"):
        train(t, "classify")
    with pytest.raises(ValueError, match="model: value 'svm'"):
        train(t, "detection", "svm")
    with pytest.raises(ValueError, match="single class"):
        train(t[t.label_crack_depth_m > 0], "detection")
    with pytest.raises(ValueError, match="'recording_id'"):
        train(t.drop(columns=["recording_id"]), "detection")


def test_cli_train_evaluate_and_report(tmp_path):
    import json
    import subprocess
    import sys

    t = synthetic_table(90, 5, seed=4)
    tr, te = split_by_group(t, test_fraction=0.4, seed=2)
    tr.to_parquet(tmp_path / "train.parquet")
    te.to_csv(tmp_path / "test.csv", index=False)
    run = lambda *a: subprocess.run([sys.executable, "-m", "phm.cli", *a], capture_output=True, text=True)  # noqa: E731
    out = run("train", str(tmp_path / "train.parquet"), "--task", "detection", "--output", str(tmp_path / "m.joblib"),
              "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["n_training_recordings"] == tr.recording_id.nunique()
    out = run("evaluate", str(tmp_path / "m.joblib"), str(tmp_path / "test.csv"), "--report",
              str(tmp_path / "eval.html"), "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    for key in ("roc_auc", "false_alarm_rate", "detection_rate", "a90_95_m", "a90_95_note", "n_recordings"):
        assert key in summary
    html = (tmp_path / "eval.html").read_text()
    assert html.count("data:image/png;base64,") >= 2 and "<h2>ROC</h2>" in html
    assert json.loads((tmp_path / "eval.json").read_text())["n_recordings"] == te.recording_id.nunique()
    bad = run("evaluate", str(tmp_path / "m.joblib"), str(tmp_path / "nope.csv"))
    assert bad.returncode == 2 and "does not exist" in bad.stderr
    some = sorted(c for c in tr.columns if "__" in c)[:2]
    out = run("train", str(tmp_path / "train.parquet"), "--task", "detection", "--output", str(tmp_path / "m2.joblib"),
              "--feature-columns", *some, "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["features"] == 2
    bad = run("train", str(tmp_path / "train.parquet"), "--task", "detection", "--output", str(tmp_path / "m3.joblib"),
              "--feature-columns", "nothing*")
    assert bad.returncode == 2 and "--feature-columns" in bad.stderr
