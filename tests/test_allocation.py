"""Tests of thrust allocation and of the thrust <-> percent <-> DroneCAN raw conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.allocation import (
    RAW_COMMAND_FULL_SCALE,
    allocate,
    percent_to_raw,
    percent_to_thrust,
    raw_to_percent,
    thrust_to_percent,
    wrench_from_thrusts,
)
from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry

GEOMETRY = ThrusterGeometry()
CALIB = ThrusterCalibration()


def test_default_max_thrust_is_36_N_at_full_command() -> None:
    assert GEOMETRY.max_thrust_N == pytest.approx(36.0, rel=1e-4)
    assert CALIB.max_thrust_N == pytest.approx(GEOMETRY.max_thrust_N)


def test_round_trip_wrench_to_thrusts_to_wrench() -> None:
    rng = np.random.default_rng(7)
    for force_N, torque_N_m in rng.uniform([-30.0, -4.0], [30.0, 4.0], size=(200, 2)):
        port, stbd = allocate(force_N, torque_N_m, GEOMETRY)
        assert max(abs(port), abs(stbd)) <= GEOMETRY.max_thrust_N
        f, n = wrench_from_thrusts(port, stbd, GEOMETRY)
        assert f == pytest.approx(force_N, abs=1e-9)
        assert n == pytest.approx(torque_N_m, abs=1e-9)


def test_pure_force_splits_evenly_and_positive_torque_pushes_port_harder() -> None:
    assert allocate(10.0, 0.0, GEOMETRY) == pytest.approx((5.0, 5.0))
    port, stbd = allocate(0.0, 1.5, GEOMETRY)
    # Port thruster sits at y = -0.15 m: pushing it forward turns the bow to starboard (+yaw).
    assert port == pytest.approx(5.0) and stbd == pytest.approx(-5.0)


def test_down_scaling_keeps_force_torque_ratio() -> None:
    force_N, torque_N_m = 100.0, 6.0
    port, stbd = allocate(force_N, torque_N_m, GEOMETRY)
    assert max(abs(port), abs(stbd)) == pytest.approx(GEOMETRY.max_thrust_N)
    f, n = wrench_from_thrusts(port, stbd, GEOMETRY)
    assert f < force_N
    assert n / f == pytest.approx(torque_N_m / force_N)


def test_allocate_rejects_non_finite() -> None:
    with pytest.raises(ValueError):
        allocate(math.nan, 0.0, GEOMETRY)
    with pytest.raises(ValueError):
        ThrusterGeometry(port_y_m=0.1, starboard_y_m=0.1)


def test_thrust_to_percent_inverts_thrust_curve() -> None:
    assert thrust_to_percent(GEOMETRY.max_thrust_N, CALIB) == pytest.approx(100.0)
    # 9 N = 1.77778e-6 * 2250^2, and 2250 RPM is 50 %.
    assert thrust_to_percent(9.0, CALIB) == pytest.approx(50.0, rel=1e-4)
    assert thrust_to_percent(-9.0, CALIB) == pytest.approx(-50.0, rel=1e-4)
    assert thrust_to_percent(0.0, CALIB) == 0.0
    for thrust_N in (0.5, 3.0, 20.0, -7.0):
        assert percent_to_thrust(thrust_to_percent(thrust_N, CALIB), CALIB) == pytest.approx(thrust_N)


def test_dead_zone_compensation() -> None:
    small_N = 0.01
    assert thrust_to_percent(small_N, CALIB) == pytest.approx(CALIB.dead_zone_percent)
    assert thrust_to_percent(-small_N, CALIB) == pytest.approx(-CALIB.dead_zone_percent)
    # The ESC side: below the dead zone nothing turns.
    assert percent_to_thrust(0.9 * CALIB.dead_zone_percent, CALIB) == 0.0
    # Inside the zero band, no command at all (no chatter around zero).
    assert thrust_to_percent(0.5 * CALIB.zero_thrust_band_N, CALIB) == 0.0


def test_thrust_to_percent_clips_at_full_command() -> None:
    assert thrust_to_percent(100.0, CALIB) == CALIB.max_percent
    assert thrust_to_percent(-100.0, CALIB) == -CALIB.max_percent


def test_thrust_to_percent_is_monotonic() -> None:
    thrusts = np.linspace(-50.0, 50.0, 2001)
    percents = [thrust_to_percent(float(t), CALIB) for t in thrusts]
    assert np.all(np.diff(percents) >= 0.0)
    assert percents[0] == -100.0 and percents[-1] == 100.0


def test_percent_to_raw_and_back() -> None:
    assert percent_to_raw(100.0) == RAW_COMMAND_FULL_SCALE
    assert percent_to_raw(-100.0) == -RAW_COMMAND_FULL_SCALE
    assert percent_to_raw(0.0) == 0
    assert percent_to_raw(150.0) == RAW_COMMAND_FULL_SCALE
    assert percent_to_raw(-150.0) == -RAW_COMMAND_FULL_SCALE
    assert raw_to_percent(RAW_COMMAND_FULL_SCALE) == 100.0
    assert raw_to_percent(np.int16(-RAW_COMMAND_FULL_SCALE)) == -100.0
    assert raw_to_percent(10000) == 100.0
    for percent in np.linspace(-100.0, 100.0, 81):
        raw = percent_to_raw(float(percent))
        assert isinstance(raw, int)
        assert abs(raw_to_percent(raw) - percent) <= 0.5 * 100.0 / RAW_COMMAND_FULL_SCALE + 1e-12
    raws = [percent_to_raw(float(p)) for p in np.linspace(-120.0, 120.0, 481)]
    assert np.all(np.diff(raws) >= 0)


def test_conversions_reject_bad_input() -> None:
    with pytest.raises(ValueError):
        thrust_to_percent(math.inf, CALIB)
    with pytest.raises(ValueError):
        percent_to_raw(math.nan)
    with pytest.raises(ValueError):
        raw_to_percent(1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        ThrusterCalibration(dead_zone_percent=120.0)
