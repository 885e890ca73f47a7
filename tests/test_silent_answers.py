"""Issue 18, item 4: the cases that gave a silent wrong answer now give a named error or say
what they dropped, and the valid path gives the same numbers as before.

- NaN (or text, infinite, negative) crack-depth labels counted as healthy in training;
- all-NaN or non-numeric feature columns dropped without a word, and tables whose
  every feature is all NaN trained and evaluated;
- ``phm features --channels foo`` wrote all-NaN feature columns;
- ``phm dataset index`` left out corrupt files but left ``dataset.json`` saying complete.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from phm.data import rebuild_manifest
from phm.data.manifest import dataset_meta
from phm.diagnosis import evaluate, split_by_group, train
from phm.diagnosis.models import screen_features, targets
from phm.errors import ParameterError
from phm.features import FeatureExtractor
from phm.features.dataset import dataset_features, feature_table

from test_diagnosis import synthetic_table

ROOT = Path(__file__).resolve().parent.parent

#: The numbers the clean split below gave before this change (logistic detector).
CLEAN_THRESHOLD = 0.6293354343219077
CLEAN_AUC = 0.9287109375
CLEAN_DETECTION_RATE = 0.828125


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "phm.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


@pytest.fixture(scope="module")
def split():
    return split_by_group(synthetic_table(), test_fraction=0.3, seed=0)


@pytest.fixture(scope="module")
def clean_model(split):
    return train(split[0], "detection", "logistic")


def with_nan_depth(table: pd.DataFrame, recordings) -> pd.DataFrame:
    t = table.copy()
    t.loc[t.recording_id.isin(recordings), "label_crack_depth_m"] = np.nan
    return t


# --------------------------------------------------------------------------------------
# labels
# --------------------------------------------------------------------------------------


def test_clean_table_trains_and_evaluates_to_the_same_numbers(split, clean_model):
    assert clean_model.threshold == pytest.approx(CLEAN_THRESHOLD, abs=1e-12)
    assert clean_model.info["dropped_features"] == []
    m = evaluate(clean_model, split[1]).metrics
    assert (m["roc_auc"], m["detection_rate"]) == pytest.approx((CLEAN_AUC, CLEAN_DETECTION_RATE), abs=1e-12)


def test_nan_depth_labels_are_a_named_error_at_train_and_evaluate(split, clean_model):
    train_t, test_t = split
    ids = sorted(train_t.recording_id.unique())[:3]
    bad = with_nan_depth(train_t, ids)
    n_rows = int(bad.label_crack_depth_m.isna().sum())
    with pytest.raises(ValueError, match=rf"'label_crack_depth_m' is missing \(NaN\) in {n_rows} of {len(bad)} rows "
                                         rf"\(3 recording\(s\): {', '.join(ids)}\).*drop those rows from the table "
                                         r"or label those recordings"):
        train(bad, "detection")
    with pytest.raises(ValueError, match="missing"):
        targets(bad, "depth")
    test_ids = sorted(test_t.recording_id.unique())
    with pytest.raises(ValueError, match=rf"is missing \(NaN\) in 8 of {len(test_t)} rows \(1 recording\(s\): "
                                         rf"{test_ids[0]}\)"):
        evaluate(clean_model, with_nan_depth(test_t, test_ids[:1]))
    # the first few recordings are named, the rest counted
    with pytest.raises(ValueError, match=r"7 recording\(s\): r\d+, r\d+, r\d+, r\d+, r\d+ \.\.\.\)"):
        targets(with_nan_depth(train_t, sorted(train_t.recording_id.unique())[:7]), "detection")


def test_text_infinite_and_negative_labels_are_named():
    t = synthetic_table(6, 2)
    text = t.astype({"label_crack_depth_m": object})
    text.loc[3, "label_crack_depth_m"] = "unknown"
    with pytest.raises(ValueError, match=r"'label_crack_depth_m' is not a number in 1 of 12 rows .*'unknown'"):
        targets(text, "detection")
    for value, what in ((np.inf, "infinite"), (-1e-4, "negative")):
        t2 = t.copy()
        t2.loc[5, "label_crack_depth_m"] = value
        with pytest.raises(ValueError, match=f"is {what} in 1 of 12 rows"):
            targets(t2, "depth")


def test_severity_labels_must_be_whole_class_indices():
    t = synthetic_table(9, 2).astype({"label_severity_index": float})
    t.loc[0, "label_severity_index"] = np.nan
    with pytest.raises(ValueError, match=r"'label_severity_index' is missing \(NaN\) in 1 of 18 rows"):
        train(t, "severity")
    t.loc[0, "label_severity_index"] = 1.5
    with pytest.raises(ValueError, match="is not a whole number in 1 of 18 rows"):
        targets(t, "severity")


def test_a_single_class_is_named_with_what_it_is():
    t = synthetic_table(9, 2)
    cracked = t[t.label_crack_depth_m > 0]
    with pytest.raises(ValueError, match=rf"single class: every one of the {len(cracked)} rows of 6 recordings is "
                                         r"cracked \(label_crack_depth_m > 0\)"):
        train(cracked, "detection")


# --------------------------------------------------------------------------------------
# feature columns
# --------------------------------------------------------------------------------------


def junk_columns(table: pd.DataFrame) -> pd.DataFrame:
    t = table.copy()
    t["bus__dead__v"] = np.nan
    t["ambient__label__1"] = "n/a"
    return t


def test_unusable_feature_columns_are_dropped_listed_and_change_nothing(split, clean_model):
    model = train(junk_columns(split[0]), "detection", "logistic")
    assert model.info["dropped_features"] == [
        {"column": "bus__dead__v", "reason": "all NaN"},
        {"column": "ambient__label__1", "reason": "non-numeric (e.g. 'n/a')"}]
    assert model.feature_names == clean_model.feature_names == ["iq__fsp_amp__a", "torque__rms__nm"]
    assert model.threshold == clean_model.threshold


def test_all_nan_features_are_refused_at_train_and_evaluate(split, clean_model):
    train_t, test_t = split
    feats = ["iq__fsp_amp__a", "torque__rms__nm"]
    dead = train_t.assign(**{c: np.nan for c in feats})
    with pytest.raises(ValueError, match=r"every one of its 2 feature columns is all NaN \(iq__fsp_amp__a, "
                                         r"torque__rms__nm\).*nothing to learn from"):
        train(dead, "detection")
    with pytest.raises(ValueError, match="none of its 2 feature columns can be learned from: iq__fsp_amp__a: "
                                         "non-numeric"):
        screen_features(train_t.assign(iq__fsp_amp__a="x", torque__rms__nm=np.nan))
    with pytest.raises(ValueError, match="every one of the model's 2 features is all NaN"):
        evaluate(clean_model, test_t.assign(**{c: np.nan for c in feats}))
    with pytest.raises(ValueError, match=r"1 of the model's feature columns are not numeric: torque__rms__nm: "
                                         r"non-numeric \(e\.g\. 'x'\)"):
        evaluate(clean_model, test_t.assign(torque__rms__nm="x"))
    partly = evaluate(clean_model, test_t.assign(torque__rms__nm=np.nan))
    assert partly.all_nan_features == ["torque__rms__nm"]
    assert partly.to_dict()["all_nan_features"] == ["torque__rms__nm"]


def test_cli_train_prints_the_dropped_columns_and_refuses_dead_tables(split, tmp_path):
    train_t, test_t = split
    junk = tmp_path / "junk.parquet"
    junk_columns(train_t).to_parquet(junk)
    r = run_cli("train", junk, "--task", "detection", "--output", tmp_path / "m.joblib")
    assert r.returncode == 0, r.stderr
    assert f"threshold P(cracked) >= {CLEAN_THRESHOLD:.4f}" in r.stdout
    assert ("  dropped 2 feature column(s) with nothing to learn from:\n    all NaN (1): bus__dead__v\n"
            "    ambient__label__1: non-numeric (e.g. 'n/a')\n") in r.stdout

    half_dead = tmp_path / "half.parquet"
    test_t.assign(torque__rms__nm=np.nan).to_parquet(half_dead)
    r = run_cli("evaluate", tmp_path / "m.joblib", half_dead)
    assert r.returncode == 0, r.stderr
    assert ("warning: 1 of the model's 2 features are all NaN in this table (filled with the training medians): "
            "torque__rms__nm") in r.stdout

    dead, nan_labels = tmp_path / "dead.csv", tmp_path / "nan_labels.csv"
    test_t.assign(iq__fsp_amp__a=np.nan, torque__rms__nm=np.nan).to_csv(dead, index=False)
    with_nan_depth(train_t, sorted(train_t.recording_id.unique())[:2]).to_csv(nan_labels, index=False)
    for args, message in ((("train", dead, "--task", "detection", "--output", tmp_path / "d.joblib"),
                           "every one of its 2 feature columns is all NaN"),
                          (("evaluate", tmp_path / "m.joblib", dead), "every one of the model's 2 features is all NaN"),
                          (("train", nan_labels, "--task", "detection", "--output", tmp_path / "n.joblib"),
                           "'label_crack_depth_m' is missing (NaN) in 16 of")):
        r = run_cli(*args)
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "d.joblib").exists() and not (tmp_path / "n.joblib").exists()


# --------------------------------------------------------------------------------------
# datasets: unknown channels, index completeness
# --------------------------------------------------------------------------------------

RECIPE = """\
name = "stiny"
description = "3 recordings of 0.25 s for the silent-answer tests"
seed = 5
preset = "ema"
mode = "grid"

[recording]
duration_s = 0.25
preview_rate_hz = 0.0
block_samples = 1024

[sensors]
sample_rate_hz = 4000.0

[[window]]
name = "bench"
mission = "bench_constant_speed"
t_start_s = 60.0

[damage]
crack_depths_m = [0.0, 0.6e-3, 1.2e-3]
"""


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    from phm.data.generate import generate

    base = tmp_path_factory.mktemp("silent")
    (base / "stiny.toml").write_text(RECIPE)
    summary = generate(base / "stiny.toml", base / "stiny", workers=1, progress=False)
    assert summary["failed"] == 0 and summary["recordings"] == 3
    return base / "stiny"


@pytest.fixture
def copy(dataset_dir, tmp_path) -> Path:
    dst = tmp_path / "ds"
    shutil.copytree(dataset_dir, dst, ignore=shutil.ignore_patterns("features"))
    return dst


def test_unavailable_channels():
    fx = FeatureExtractor(channels=("foo", "iq_a", "ia_a"))
    assert fx.unavailable_channels(["ia_a", "ib_a", "motor_angle_rad"]) == ["foo"]
    assert fx.unavailable_channels(["ia_a", "ib_a"]) == ["foo", "iq_a"]  # no angle: no Park transform


def test_unknown_channel_is_a_named_error_before_any_work(copy, tmp_path):
    with pytest.raises(ParameterError, match=r"dataset_features.channels: value \['foo', 'iq_a'\] names \['foo'\], "
                                             r"which the recordings do not have: stiny-00000.mcap has the sensor "
                                             r"channels \['ia_a', .*'output_torque_nm'"):
        dataset_features(copy, channels=("foo", "iq_a"), progress=False)
    out = tmp_path / "T.parquet"
    r = run_cli("features", copy, "-o", out, "--channels", "foo")
    assert r.returncode == 2, r.stderr
    assert "phm features: error: --channels: value ['foo'] names ['foo'], which the recordings do not have" in r.stderr
    assert "motor_speed_rad_s" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() and not (copy / "features").exists()  # nothing computed, nothing cached
    table, _ = feature_table(copy, channels=("motor_speed_rad_s", "iq_a"), progress=False, cache=False)
    feats = [c for c in table.columns if "__" in c]
    assert {c.split("__")[0] for c in feats} >= {"motor_speed_rad_s", "iq_a"}
    assert not [c for c in feats if c.startswith("output_torque_nm__")]


def test_index_marks_the_dataset_incomplete_and_features_warn(copy, tmp_path):
    before = dataset_meta(copy)
    assert before["complete"] is True and before["planned"] == 3
    _, bad = rebuild_manifest(copy)  # every file good: nothing changes but the (empty) list of left-out files
    assert bad == [] and dataset_meta(copy) == {**before, "left_out": []}

    victim = copy / "stiny-00001.mcap"
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    r = run_cli("dataset", "index", copy)
    assert r.returncode == 1 and "1 bad files left out" in r.stdout
    meta = dataset_meta(copy)
    assert (meta["complete"], meta["recordings"], meta["planned"]) == (False, 2, 3)
    assert [b["path"] for b in meta["left_out"]] == ["stiny-00001.mcap"] and "CRC" in meta["left_out"][0]["reason"]

    r = run_cli("dataset", "info", copy)
    assert r.returncode == 0, r.stderr
    assert "(INCOMPLETE: 1 bad file(s) left out by `phm dataset index`; 2 of 3 planned recordings)" in r.stdout
    assert "  left out stiny-00001.mcap: corrupt:" in r.stdout
    with pytest.warns(RuntimeWarning, match=r"dataset.json says the dataset is incomplete \(1 bad file\(s\) left "
                                            r"out \(stiny-00001.mcap\); 2 of 3 planned recordings\)"):
        table = dataset_features(copy, progress=False)
    assert len(table) == 2


def test_index_does_not_invent_completeness(copy):
    (copy / "dataset.json").unlink()
    rebuild_manifest(copy)
    assert not (copy / "dataset.json").exists()  # index cannot know that a folder is complete
    (copy / "stiny-00002.mcap").write_bytes(b"not a recording")
    rebuild_manifest(copy)
    meta = dataset_meta(copy)
    assert meta["complete"] is False and [b["path"] for b in meta["left_out"]] == ["stiny-00002.mcap"]
