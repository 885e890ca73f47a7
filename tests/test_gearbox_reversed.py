"""Reversed operation of the gearbox bench: a reversed speed or torque is a real operating
point (retracting, an aiding load back-driving the motor). The efficiency is taken on the
direction of power flow and never exceeds 1; the losses are dissipative in both directions;
speed and torque reversed together are the mirror image of the forward run."""

import pytest

from simulator.gearbox import GearboxCase, GearboxModel
from simulator.params import preset

SPEED_RPM, TORQUE_NM = 3000.0, 5.0
DURATION_S, RATE_HZ = 0.04, 5000.0

#: (speed sign, torque sign) -> the end that drives
FLOWS = {(1, 1): "motor_to_load", (-1, -1): "motor_to_load", (-1, 1): "load_to_motor", (1, -1): "load_to_motor"}


@pytest.fixture(scope="module")
def runs():
    """{(losses, speed sign, torque sign): result} on the thesis bench."""
    out = {}
    for losses in (False, True):
        model = GearboxModel(preset("thesis"), include_losses=losses)
        for s, t in FLOWS:
            case = GearboxCase(sun_speed_rpm=s * SPEED_RPM, input_torque_nm=t * TORQUE_NM)
            out[losses, s, t] = model.simulate(case, DURATION_S, RATE_HZ)
    return out


@pytest.mark.parametrize("signs", list(FLOWS))
def test_lossless_efficiency_is_one_in_every_direction(runs, signs):
    r = runs[(False, *signs)]
    assert r.power_flow == FLOWS[signs]
    assert r.efficiency == pytest.approx(1.0, abs=1e-4)
    p_motor, p_load = r.port_powers_w
    assert p_motor + p_load == pytest.approx(0.0, abs=1e-4 * abs(p_motor))  # the raw balance, before the cap


@pytest.mark.parametrize("signs", list(FLOWS))
def test_losses_cost_power_in_every_direction(runs, signs):
    r = runs[(True, *signs)]
    p_motor, p_load = r.port_powers_w
    delivered, absorbed = (p_motor, -p_load) if FLOWS[signs] == "motor_to_load" else (p_load, -p_motor)
    assert r.power_flow == FLOWS[signs]
    assert 0.5 < r.efficiency < 0.95
    assert r.efficiency == pytest.approx(absorbed / delivered, rel=1e-12)
    assert r.f_mesh_hz == pytest.approx(675.0) and r.f_sp_hz == pytest.approx(112.5)  # magnitudes


@pytest.mark.parametrize("signs", [(1, 1), (-1, 1)])
def test_speed_and_torque_reversed_together_mirror_the_run(runs, signs):
    s, t = signs
    r, m = runs[True, s, t], runs[True, -s, -t]
    assert m.efficiency == pytest.approx(r.efficiency, abs=1e-3)
    assert m.signals["output_torque_nm"].mean() == pytest.approx(-r.signals["output_torque_nm"].mean(), rel=1e-3)


def test_back_driving_delivers_more_torque_at_the_load_than_the_motor_holds(runs):
    """The load drives: its torque covers the motor's and the losses (ratio 4 on the thesis set)."""
    forward, back = runs[True, 1, 1], runs[True, -1, 1]
    assert forward.signals["output_torque_nm"].mean() < 4 * TORQUE_NM < back.signals["output_torque_nm"].mean()


def test_standstill_and_torque_below_the_drag():
    model = GearboxModel(preset("thesis"))
    still = model.simulate(GearboxCase(sun_speed_rpm=0.0, input_torque_nm=TORQUE_NM), DURATION_S, RATE_HZ)
    idle = model.simulate(GearboxCase(sun_speed_rpm=SPEED_RPM, input_torque_nm=0.0), DURATION_S, RATE_HZ)
    assert (still.power_flow, still.efficiency) == ("none", None)
    assert (idle.power_flow, idle.efficiency) == ("losses_only", 0.0)
    assert model.frequencies_hz(-SPEED_RPM) == model.frequencies_hz(SPEED_RPM)
