"""Tests of the navigation filter against synthetic truth with seeded sensor noise."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.nav.filter import NavEstimate, NavFilter, NavFilterParams

PARAMS = NavFilterParams()
POSITION_PERIOD_S = 1.0
HEADING_PERIOD_S = 0.1
SURGE_PERIOD_S = 0.2
YAW_RATE_PERIOD_S = 0.1
SURGE_M_S = 0.5
CURRENT_M_S = 0.1
HEADING_RAD = math.radians(30.0)


class Truth:
    """Constant surge through the water, constant yaw rate, uniform current."""

    def __init__(self, psi0_rad: float, r_rad_s: float, current_ne_m_s: tuple[float, float]) -> None:
        self.psi0, self.r, self.current = psi0_rad, r_rad_s, current_ne_m_s

    def psi(self, t: float) -> float:
        return self.psi0 + self.r * t

    def position(self, t: float) -> tuple[float, float]:
        cn, ce = self.current
        if self.r == 0.0:
            return (SURGE_M_S * math.cos(self.psi0) * t + cn * t, SURGE_M_S * math.sin(self.psi0) * t + ce * t)
        k = SURGE_M_S / self.r
        return (
            k * (math.sin(self.psi(t)) - math.sin(self.psi0)) + cn * t,
            -k * (math.cos(self.psi(t)) - math.cos(self.psi0)) + ce * t,
        )


def _events(duration_s: float) -> list[tuple[float, str]]:
    # Small offsets so that the streams interleave as independent sensors would.
    ev = [(k * POSITION_PERIOD_S + 0.03, "pos") for k in range(round(duration_s / POSITION_PERIOD_S))]
    ev += [(k * HEADING_PERIOD_S + 0.01, "hdg") for k in range(round(duration_s / HEADING_PERIOD_S))]
    ev += [(k * YAW_RATE_PERIOD_S + 0.02, "rate") for k in range(round(duration_s / YAW_RATE_PERIOD_S))]
    ev += [(k * SURGE_PERIOD_S + 0.005, "surge") for k in range(round(duration_s / SURGE_PERIOD_S))]
    return sorted(ev)


def _run(truth: Truth, duration_s: float, seed: int, score_after_s: float):
    rng = np.random.default_rng(seed)
    nav = NavFilter(PARAMS)
    errors, fix_errors = [], []
    for t, kind in _events(duration_s):
        if kind == "pos":
            n, e = truth.position(t)
            zn = n + rng.normal(0.0, PARAMS.position_noise_std_m)
            ze = e + rng.normal(0.0, PARAMS.position_noise_std_m)
            nav.update_position(t, zn, ze)
            if t > score_after_s:
                fix_errors.append(math.hypot(zn - n, ze - e))
        elif kind == "hdg":
            psi = truth.psi(t) + rng.normal(0.0, PARAMS.heading_noise_std_rad)
            nav.update_heading(t, math.atan2(math.sin(psi), math.cos(psi)))
        elif kind == "rate":
            nav.update_yaw_rate(t, truth.r + rng.normal(0.0, PARAMS.yaw_rate_noise_std_rad_s))
        else:
            nav.update_surge_speed(t, SURGE_M_S + rng.normal(0.0, PARAMS.surge_speed_noise_std_m_s))
        if kind == "hdg" and t > score_after_s:
            est = nav.estimate(t)
            n, e = truth.position(t)
            errors.append(math.hypot(est.north_m - n, est.east_m - e))
    rms = math.sqrt(float(np.mean(np.square(errors))))
    fix_rms = math.sqrt(float(np.mean(np.square(fix_errors))))
    return nav, rms, fix_rms


def _angle_diff(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


CROSS_CURRENT = (-CURRENT_M_S * math.sin(HEADING_RAD), CURRENT_M_S * math.cos(HEADING_RAD))


def test_straight_line_in_cross_current_position_and_current_converge() -> None:
    duration_s = 60.0
    nav, rms, fix_rms = _run(Truth(HEADING_RAD, 0.0, CROSS_CURRENT), duration_s, seed=1, score_after_s=30.0)
    assert rms < 0.6 * fix_rms
    assert rms < PARAMS.position_noise_std_m
    est = nav.estimate(duration_s)
    assert math.hypot(est.current_north_m_s - CROSS_CURRENT[0], est.current_east_m_s - CROSS_CURRENT[1]) < 0.02


def test_course_reflects_crab_angle() -> None:
    duration_s = 60.0
    nav, _, _ = _run(Truth(HEADING_RAD, 0.0, CROSS_CURRENT), duration_s, seed=2, score_after_s=30.0)
    est = nav.estimate(duration_s)
    crab_rad = math.atan2(CURRENT_M_S, SURGE_M_S)  # current from port: track 11.3 deg to starboard of heading
    assert _angle_diff(est.course_rad, HEADING_RAD + crab_rad) < math.radians(3.0)
    assert _angle_diff(est.course_rad, est.psi_rad) > math.radians(8.0)
    assert est.ground_speed_m_s == pytest.approx(math.hypot(SURGE_M_S, CURRENT_M_S), abs=0.02)
    assert _angle_diff(est.psi_rad, HEADING_RAD) < math.radians(0.5)


def test_steady_turn_tracks_heading_and_yaw_rate() -> None:
    r_rad_s = 0.05
    duration_s = 60.0
    truth = Truth(HEADING_RAD, r_rad_s, (0.0, 0.0))
    nav, rms, fix_rms = _run(truth, duration_s, seed=3, score_after_s=20.0)
    est = nav.estimate(duration_s)
    assert est.r_rad_s == pytest.approx(r_rad_s, abs=0.003)
    assert _angle_diff(est.psi_rad, truth.psi(duration_s)) < math.radians(1.0)
    assert rms < 0.6 * fix_rms


def test_valid_needs_position_and_heading() -> None:
    nav = NavFilter(PARAMS)
    assert not nav.estimate(0.0).valid
    nav.update_heading(0.1, 0.0)
    assert not nav.estimate(0.1).valid
    nav.update_position(0.2, 1.0, 2.0)
    est = nav.estimate(0.2)
    assert est.valid
    assert (est.north_m, est.east_m) == (1.0, 2.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_readings_are_rejected_and_counted(bad: float) -> None:
    nav = NavFilter(PARAMS)
    nav.update_position(0.0, 0.0, 0.0)
    nav.update_heading(0.0, 0.5)
    nav.update_surge_speed(0.0, 0.5)
    before = nav.estimate(1.0)
    assert nav.update_position(0.5, bad, 0.0) is False
    assert nav.update_heading(0.5, bad) is False
    assert nav.update_surge_speed(0.5, bad) is False
    assert nav.update_yaw_rate(0.5, bad) is False
    assert nav.update_heading(bad, 0.5) is False
    assert nav.rejected == 5
    assert nav.estimate(1.0) == before


def test_out_of_order_readings_are_rejected() -> None:
    nav = NavFilter(PARAMS)
    assert nav.update_heading(1.0, 0.2)
    assert nav.update_heading(0.5, 1.0) is False
    assert nav.update_position(0.9, 5.0, 5.0) is False
    assert nav.rejected == 2
    assert nav.estimate(1.0).psi_rad == pytest.approx(0.2)
    assert nav.update_heading(1.0, 0.2)  # same timestamp is fine


def test_estimate_does_not_mutate_and_dead_reckons() -> None:
    def fresh() -> NavFilter:
        nav = NavFilter(PARAMS)
        nav.update_position(0.0, 0.0, 0.0)
        nav.update_heading(0.0, 0.0)
        nav.update_surge_speed(0.0, 0.5)
        return nav

    probed, untouched = fresh(), fresh()
    ahead = probed.estimate(4.0)
    assert ahead.north_m == pytest.approx(2.0) and ahead.east_m == pytest.approx(0.0)
    assert probed.estimate(4.0) == ahead
    probed.update_heading(2.0, 0.1)
    untouched.update_heading(2.0, 0.1)
    assert probed.estimate(3.0) == untouched.estimate(3.0)


def test_heading_wraps_around_pi() -> None:
    nav = NavFilter(PARAMS)
    for k in range(50):
        nav.update_heading(0.1 * k, math.pi - 0.01 if k % 2 else -math.pi + 0.01)
    assert _angle_diff(nav.estimate(5.0).psi_rad, math.pi) < 0.02


def test_bad_params_raise() -> None:
    with pytest.raises(ValueError):
        replace(PARAMS, position_noise_std_m=0.0)
    with pytest.raises(ValueError):
        NavFilter(PARAMS).estimate(math.nan)


def test_estimate_type() -> None:
    assert isinstance(NavFilter(PARAMS).estimate(0.0), NavEstimate)
