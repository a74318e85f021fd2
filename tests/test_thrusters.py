"""Thruster bank (sitl.dynamics.thrusters): delay, dead zone, RPM lag, saturation, wrench."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.dynamics.thrusters import PORT, STARBOARD, ThrusterBank, ThrusterParams, body_wrench

DT_S = 0.01
DT_US = 10_000
PARAMS = ThrusterParams()
SETTLE_S = 3.0   # delay 0.345 s + > 15 lag time constants


def _run(bank: ThrusterBank, start_us: int, duration_s: float) -> np.ndarray:
    """Step the bank over [start_us, start_us + duration); thrust after the last step."""
    thrust = np.zeros((bank.n_vehicles, 2))
    for k in range(round(duration_s / DT_S)):
        thrust = bank.step(start_us + k * DT_US)
    return thrust


@pytest.mark.parametrize("percent", [10.0, 50.0, -37.5, 100.0])
def test_steady_rpm_is_gain_times_percent(percent: float) -> None:
    bank = ThrusterBank(1, PARAMS, DT_S)
    bank.set_command_percent(0, PORT, percent, 0)
    thrust = _run(bank, 0, SETTLE_S)
    expected_rpm = 45.0 * percent
    assert bank.rpm[0, PORT] == pytest.approx(expected_rpm, rel=1e-6)
    assert bank.rpm[0, STARBOARD] == 0.0
    expected_thrust = 1.77778e-6 * expected_rpm * abs(expected_rpm)
    assert thrust[0, PORT] == pytest.approx(min(expected_thrust, 36.0), rel=1e-6)
    assert math.copysign(1.0, thrust[0, PORT]) == math.copysign(1.0, percent)
    assert bank.commanded_percent[0, PORT] == percent


def test_dead_zone_gives_zero_rpm_below_threshold_only() -> None:
    bank = ThrusterBank(2, PARAMS, DT_S)
    bank.set_command_percent(0, PORT, 8.5, 0)
    bank.set_command_percent(0, STARBOARD, -8.5, 0)
    bank.set_command_percent(1, PORT, 8.6, 0)
    bank.set_command_percent(1, STARBOARD, -9.0, 0)
    thrust = _run(bank, 0, SETTLE_S)
    assert bank.rpm[0, PORT] == 0.0 and bank.rpm[0, STARBOARD] == 0.0
    assert thrust[0, PORT] == 0.0 and thrust[0, STARBOARD] == 0.0
    assert bank.rpm[1, PORT] == pytest.approx(45.0 * 8.6, rel=1e-6)
    assert bank.rpm[1, STARBOARD] == pytest.approx(-45.0 * 9.0, rel=1e-6)
    # The command itself is recorded even inside the dead zone.
    assert bank.commanded_percent[0, PORT] == 8.5


def test_saturation_clips_command_and_thrust() -> None:
    bank = ThrusterBank(1, PARAMS, DT_S)
    bank.set_command_percent(0, PORT, 150.0, 0)
    bank.set_command_percent(0, STARBOARD, -250.0, 0)
    thrust = _run(bank, 0, SETTLE_S)
    np.testing.assert_array_equal(bank.commanded_percent[0], [100.0, -100.0])
    assert bank.rpm[0, PORT] == pytest.approx(4500.0, rel=1e-6)
    assert thrust[0, PORT] == 36.0 and thrust[0, STARBOARD] == -36.0
    # A stronger motor map still cannot exceed the thrust limit.
    strong = ThrusterBank(1, ThrusterParams(rpm_per_percent=60.0), DT_S)
    strong.set_command_percent(0, PORT, 100.0, 0)
    thrust = _run(strong, 0, SETTLE_S)
    assert strong.rpm[0, PORT] == pytest.approx(6000.0, rel=1e-6)
    assert thrust[0, PORT] == 36.0


@pytest.mark.parametrize("issued_us, first_effective_step_us",
                         [(0, 350_000), (5_000, 350_000), (10_000, 360_000)])
def test_delay_rounded_up_to_the_step_grid(issued_us: int,
                                           first_effective_step_us: int) -> None:
    bank = ThrusterBank(1, PARAMS, DT_S)
    assert bank.delay_us == 345_000
    bank.set_command_percent(0, PORT, 50.0, issued_us)
    t_us = 0
    while t_us < first_effective_step_us:
        bank.step(t_us)
        assert bank.rpm[0, PORT] == 0.0, f"moved early at step {t_us}"
        assert bank.commanded_percent[0, PORT] == 0.0
        t_us += DT_US
    bank.step(t_us)
    assert bank.rpm[0, PORT] > 0.0
    assert bank.commanded_percent[0, PORT] == 50.0
    assert bank.pending_commands == 0


def test_lag_is_exact_first_order_with_63_percent_at_one_time_constant() -> None:
    bank = ThrusterBank(1, PARAMS, DT_S)
    bank.set_command_percent(0, PORT, 80.0, 0)
    effective_us = 350_000
    ref_rpm = 45.0 * 80.0
    pole = 7.2115
    times_s, fractions = [], []
    t_us = 0
    while t_us < effective_us + 1_000_000:
        bank.step(t_us)
        if t_us >= effective_us:
            # step(t) leaves the RPM at t + dt.
            elapsed_s = (t_us + DT_US - effective_us) * 1e-6
            fraction = bank.rpm[0, PORT] / ref_rpm
            assert fraction == pytest.approx(1.0 - math.exp(-pole * elapsed_s), rel=1e-12)
            times_s.append(elapsed_s)
            fractions.append(fraction)
        t_us += DT_US
    crossing_s = next(t for t, f in zip(times_s, fractions, strict=True) if f >= 1.0 - math.exp(-1.0))
    assert abs(crossing_s - 1.0 / pole) <= DT_S


def test_latest_command_wins_and_queue_keeps_order() -> None:
    bank = ThrusterBank(1, PARAMS, DT_S)
    bank.set_command_percent(0, PORT, 20.0, 0)
    bank.set_command_percent(0, PORT, 60.0, 0)       # same time: issued later, wins
    bank.set_command_percent(0, PORT, -40.0, 1_000_000)
    _run(bank, 0, 1.0)
    assert bank.commanded_percent[0, PORT] == 60.0
    _run(bank, 1_000_000, SETTLE_S)
    assert bank.commanded_percent[0, PORT] == -40.0
    assert bank.rpm[0, PORT] == pytest.approx(-1800.0, rel=1e-6)


def test_vehicles_are_independent() -> None:
    bank = ThrusterBank(3, PARAMS, DT_S)
    bank.set_command_percent(1, STARBOARD, 30.0, 0)
    thrust = _run(bank, 0, SETTLE_S)
    nonzero = np.argwhere(thrust != 0.0)
    np.testing.assert_array_equal(nonzero, [[1, STARBOARD]])


def test_body_wrench_signs() -> None:
    thrust = np.array([[10.0, 10.0], [10.0, -10.0], [10.0, 0.0]])
    wrench = body_wrench(thrust, PARAMS)
    np.testing.assert_allclose(wrench[0], [20.0, 0.0, 0.0], atol=0.0)
    np.testing.assert_allclose(wrench[1], [0.0, 0.0, 3.0])
    # Port alone pushing forward yaws to starboard (positive N, positive r).
    np.testing.assert_allclose(wrench[2], [10.0, 0.0, 1.5])
    np.testing.assert_allclose(thrust @ PARAMS.wrench_matrix, wrench, atol=1e-12)


def test_bad_inputs_raise_value_error() -> None:
    bank = ThrusterBank(2, PARAMS, DT_S)
    with pytest.raises(ValueError, match="vehicle"):
        bank.set_command_percent(2, PORT, 10.0, 0)
    with pytest.raises(ValueError, match="thruster"):
        bank.set_command_percent(0, 2, 10.0, 0)
    with pytest.raises(ValueError, match="finite"):
        bank.set_command_percent(0, PORT, math.nan, 0)
    with pytest.raises(ValueError, match="t_us"):
        bank.set_command_percent(0, PORT, 10.0, -1)
    bank.step(0)
    with pytest.raises(ValueError, match="increase"):
        bank.step(0)
    with pytest.raises(ValueError, match="dt_s"):
        ThrusterBank(1, PARAMS, 0.0)
    with pytest.raises(ValueError, match="microseconds"):
        ThrusterBank(1, PARAMS, 1e-7)
    with pytest.raises(ValueError, match="n_vehicles"):
        ThrusterBank(0, PARAMS, DT_S)
    with pytest.raises(ValueError, match="dead_zone"):
        ThrusterParams(dead_zone_percent=-1.0)
    with pytest.raises(ValueError, match="shape"):
        body_wrench(np.zeros((2, 3)), PARAMS)


def test_cut_stops_drive_at_once_and_discards_commands_in_flight():
    from sitl.dynamics.thrusters import ThrusterBank, ThrusterParams

    params = ThrusterParams()
    dt_s = 0.01
    bank = ThrusterBank(1, params, dt_s)
    bank.set_command_percent(0, 0, 50.0, 0)
    t_us = 0
    for _ in range(300):
        bank.step(t_us)
        t_us += 10_000
    assert bank.rpm[0, 0] > 0.9 * 45.0 * 50.0
    bank.set_command_percent(0, 0, 80.0, t_us)  # in flight when the cut comes
    bank.cut(0, 0, t_us)
    assert bank.commanded_percent[0, 0] == 0.0
    for _ in range(100):  # 1 s: about 7 lag time constants
        bank.step(t_us)
        t_us += 10_000
    assert abs(bank.rpm[0, 0]) < 0.01 * 45.0 * 50.0
    assert bank.commanded_percent[0, 0] == 0.0
