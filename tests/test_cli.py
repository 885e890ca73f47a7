"""The ``phm`` command line, run as a user runs it (a real subprocess)."""

import json
import subprocess
import sys

import pytest

STIFFNESS_KEYS = {
    "contact_ratio_sun_planet",
    "contact_ratio_planet_ring",
    "mesh_stiffness_mean_sun_planet_N_per_m",
    "mesh_stiffness_mean_planet_ring_N_per_m",
    "critical_crack_depth_m",
}


def run_phm(*args):
    return subprocess.run([sys.executable, "-m", "phm.cli", *args], capture_output=True, text=True)


def test_stiffness_json_has_the_stable_keys():
    out = run_phm("stiffness", "--preset", "thesis", "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert STIFFNESS_KEYS <= set(summary)
    assert "cracked_pair_stiffness_ratio" not in summary
    assert round(summary["contact_ratio_sun_planet"], 3) == 1.530


def test_stiffness_with_crack_and_plot(tmp_path):
    png = tmp_path / "k.png"
    out = run_phm("stiffness", "--preset", "ema", "--crack-depth", "5e-4", "--plot", str(png), "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert STIFFNESS_KEYS | {"cracked_pair_stiffness_ratio"} <= set(summary)
    assert 0.0 < summary["cracked_pair_stiffness_ratio"] < 1.0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_stiffness_readable_output():
    out = run_phm("stiffness", "--preset", "ema", "--crack-depth", "3e-4")
    assert out.returncode == 0
    assert "contact ratio" in out.stdout and "critical crack depth" in out.stdout
    assert "x healthy" in out.stdout


@pytest.mark.parametrize(
    "args, words",
    [
        (("stiffness", "--preset", "ema", "--crack-depth", "0.1"), "--crack-depth: value 0.1 m must lie in"),
        (("stiffness", "--preset", "nope"), "preset: value 'nope'"),
        (("stiffness", "--crack-depth", "abc"), "--crack-depth: value 'abc' is not a number"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(args, words):
    out = run_phm(*args)
    assert out.returncode == 2
    assert words in out.stderr


def test_simulate_gearbox_writes_a_pandas_readable_csv_and_json(tmp_path):
    import pandas as pd

    csv = tmp_path / "g.csv"
    png = tmp_path / "g.png"
    out = run_phm("simulate", "gearbox", "--preset", "ema", "--sun-speed-rpm", "490", "--input-torque-nm",
                  "2.1", "--crack-depth", "4e-4", "--temperature-c", "0", "--duration", "0.25",
                  "--sample-rate", "4000", "--output", str(csv), "--plot", str(png), "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert {"mean_output_torque_nm", "efficiency", "f_mesh_hz", "f_sp_hz"} <= set(summary)
    assert summary["f_sp_hz"] == pytest.approx(3 * (490 / 60) * (1 - 1 / 3.9))
    assert summary["f_mesh_hz"] == pytest.approx(58 * 490 / 60 / 3.9)
    df = pd.read_csv(csv)
    assert df.columns[0] == "time_s" and len(df) == 1000
    assert {"sun_speed_rad_s", "carrier_speed_rad_s", "output_torque_nm"} <= set(df.columns)
    assert df["output_torque_nm"].mean() == pytest.approx(summary["mean_output_torque_nm"], rel=1e-9)
    assert 0.9 < summary["efficiency"] < 1.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "extra, words",
    [
        (("--duration", "-1"), "--duration: value '-1' must be > 0"),
        (("--crack-depth=-1e-3",), "--crack-depth: value '-1e-3' must be >= 0"),
        (("--crack-depth", "0.5"), "--crack-depth: value 0.5 m must lie in [0, "),
    ],
)
def test_simulate_gearbox_bad_input(tmp_path, extra, words):
    args = ["simulate", "gearbox", "--preset", "ema", "--sun-speed-rpm", "490", "--input-torque-nm", "2",
            "--duration", "0.1", "--sample-rate", "4000", "--output", str(tmp_path / "x.csv")]
    args += list(extra)
    out = run_phm(*args)
    assert out.returncode == 2, out.stderr
    assert words in out.stderr
    assert not (tmp_path / "x.csv").exists()
