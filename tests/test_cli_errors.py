"""The command line's one error boundary, as a user meets it (real ``python -m phm.cli``
subprocesses): bad inputs and bad targets exit 2 with one line naming the option or path and
the cause, failures of the environment exit 1, Ctrl-C exits 130; never a traceback, and
nothing partial or ``*.tmp`` left behind.

The refusals run through ``main(argv)`` (the same boundary, no start-up per case), a few of
them also as real subprocesses, concurrently. The read-only and
the full target are small tmpfs mounts (as root, permission bits do not stop writes: a
read-only mount does); without the right to mount those cases are skipped.
"""

import argparse
import errno
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from phm.cli import main
from phm.cli.common import run

ROOT = Path(__file__).resolve().parent.parent

GEARBOX = ["simulate", "gearbox", "--preset", "ema", "--sun-speed-rpm", "490", "--input-torque-nm", "2",
           "--duration", "0.05", "--sample-rate", "4000"]
EMA = ["simulate", "ema", "--duration", "0.05"]


def _phm(*args, cwd):
    return subprocess.run([sys.executable, "-m", "phm.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True)
    return path


def _file(path: Path, text: str = "keep me") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _beside(path: Path, suffix: str) -> Path:
    """``path`` (not created) with an existing file of the same stem and ``suffix`` beside it."""
    _file(path.with_suffix(suffix))
    return path


def _non_utf8_recipe(d: Path) -> Path:
    path = d / "bad.toml"
    path.write_bytes(b'name = "caf\xe9"\n')  # Latin-1, not UTF-8: 0xe9 at offset 11
    return path


#: name -> (set the case up in its folder and return the arguments, words the one error line holds)
REFUSALS = {
    # targets: a directory where a file is needed, the reverse, an existing output
    "gearbox output is a directory": (lambda d: [*GEARBOX, "--output", _mkdir(d / "g.csv")],
                                      ["--output", "is a directory"]),
    "gearbox output exists": (lambda d: [*GEARBOX, "--output", _file(d / "g.csv")], ["--output", "exists", "--overwrite"]),
    "gearbox plot exists": (lambda d: [*GEARBOX, "--output", d / "g.csv", "--plot", _file(d / "g.png")],
                            ["--plot", "exists", "--overwrite"]),
    "gearbox plot of an unknown type": (lambda d: [*GEARBOX, "--output", d / "g.csv", "--plot", d / "g.txt"],
                                        ["--plot", "must end in one of .png, .pdf, .svg"]),
    "ema output exists": (lambda d: [*EMA, "--output", _file(d / "e.csv")], ["--output", "exists", "--overwrite"]),
    "stiffness plot is a directory": (lambda d: ["stiffness", "--plot", _mkdir(d / "k.png")],
                                      ["--plot", "is a directory"]),
    "life output is a file": (lambda d: ["simulate", "life", "--output", _file(d / "life")],
                              ["--output", "is a file; a folder is needed"]),
    "life output is not empty": (lambda d: ["simulate", "life", "--output", _file(d / "life" / "notes.txt").parent],
                                 ["--output", "files in it", "--overwrite"]),
    "features output exists": (lambda d: ["features", d / "dataset", "-o", _file(d / "T.parquet")],
                               ["-o:", "exists", "--overwrite"]),
    "train output is a directory": (lambda d: ["train", d / "T.parquet", "--task", "detection",
                                               "--output", _mkdir(d / "m.joblib")], ["--output", "is a directory"]),
    "train sidecar exists": (lambda d: ["train", d / "T.parquet", "--task", "detection", "--output",
                                        _beside(d / "m.joblib", ".joblib.json")], ["--output", "m.joblib.json beside it"]),
    "evaluate report exists": (lambda d: ["evaluate", d / "m.joblib", d / "T.parquet", "--report", _file(d / "r.html")],
                               ["--report", "exists", "--overwrite"]),
    "evaluate report json exists": (lambda d: ["evaluate", d / "m.joblib", d / "T.parquet", "--report",
                                               _beside(d / "r.html", ".json")], ["--report", "r.json beside it"]),
    "export default folder not empty": (lambda d: ["dataset", "export", _file(d / "ds" / "csv" / "x.csv").parents[1],
                                                   "--csv"], ["--output", "csv", "files in it", "--overwrite"]),
    "rul output not empty": (lambda d: ["rul", "simulate", "--output", _file(d / "out" / "fleet.html").parent],
                             ["--output", "files in it", "--overwrite"]),
    # unclear messages of the trial, now naming the option or file, the value and the rule
    "recipe not UTF-8": (lambda d: ["dataset", "generate", _non_utf8_recipe(d), "-o", d / "ds"],
                         ["bad.toml", "not UTF-8", "byte 0xe9 at offset 11"]),
    "ema t-start after the mission": (lambda d: [*EMA, "--t-start", "1e7", "--output", d / "e.csv"],
                                      ["--t-start: value 10000000.0 s must lie in [0, 4199.95] s",
                                       "'ema_flight' lasts 4200 s"]),
    "ema temperature below absolute zero": (lambda d: [*EMA, "--temperature-c", "-300", "--output", d / "e.csv"],
                                            ["--temperature-c: value -300.0 C must lie in [-70, 150] C"]),
    "gearbox temperature below absolute zero": (lambda d: [*GEARBOX, "--temperature-c", "-300", "--output", d / "g.csv"],
                                                ["--temperature-c: value -300.0 C must lie in [-70, 150] C"]),
    "features window inf": (lambda d: ["features", d, "-o", d / "T.parquet", "--window", "inf"],
                            ["--window: value 'inf' is not a finite number"]),
    # sample rates that cannot hold the recording, runs that would not fit in memory
    "gearbox sample rate 1": (lambda d: [*GEARBOX[:-1], "1", "--output", d / "g.csv"],
                              ["--sample-rate: value 1.0 Hz must be >= 242.9", "twice the mesh frequency"]),
    "ema sample rate 1": (lambda d: [*EMA, "--sample-rate", "1", "--output", d / "e.csv"],
                          ["--sample-rate: value 1.0 Hz must lie in [2000, 200000] Hz"]),
    "ema sample rate off the grid": (lambda d: [*EMA, "--sample-rate", "3000", "--output", d / "e.csv"],
                                     ["--sample-rate: value 3000.0 Hz must be a multiple of 2000 Hz"]),
    "ema sample rate 1e12": (lambda d: [*EMA, "--sample-rate", "1e12", "--output", d / "e.csv"],
                             ["--sample-rate: value 1000000000000.0 Hz must lie in [2000, 200000] Hz"]),
    "ema duration 1e12": (lambda d: ["simulate", "ema", "--duration", "1e12", "--output", d / "e.csv"],
                          ["--duration: value 1000000000000.0 s must be <= 4200 s"]),
    "ema needs too much memory": (lambda d: ["simulate", "ema", "--t-start", "0", "--duration", "4000", "--sample-rate",
                                             "200000", "--output", d / "e.csv"],
                                  ["--duration: value 4000.0 s at 200000 Hz would need", "GiB of arrays",
                                   "the limit is 2 GiB: at most"]),
    "gearbox duration 1e12": (lambda d: [*GEARBOX[:-3], "1e12", "--sample-rate", "4000", "--output", d / "g.csv"],
                              ["--duration: value 1000000000000.0 s at 4000 Hz would need", "at most 466"]),
    "gearbox sample rate 1e12": (lambda d: [*GEARBOX[:-1], "1e12", "--output", d / "g.csv"],
                                 ["--duration: value 0.05 s at 1e+12 Hz would need", "GiB of arrays"]),
}


#: The cases that also run as a real subprocess, end to end (the others run through
#: ``main(argv)``, the same boundary without a start-up per case).
AS_SUBPROCESS = ("gearbox output is a directory", "recipe not UTF-8", "ema t-start after the mission",
                 "features window inf", "ema needs too much memory", "evaluate report json exists")


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


def _main(args) -> int:
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:  # argparse's usage errors
        return exc.code


def _assert_refused(name: str, code: int, stdout: str, stderr: str, folder: Path, before: dict) -> None:
    assert code == 2, stderr
    assert "Traceback" not in stderr
    error = stderr.strip().splitlines()[-1]
    for words in REFUSALS[name][1]:
        assert words in error, error
    assert stdout == ""
    assert _snapshot(folder) == before  # no output, no *.tmp, the existing files as they were


@pytest.mark.parametrize("name", list(REFUSALS))
def test_refused_with_one_line_exit_2_and_nothing_written(name, tmp_path, capsys):
    args = REFUSALS[name][0](tmp_path)
    before = _snapshot(tmp_path)
    code = _main(args)
    out = capsys.readouterr()
    _assert_refused(name, code, out.out, out.err, tmp_path, before)


@pytest.fixture(scope="module")
def subprocess_refusals(tmp_path_factory):
    """The AS_SUBPROCESS cases run once, concurrently: name -> (process, folder, files before)."""
    cases = {}
    for i, name in enumerate(AS_SUBPROCESS):
        d = tmp_path_factory.mktemp(f"case{i}")
        args = REFUSALS[name][0](d)
        cases[name] = (args, d, _snapshot(d))
    with ThreadPoolExecutor(max_workers=3) as pool:
        procs = dict(zip(cases, pool.map(lambda c: _phm(*c[0], cwd=c[1]), cases.values())))
    return {name: (procs[name], d, before) for name, (_, d, before) in cases.items()}


@pytest.mark.parametrize("name", AS_SUBPROCESS)
def test_refused_by_the_real_command(name, subprocess_refusals):
    proc, folder, before = subprocess_refusals[name]
    _assert_refused(name, proc.returncode, proc.stdout, proc.stderr, folder, before)


# --------------------------------------------------------------------------------------
# Targets that cannot take the output: a read-only and a full file system
# --------------------------------------------------------------------------------------


@pytest.fixture
def tmpfs(tmp_path):
    """mount(options) -> a fresh 64 kB tmpfs folder; unmounted at teardown."""
    mounted = []

    def mount(options: str) -> Path:
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size=64k,{options}", "tmpfs", str(d)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip()})")
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", str(d)], check=True)


def test_read_only_target_is_refused_before_the_run(tmpfs, tmp_path):
    ro = tmpfs("ro")
    proc = _phm(*GEARBOX, "--output", ro / "g.csv", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"--output: value '{ro / 'g.csv'}' cannot be written: the folder {ro} is read-only" in proc.stderr
    assert list(ro.iterdir()) == []


def test_full_disk_names_the_file_and_leaves_no_temporary(tmpfs, tmp_path):
    full = tmpfs("rw")
    with open(full / "filler", "wb", buffering=0) as f:  # fill the 64 kB
        with pytest.raises(OSError) as info:
            while True:
                f.write(b"\0" * 4096)
    assert info.value.errno == errno.ENOSPC
    proc = _phm(*GEARBOX, "--output", full / "g.csv", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"phm simulate gearbox: error: {full / 'g.csv'}: No space left on device"
    assert [p.name for p in full.iterdir()] == ["filler"]


def test_overwrite_replaces_an_existing_output(tmp_path):
    out = _file(tmp_path / "g.csv")
    proc = _phm(*GEARBOX, "--output", out, "--overwrite", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().startswith("time_s,") and len(out.read_text().splitlines()) == 201
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.csv"]


# --------------------------------------------------------------------------------------
# Ctrl-C, the environment's errors, memory
# --------------------------------------------------------------------------------------


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _default_sigint():
    """SIGINT as at a terminal (a background job may start with it ignored, and Python then
    installs no KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_prints_interrupted_and_exits_130(tmp_path):
    """One SIGINT once the run is under way (past the start-up's 3-4.5 s of CPU; the 8 s run
    takes about as long again). Inside the compiled kernel a Python callback can swallow the
    KeyboardInterrupt; the command raises it again until it stops. No traceback, no partial
    output."""
    out = tmp_path / "long.csv"
    cmd = [sys.executable, "-m", "phm.cli", *GEARBOX[:-3], "8", "--sample-rate", "4000", "--output", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            preexec_fn=_default_sigint)
    deadline = time.monotonic() + 120
    while proc.poll() is None and _cpu_seconds(proc.pid) < 6.5 and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert stderr.strip() == "phm simulate gearbox: interrupted"
    assert list(tmp_path.iterdir()) == []


def _namespace(func) -> argparse.Namespace:
    return argparse.Namespace(command="probe", func=func)


def test_an_environment_os_error_exits_1_with_its_cause(capsys):
    """An I/O error of the machine (EIO reading a process's unmapped memory), not the user's
    (the read of an open file names no path: the cause alone)."""
    def handler(args):
        with open("/proc/self/mem", "rb") as f:
            f.read(1)

    assert run(_namespace(handler)) == 1
    assert capsys.readouterr().err.strip() == "phm probe: failed: Input/output error"


def test_memory_error_exits_1_with_what_was_allocated(capsys):
    def handler(args):
        np.empty((2**30, 2**20))  # 8 PiB, beyond any address space

    assert run(_namespace(handler)) == 1
    err = capsys.readouterr().err
    assert err.startswith("phm probe: failed: out of memory (Unable to allocate 8.00 PiB for an array with shape")
    assert "a shorter duration, a lower sample rate or a smaller input" in err
