"""Generate a dataset from a recipe: local process pool (default) or a Dask cluster.

Each recording is built by ``build_recording(spec)`` (simulate, convert, encode to MCAP bytes)
on a worker; the calling process writes the bytes atomically (``NAME.mcap.tmp`` then
``os.replace``), so a worker never leaves a partial file and a cluster needs no shared
filesystem. A run's spec (``Recipe.plan``) depends only on the recipe seed and its index, and
encoding is deterministic, so any worker count, order or executor gives the same bytes.

Resume: a recording whose file exists, passes the structural and CRC checks, and whose stored
``provenance.run_spec`` equals the planned spec is skipped; everything else is (re)generated.
Leftover ``*.tmp`` files are removed first. A failed run (an exception, a non-finite value) is
reported with its parameters and does not stop the others; the manifest, written atomically
at the end, lists the complete recordings.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator

from tqdm import tqdm
import multiprocessing as mp
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed

from phm.data.format import (
    FORMAT_VERSION,
    DataFormatError,
    json_plain,
    atomic_write_bytes,
    encode_recording,
    from_simulated,
    read_info,
)
from phm.data.manifest import DATASET_NAME, MANIFEST_NAME, ManifestEntry, entry_from_info, read_manifest, write_manifest
from phm.data.recipe import Recipe, load_recipe
from phm.errors import ParameterError, fail
from simulator.api import Scenario, simulate
from simulator.ema import DEFAULT_FIDELITY, actuator_gearbox_model, ema_actuator
from simulator.life import LifeScenario, simulate_life
from simulator.version import package_version

__all__ = ["generate", "build_recording", "compute_life", "default_workers", "plan_recipe", "GenerationError"]

LIVES_DIR = ".lives"


class GenerationError(RuntimeError):
    """A failure that stops the whole generation (a life trajectory could not be computed)."""


def default_workers() -> int:
    """Processes of the local pool: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------------------
# Work functions (run on the workers; module level so they pickle)
# --------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _actuator_and_model(preset: str, fidelity: str | None = None):
    """The preset's actuator and its gearbox model (stiffness tables), built once per process
    instead of once per recording; the model is stateless between runs, so the results are
    bit-identical to ``simulate``'s own (tested)."""
    if preset != "ema":  # pragma: no cover - the recipe allows only "ema"
        raise ValueError(f"preset: value {preset!r} must be 'ema'")
    actuator = ema_actuator()
    return actuator, actuator_gearbox_model(actuator, fidelity or DEFAULT_FIDELITY)


def _simulate(scenario: dict):
    """The simulator call of one run (a seam for tests)."""
    actuator, model = _actuator_and_model(scenario["preset"], scenario.get("fidelity"))
    return simulate(Scenario(**scenario), actuator=actuator, model=model)


def build_recording(spec: dict) -> dict:
    """Simulate one run and encode it: ``{"index", "ok": True, "data": bytes, "seconds"}`` or
    ``{"index", "ok": False, "error", "traceback", "seconds"}``. Never raises."""
    t0 = time.perf_counter()
    try:
        sim = _simulate(spec["scenario"])
        rec = from_simulated(sim, recording_id=spec["recording_id"])
        fs = spec["scenario"]["sample_rate_hz"]
        for ch in rec.channels.values():
            if ch.sample_rate_hz != fs:
                raise ValueError(f"channel {ch.name!r} came out at {ch.sample_rate_hz:g} Hz, not the recipe's {fs:g} Hz")
            if ch.role == "truth" and not all(map(math.isfinite, (float(ch.data.min()), float(ch.data.max())))):
                raise FloatingPointError(f"non-finite values in truth channel {ch.name!r} (numerical blow-up)")
        n = {ch.n_samples for ch in rec.channels.values()}
        if len(n) != 1:
            raise ValueError(f"channels have different lengths {sorted(n)}")
        for k in spec.get("drop_labels", []):
            rec.labels.pop(k, None)
        rec.labels.update(spec["labels"])
        rec.conditions.update(spec["conditions"])
        rec.provenance.update({"recipe": spec["recipe"], "recipe_seed": spec["recipe_seed"],
                               "run_index": spec["index"], "run_spec": spec})
        rec = dataclasses.replace(rec)  # normalises the updated dicts again (JSON-plain)
        data = encode_recording(rec, **spec["encode"])
        return {"index": spec["index"], "ok": True, "data": data, "seconds": time.perf_counter() - t0}
    except Exception as exc:
        return {"index": spec["index"], "ok": False, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "seconds": time.perf_counter() - t0}


def compute_life(spec: dict) -> dict:
    """One unit's life trajectory (``simulator.life.simulate_life``) at its snapshot points."""
    kw = {"preset": spec["preset"], "mission": spec["mission"], "seed": spec["seed"],
          "snapshot_points": tuple(spec["snapshot_points"]), "max_flights": spec["max_flights"]}
    if spec.get("dynamic_load_factor") is not None:
        kw["dynamic_load_factor"] = spec["dynamic_load_factor"]
    sc = LifeScenario(**kw)
    res = simulate_life(sc)
    per_flight = sc.flight_hours_per_flight
    snaps = [{"point": float(s.point), "depth_m": float(s.depth_m), "flights": float(s.flight_hours / per_flight),
              "cycles": float(s.cycles)} for s in res.snapshots]
    return {"unit": spec["unit"], "failed": bool(res.failed), "failure_reason": res.failure_reason,
            "flights_to_failure": float(res.flights_to_failure) if res.failed else None,
            "cycles_to_failure": float(res.cycles_to_failure) if res.failed else None,
            "initial_depth_m": float(res.initial_depth_m), "critical_depth_m": float(res.critical_depth_m),
            "snapshots": snaps}


# --------------------------------------------------------------------------------------
# Executors: in this process, a local process pool, a Dask cluster
# --------------------------------------------------------------------------------------


class _Failure:
    def __init__(self, exc: BaseException):
        self.exc = exc


class _Serial:
    name = "serial"

    def map_unordered(self, fn: Callable, items: list) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            try:
                yield i, fn(item)
            except Exception as exc:
                yield i, _Failure(exc)

    def close(self):
        pass


class _Pool:
    def __init__(self, workers: int, warm: Callable[[], None] | None = None):
        # fork when this process has a single thread (safe): the workers inherit the imported
        # simulator and the warmed-up model instead of each importing and building them;
        # otherwise (threads of a Dask client, a progress monitor...) spawn fresh processes.
        method = "fork" if threading.active_count() == 1 and "fork" in mp.get_all_start_methods() else "spawn"
        if method == "fork" and warm is not None:
            warm()
        self.name = f"process pool ({workers} workers, {method})"
        self.ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method))
        if method == "fork":
            self.ex.submit(int).result()  # start the workers now, before any other thread exists

    def map_unordered(self, fn, items):
        futs = {self.ex.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for f in as_completed(futs):
                try:
                    yield futs[f], f.result()
                except Exception as exc:  # a worker died (BrokenProcessPool) or could not pickle
                    yield futs[f], _Failure(exc)
        except BaseException:
            for f in futs:
                f.cancel()
            raise

    def close(self):
        self.ex.shutdown(wait=True, cancel_futures=True)


class _Dask:
    def __init__(self, scheduler):
        try:
            from distributed import Client  # dask: only for a run on a scheduler, heavy to import
        except ImportError:  # pragma: no cover
            raise ParameterError("generate.scheduler", scheduler,
                                 "needs dask.distributed: pip install 'dask[distributed]'") from None
        self.own = not hasattr(scheduler, "submit")
        if self.own:
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ParameterError("generate.scheduler", scheduler, f"names no reachable Dask scheduler ({exc})") from None
        else:
            self.client = scheduler
        self.name = f"dask cluster {self.client.scheduler.address}"

    def map_unordered(self, fn, items):
        from distributed import as_completed  # dask: only for a run on a scheduler

        futs = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for f in as_completed(futs):
                i = index[f.key]
                try:
                    yield i, f.result()
                except Exception as exc:
                    yield i, _Failure(exc)
                finally:
                    f.release()
        except BaseException:
            self.client.cancel(futs)
            raise

    def close(self):
        if self.own:
            self.client.close()


def _warm_simulator() -> None:
    """Build the default model once in the parent, inherited by forked workers."""
    _actuator_and_model("ema")


def _executor(workers: int | None, scheduler, n_jobs: int, warm: Callable[[], None] | None = None):
    if scheduler is not None:
        if workers is not None:
            fail("generate.workers", workers, "and a scheduler exclude each other (a cluster sizes itself)")
        return _Dask(scheduler)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        fail("generate.workers", workers, "must be an integer >= 1")
    n = min(workers or default_workers(), max(1, n_jobs))
    return _Serial() if n == 1 else _Pool(n, warm)


# --------------------------------------------------------------------------------------
# Planning (with cached life trajectories) and generation
# --------------------------------------------------------------------------------------


def _bar(**kw):
    """A tqdm progress bar (ETA included) without tqdm's monitor thread, so that the process
    stays single-threaded and the next local pool can still fork."""
    class _Bar(tqdm):
        monitor_interval = 0

    return _Bar(**kw)


def _life_key(spec: dict) -> str:
    blob = json.dumps({"spec": spec, "package_version": package_version()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _lives(recipe: Recipe, out_dir: Path, make_executor, progress: bool) -> dict[int, dict]:
    specs = recipe.life_specs()
    if not specs:
        return {}
    cache = out_dir / LIVES_DIR
    cache.mkdir(parents=True, exist_ok=True)
    lives, todo = {}, []
    for s in specs:
        p = cache / f"unit-{s['unit']:04d}-{_life_key(s)}.json"
        try:
            life = json.loads(p.read_text())
            if life.get("unit") == s["unit"]:
                lives[s["unit"]] = life
                continue
        except (OSError, json.JSONDecodeError):
            pass
        todo.append((s, p))
    if todo:
        ex = make_executor(len(todo))
        try:
            bar = _bar(total=len(todo), desc=f"{recipe.name}: life trajectories", unit="unit", disable=not progress,
                       file=sys.stderr, dynamic_ncols=True)
            for i, res in ex.map_unordered(compute_life, [s for s, _ in todo]):
                s, p = todo[i]
                if isinstance(res, _Failure):
                    bar.close()
                    raise GenerationError(f"life trajectory of unit {s['unit']} failed ({type(res.exc).__name__}: "
                                          f"{res.exc}); parameters {s}")
                atomic_write_bytes(p, json.dumps(res).encode())
                lives[s["unit"]] = res
                bar.update(1)
            bar.close()
        finally:
            ex.close()
    return lives


def plan_recipe(recipe: Recipe | str | os.PathLike, out_dir=None, *, workers=None, scheduler=None,
                progress: bool = False) -> list[dict]:
    """The run specs of a recipe (life trajectories computed, or read from ``DIR/.lives``)."""
    recipe = recipe if isinstance(recipe, Recipe) else load_recipe(recipe)
    out_dir = Path(out_dir) if out_dir is not None else Path("data") / recipe.name
    lives = _lives(recipe, out_dir, lambda n: _executor(workers, scheduler, n), progress)
    return [json_plain(s) for s in recipe.plan(lives, package_version=package_version())]


def _existing_ok(path: Path, spec: dict, old: dict[str, ManifestEntry], root: Path) -> ManifestEntry | None:
    """The manifest entry of a complete, valid file made from ``spec``; None if it must be made."""
    if not path.is_file():
        return None
    try:
        info = read_info(path)  # magic, footer, summary CRC, data-section CRC (covers every chunk)
    except DataFormatError:
        return None
    if info.provenance.get("run_spec") != spec:
        return None
    entry = entry_from_info(info, root)
    prev = old.get(entry.path)
    if prev is not None and prev.sha256 != entry.sha256:
        return None
    return entry


def _old_manifest(out_dir: Path) -> dict[str, ManifestEntry]:
    try:
        return {e.path: e for e in read_manifest(out_dir)}
    except ValueError:
        return {}


def generate(recipe: Recipe | str | os.PathLike, out_dir=None, *, workers: int | None = None, scheduler=None,
             progress: bool = True, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Generate (or complete) the dataset of a recipe in ``out_dir`` (default ``data/<name>``).

    ``workers``: local processes (default: one per CPU; 1 runs in this process).
    ``scheduler``: a Dask scheduler address (or a ``distributed.Client``) instead.
    Returns the summary: ``recipe, output, manifest, recordings, generated, skipped, failed,
    failures [{index, path, params, error}], seconds, recorded_seconds, executor``."""
    t_start = time.perf_counter()
    recipe = recipe if isinstance(recipe, Recipe) else load_recipe(recipe)
    out_dir = Path(out_dir) if out_dir is not None else Path("data") / recipe.name
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"-o: {out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    say = log or (lambda msg: print(msg, file=sys.stderr))
    for tmp in sorted(out_dir.glob("*.tmp")):  # leftovers of an interrupted write
        tmp.unlink()

    specs = plan_recipe(recipe, out_dir, workers=workers, scheduler=scheduler, progress=progress)
    old = _old_manifest(out_dir)
    entries: dict[int, ManifestEntry] = {}
    todo = []
    for spec in specs:
        e = _existing_ok(out_dir / spec["file"], spec, old, out_dir)
        if e is None:
            todo.append(spec)
        else:
            entries[spec["index"]] = e
    skipped = len(entries)
    failures: list[dict[str, Any]] = []
    executor_name = "none (all complete)"
    if todo:
        for stale in (MANIFEST_NAME, DATASET_NAME):  # the folder is incomplete until the end
            (out_dir / stale).unlink(missing_ok=True)
        ex = _executor(workers, scheduler, len(todo), warm=_warm_simulator)
        executor_name = ex.name
        if skipped and progress:
            say(f"{recipe.name}: {skipped} of {len(specs)} recordings already complete, generating {len(todo)}")
        bar = _bar(total=len(todo), desc=f"{recipe.name}", unit="rec", disable=not progress, file=sys.stderr,
                   dynamic_ncols=True)
        try:
            for i, res in ex.map_unordered(build_recording, todo):
                spec = todo[i]
                if isinstance(res, _Failure):
                    res = {"ok": False, "error": f"{type(res.exc).__name__}: {res.exc}"}
                if res["ok"]:
                    path = out_dir / spec["file"]
                    atomic_write_bytes(path, res["data"])
                    entries[spec["index"]] = entry_from_info(read_info(path, data=res["data"]), out_dir)
                else:
                    failures.append({"index": spec["index"], "path": spec["file"], "params": spec["scenario"],
                                     "labels": spec["labels"], "error": res["error"]})
                    msg = (f"{recipe.name}: run {spec['index']} ({spec['file']}) failed: {res['error']}; "
                           f"parameters {json.dumps(spec['scenario'])}")
                    bar.write(msg, file=sys.stderr) if progress else say(msg)
                    bar.set_postfix(failed=len(failures))
                bar.update(1)
        finally:
            bar.close()
            ex.close()

    manifest = write_manifest(out_dir, entries.values())
    failures.sort(key=lambda f: f["index"])
    meta = {"format": "phm.data.dataset", "format_version": FORMAT_VERSION, "name": recipe.name,
            "description": recipe.description, "mode": recipe.mode, "recipe_file": Path(recipe.path).name,
            "recipe_sha256": recipe.sha256, "seed": recipe.seed, "planned": len(specs), "recordings": len(entries),
            "complete": not failures, "manifest": MANIFEST_NAME}
    atomic_write_bytes(out_dir / DATASET_NAME, (json.dumps(meta, indent=2) + "\n").encode())
    if recipe.source_text:
        atomic_write_bytes(out_dir / "recipe.toml", recipe.source_text.encode("utf-8"))
    return {
        "recipe": recipe.name,
        "output": str(out_dir),
        "manifest": str(manifest),
        "recordings": len(specs),
        "generated": len(todo) - len(failures),
        "skipped": skipped,
        "failed": len(failures),
        "failures": failures,
        "seconds": time.perf_counter() - t_start,
        "recorded_seconds": sum(e.duration_s for e in entries.values()),
        "executor": executor_name,
    }
