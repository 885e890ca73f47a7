"""End-to-end pipelines: a TOML file names its steps and their settings; ``phm run`` executes
them in dependency order and caches each step's output under a key of its kind, its settings
and its inputs' keys, so a rerun with nothing changed does nothing and a changed setting reruns
only what depends on it.

Pipeline file::

    name = "quickstart"
    output = "out/quickstart"          # relative to the current directory

    [[step]]
    name = "dataset"                   # unique; other steps refer to it
    kind = "generate"                  # one of STEP_KINDS
    recipe = "datasets/quickstart.toml"

    [[step]]
    name = "features"
    kind = "features"
    input = "dataset"                  # the step whose output this one reads
    ...

Each step writes into ``OUTPUT/NAME/`` and finishes by writing ``step.json`` (its key, its
outputs, its wall time); a step whose ``step.json`` carries the current key is skipped.
"""

from __future__ import annotations

import hashlib
import json
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from phm.steps import STEP_KINDS, register_step

__all__ = ["Step", "Pipeline", "load_pipeline", "run_pipeline", "STEP_KINDS", "register_step"]

@dataclass
class Step:
    name: str
    kind: str
    settings: dict[str, Any]
    inputs: dict[str, str]
    """setting key -> name of the step it refers to"""
    files: dict[str, Path] = field(default_factory=dict)


@dataclass
class Pipeline:
    name: str
    path: Path
    output: Path
    steps: list[Step]
    """In execution order (inputs first)."""


def _fail(path: Path, where: str, message: str):
    raise ValueError(f"{path}: {where}: {message}")


def load_pipeline(path: str | Path) -> Pipeline:
    """Parse and validate a pipeline file: unknown keys or step kinds, missing files, references
    to unknown steps and cycles are errors that name the file, the key and the fix."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: pipeline file not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - {"name", "output", "step", "description"})
    if unknown:
        _fail(path, f"key(s) {unknown}", "unknown; allowed top-level keys: name, output, description, [[step]]")
    raw_steps = data.get("step")
    if not raw_steps:
        _fail(path, "[[step]]", "the pipeline has no steps; add [[step]] tables")
    steps: dict[str, Step] = {}
    for i, raw in enumerate(raw_steps):
        where = f"step {i + 1}"
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            _fail(path, f"{where}.name", "every step needs a name (string)")
        where = f"step '{name}'"
        if name in steps:
            _fail(path, f"{where}.name", "duplicate step name; names must be unique")
        kind = raw.get("kind")
        if kind not in STEP_KINDS:
            _fail(path, f"{where}.kind", f"value {kind!r} is not a step kind; use one of {sorted(STEP_KINDS)}")
        _, allowed, input_keys, file_keys = STEP_KINDS[kind]
        settings = {k: v for k, v in raw.items() if k not in ("name", "kind")}
        bad = sorted(set(settings) - allowed)
        if bad:
            _fail(path, f"{where}: key(s) {bad}", f"unknown for kind '{kind}'; allowed: {sorted(allowed)}")
        inputs = {k: settings[k] for k in input_keys if k in settings}
        files = {}
        for k in file_keys:
            if k in settings:
                f = (path.parent / settings[k]) if not Path(settings[k]).is_absolute() else Path(settings[k])
                if not f.exists():
                    f = Path(settings[k])
                if not f.exists():
                    _fail(path, f"{where}.{k}", f"file {settings[k]!r} not found (relative to {path.parent} or the "
                          "current directory)")
                files[k] = f
        steps[name] = Step(name, kind, settings, inputs, files)
    for s in steps.values():
        for k, ref in s.inputs.items():
            if ref not in steps:
                _fail(path, f"step '{s.name}'.{k}", f"refers to unknown step {ref!r}; steps are {sorted(steps)}")
    order: list[Step] = []
    state: dict[str, int] = {}

    def visit(s: Step, chain: list[str]):
        if state.get(s.name) == 2:
            return
        if state.get(s.name) == 1:
            _fail(path, f"step '{s.name}'", f"cycle in inputs: {' -> '.join(chain + [s.name])}; remove one reference")
        state[s.name] = 1
        for ref in s.inputs.values():
            visit(steps[ref], chain + [s.name])
        state[s.name] = 2
        order.append(s)

    for s in steps.values():
        visit(s, [])
    output = Path(data.get("output", f"out/{data.get('name', path.stem)}"))
    return Pipeline(data.get("name", path.stem), path, output, order)


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def step_key(step: Step, input_keys: dict[str, str]) -> str:
    """Hash of the step's kind, settings, the contents of its files and its inputs' keys."""
    blob = {"kind": step.kind, "settings": step.settings,
            "files": {k: _file_digest(p) for k, p in sorted(step.files.items())},
            "inputs": {k: input_keys[ref] for k, ref in sorted(step.inputs.items())}}
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_pipeline(pipeline: Pipeline, force: bool = False, echo: Callable[[str], None] = print) -> dict:
    """Run the steps in order, skipping those whose cached output carries the current key."""
    keys: dict[str, str] = {}
    results: dict[str, dict] = {}
    summary = {"pipeline": pipeline.name, "output": str(pipeline.output), "steps": []}
    for i, step in enumerate(pipeline.steps, 1):
        key = step_key(step, keys)
        keys[step.name] = key
        out_dir = pipeline.output / step.name
        marker = out_dir / "step.json"
        cached = None
        if marker.exists() and not force:
            try:
                cached = json.loads(marker.read_text())
            except json.JSONDecodeError:
                cached = None
        if cached and cached.get("key") == key:
            results[step.name] = cached["outputs"]
            echo(f"[{i}/{len(pipeline.steps)}] {step.name} ({step.kind}): up to date")
            summary["steps"].append({"name": step.name, "kind": step.kind, "status": "cached", "key": key,
                                     "outputs": cached["outputs"]})
            continue
        echo(f"[{i}/{len(pipeline.steps)}] {step.name} ({step.kind}): running")
        out_dir.mkdir(parents=True, exist_ok=True)
        fn = STEP_KINDS[step.kind][0]
        t0 = time.perf_counter()
        outputs = fn(step, {k: results[ref] for k, ref in step.inputs.items()}, out_dir)
        wall = time.perf_counter() - t0
        results[step.name] = outputs
        tmp = marker.with_name("step.json.tmp")
        tmp.write_text(json.dumps({"key": key, "kind": step.kind, "outputs": outputs, "seconds": wall}, indent=2,
                                  default=str))
        tmp.replace(marker)
        echo(f"    done in {wall:.1f} s")
        summary["steps"].append({"name": step.name, "kind": step.kind, "status": "ran", "key": key,
                                 "seconds": wall, "outputs": outputs})
    summary["reports"] = [o for s in summary["steps"] for k, o in s["outputs"].items() if k.endswith("report")]
    return summary
