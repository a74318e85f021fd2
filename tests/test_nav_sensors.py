"""Navigation sensor suite (sitl.devices.nav_sensors): schedules, noise, determinism."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest

from sitl.devices.nav_sensors import NavSensorParams, NavSensorSuite, Reading, SensorKind

DT_US = 10_000
TRUTH = np.array([12.0, -7.5, 0.4, 0.55, 0.02, -0.03])


def _collect(suite: NavSensorSuite, duration_us: int, step_us: int = DT_US,
             truth: np.ndarray = TRUTH) -> dict[SensorKind, list[Reading]]:
    out: dict[SensorKind, list[Reading]] = defaultdict(list)
    for t_us in range(0, duration_us, step_us):
        for reading in suite.sample(t_us, truth):
            out[reading.kind].append(reading)
    return out


def test_default_parameters_are_the_documented_ones() -> None:
    p = NavSensorParams()
    assert (p.position_rate_hz, p.position_std_m) == (1.0, 0.3)
    assert (p.heading_rate_hz, p.heading_std_rad) == (10.0, math.radians(0.5))
    assert (p.surge_speed_rate_hz, p.surge_speed_std_m_s) == (5.0, 0.02)
    assert (p.yaw_rate_rate_hz, p.yaw_rate_std_rad_s) == (10.0, math.radians(0.2))
    assert p.noise_enabled


@pytest.mark.parametrize("phase_us", [0, 20_000])
def test_rates_are_exact(phase_us: int) -> None:
    suite = NavSensorSuite(NavSensorParams(), np.random.default_rng(0), phase_us=phase_us)
    duration_us = 10_000_000
    got = _collect(suite, duration_us + phase_us)
    expected_period_us = {SensorKind.POSITION: 1_000_000, SensorKind.HEADING: 100_000,
                          SensorKind.SURGE_SPEED: 200_000, SensorKind.YAW_RATE: 100_000}
    for kind, period_us in expected_period_us.items():
        stamps = [r.t_us for r in got[kind]]
        assert len(stamps) == duration_us // period_us, kind
        assert stamps[0] == phase_us
        assert set(np.diff(stamps).tolist()) == {period_us}, kind


def test_no_reading_before_phase_and_off_grid_phase_fires_at_next_step() -> None:
    suite = NavSensorSuite(NavSensorParams(), np.random.default_rng(0), phase_us=15_000)
    assert suite.sample(0, TRUTH) == []
    assert suite.sample(10_000, TRUTH) == []
    readings = suite.sample(20_000, TRUTH)
    assert sorted(r.kind for r in readings) == list(SensorKind)
    assert all(r.t_us == 20_000 for r in readings)
    # The schedule stays on phase + k * period: heading is next due at 115000.
    assert suite.sample(110_000, TRUTH) == []
    assert {r.kind for r in suite.sample(120_000, TRUTH)} == {SensorKind.HEADING,
                                                              SensorKind.YAW_RATE}


def test_noise_off_gives_truth() -> None:
    suite = NavSensorSuite(NavSensorParams(noise_enabled=False), np.random.default_rng(0))
    truth = TRUTH.copy()
    truth[2] = 3.5   # outside (-pi, pi]: the heading sensor reports it wrapped
    readings = {r.kind: r for r in suite.sample(0, truth)}
    assert readings[SensorKind.POSITION].values == (12.0, -7.5)
    assert readings[SensorKind.HEADING].values == pytest.approx((3.5 - 2 * math.pi,),
                                                               abs=1e-15)
    assert readings[SensorKind.SURGE_SPEED].values == (0.55,)
    assert readings[SensorKind.YAW_RATE].values == (-0.03,)
    assert all(isinstance(v, float) for r in readings.values() for v in r.values)


def test_noise_statistics_match_parameters() -> None:
    params = NavSensorParams()
    suite = NavSensorSuite(params, np.random.default_rng(123))
    # Sampling every 100 ms hits every sensor's schedule; 2000 s of readings.
    got = _collect(suite, 2_000_000_000, step_us=100_000)
    position = np.array([r.values for r in got[SensorKind.POSITION]])
    errors = {
        "north": (position[:, 0] - TRUTH[0], params.position_std_m),
        "east": (position[:, 1] - TRUTH[1], params.position_std_m),
        "heading": (np.array([r.values[0] for r in got[SensorKind.HEADING]]) - TRUTH[2],
                    params.heading_std_rad),
        "surge": (np.array([r.values[0] for r in got[SensorKind.SURGE_SPEED]]) - TRUTH[3],
                  params.surge_speed_std_m_s),
        "yaw_rate": (np.array([r.values[0] for r in got[SensorKind.YAW_RATE]]) - TRUTH[5],
                     params.yaw_rate_std_rad_s),
    }
    for name, (err, std) in errors.items():
        assert len(err) >= 2000, name
        assert err.std() == pytest.approx(std, rel=0.10), name
        assert abs(err.mean()) < 4.0 * std / math.sqrt(len(err)), name
    # North and east noise are independent draws.
    assert abs(np.corrcoef(errors["north"][0], errors["east"][0])[0, 1]) < 0.1


def test_same_seed_same_readings_different_seed_different() -> None:
    def run(seed: int) -> list[Reading]:
        suite = NavSensorSuite(NavSensorParams(), np.random.default_rng(seed))
        readings: list[Reading] = []
        for t_us in range(0, 5_000_000, DT_US):
            readings.extend(suite.sample(t_us, TRUTH))
        return readings

    a, b, c = run(42), run(42), run(43)
    assert a == b
    assert [r.t_us for r in a] == [r.t_us for r in c]
    assert [r.values for r in a] != [r.values for r in c]


def test_heading_stays_wrapped_with_noise_near_pi() -> None:
    truth = TRUTH.copy()
    truth[2] = math.pi - 1e-4
    suite = NavSensorSuite(NavSensorParams(), np.random.default_rng(5))
    headings = [r.values[0] for r in _collect(suite, 100_000_000, truth=truth)
                [SensorKind.HEADING]]
    assert all(-math.pi < h <= math.pi for h in headings)
    assert min(headings) < 0.0 < max(headings)   # some noise pushed it over pi


def test_zero_rate_disables_a_sensor_and_coarse_caller_drops_samples() -> None:
    params = NavSensorParams(position_rate_hz=0.0)
    suite = NavSensorSuite(params, np.random.default_rng(0))
    assert params.period_us(SensorKind.POSITION) is None
    got = _collect(suite, 2_000_000, step_us=250_000)
    assert SensorKind.POSITION not in got
    # Heading is due every 100 ms but the caller only comes every 250 ms: one each call.
    assert [r.t_us for r in got[SensorKind.HEADING]] == list(range(0, 2_000_000, 250_000))


def test_bad_inputs_raise_value_error() -> None:
    with pytest.raises(ValueError, match="heading_rate_hz"):
        NavSensorParams(heading_rate_hz=-1.0)
    with pytest.raises(ValueError, match="position_std_m"):
        NavSensorParams(position_std_m=math.nan)
    with pytest.raises(ValueError, match="phase_us"):
        NavSensorSuite(NavSensorParams(), np.random.default_rng(0), phase_us=-5)
    with pytest.raises(ValueError, match="Generator"):
        NavSensorSuite(NavSensorParams(), None)  # type: ignore[arg-type]
    suite = NavSensorSuite(NavSensorParams(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="6 values"):
        suite.sample(0, np.zeros(5))
    with pytest.raises(ValueError, match="non-finite"):
        suite.sample(0, np.array([math.nan, 0, 0, 0, 0, 0]))
