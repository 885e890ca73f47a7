"""``phm dataset import`` (phm.data.importer): recordings from other people's files, not from our
exporter: other column names, other units (mA, rpm, deg, kN m, N mm), a time column in ms (one
with jitter), one CSV table with a recording column and one Parquet file per recording, and a
different gear train declared in the spec. Then the real ``phm features`` / ``train`` /
``evaluate`` commands on an import."""

import hashlib
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from phm.cli import main
from phm.data import Dataset, read_recording, verify_dataset
from phm.data.gear_train import GearTrain
from phm.data.importer import JITTER_TOLERANCE, import_recordings, import_spec_from_dict, load_import_spec

ROOT = Path(__file__).resolve().parent.parent
FS = 8000.0
#: (crack depth [m], seed) of the simulated recordings the source files are made from.
RUNS = [(0.0, 1), (1.2e-3, 2), (0.0, 3), (1.2e-3, 4)]

# The CSV: one table, a recording column, time in ms (no jitter) and the sample rate both given.
CSV_COLUMNS = {"ia": "I_A_mA", "ib": "I_B_mA", "ic": "I_C_mA", "motor_angle": "theta_deg", "motor_speed": "n_rpm",
               "output_torque": "T_out_kNm"}
CSV_SPEC = """\
name = "bench-ema"
description = "four runs of the EMA rig"

[source]
recording_column = "run"
time_column = "t_ms"
time_unit = "ms"
sample_rate_hz = 8000.0

[channels.ia]
column = "I_A_mA"
unit = "mA"
[channels.ib]
column = "I_B_mA"
unit = "mA"
[channels.ic]
column = "I_C_mA"
unit = "mA"
[channels.motor_angle]
column = "theta_deg"
unit = "deg"
[channels.motor_speed]
column = "n_rpm"
unit = "rpm"
[channels.output_torque]
column = "T_out_kNm"
unit = "kN m"

[gear_train]
sun_teeth = 20
planet_teeth = 19
ring_teeth = 58
n_planets = 3
pole_pairs = 4

[label_columns]
crack_depth_m = "crack_m"
unit = "unit_no"

[conditions]
temperature_c = 20.0
"""

# The Parquet files: one per recording, time in ms with jitter only, the thesis gear train,
# a counts-like column with a scale, labels per recording in the spec.
PARQUET_SPEC = """\
[source]
time_column = "time"
time_unit = "ms"

[channels.ia]
column = "ia [mA]"
unit = "mA"
[channels.ib]
column = "ib_counts"
unit = "A"
scale = 0.001
[channels.motor_angle]
column = "angle"
unit = "deg"
[channels.motor_speed]
column = "speed"
unit = "rpm"
[channels.output_torque]
column = "torque"
unit = "N mm"

[gear_train]
sun_teeth = 18
planet_teeth = 18
ring_teeth = 54
n_planets = 3

[labels]
unit = 7

[conditions]
rig = "B2"

[recordings.bench-a.labels]
crack_depth_m = 0.0
[recordings.bench-b.labels]
crack_depth_m = 1.2e-3
"""


@pytest.fixture(scope="module")
def sims():
    from simulator.api import Scenario, simulate

    return [simulate(Scenario(duration_s=0.5, crack_depth_m=d, seed=s, sample_rate_hz=FS)) for d, s in RUNS]


def physical(sim) -> dict[str, np.ndarray]:
    """The simulated sensor values in the project's units, by channel name."""
    return {name: m.to_physical() for name, m in sim.measurements.items()}


def csv_table(sims) -> pd.DataFrame:
    parts = []
    for k, sim in enumerate(sims):
        x = physical(sim)
        parts.append(pd.DataFrame({
            "run": f"flight-{k}", "t_ms": sim.time_s * 1e3,
            "I_A_mA": x["ia"] * 1e3, "I_B_mA": x["ib"] * 1e3, "I_C_mA": x["ic"] * 1e3,
            "theta_deg": np.degrees(x["motor_angle"]), "n_rpm": x["motor_speed"] * 60 / (2 * np.pi),
            "T_out_kNm": x["output_torque"] / 1e3, "crack_m": RUNS[k][0], "unit_no": k % 2}))
    return pd.concat(parts, ignore_index=True)


def jittered_times_ms(sim, seed) -> np.ndarray:
    u = np.random.default_rng(seed).uniform(-0.1, 0.1, sim.n_samples)
    u[0] = 0.0
    return (sim.t0_s + (np.arange(sim.n_samples) + u) / FS) * 1e3


def parquet_table(sim, seed) -> pd.DataFrame:
    x = physical(sim)
    return pd.DataFrame({"time": jittered_times_ms(sim, seed), "ia [mA]": x["ia"] * 1e3, "ib_counts": x["ib"] * 1e3,
                         "angle": np.degrees(x["motor_angle"]), "speed": x["motor_speed"] * 60 / (2 * np.pi),
                         "torque": x["output_torque"] * 1e3, "note": "raw"})


@pytest.fixture(scope="module")
def sources(sims, tmp_path_factory):
    base = tmp_path_factory.mktemp("import_sources")
    csv_table(sims).to_csv(base / "runs.csv", index=False)
    (base / "ema.toml").write_text(CSV_SPEC)
    pq = base / "parquet"
    pq.mkdir()
    for name, k in (("bench-a", 0), ("bench-b", 1)):
        parquet_table(sims[k], seed=10 + k).to_parquet(pq / f"{name}.parquet")
    (base / "thesis.toml").write_text(PARQUET_SPEC)
    return base


@pytest.fixture(scope="module")
def ema_import(sources, tmp_path_factory):
    out = tmp_path_factory.mktemp("imported") / "ema"
    summary = import_recordings(sources / "runs.csv", out, sources / "ema.toml")
    return out, summary


@pytest.fixture(scope="module")
def thesis_import(sources, tmp_path_factory):
    out = tmp_path_factory.mktemp("imported") / "thesis"
    summary = import_recordings(sources / "parquet", out, load_import_spec(sources / "thesis.toml"))
    return out, summary


def close(a, b):
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.max(np.abs(b))))


# --------------------------------------------------------------------------------------
# What comes out
# --------------------------------------------------------------------------------------


def test_csv_table_with_recording_column(ema_import, sources, sims):
    out, summary = ema_import
    assert summary.n_recordings == 4 and summary.n_resampled == 0
    assert summary.max_time_jitter_fraction < JITTER_TOLERANCE
    assert verify_dataset(out)["ok"]
    ds = Dataset(out)
    assert sorted(e.recording_id for e in ds.entries) == [f"flight-{k}" for k in range(4)]
    for k, sim in enumerate(sims):
        rec = read_recording(out / f"flight-{k}.mcap")
        assert list(rec.channels) == list(CSV_COLUMNS)
        x = physical(sim)
        for name, ch in rec.channels.items():
            assert ch.role == "sensor" and not ch.is_counts and ch.data.dtype == np.float64
            assert ch.unit == sim.measurements[name].unit  # A, rad, rad/s, N m
            assert ch.sample_rate_hz == FS and ch.n_samples == sim.n_samples
            assert ch.t0_s == pytest.approx(sim.t0_s, abs=1e-9)
            close(ch.values(), x[name])  # mA, deg, rpm, kN m back to A, rad, rad/s, N m
        assert rec.gear_train == GearTrain.ema().to_metadata()
        assert rec.labels == {"crack_depth_m": RUNS[k][0], "unit": k % 2, "cracked": RUNS[k][0] > 0}
        assert rec.conditions == {"temperature_c": 20.0}
        prov = rec.provenance
        assert prov["source_file"] == "runs.csv" and prov["resampled"] is False
        assert prov["source_sha256"] == hashlib.sha256((sources / "runs.csv").read_bytes()).hexdigest()
        assert prov["spec_sha256"] == hashlib.sha256(CSV_SPEC.encode()).hexdigest()
        assert prov["importer"] == "phm.data.importer" and prov["package_version"]
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["name"] == "bench-ema" and meta["mode"] == "import" and meta["complete"] is True
    assert (out / "import-spec.toml").read_text() == CSV_SPEC


def test_parquet_per_recording_with_jitter_is_resampled(thesis_import, sources, sims):
    out, summary = thesis_import
    assert summary.n_recordings == 2 and summary.n_resampled == 2
    assert summary.gear_train == GearTrain.thesis().to_metadata()  # pole_pairs and members filled in
    assert verify_dataset(out)["ok"]
    jitters = []
    for name, k in (("bench-a", 0), ("bench-b", 1)):
        rec = read_recording(out / f"{name}.mcap")
        t = jittered_times_ms(sims[k], 10 + k) * 1e-3  # the times the file says, in s
        step = np.diff(t)
        jitters.append(np.max(np.abs(step - np.median(step))) / np.median(step))
        rate = rec.sample_rate_hz
        assert rate == pytest.approx(1 / np.median(step), rel=1e-11) and rate == pytest.approx(FS, rel=0.01)
        grid = t[0] + np.arange(rec.n_samples) / rate
        assert rec.n_samples == int(np.floor((t[-1] - t[0]) * rate)) + 1 and grid[-1] <= t[-1]
        assert rec.t0_s == pytest.approx(sims[k].t0_s, abs=1e-9)
        x = physical(sims[k])
        for ch in ("ia", "ib", "motor_speed", "output_torque"):
            close(rec.array(ch), np.interp(grid, t, x[ch]))
        # the wrapped resolver angle is unwrapped before the interpolation (and stays unwrapped)
        close(rec.array("motor_angle"), np.interp(grid, t, np.unwrap(x["motor_angle"])))
        assert rec.gear_train == GearTrain.thesis().to_metadata()
        assert rec.labels == {"unit": 7, "crack_depth_m": RUNS[k][0], "cracked": RUNS[k][0] > 0}
        assert rec.conditions == {"rig": "B2"}
        assert rec.provenance["resampled"] is True and rec.provenance["source_file"] == f"{name}.parquet"
    assert summary.max_time_jitter_fraction == pytest.approx(max(jitters), rel=1e-9)
    assert summary.max_time_jitter_fraction > JITTER_TOLERANCE
    assert "dataset.json" in {p.name for p in out.iterdir()} and not list(out.glob("*.tmp"))


# --------------------------------------------------------------------------------------
# Named errors; nothing written
# --------------------------------------------------------------------------------------


def spec_dict(**changes):
    """The CSV spec as a dict, with tables replaced (None removes a key)."""
    d = tomllib.loads(CSV_SPEC)
    for key, value in changes.items():
        table, _, leaf = key.rpartition(".")
        target = d
        for part in filter(None, table.split(".")):
            target = target[part]
        if value is None:
            target.pop(leaf)
        else:
            target[leaf] = value
    return import_spec_from_dict(d)


@pytest.mark.parametrize("changes, message", [
    ({"source.time_column": None, "source.time_unit": None, "source.sample_rate_hz": None},
     "neither 'source.sample_rate_hz' nor 'source.time_column' is given"),
    ({"channels.ia.unit": "furlongs"}, r"key 'channels.ia.unit': value 'furlongs' must be one of \['A', 'mA'\]"),
    ({"channels.motor_speed.unit": "mA"}, r"'channels.motor_speed.unit': value 'mA' must be one of \['rad/s', 'rpm'"),
    ({"channels.speed": {"column": "n_rpm", "unit": "rpm"}}, "unknown key 'channels.speed'"),
    ({"channels.ia.scale": 0.0}, "'channels.ia.scale': value 0.0 must not be 0"),
    ({"source.time_unit": None}, "'source.time_unit' is required with source.time_column"),
    ({"gear_train": {}}, "key 'gear_train': no gear train"),
    ({"gear_train.ring_teeth": 59}, "key 'gear_train'.*ring_teeth: value 59 must equal"),
    ({"gear_train.fixed_member": "sun"}, "key 'gear_train'.*fixed_member value 'sun' is not supported"),
    ({"labels": {"crack_depth_m": 0.001}}, "keys 'labels.crack_depth_m' and 'label_columns.crack_depth_m'"),
    ({"labels": {"cracked": "yes"}}, "'labels.cracked': value 'yes' must be true or false"),
    ({"colour": "red"}, "unknown key 'colour'"),
])
def test_invalid_specs_are_named(changes, message):
    with pytest.raises(ValueError, match=message):
        spec_dict(**changes)


@pytest.mark.parametrize("changes, message", [
    ({"source.sample_rate_hz": 4000.0},
     "source.sample_rate_hz = 4000 Hz but time column 't_ms' gives 8000 Hz .*contradictory"),
    ({"channels.ia.column": "I_phase_A"}, r"key 'channels.ia.column': value 'I_phase_A' is not a column of .*runs.csv "
                                          r"\(recording 'flight-0'\) \(columns: \['run', 't_ms'"),
    ({"label_columns.crack_depth_m": "depth"}, "key 'label_columns.crack_depth_m': value 'depth' is not a column"),
    ({"source.recording_column": "Run"}, "key 'source.recording_column': value 'Run' is not a column"),
    ({"label_columns.crack_depth_m": "n_rpm"},
     r"column 'n_rpm' \(spec label_columns.crack_depth_m\) has \d+ different values in the recording \(\[490.66"),
    ({"channels.ia.column": "run"}, "key 'channels.ia.column': column 'run' of .* is not numeric"),
    ({"recordings": {"flight-9": {"labels": {"health": "x"}}}}, "key 'recordings.flight-9': no such recording"),
    ({"labels": {"cracked": False}},
     "recording 'flight-1'.*labels crack_depth_m = 0.0012 and cracked = False contradict each other"),
])
def test_files_that_do_not_fit_the_spec_are_named_and_nothing_is_written(sources, tmp_path, changes, message):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=message):
        import_recordings(sources / "runs.csv", out, spec_dict(**changes))
    assert not out.exists()


def write_times(tmp_path, sim, t_s, name="r.csv"):
    x = physical(sim)
    pd.DataFrame({"t": t_s, "ia": x["ia"]}).to_csv(tmp_path / name, index=False)
    return import_spec_from_dict({"source": {"time_column": "t", "time_unit": "s"},
                                  "channels": {"ia": {"column": "ia", "unit": "A"}},
                                  "gear_train": GearTrain.ema().to_metadata()})


def test_time_column_errors(sims, tmp_path):
    t = sims[0].time_s.copy()
    t[100], t[101] = t[101], t[100]
    spec = write_times(tmp_path, sims[0], t)
    with pytest.raises(ValueError, match=r"time column 't' does not increase at sample 101: 3361.012.* s after "
                                         r"3361.012.* s \(times must be finite and increasing\)"):
        import_recordings(tmp_path / "r.csv", tmp_path / "out", spec)
    t = sims[0].time_s.copy()
    t[2000:] += 10 / FS
    write_times(tmp_path, sims[0], t)
    with pytest.raises(ValueError, match=r"has a gap of 0.001375 s \(11.0 sample periods\) after 3361.249875 s: at "
                                         r"most 3 periods"):
        import_recordings(tmp_path / "r.csv", tmp_path / "out", spec)
    write_times(tmp_path, sims[0], sims[0].time_s - 3361.0 - 1.0)
    with pytest.raises(ValueError, match=r"starts at -1.0 s: recording times must be >= 0"):
        import_recordings(tmp_path / "r.csv", tmp_path / "out", spec)
    assert not (tmp_path / "out").exists()


def test_source_and_output_errors(sources, ema_import, tmp_path):
    spec = sources / "ema.toml"
    with pytest.raises(ValueError, match="does not exist"):
        import_recordings(tmp_path / "nothing.csv", tmp_path / "out", spec)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="is not a .csv or .parquet file"):
        import_recordings(tmp_path / "notes.txt", tmp_path / "out", spec)
    with pytest.raises(ValueError, match="holds no .csv or .parquet file"):
        import_recordings(tmp_path, tmp_path / "out", spec)
    with pytest.raises(ValueError, match="already holds recordings"):
        import_recordings(sources / "runs.csv", ema_import[0], spec)
    (tmp_path / "dup").mkdir()
    for suffix in (".csv", ".parquet"):
        getattr(pd.read_csv(sources / "runs.csv").query("run == 'flight-0'"), f"to_{suffix[1:]}")(
            tmp_path / "dup" / f"a{suffix}", index=False)
    with pytest.raises(ValueError, match="recording id 'flight-0' appears twice"):
        import_recordings(tmp_path / "dup", tmp_path / "out", spec)
    (tmp_path / "bad.toml").write_text("[source\n")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_import_spec(tmp_path / "bad.toml")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def phm(argv) -> int:
    """The ``phm`` command in this process."""
    return main([str(a) for a in argv])


def test_import_command(sources, tmp_path, capsys):
    out = tmp_path / "ds"
    assert phm(["dataset", "import", str(sources / "parquet"), "-o", str(out), "--spec",
                str(sources / "thesis.toml"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert {"output", "n_recordings", "n_resampled", "max_time_jitter_fraction", "channels", "gear_train"} <= set(s)
    assert (s["output"], s["n_recordings"], s["n_resampled"]) == (str(out), 2, 2)
    assert s["gear_train"]["ring_teeth"] == 54
    assert s["channels"][0] == {"name": "ia", "column": "ia [mA]", "source_unit": "mA", "unit": "A", "factor": 1e-3}
    assert phm(["dataset", "verify", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    assert phm(["dataset", "info", str(out)]) == 0
    assert ("sensor channels (5): ia [A], ib [A], motor_angle [rad], motor_speed [rad/s], output_torque [N m]"
            in capsys.readouterr().out)
    assert phm(["dataset", "import", str(sources / "runs.csv"), "-o", str(tmp_path / "ema"), "--spec",
                str(sources / "ema.toml")]) == 0
    text = capsys.readouterr().out
    assert "Imported 4 recordings" in text and "20/19/58 teeth, 3 planets" in text
    assert "motor_speed [rad/s] <- column 'n_rpm' [rpm]" in text and "0 of 4 recordings resampled" in text
    assert phm(["dataset", "import", str(sources / "runs.csv"), "-o", str(tmp_path / "x"), "--spec",
                str(sources / "thesis.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("phm dataset import: error: spec ") and not (tmp_path / "x").exists()
    assert "thesis.toml: key 'source.time_column': value 'time' is not a column of" in err


# --------------------------------------------------------------------------------------
# The pipeline on imported data
# --------------------------------------------------------------------------------------


def phm_cli(*args):
    r = subprocess.run([sys.executable, "-m", "phm.cli", *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_features_train_evaluate_on_an_import(ema_import, tmp_path):
    out, _ = ema_import
    f = phm_cli("features", out, "-o", tmp_path / "T.parquet", "--json", "--no-progress")
    assert f["recordings"] == 4
    table = pd.read_parquet(tmp_path / "T.parquet")
    assert sorted(table.groupby("recording_id")["label_crack_depth_m"].first()) == [0.0, 0.0, 1.2e-3, 1.2e-3]
    assert {"unit_id", "cond_temperature_c"} <= set(table.columns)
    ratio = GearTrain.ema().frequencies(1.0).f_sp_hz  # the ema stage: what the preset fallback gives today too
    np.testing.assert_allclose(table["est_f_sp_hz"] / table["est_f_sun_hz"], ratio, rtol=1e-12)
    t = phm_cli("train", tmp_path / "T.parquet", "--task", "detection", "--output", tmp_path / "m.joblib", "--json")
    assert t["n_training_recordings"] == 4
    e = phm_cli("evaluate", tmp_path / "m.joblib", tmp_path / "T.parquet", "--json")
    assert e["n_recordings"] == 4 and "roc_auc" in e and "detection_rate" in e


def test_features_use_the_imported_gear_train(thesis_import):
    from phm.features.dataset import dataset_features

    table = dataset_features(thesis_import[0], progress=False, channels=("motor_speed_rad_s",), families=("spectral",))
    ratio = GearTrain.thesis().frequencies(1.0).f_sp_hz  # f_sp / f_sun = N (1 - 1/i) = 2.25 for 18/18/54
    np.testing.assert_allclose(table["est_f_sp_hz"] / table["est_f_sun_hz"], ratio, rtol=1e-12)


def test_the_user_guide_example_spec_is_valid():
    text = (ROOT / "docs" / "user-guide.md").read_text().split("## Your own recordings", 1)[1]
    toml = text.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = import_spec_from_dict(tomllib.loads(toml))
    assert [c.name for c in spec.channels] == ["ia", "ib", "ic", "motor_angle", "motor_speed", "output_torque"]
    assert spec.gear_train == GearTrain.thesis().to_metadata() and spec.time_unit == "ms"
    assert spec.channels[-1].factor == 0.01 and spec.recordings["run-07"]["conditions"] == {"note": "torque sensor re-seated"}
