"""simulate(scenario) -> Recording: sensors, truth, determinism (ARCHITECTURE.md contracts)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from simulator.api import Scenario, simulate


@pytest.fixture(scope="module")
def rec():
    return simulate(Scenario(t_start_s=3361.0, duration_s=0.5, crack_depth_m=5e-4, seed=7))


def test_recording_has_sensor_counts_truth_and_metadata(rec):
    assert rec.sample_rate_hz == 8000.0 and rec.n_samples == 4000
    ia = rec.measurements["ia"]
    assert ia.counts.dtype.kind == "i" and ia.unit == "A"
    # 12-bit over +-30 A: LSB 14.65 mA (EMA-PARAMETERS.md section 7)
    assert ia.scale == pytest.approx(60 / 4096, rel=1e-3)
    assert np.array_equal(ia.to_physical(), ia.counts * ia.scale + ia.offset)
    assert set(rec.truth) >= {"truth_crack_depth_m", "truth_cracked_tooth_force_n", "truth_cracked_tooth_in_contact"}
    assert all(x.dtype == np.float64 and x.size == rec.n_samples for x in rec.truth.values())
    assert rec.labels["crack_depth_m"] == 5e-4 and rec.labels["cracked"]
    assert 1.2e-3 < rec.labels["critical_depth_m"] < 1.6e-3
    assert rec.conditions["mission_phase"] == "approach, flaps 15"
    assert rec.conditions["mean_motor_speed_rpm"] == pytest.approx(490, rel=0.01)
    assert rec.conditions["f_sp_hz"] == pytest.approx(3 * 490 / 60 * (1 - 1 / 3.9), rel=0.01)
    assert {"package_version", "parameter_hash", "seed", "preset"} <= set(rec.provenance)


def test_measured_currents_follow_the_motor_torque(rec):
    """Park transform of the measured phase currents with the measured rotor angle gives i_q
    whose mean times K_t matches the output torque / (i eta) within the sensor errors."""
    ia, ib = rec.measurements["ia"].to_physical(), rec.measurements["ib"].to_physical()
    theta = np.unwrap(rec.measurements["motor_angle"].to_physical()) * 4  # electrical angle
    i_alpha = ia
    i_beta = (ia + 2 * ib) / np.sqrt(3)
    i_q = -np.sin(theta) * i_alpha + np.cos(theta) * i_beta
    from simulator.losses import stage_efficiency
    from simulator.params import preset

    t_motor = 0.368 * i_q.mean()
    t_out = rec.measurements["output_torque"].to_physical().mean()
    eta = stage_efficiency(preset("ema"), t_motor, rec.conditions["mean_motor_speed_rpm"], 20.0).efficiency
    # sensor accuracy: the torque sensor's 1 % FS linearity is 0.25 N m, ~10 % of this reading
    assert t_out / (3.9 * t_motor) == pytest.approx(eta, abs=0.1)


def test_same_seed_same_bits_other_seed_other_noise():
    a = simulate(Scenario(t_start_s=3361.0, duration_s=0.1, seed=1))
    b = simulate(Scenario(t_start_s=3361.0, duration_s=0.1, seed=1))
    c = simulate(Scenario(t_start_s=3361.0, duration_s=0.1, seed=2))
    for k in a.measurements:
        assert np.array_equal(a.measurements[k].counts, b.measurements[k].counts)
    assert not np.array_equal(a.measurements["ia"].counts, c.measurements["ia"].counts)
    same_unit = simulate(Scenario(t_start_s=3361.0, duration_s=0.1, seed=2, unit_seed=1))
    assert same_unit.provenance["unit_seed"] == 1


def test_bad_scenarios():
    with pytest.raises(ValueError, match="Scenario.crack_depth_m: value -0.001"):
        Scenario(crack_depth_m=-1e-3)
    with pytest.raises(ValueError, match="Scenario.preset: value 'thesis'"):
        Scenario(preset="thesis")


def test_cli_simulate_ema(tmp_path):
    import pandas as pd

    csv = tmp_path / "e.csv"
    out = subprocess.run([sys.executable, "-m", "phm.cli", "simulate", "ema", "--mission", "ema_flight",
                          "--t-start", "3361", "--crack-depth", "5e-4", "--duration", "0.2", "--output", str(csv),
                          "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert {"f_sp_hz", "mean_output_torque_nm", "sensor_channels", "truth_channels"} <= set(summary)
    df = pd.read_csv(csv)
    assert df.columns[0] == "time_s" and len(df) == 1600
    assert {"ia_a", "motor_speed_rad_s", "output_torque_nm"} <= set(df.columns)
    assert all(c.startswith("truth_") for c in summary["truth_channels"]) and "truth_crack_depth_m" in df
    bad = subprocess.run([sys.executable, "-m", "phm.cli", "simulate", "ema", "--mission", "moon", "--duration",
                          "0.1", "--output", str(tmp_path / "x.csv")], capture_output=True, text=True)
    assert bad.returncode == 2 and "--mission: value 'moon' must be one of" in bad.stderr


def test_package_exports_the_public_api():
    import simulator
    from simulator import PRESETS, LifeScenario, Recording, Scenario, __version__, preset, simulate, simulate_life
    from simulator import api, life, params
    from simulator.version import package_version

    assert (Scenario, simulate, Recording) == (api.Scenario, api.simulate, api.Recording)
    assert (LifeScenario, simulate_life) == (life.LifeScenario, life.simulate_life)
    assert (preset, PRESETS) == (params.preset, params.PRESETS)
    assert __version__ == package_version() == simulator.__version__
    assert set(simulator.__all__) <= set(dir(simulator))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        simulator.nothing  # noqa: B018


def test_version_module_imports_neither_numpy_nor_numba():
    """``phm --version`` reads simulator.version: it must not pull in the simulator."""
    code = "import sys, simulator.version; print(sorted(m for m in ('numpy', 'numba', 'scipy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
