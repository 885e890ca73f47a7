"""Property test over the simulator commands' numeric options: whatever numbers a user types
(negative, zero, tiny, huge), a command either refuses them (exit 2, one line naming the
option) or exits 0 with a physical summary: nothing NaN or infinite, efficiencies in (0, 1]
on the direction of power flow, frequencies >= 0, torques and speeds consistent in sign with
the inputs. Run in process through ``phm.cli.main`` to keep it fast."""

import json
import math

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from phm.cli import main

#: Values a user may type that sit at or beyond the edges of any range.
EDGES = [0.0, -0.0, 5e-324, -5e-324, 1e-12, -1e-12, -1.0, 1e6, -1e6, 1e300, -1e300]

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def numbers(lo: float, hi: float, *extra: float):
    """Values inside [lo, hi] three times in four, else an edge (so that a fair share of the
    examples has every option inside its range and runs)."""
    inside = st.floats(lo, hi)
    return st.one_of(inside, inside, inside, st.sampled_from(EDGES + list(extra)))


def cli(capsys, argv: list[str]) -> tuple[int, dict | None, str]:
    """(exit code, the --json summary or None, stderr)."""
    try:
        rc = main([*argv, "--json"])
    except SystemExit as stop:  # argparse refuses the value before the command runs
        rc = stop.code
    out, err = capsys.readouterr()
    event(f"exit {rc}")  # --hypothesis-show-statistics: how many examples ran, how many were refused
    return rc, (json.loads(out) if rc == 0 else None), err


def options(argv: list[str]) -> set[str]:
    return {a.split("=")[0] for a in argv if a.startswith("--")}


def assert_named_error(rc: int, err: str, argv: list[str]) -> None:
    """Exit 2 and a last line that names one of the options given."""
    assert rc == 2, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("phm") and any(opt in line for opt in options(argv)), line


def finite_numbers(obj, path="summary"):
    """Every number in the summary, with its key path; asserts none is NaN or infinite."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from finite_numbers(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from finite_numbers(v, f"{path}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        assert math.isfinite(obj), f"{path} = {obj!r}"
        yield path, obj


def assert_physical(summary: dict) -> None:
    """No NaN or inf anywhere, every frequency >= 0, an efficiency in [0, 1]."""
    for path, value in finite_numbers(summary):
        if path.endswith("_hz"):
            assert value >= 0, f"{path} = {value!r}"
        if path.endswith("efficiency"):
            assert 0.0 <= value <= 1.0, f"{path} = {value!r}"


def sign(x: float) -> int:
    return (x > 0) - (x < 0)


def arg(name: str, value) -> str:
    """``--name=value``: the form that also carries a negative number in e-notation."""
    return f"--{name}={value!r}"


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli_properties")


#: (power flow) -> sign of speed x torque it needs
FLOW_SIGN = {"motor_to_load": 1, "load_to_motor": -1}


@SETTINGS
@given(speed=numbers(-10000.0, 10000.0, 25000.0, -25000.0, 1.0, -1.0),
       torque=numbers(-50.0, 50.0, 1e4, -1e4),
       crack=numbers(0.0, 1.4e-3, 2e-3),
       temperature=numbers(-70.0, 150.0, -90.0, 170.0),
       duration=numbers(0.02, 0.05, 1e4),
       rate=numbers(5000.0, 20000.0, 1.0, 1000.0, 1e9),
       preset=st.sampled_from(["thesis", "ema"]), losses=st.booleans())
def test_simulate_gearbox(capsys, out_dir, speed, torque, crack, temperature, duration, rate, preset, losses):
    argv = ["simulate", "gearbox", f"--preset={preset}", arg("sun-speed-rpm", speed),
            arg("input-torque-nm", torque), arg("crack-depth", crack), arg("temperature-c", temperature),
            arg("duration", duration), arg("sample-rate", rate), "--output", str(out_dir / "g.csv"), "--overwrite",
            *([] if losses else ["--no-losses"])]
    rc, s, err = cli(capsys, argv)
    if rc != 0:
        assert_named_error(rc, err, argv)
        return
    assert_physical(s)
    flow = s["power_flow"]
    if flow in FLOW_SIGN:
        assert sign(speed) * sign(torque) == FLOW_SIGN[flow], s
        assert sign(s["mean_output_torque_nm"]) == sign(torque), s  # the torque carried has the input's sign
        assert 0.0 < s["efficiency"] <= 1.0
    elif flow == "losses_only":
        assert losses and s["efficiency"] == 0.0 and sign(speed) * sign(torque) >= 0, s
    else:
        no_power = speed == 0.0 or (not losses and abs(speed * torque) < 1e-300)  # standstill, or lossless idling
        assert flow == "none" and s["efficiency"] is None and no_power, s


@SETTINGS
@given(crack=numbers(0.0, 1.4e-3, 2e-3), preset=st.sampled_from(["thesis", "ema"]))
def test_stiffness(capsys, crack, preset):
    argv = ["stiffness", f"--preset={preset}", arg("crack-depth", crack)]
    rc, s, err = cli(capsys, argv)
    if rc != 0:
        assert_named_error(rc, err, argv)
        return
    assert_physical(s)
    assert 0.0 <= crack <= s["critical_crack_depth_m"]
    assert 0.0 < s["cracked_pair_stiffness_ratio"] <= 1.0
    assert s["mesh_stiffness_mean_sun_planet_N_per_m"] > 0 and s["mesh_stiffness_mean_planet_ring_N_per_m"] > 0


@SETTINGS
@given(initial=numbers(1e-5, 2e-4, 1e-4, 3e-3), final=numbers(3e-4, 1.5e-3, 2e-3, 5e-3),
       stress=numbers(50.0, 1500.0, 2000.0), r_ratio=numbers(-1.0, 0.9, 0.99, 1.0, 1.2), law=st.sampled_from(["paris", "nasgro"]))
def test_crack_grow(capsys, initial, final, stress, r_ratio, law):
    argv = ["crack", "grow", f"--law={law}", arg("initial-depth", initial), arg("final-depth", final),
            arg("stress-range-mpa", stress), arg("r-ratio", r_ratio)]
    rc, s, err = cli(capsys, argv)
    if rc != 0:
        assert_named_error(rc, err, argv)
        return
    assert_physical(s)
    assert s["cycles"] is None or s["cycles"] > 0, s
    assert initial <= s["a_final_m"] <= final * (1 + 1e-9), s


@SETTINGS
@given(t_start=numbers(0.0, 7200.0, 3361.0, 1e5), duration=numbers(0.02, 0.05, 1e4),
       crack=numbers(0.0, 1.4e-3, 2e-3), temperature=numbers(-70.0, 150.0, -90.0, 170.0))
def test_simulate_ema(capsys, out_dir, t_start, duration, crack, temperature):
    argv = ["simulate", "ema", arg("t-start", t_start), arg("duration", duration), arg("crack-depth", crack),
            arg("temperature-c", temperature), "--output", str(out_dir / "e.csv"), "--overwrite"]
    rc, s, err = cli(capsys, argv)
    if rc != 0:
        assert_named_error(rc, err, argv)
        return
    assert_physical(s)
    assert s["mean_motor_speed_rpm"] >= 0  # a mean of |speed|
