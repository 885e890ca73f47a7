"""Recipes and dataset generation: validation, determinism across a local pool and a real Dask
LocalCluster, resume after interruption, failed runs, and the ``phm dataset`` commands."""

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phm.data import Dataset, read_recording, verify_dataset
from phm.data import generate as G
from phm.cli.dataset import add_dataset_commands
from phm.data.recipe import derive_seed, load_recipe, recipe_from_dict

ROOT = Path(__file__).resolve().parent.parent

TINY = """\
name = "tiny"
description = "4 recordings of 0.1 s for the tests"
seed = 3
mode = "grid"

[recording]
duration_s = 0.1
preview_rate_hz = 500.0
block_samples = 256

[sensors]
units = 2

[[window]]
name = "approach"
mission = "ema_flight"
t_start_s = 3361.0

[[window]]
name = "bench"
mission = "bench_constant_speed"
t_start_s = 60.0
jitter_s = 1.0

[damage]
crack_depths_m = [0.0, 0.6e-3]

[[labels.severity]]
name = "healthy"
max_depth_m = 0.0

[[labels.severity]]
name = "cracked"
max_depth_m = 1.4e-3
"""


def mcap_bytes(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.glob("*.mcap"))}


@pytest.fixture(scope="module")
def tiny_recipe(tmp_path_factory):
    path = tmp_path_factory.mktemp("recipe") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def serial_run(tiny_recipe, tmp_path_factory):
    """The reference: the tiny recipe generated in this process (workers=1)."""
    out = tmp_path_factory.mktemp("serial") / "tiny"
    summary = G.generate(tiny_recipe, out, workers=1, progress=False)
    return out, summary


@pytest.fixture()
def copy_of(serial_run, tmp_path):
    def make():
        dst = tmp_path / "copy"
        shutil.copytree(serial_run[0], dst)
        return dst

    return make


# --------------------------------------------------------------------------------------
# Recipes
# --------------------------------------------------------------------------------------


def test_shipped_recipes_load():
    quick = load_recipe(ROOT / "datasets" / "quickstart.toml")
    # small: about a minute of generation on 2 cores (48 x 1.5 s)
    assert 24 <= quick.n_recordings <= 64 and quick.duration_s <= 2.0 and len(quick.plan()) == quick.n_recordings
    sev = load_recipe(ROOT / "datasets" / "severity.toml")
    assert sev.mode == "random" and sev.n_recordings >= 200
    depths = [s["scenario"]["crack_depth_m"] for s in sev.plan()]
    assert 0.0 in depths and max(depths) > 0.9e-3 and len({s["conditions"]["window"] for s in sev.plan()}) >= 6
    rtf = load_recipe(ROOT / "datasets" / "run-to-failure.toml")
    assert rtf.mode == "run_to_failure" and rtf.run_to_failure.units >= 4 and rtf.labels.rul


def _recipe_error(text: str, tmp_path) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as exc:
        load_recipe(path)
    msg = str(exc.value)
    assert str(path) in msg, msg
    return msg


@pytest.mark.parametrize("old,new,expected", [
    ('seed = 3', 'seed = 3\ncolour = "red"', "unknown key 'colour'"),
    ('block_samples = 256', 'block_samples = 256\nduration = 1', "unknown key 'recording.duration'"),
    ('jitter_s = 1.0', 'jitter_s = 1.0\nspeed = 3', "unknown key 'window[1].speed'"),
    ('seed = 3', 'seed = "3"', "key 'seed': value '3' must be an integer"),
    ('duration_s = 0.1', 'duration_s = "long"', "key 'recording.duration_s': value 'long' must be a number"),
    ('duration_s = 0.1', 'duration_s = -0.1', "key 'recording.duration_s': value -0.1 must be > 0.0"),
    ('crack_depths_m = [0.0, 0.6e-3]', 'crack_depths_m = [0.0, -1e-4]',
     "key 'damage.crack_depths_m[1]': value -0.0001 must be >= 0.0"),
    ('crack_depths_m = [0.0, 0.6e-3]', 'crack_depths_m = [0.0, 2e-3]', "below the critical (ligament) depth"),
    ('crack_depths_m = [0.0, 0.6e-3]', 'crack_depths_m = []', "key 'damage.crack_depths_m': the list is empty"),
    ('t_start_s = 60.0', 't_start_s = 1e6', "key 'window[1].t_start_s'"),
    ('mission = "ema_flight"', 'mission = "moon_landing"', "key 'window[0].mission': value 'moon_landing'"),
    ('mode = "grid"', 'mode = "grid"\nruns = 5', "key 'runs'"),
    ('mode = "grid"', 'mode = "sometimes"', "key 'mode': value 'sometimes' must be one of"),
    ('[sensors]\nunits = 2', '[sensors]\nunits = 2\nsample_rate_hz = 100.0', "key 'sensors.sample_rate_hz'"),
    ('max_depth_m = 1.4e-3', 'max_depth_m = 0.0', "key 'labels.severity[1].max_depth_m'"),
    ('mode = "grid"', 'mode = "grid"\n[labels]\nrul = true', "key 'labels.rul'"),
    ('seed = 3', 'seed = 3\nseed = 4', "not valid TOML"),
    ('block_samples = 256', 'block_samples = 256\nfidelity = "coarse"', "key 'recording.fidelity': value 'coarse'"),
    ('block_samples = 256', 'block_samples = 256\noversampling = 1', "key 'recording.oversampling': value 1"),
])
def test_recipe_errors_name_the_file_and_key(tmp_path, old, new, expected):
    assert old in TINY
    msg = _recipe_error(TINY.replace(old, new, 1), tmp_path)
    assert expected in msg, msg


def test_recipe_missing_sections_and_file(tmp_path):
    assert "[[window]] is required" in _recipe_error(TINY.split("[[window]]")[0], tmp_path)
    with pytest.raises(ValueError, match="recipe file not found"):
        load_recipe(tmp_path / "nope.toml")


def test_plan_is_a_function_of_seed_and_index(tiny_recipe):
    r = load_recipe(tiny_recipe)
    a, b = r.plan(), r.plan()
    assert a == b and len(a) == 4
    assert [s["scenario"]["seed"] for s in a] == [derive_seed(3, 0, i) for i in range(4)]
    assert len({s["scenario"]["seed"] for s in a}) == 4
    assert {s["scenario"]["unit_seed"] for s in a} == {derive_seed(3, 2, 0), derive_seed(3, 2, 1)}
    bench = [s for s in a if s["conditions"]["window"] == "bench"]
    assert all(60.0 <= s["scenario"]["t_start_s"] <= 61.0 for s in bench)
    assert [s["labels"]["severity"] for s in a] == ["healthy", "cracked"] * 2
    # random mode: the first runs do not change when more runs are asked for
    sev = load_recipe(ROOT / "datasets" / "severity.toml")
    data = __import__("tomllib").loads(sev.source_text)
    data["runs"] = 7
    few = recipe_from_dict(data, "few").plan()
    assert [s["scenario"] for s in few] == [s["scenario"] for s in sev.plan()[:7]]


def test_run_to_failure_plans(tmp_path):
    explicit = TINY.split("[damage]")[0].replace('mode = "grid"', 'mode = "run_to_failure"') + """
[run_to_failure]
source = "explicit"
[[run_to_failure.unit]]
depths_m = [0.0, 0.3e-3, 0.9e-3]
life_fractions = [0.0, 0.5, 0.9]
[[run_to_failure.unit]]
depths_m = [0.1e-3, 0.2e-3]
life_fractions = [0.1, 0.6]
[labels]
rul = false
"""
    r = recipe_from_dict(__import__("tomllib").loads(explicit), "rtf")
    plan = r.plan()
    assert len(plan) == r.n_recordings == (3 + 2) * 2
    assert [s["labels"]["life_fraction"] for s in plan[:6]] == [0.0, 0.0, 0.5, 0.5, 0.9, 0.9]
    assert {s["scenario"]["unit_seed"] for s in plan[:6]} == {derive_seed(3, 2, 0)}  # one actuator per unit
    assert [s["conditions"]["unit"] for s in plan] == [0] * 6 + [1] * 4
    # life trajectories from simulator.life (fixed dynamic factor keeps it quick)
    life = explicit.split("[run_to_failure]")[0] + """
[run_to_failure]
units = 2
life_fractions = [0.0, 0.5, 0.9]
dynamic_load_factor = 1.3
"""
    path = tmp_path / "life.toml"
    path.write_text(life)
    plan = G.plan_recipe(path, tmp_path / "out", workers=1)
    assert len(plan) == 2 * 3 * 2
    unit0 = [s for s in plan if s["labels"]["unit"] == 0 and s["conditions"]["window"] == "approach"]
    depths = [s["scenario"]["crack_depth_m"] for s in unit0]
    assert depths == sorted(depths) and depths[0] > 0
    rul = [s["labels"]["rul_flights"] for s in unit0]
    assert rul == sorted(rul, reverse=True) and rul[-1] > 0
    assert [s["labels"]["life_fraction"] for s in unit0] == [0.0, 0.5, 0.9]
    assert list((tmp_path / "out" / ".lives").glob("*.json"))  # cached for a resume
    assert G.plan_recipe(path, tmp_path / "out", workers=1) == plan


# --------------------------------------------------------------------------------------
# Generation: identical bytes on every executor, resume, failures
# --------------------------------------------------------------------------------------


def test_serial_generation_is_a_verified_dataset(serial_run):
    out, s = serial_run
    assert (s["recordings"], s["generated"], s["skipped"], s["failed"]) == (4, 4, 0, 0)
    assert verify_dataset(out)["ok"]
    ds = Dataset(out)
    assert len(ds) == 4 and len(ds.filter(health="cracked")) == 2
    rec = ds.read(1)
    assert rec.labels["crack_depth_m"] == 0.6e-3 and rec.labels["severity"] == "cracked"
    assert rec.conditions["window"] == "approach" and rec.conditions["unit"] == 1
    assert rec.provenance["run_spec"]["index"] == 1 and rec.n_samples == 800
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["complete"] and meta["planned"] == 4 and (out / "recipe.toml").read_text() == TINY


def test_pool_and_dask_cluster_write_identical_files(tiny_recipe, serial_run, tmp_path):
    from distributed import LocalCluster

    ref = mcap_bytes(serial_run[0])
    pool = G.generate(tiny_recipe, tmp_path / "pool", workers=2, progress=False)
    assert pool["generated"] == 4 and pool["executor"].startswith("process pool (2")
    assert mcap_bytes(tmp_path / "pool") == ref
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = G.generate(tiny_recipe, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert dask["generated"] == 4 and dask["executor"].startswith("dask cluster")
    assert mcap_bytes(tmp_path / "dask") == ref
    for d in ("pool", "dask"):
        assert (tmp_path / d / "manifest.jsonl").read_bytes() == (serial_run[0] / "manifest.jsonl").read_bytes()


def test_resume_completes_only_the_missing_recordings(tiny_recipe, serial_run, copy_of):
    ref = mcap_bytes(serial_run[0])
    d = copy_of()
    (d / "tiny-00001.mcap").unlink()
    (d / "tiny-00002.mcap").unlink()
    (d / "tiny-00003.mcap.tmp").write_bytes(b"half-written")  # a crashed writer's leftover
    (d / "manifest.jsonl").unlink()  # interrupted before the manifest
    s = G.generate(tiny_recipe, d, workers=1, progress=False)
    assert (s["generated"], s["skipped"], s["failed"]) == (2, 2, 0)
    assert mcap_bytes(d) == ref and not list(d.glob("*.tmp"))
    assert (d / "manifest.jsonl").read_bytes() == (serial_run[0] / "manifest.jsonl").read_bytes()
    # a corrupt file is regenerated, not trusted; a complete folder is left alone
    data = (d / "tiny-00000.mcap").read_bytes()
    (d / "tiny-00000.mcap").write_bytes(data[: len(data) // 3])
    s = G.generate(tiny_recipe, d, workers=1, progress=False)
    assert (s["generated"], s["skipped"]) == (1, 3) and mcap_bytes(d) == ref
    s = G.generate(tiny_recipe, d, workers=1, progress=False)
    assert (s["generated"], s["skipped"]) == (0, 4) and s["executor"] == "none (all complete)"


def test_failed_run_is_reported_and_does_not_stop_the_others(tiny_recipe, serial_run, tmp_path, monkeypatch):
    real = G._simulate

    def flaky(scenario):
        if scenario["crack_depth_m"] > 0 and scenario["mission"] == "bench_constant_speed":
            raise FloatingPointError("integrator blew up")
        sim = real(scenario)
        if scenario["crack_depth_m"] > 0:  # a silent NaN is a failure too
            sim.truth["truth_cracked_tooth_force_n"][5] = np.nan
        return sim

    monkeypatch.setattr(G, "_simulate", flaky)
    out = tmp_path / "flaky"
    s = G.generate(tiny_recipe, out, workers=1, progress=False)
    assert (s["generated"], s["failed"]) == (2, 2)
    errors = {f["path"]: f for f in s["failures"]}
    assert set(errors) == {"tiny-00001.mcap", "tiny-00003.mcap"}
    assert "integrator blew up" in errors["tiny-00003.mcap"]["error"]
    assert errors["tiny-00003.mcap"]["params"]["crack_depth_m"] == 0.6e-3
    assert "non-finite values in truth channel 'truth_cracked_tooth_force_n'" in errors["tiny-00001.mcap"]["error"]
    assert sorted(p.name for p in out.glob("*.mcap*")) == ["tiny-00000.mcap", "tiny-00002.mcap"]
    assert len(Dataset(out)) == 2 and verify_dataset(out)["ok"]
    assert json.loads((out / "dataset.json").read_text())["complete"] is False
    monkeypatch.setattr(G, "_simulate", real)
    s = G.generate(tiny_recipe, out, workers=1, progress=False)
    assert (s["generated"], s["skipped"], s["failed"]) == (2, 2, 0)
    assert mcap_bytes(out) == mcap_bytes(serial_run[0])


def test_other_sample_rate(tmp_path):
    text = TINY.replace("[sensors]\nunits = 2", "[sensors]\nsample_rate_hz = 4000.0").replace(
        "crack_depths_m = [0.0, 0.6e-3]", "crack_depths_m = [0.3e-3]")
    text = text.split("[[window]]\nname = \"bench\"")[0] + "[damage]\ncrack_depths_m = [0.3e-3]\n"
    path = tmp_path / "r4k.toml"
    path.write_text(text)
    s = G.generate(path, tmp_path / "out", workers=1, progress=False)
    assert s["generated"] == 1
    rec = read_recording(next((tmp_path / "out").glob("*.mcap")))
    assert {c.sample_rate_hz for c in rec.channels.values()} == {4000.0} and rec.n_samples == 400


# --------------------------------------------------------------------------------------
# Command line: mounted on a parser (as phm.cli does) and as a real subprocess
# --------------------------------------------------------------------------------------


def run_mounted(argv):
    parser = argparse.ArgumentParser(prog="phm")
    sub = parser.add_subparsers(dest="command", required=True)
    add_dataset_commands(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_commands_mounted_on_a_parser(tiny_recipe, copy_of, capsys, tmp_path):
    d = copy_of()
    assert run_mounted(["dataset", "generate", str(tiny_recipe), "-o", str(d), "--workers", "1", "--json",
                        "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert {"recordings", "generated", "skipped", "failed", "output", "seconds"} <= set(s)
    assert (s["recordings"], s["skipped"], s["output"]) == (4, 4, str(d))
    assert run_mounted(["dataset", "info", str(d), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["recordings"] == 4 and info["labels"]["severity"]["values"] == {"cracked": 2, "healthy": 2}
    assert run_mounted(["dataset", "info", str(d)]) == 0
    assert "4 recordings" in capsys.readouterr().out
    assert run_mounted(["dataset", "verify", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"directory": str(d), "ok": True, "checked": 4, "bad": [],
                                                   "warnings": []}
    assert run_mounted(["dataset", "export", str(d), "--csv", "-o", str(tmp_path / "csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["recordings"] == 4 and (tmp_path / "csv" / "tiny-00003.csv").is_file()
    (d / "manifest.jsonl").unlink()
    assert run_mounted(["dataset", "index", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["recordings"] == 4
    with pytest.raises(ValueError, match="no manifest.jsonl"):
        run_mounted(["dataset", "verify", str(tmp_path)])
    with pytest.raises(ValueError, match="recipe file not found"):
        run_mounted(["dataset", "generate", str(tmp_path / "none.toml")])


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "phm.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_cli_subprocess(tiny_recipe, copy_of, tmp_path):
    d = copy_of()
    (d / "tiny-00002.mcap").unlink()
    out = run_cli("dataset", "generate", str(tiny_recipe), "-o", str(d), "--workers", "1")
    assert out.returncode == 0, out.stderr
    assert "1 generated, 3 already complete, 0 failed" in out.stdout
    assert "1/1" in out.stderr and "rec" in out.stderr  # the progress bar (tqdm, on stderr)
    out = run_cli("dataset", "verify", str(d), "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["ok"] is True
    data = bytearray((d / "tiny-00001.mcap").read_bytes())
    data[len(data) // 2] ^= 0x10
    (d / "tiny-00001.mcap").write_bytes(bytes(data))
    out = run_cli("dataset", "verify", str(d), "--json")
    report = json.loads(out.stdout)
    assert out.returncode == 1 and [b["path"] for b in report["bad"]] == ["tiny-00001.mcap"]
    assert "checksum mismatch" in report["bad"][0]["reason"]
    out = run_cli("dataset", "verify", str(d))
    assert out.returncode == 1 and "BAD tiny-00001.mcap: checksum mismatch" in out.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("duration_s = 0.1", "duration_s = 0"))
    out = run_cli("dataset", "generate", str(bad))
    assert out.returncode == 2 and "key 'recording.duration_s': value 0 must be > 0.0" in out.stderr
    out = run_cli("dataset", "generate", str(tiny_recipe), "--workers", "2", "--scheduler", "tcp://x:1")
    assert out.returncode == 2 and "not allowed with argument" in out.stderr


def test_cached_gearbox_model_gives_the_simulators_own_results(tiny_recipe):
    from simulator.api import Scenario, simulate

    for spec in load_recipe(tiny_recipe).plan()[1:3]:  # two runs: the second reuses the cached model
        ours = G._simulate(spec["scenario"])
        ref = simulate(Scenario(**spec["scenario"]))
        assert all(np.array_equal(ours.measurements[k].counts, ref.measurements[k].counts) for k in ref.measurements)
        assert all(ours.truth[k].tobytes() == ref.truth[k].tobytes() for k in ref.truth)
        assert (ours.conditions, ours.labels, ours.provenance) == (ref.conditions, ref.labels, ref.provenance)


def test_killed_generation_resumes_to_the_same_bytes(tiny_recipe, serial_run, tmp_path):
    """A real interruption: the generating process is killed (SIGKILL, no clean-up at all) as
    soon as its first file is complete; the rerun completes only the missing recordings."""
    import time

    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "phm.cli", "dataset", "generate", str(tiny_recipe), "-o",
                             str(out), "--workers", "1", "--no-progress"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob("*.mcap")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        proc.kill()
        proc.wait()
    done = sorted(p.name for p in out.glob("*.mcap"))
    assert 1 <= len(done) < 4 and not (out / "manifest.jsonl").exists()
    s = G.generate(tiny_recipe, out, workers=1, progress=False)
    assert (s["skipped"], s["generated"], s["failed"]) == (len(done), 4 - len(done), 0)
    assert mcap_bytes(out) == mcap_bytes(serial_run[0]) and not list(out.glob("*.tmp"))
    assert verify_dataset(out)["ok"]


