"""The life of a generation's processes, with real subprocesses and real signals: pool workers
end with their parent (kill -9), SIGTERM / SIGINT stop cleanly (exit 143 / 130, no traceback,
no worker, no temporary left; a rerun completes the same bytes), a worker that dies is
reported as such and its recordings retried or left for the resume; and a folder belongs to
one recipe (another one is refused unless overwrite)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from phm.data import Dataset, verify_dataset
from phm.data import generate as G
from phm.data.format import read_info
from phm.data.recipe import load_recipe
from phm.features.dataset import CACHE_DIR

ROOT = Path(__file__).resolve().parent.parent

RECIPE = """\
name = "life"
description = "12 recordings of 0.5 s: long enough to interrupt a 2-worker pool mid-way"
seed = 5
mode = "grid"

[recording]
duration_s = 0.5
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

[damage]
crack_depths_m = [0.0, 0.15e-3, 0.3e-3, 0.45e-3, 0.6e-3, 0.75e-3]

[[labels.severity]]
name = "healthy"
max_depth_m = 0.0

[[labels.severity]]
name = "cracked"
max_depth_m = 1.4e-3
"""
N = 12


def mcap_bytes(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.glob("*.mcap"))}


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    path = tmp_path_factory.mktemp("recipe") / "life.toml"
    path.write_text(RECIPE)
    return path


@pytest.fixture(scope="module")
def reference(recipe, tmp_path_factory):
    """The uninterrupted dataset, generated in this process."""
    out = tmp_path_factory.mktemp("reference") / "life"
    assert G.generate(recipe, out, workers=1, progress=False)["generated"] == N
    return out


class Run:
    """``phm dataset generate RECIPE -o OUT --workers 2`` in its own session (the test's
    signals reach it alone), stdout and stderr to files (a dead parent's workers would hold
    pipes open)."""

    def __init__(self, recipe: Path, out: Path, *extra: str):
        self.out, self.log = out, out.parent / f"{out.name}.log"
        self.stdout = out.parent / f"{out.name}.json"
        with open(self.log, "w") as err, open(self.stdout, "w") as so:
            self.proc = subprocess.Popen([sys.executable, "-m", "phm.cli", "dataset", "generate", str(recipe), "-o",
                                          str(out), "--workers", "2", "--no-progress", *extra], cwd=ROOT,
                                         stdout=so, stderr=err, start_new_session=True)
        self.ps = psutil.Process(self.proc.pid)

    def workers(self) -> list[psutil.Process]:
        """The pool's worker processes (children of the run; not multiprocessing's resource tracker)."""
        try:
            return [c for c in self.ps.children() if "resource_tracker" not in " ".join(c.cmdline())]
        except psutil.NoSuchProcess:
            return []

    def files(self) -> list[str]:
        return sorted(p.name for p in self.out.glob("*.mcap"))

    def stderr(self) -> str:
        return self.log.read_text()

    def wait(self, timeout=60) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def wait_for(condition, timeout=60.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def alive(procs: list[psutil.Process]) -> list[int]:
    """The pids still running (a zombie waiting for a non-reaping init counts as gone)."""
    left = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                left.append(p.pid)
        except psutil.NoSuchProcess:
            pass
    return left


def busy_pool(run: Run) -> list[psutil.Process]:
    """Both workers, once the first recording is written (the others are being built)."""
    return wait_for(lambda: len(run.workers()) == 2 and run.files() and run.workers(), what="a busy pool")


# --------------------------------------------------------------------------------------
# Workers end with their parent
# --------------------------------------------------------------------------------------


def test_killed_parent_leaves_no_worker(recipe, tmp_path):
    run = Run(recipe, tmp_path / "out")
    try:
        workers = busy_pool(run)
        run.proc.send_signal(signal.SIGKILL)
        run.wait()
        assert wait_for(lambda: not alive(workers), timeout=10, what=f"workers {alive(workers)} to end")
    finally:
        run.stop()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_cleanly_and_the_rerun_completes_the_same_bytes(recipe, reference, tmp_path, sig):
    run = Run(recipe, tmp_path / "out")
    try:
        workers = busy_pool(run)
        run.proc.send_signal(sig)
        assert run.wait() == 128 + sig  # 143 for SIGTERM, 130 for SIGINT
    finally:
        run.stop()
    err = run.stderr()
    assert "Traceback" not in err, err
    assert f"interrupted by {sig.name}" in err and "rerun the same command to resume" in err, err
    assert wait_for(lambda: not alive(workers), timeout=10, what="the workers to end")
    out = run.out
    done = run.files()
    assert 1 <= len(done) < N, done
    assert f"{len(done)} of {N} recordings complete" in err, err
    assert not list(out.glob("*.tmp"))
    # what is complete is listed, and the folder says it is incomplete
    assert sorted(e.path for e in Dataset(out).entries) == done and verify_dataset(out)["ok"]
    meta = json.loads((out / "dataset.json").read_text())
    assert (meta["complete"], meta["recordings"], meta["planned"]) == (False, len(done), N)
    s = G.generate(recipe, out, workers=1, progress=False)
    assert (s["skipped"], s["generated"], s["failed"]) == (len(done), N - len(done), 0)
    assert mcap_bytes(out) == mcap_bytes(reference)
    assert (out / "manifest.jsonl").read_bytes() == (reference / "manifest.jsonl").read_bytes()


def test_signal_handlers_are_restored_after_a_generation(recipe, reference, tmp_path):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    shutil.copytree(reference, tmp_path / "copy")
    assert G.generate(recipe, tmp_path / "copy", workers=1, progress=False)["skipped"] == N
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


# --------------------------------------------------------------------------------------
# A worker that dies
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("deaths", [1, 2])
def test_a_dead_worker_is_reported_as_such_and_its_recordings_retried(recipe, reference, tmp_path, deaths):
    """One death: the unfinished recordings are retried in a fresh pool and the dataset is
    complete. Two (the retry's pool loses a worker too): they are left for the resume, listed
    as not generated because a worker died, exit 1; the rerun completes the same bytes."""
    run = Run(recipe, tmp_path / "out", "--json")
    try:
        first = [w.pid for w in busy_pool(run)]
        os.kill(first[0], signal.SIGKILL)
        if deaths == 2:
            retry = wait_for(lambda: len(new := [w.pid for w in run.workers() if w.pid not in first]) == 2 and new,
                             what="the retry's pool")
            os.kill(retry[0], signal.SIGKILL)
        code = run.wait()
    finally:
        run.stop()
    err = run.stderr()
    summary = json.loads(run.stdout.read_text())
    assert "worker process died (signal 9, SIGKILL); retrying the" in err, err
    assert summary["failed"] == 0 and summary["failures"] == [] and 1 <= summary["retried"] < N
    assert "parameters" not in err and "Traceback" not in err, err
    if deaths == 1:
        assert code == 0 and summary["not_generated"] == [] and summary["generated"] == N
        assert mcap_bytes(run.out) == mcap_bytes(reference)
        return
    lost = summary["not_generated"]  # the files written before the first death are kept
    assert code == 1 and len(lost) == summary["retried"]
    assert {f["reason"] for f in lost} == {"worker died (signal 9, SIGKILL)"}
    assert summary["generated"] + len(lost) == N and sorted(run.files()) == sorted(
        e.path for e in Dataset(run.out).entries)
    assert not {f["path"] for f in lost} & set(run.files())
    assert json.loads((run.out / "dataset.json").read_text())["complete"] is False
    s = G.generate(recipe, run.out, workers=1, progress=False)
    assert (s["generated"], s["failed"], s["not_generated"]) == (len(lost), 0, [])
    assert mcap_bytes(run.out) == mcap_bytes(reference)


# --------------------------------------------------------------------------------------
# A folder belongs to one recipe
# --------------------------------------------------------------------------------------


def test_another_recipe_is_refused_unless_overwrite(recipe, reference, tmp_path):
    out = tmp_path / "life"
    shutil.copytree(reference, out)
    old = mcap_bytes(out)
    (out / CACHE_DIR).mkdir()
    (out / CACHE_DIR / "features-0123-4567.parquet").write_bytes(b"a cached table")
    (out / "notes.txt").write_text("mine")
    (out / "manifest.jsonl").unlink()  # as an interrupted run leaves it: the files say what made them
    changed = tmp_path / "changed.toml"
    changed.write_text(RECIPE.replace("[0.0, 0.15e-3, 0.3e-3, 0.45e-3, 0.6e-3, 0.75e-3]", "[0.0]"))
    renamed = tmp_path / "renamed.toml"
    renamed.write_text(RECIPE.replace('name = "life"', 'name = "other"'))
    old_sha, new_sha = load_recipe(recipe).sha256[:12], load_recipe(changed).sha256[:12]

    with pytest.raises(G.ForeignDataset) as exc:
        G.generate(changed, out, workers=1, progress=False)
    assert str(exc.value) == (f"generate.out_dir: value {str(out)!r} holds the dataset of recipe 'life' (sha256 "
                              f"{old_sha}), not the dataset of recipe 'life' (sha256 {new_sha}); use another "
                              "folder, or overwrite=True to replace it")
    with pytest.raises(G.ForeignDataset, match="not the dataset of recipe 'other'"):
        G.generate(renamed, out, workers=1, progress=False)
    cli = subprocess.run([sys.executable, "-m", "phm.cli", "dataset", "generate", str(changed), "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr
    assert f"--output: value {str(out)!r} holds the dataset of recipe 'life'" in cli.stderr
    assert "or --overwrite to replace it" in cli.stderr
    assert mcap_bytes(out) == old  # nothing touched

    s = G.generate(changed, out, workers=1, overwrite=True, progress=False)
    assert s["replaced"] == {"dataset": f"the dataset of recipe 'life' (sha256 {old_sha})", "recordings_removed": N}
    assert (s["generated"], s["skipped"], s["failed"]) == (2, 0, 0)
    plan = {spec["file"]: spec for spec in G.plan_recipe(changed, out)}
    assert sorted(plan) == ["life-00000.mcap", "life-00001.mcap"]  # the new dataset alone:
    assert sorted(mcap_bytes(out)) == sorted(e.path for e in Dataset(out).entries) == sorted(plan)
    assert all(read_info(out / f).provenance["run_spec"] == spec for f, spec in plan.items())
    assert json.loads((out / "dataset.json").read_text())["recipe_sha256"][:12] == new_sha
    assert (out / "recipe.toml").read_text() == changed.read_text()
    assert not (out / CACHE_DIR).exists() and (out / "notes.txt").read_text() == "mine"
    # the same recipe again: resumed as always, nothing replaced
    s = G.generate(changed, out, workers=1, progress=False)
    assert (s["skipped"], s["generated"], s["replaced"]) == (2, 0, None)


def test_the_feature_cache_folder_is_the_features_own():
    assert G.FEATURE_CACHE_DIR == CACHE_DIR
