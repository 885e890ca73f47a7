"""The first minutes of a new user: ``phm --help`` and ``phm --version`` answer at once
(the command line imports no command module for them), and the README's quickstart runs in a
fresh virtual environment with nothing compiled yet (docs/architecture.md, "Cold start")."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from phm.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]
#: Modules that take seconds to import; none of them is needed to list the commands.
HEAVY = ("numba", "sklearn", "pandas", "scipy", "simulator.api", "phm.cli.common")


def _modules_after(args: list[str]) -> set[str]:
    """The modules loaded by ``phm ARGS`` (which exits through argparse), from a real process."""
    code = ("import sys\nfrom phm.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print('\\n'.join(sys.modules), file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT, check=True)
    return set(proc.stderr.split())


@pytest.mark.parametrize("args", [["--help"], ["--version"], []])
def test_the_listing_imports_no_command_module(args):
    loaded = _modules_after(args)
    assert not [m for m in HEAVY if m in loaded]


def test_a_command_loads_its_own_module_only():
    loaded = _modules_after(["crack", "grow", "--help"])
    assert "phm.cli.simulate" in loaded and not {"phm.cli.diagnosis", "phm.cli.rul", "sklearn"} & loaded


@pytest.mark.parametrize("flag", ["--help", "--version"])
def test_help_and_version_take_well_under_a_second_of_cpu(flag):
    """Process CPU time (the machine is shared: wall time measures the neighbours)."""
    before = os.times()
    subprocess.run([sys.executable, "-m", "phm", flag], capture_output=True, cwd=ROOT, check=True)
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    assert cpu < 0.6, f"phm {flag}: {cpu:.2f} s of CPU"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_the_listed_help_is_the_commands_own(name):
    """The table's one-line help is what the command's module says (the two cannot drift)."""
    listing = " ".join(build_parser(name).format_help().split())
    assert f"{name} {COMMANDS[name].help}" in listing


def _not_source(folder: str, names: list[str]) -> set[str]:
    """What a fresh clone does not have: caches, outputs, git metadata, build files."""
    at_root = {"out", "data", ".git", "build"} if Path(folder) == ROOT else set()
    return {n for n in names if n in at_root or n in {"__pycache__", ".pytest_cache"} or n.endswith(".egg-info")}


def _fresh_venv(tmp: Path) -> Path:
    """A virtual environment with the dependencies of this interpreter and the project
    installed fresh into it from ``tmp/repo`` (a copy without caches)."""
    repo = tmp / "repo"
    shutil.copytree(ROOT, repo, ignore=_not_source)
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "-e", str(repo)], check=True, cwd=repo)
    return python


@pytest.mark.slow
def test_the_quickstart_from_a_fresh_install_with_nothing_compiled(tmp_path, record_property):
    python = _fresh_venv(tmp_path)
    repo = tmp_path / "repo"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")  # empty: every kernel compiles
    where = subprocess.run([str(python), "-c", "import phm; print(phm.__file__)"], capture_output=True, text=True,
                           env=env, cwd=tmp_path, check=True).stdout.strip()
    assert Path(where).is_relative_to(repo), where  # the fresh install, not the developer's
    t0 = time.perf_counter()
    proc = subprocess.run([str(python), "-m", "phm", "run", "pipelines/quickstart.toml"], cwd=repo, env=env,
                          capture_output=True, text=True, timeout=40 * 60)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = repo / "out" / "quickstart"
    evaluation = json.loads(next((out / "evaluation").rglob("evaluation.json")).read_text())
    fleet = json.loads(next((out / "rul").rglob("fleet.json")).read_text())
    for key in ("roc_auc", "false_alarm_rate", "detection_rate"):
        assert isinstance(evaluation[key], float) and 0.0 <= evaluation[key] <= 1.0, (key, evaluation[key])
    assert 0.0 <= fleet["summary"]["alpha_lambda_pass_fraction"] <= 1.0
    assert re.search(r"rul \(rul\): running", proc.stdout)
    record_property("cold_quickstart_wall_s", round(wall, 1))  # in the JUnit report; -s prints it too
    print(f"\ncold quickstart (fresh venv, empty numba cache): {wall:.0f} s wall")
