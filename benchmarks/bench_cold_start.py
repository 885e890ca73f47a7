"""Cold-start benchmark (issue 17): the first minutes of a new user.

1. ``phm --help`` and ``phm --version`` against a bare interpreter (``python -c pass``), each a
   fresh process, best of 5: wall and CPU seconds, and the ratio to the bare interpreter.
2. The quickstart (``phm run pipelines/quickstart.toml``) from a temporary copy of
   ``pipelines/`` and ``datasets/``, twice in fresh processes: cold (``NUMBA_CACHE_DIR`` an
   empty folder, so every kernel compiles) and warm (the same kernel cache, a new output
   folder, so every step reruns). Per step: the wall seconds the pipeline records in its
   ``step.json``; per run: wall and CPU seconds of the process, and cold / warm.

CPU seconds are the honest figure on a shared machine (wall time counts the neighbours'
work too). Targets (issue 17, 2 idle cores): quickstart cold <= 150 s, warm <= 45 s;
``phm --help`` and ``phm --version`` < 1 s.

Usage: python benchmarks/bench_cold_start.py [--skip-quickstart] [--keep DIR]
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], **kw) -> tuple[float, float]:
    """(wall, CPU) seconds of one child process run to completion."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, **kw)
    wall = time.perf_counter() - t0
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def best_of(cmd: list[str], repeats: int = 5) -> tuple[float, float]:
    runs = [timed(cmd, capture_output=True, cwd=ROOT) for _ in range(repeats)]
    return min(w for w, _ in runs), min(c for _, c in runs)


def start_up() -> None:
    base_wall, base_cpu = best_of([sys.executable, "-c", "pass"])
    print(f"{'python -c pass':24s} wall {base_wall:6.3f} s  cpu {base_cpu:6.3f} s  (baseline)")
    for flag in ("--help", "--version"):
        wall, cpu = best_of([sys.executable, "-m", "phm", flag])
        print(f"{'phm ' + flag:24s} wall {wall:6.3f} s  cpu {cpu:6.3f} s  "
              f"x{wall / base_wall:5.1f} the bare interpreter; target < 1 s: {'met' if wall < 1.0 else 'MISSED'}")


def quickstart(work: Path, env: dict, label: str) -> float:
    out = work / "out" / "quickstart"
    shutil.rmtree(out, ignore_errors=True)
    wall, cpu = timed([sys.executable, "-m", "phm", "run", "pipelines/quickstart.toml"], cwd=work, env=env,
                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    steps = {p.parent.name: json.loads(p.read_text()).get("seconds", float("nan")) for p in out.glob("*/step.json")}
    print(f"quickstart {label:5s} wall {wall:6.1f} s  cpu {cpu:6.1f} s  steps: "
          + ", ".join(f"{name} {s:.1f}" for name, s in sorted(steps.items(), key=lambda kv: -kv[1])))
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-quickstart", action="store_true", help="only the start-up of --help and --version")
    ap.add_argument("--keep", default=None, metavar="DIR", help="work in DIR (kept) instead of a temporary folder")
    args = ap.parse_args()
    start_up()
    if args.skip_quickstart:
        return
    work = Path(args.keep or tempfile.mkdtemp(prefix="bench-cold-"))
    for part in ("pipelines", "datasets"):
        shutil.copytree(ROOT / part, work / part, dirs_exist_ok=True)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(work / "numba-cache")}
    shutil.rmtree(work / "numba-cache", ignore_errors=True)
    cold = quickstart(work, env, "cold")
    warm = quickstart(work, env, "warm")
    print(f"cold / warm x{cold / warm:.1f}; targets: cold <= 150 s {'met' if cold <= 150 else 'MISSED'}, "
          f"warm <= 45 s {'met' if warm <= 45 else 'MISSED'} (wall, on this machine's current load)")
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
