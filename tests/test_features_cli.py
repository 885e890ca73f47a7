"""``phm features DATASET -o TABLE`` and ``phm.features.dataset``: a real (tiny) generated
dataset in, a feature table out; the cache in DATASET/features/; a damaged file fails by name;
the table goes through ``phm.diagnosis`` train + evaluate."""

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from phm.data import DataFormatError, Dataset, rebuild_manifest
from phm.features import feature_columns
from phm.features import dataset as D

ROOT = Path(__file__).resolve().parent.parent

# 2 windows (a flight move, a bench run at constant load) x 3 crack depths = 6 recordings of
# 0.5 s (3 sun-relative revolutions at the approach speed: enough for the synchronous
# average's minimum of 2); the ema preset's critical depth is 1.40 mm.
RECIPE = """\
name = "ftiny"
description = "6 recordings of 0.5 s for the feature-command tests"
seed = 11
preset = "ema"
mode = "grid"

[recording]
duration_s = 0.5
preview_rate_hz = 0.0
block_samples = 1024

[sensors]
sample_rate_hz = 8000.0
units = 2

[[window]]
name = "approach"
mission = "ema_flight"
t_start_s = 3361.0

[[window]]
name = "bench"
mission = "bench_constant_speed"
t_start_s = 60.0

[damage]
crack_depths_m = [0.0, 0.6e-3, 1.2e-3]
"""
N_RECORDINGS = 6


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    from phm.data.generate import generate

    base = tmp_path_factory.mktemp("features_cli")
    recipe = base / "ftiny.toml"
    recipe.write_text(RECIPE)
    out = base / "ftiny"
    summary = generate(recipe, out, workers=1, progress=False)
    assert summary["failed"] == 0 and summary["recordings"] == N_RECORDINGS
    return out


@pytest.fixture
def fresh_copy(dataset_dir, tmp_path) -> Path:
    """A private copy (without any feature cache) for tests that change the dataset."""
    dst = tmp_path / "ds"
    shutil.copytree(dataset_dir, dst, ignore=shutil.ignore_patterns(D.CACHE_DIR))
    return dst


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "phm.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or ROOT, timeout=120)


def test_features_command_json(dataset_dir, tmp_path):
    out = tmp_path / "T.parquet"
    r = run_cli("features", dataset_dir, "-o", out, "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert {"rows", "recordings", "features", "output", "seconds"} <= set(s)
    assert s["recordings"] == N_RECORDINGS and s["rows"] >= N_RECORDINGS and s["output"] == str(out)
    assert s["seconds"] > 0
    table = pd.read_parquet(out)
    assert len(table) == s["rows"] and len(feature_columns(table)) == s["features"] > 50
    ids = {e.recording_id for e in Dataset(dataset_dir).entries}
    assert set(table["recording_id"]) == ids
    assert (table.groupby("recording_id").size() >= 1).all()
    # truth labels from the files' metadata, in metres; conditions and the sensor unit
    depths = sorted(table.groupby("recording_id")["label_crack_depth_m"].first().round(6))
    assert depths == [0.0, 0.0, 0.0006, 0.0006, 0.0012, 0.0012]
    assert {"cond_window", "cond_temperature_c", "unit_id", "source_path"} <= set(table.columns)
    assert set(table["cond_window"]) == {"approach", "bench"}
    assert (table["tsa_n_averages"] >= 2).all()
    assert table[feature_columns(table)].notna().mean().mean() > 0.9
    # readable output: the numbers are there
    r = run_cli("features", dataset_dir, "-o", tmp_path / "T.csv")
    assert r.returncode == 0, r.stderr
    assert f"from {N_RECORDINGS} recordings" in r.stdout and "feature columns" in r.stdout
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "T.csv"), table, check_dtype=False, atol=1e-9)


def test_bad_input_exits_2(dataset_dir, tmp_path):
    r = run_cli("features", tmp_path, "-o", tmp_path / "T.parquet")  # a folder without manifest
    assert r.returncode == 2 and "manifest.jsonl" in r.stderr
    r = run_cli("features", dataset_dir, "-o", tmp_path / "T.txt")
    assert r.returncode == 2 and ".parquet or .csv" in r.stderr
    r = run_cli("features", dataset_dir, "-o", tmp_path / "T.parquet", "--overlap", "1.5")
    assert r.returncode == 2


def test_held_out_side_channels_load_gate_and_averaging(dataset_dir, tmp_path):
    """--held-out/--side write one side of a split by condition; --channels drops the torque
    sensor; --average-by gives the per-group means of the full table's features."""
    r = run_cli("features", dataset_dir, "-o", tmp_path / "full.parquet", "--channels", "motor_speed_rad_s,iq_a")
    assert r.returncode == 0, r.stderr
    full = pd.read_parquet(tmp_path / "full.parquet")
    assert not [c for c in full.columns if c.startswith("output_torque_nm__")]
    for side, want in (("train", {"approach"}), ("test", {"bench"})):
        r = run_cli("features", dataset_dir, "-o", tmp_path / f"{side}.parquet", "--channels", "motor_speed_rad_s,iq_a",
                    "--held-out", "window=bench", "--side", side, "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["held_out"] == {"column": "cond_window", "values": ["bench"], "side": side}
        assert set(pd.read_parquet(tmp_path / f"{side}.parquet")["cond_window"]) == want
    r = run_cli("features", dataset_dir, "-o", tmp_path / "avg.parquet", "--channels", "motor_speed_rad_s,iq_a",
                "--average-by", "label_crack_depth_m")
    assert r.returncode == 0, r.stderr
    avg = pd.read_parquet(tmp_path / "avg.parquet")
    feats = feature_columns(full)
    want = full.groupby("label_crack_depth_m")[feats].mean()
    np.testing.assert_allclose(avg.set_index("label_crack_depth_m")[feats].to_numpy(), want.to_numpy(), rtol=1e-12)
    assert list(avg["meta_rows_averaged"]) == [2, 2, 2]
    r = run_cli("features", dataset_dir, "-o", tmp_path / "none.parquet", "--min-load-a", "1e9")
    assert r.returncode == 2 and "load gate" in r.stderr
    r = run_cli("features", dataset_dir, "-o", tmp_path / "x.parquet", "--side", "test")
    assert r.returncode == 2 and "--held-out" in r.stderr


def test_windows_give_several_rows_per_recording(dataset_dir):
    table = D.dataset_features(dataset_dir, window_s=0.1, overlap=0.5, progress=False)
    assert (table.groupby("recording_id").size() == 9).all()  # 0.5 s, 0.1 s windows, hop 0.05 s
    assert table["window_index"].max() == 8
    only = D.dataset_features(dataset_dir, where={"window": "bench"}, progress=False)
    assert len(only) == 3 and set(only["cond_window"]) == {"bench"}
    with pytest.raises(ValueError, match="na4_baseline"):
        D.dataset_features(dataset_dir, na4_baseline=True)
    with pytest.raises(ValueError, match="not FeatureExtractor parameters"):
        D.dataset_features(dataset_dir, no_such_parameter=1)


def test_table_or_dataset_caches_and_recomputes(fresh_copy, tmp_path):
    t0 = time.perf_counter()
    first, run = D.feature_table(fresh_copy, progress=False)
    t_first = time.perf_counter() - t0
    assert not run["cached"]
    cached_files = sorted((fresh_copy / D.CACHE_DIR).glob("*.parquet"))
    assert len(cached_files) == 1
    t0 = time.perf_counter()
    second, run = D.feature_table(fresh_copy, progress=False)
    t_second = time.perf_counter() - t0
    assert run["cached"]
    pd.testing.assert_frame_equal(first, second)
    assert t_second < 0.5 * t_first, (t_first, t_second)
    # other parameters: another cache entry, not the first one
    windowed, run = D.feature_table(fresh_copy, window_s=0.25, progress=False)
    assert not run["cached"] and len(windowed) == 2 * N_RECORDINGS
    assert len(list((fresh_copy / D.CACHE_DIR).glob("*.parquet"))) == 2
    # the dataset changes (a recording removed, manifest rebuilt): computed again
    victim = sorted(fresh_copy.glob("*.mcap"))[0]
    victim.unlink()
    rebuild_manifest(fresh_copy)
    third, run = D.feature_table(fresh_copy, progress=False)
    assert not run["cached"]
    assert third["recording_id"].nunique() == N_RECORDINGS - 1
    assert len(list((fresh_copy / D.CACHE_DIR).glob("*.parquet"))) == 2  # the stale entry was replaced
    # a feature table file is read as it is
    path = D.write_feature_table(third, tmp_path / "t.parquet")
    pd.testing.assert_frame_equal(D.table_or_dataset(path), third)
    with pytest.raises(ValueError, match="does not exist"):
        D.table_or_dataset(tmp_path / "nothing.parquet")


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def test_corrupt_file_fails_by_name(fresh_copy, tmp_path):
    D.table_or_dataset(fresh_copy, progress=False)  # a valid cache entry exists ...
    victim = sorted(fresh_copy.glob("*.mcap"))[2]
    _flip_byte(victim)  # ... but the file changed after it was computed
    with pytest.raises(DataFormatError, match=victim.name) as info:
        D.table_or_dataset(fresh_copy, progress=False)
    assert "checksum mismatch" in str(info.value)
    r = run_cli("features", fresh_copy, "-o", tmp_path / "T.parquet", "--json")
    assert r.returncode == 2
    assert victim.name in r.stderr and "checksum mismatch" in r.stderr, r.stderr
    assert r.stdout == "" and not (tmp_path / "T.parquet").exists()


@pytest.mark.filterwarnings("ignore:Skipping features without any observed values")  # NaN lines in 0.5 s
def test_end_to_end_train_and_evaluate(dataset_dir, tmp_path):
    from phm.diagnosis import evaluate, held_out_conditions, train

    out = tmp_path / "T.parquet"
    r = run_cli("features", dataset_dir, "-o", out)
    assert r.returncode == 0, r.stderr
    table = pd.read_parquet(out)
    train_t, test_t = held_out_conditions(table, "cond_window", ["bench"])
    assert set(train_t["recording_id"]).isdisjoint(test_t["recording_id"])
    model = train(train_t, "detection")
    assert "unit_id" not in model.feature_names and "source_path" not in model.feature_names
    assert not any(c.startswith(("label_", "cond_")) for c in model.feature_names)
    res = evaluate(model, test_t)
    d = res.to_dict()
    assert d["n_recordings"] == 3 and d["roc_auc"] is not None and 0.0 <= d["roc_auc"] <= 1.0
    assert d["false_alarm_rate"] is not None and d["detection_rate"] is not None
    assert "a90_95_m" in d and (d["a90_95_m"] is not None or d["a90_95_note"])
    depth = train(train_t, "depth", "forest")
    assert np.isfinite(evaluate(depth, test_t).metrics["mae_m"])


def test_test_bench_recordings_without_simulator_labels(tmp_path):
    """Float channels written by a test bench (no counts, no truth), its gear train, a
    run-to-failure style ``unit`` label and only ``cracked``: the table gets unit_id,
    label_unit_id and the labels as written (no depth is made up). Without the gear train the
    features refuse the recording, saying what to add."""
    from phm.data import Channel, Recording, write_recording
    from phm.data.gear_train import GearTrain

    fs, n = 8000.0, 4000
    t = np.arange(n) / fs
    w = 2 * np.pi * 8.0  # 8 rev/s motor
    theta = w * t
    rng = np.random.default_rng(0)
    for i in range(2):
        chans = {"motor_angle": np.mod(theta, 2 * np.pi), "motor_speed": w + 0.01 * rng.standard_normal(n)}
        for k, ph in enumerate(("ia", "ib", "ic")):
            chans[ph] = 2.0 * np.cos(4 * theta + np.pi / 2 - 2 * np.pi * k / 3) + 0.01 * rng.standard_normal(n)
        units = {"motor_angle": "rad", "motor_speed": "rad/s", "ia": "A", "ib": "A", "ic": "A"}
        for folder, gear_train in (("with", GearTrain.ema().to_metadata()), ("without", {})):
            rec = Recording({k: Channel(k, units[k], fs, v) for k, v in chans.items()},
                            conditions={"speed_rpm": 480.0}, labels={"cracked": False, "unit": 3},
                            recording_id=f"bench-{i}", gear_train=gear_train)
            (tmp_path / folder).mkdir(exist_ok=True)
            write_recording(rec, tmp_path / folder / f"bench-{i}.mcap")
    for folder in ("with", "without"):
        rebuild_manifest(tmp_path / folder)
    with pytest.raises(ValueError, match="no gear train.*sun_teeth"):
        D.dataset_features(tmp_path / "without", progress=False)
    table = D.dataset_features(tmp_path / "with", progress=False, channels=("motor_speed_rad_s", "iq_a"))
    assert list(table["recording_id"]) == ["bench-0", "bench-1"]
    assert "label_crack_depth_m" not in table and not table["label_cracked"].any() and (table["unit_id"] == 3).all()
    assert (table["label_unit_id"] == 3).all() and (table["cond_speed_rpm"] == 480.0).all()
    np.testing.assert_allclose(table["iq_a__mean__a"], 2.0, rtol=0.02)  # i_q from the Park transform
