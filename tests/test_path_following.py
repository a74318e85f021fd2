"""Tests of autopilot.control.path_following: the Lapierre law on a kinematic unicycle."""

import dataclasses
import math

import pytest

from autopilot import law_config
from autopilot.control.path_following import LapierreGains, update
from autopilot.mission.path import Arc, Path, build_path
from autopilot.params import ParamStore

DT_S = 0.1  # the vehicles' control-loop period
GAINS = law_config.lapierre_gains(ParamStore())  # the paper's k1 0.3, k2 1.0, gamma 0.3 (DSOR's values)


def simulate(path, north_m, east_m, heading_rad, speed_m_s, duration_s, current_ne_m_s=(0.0, 0.0),
             s_m=0.0, use_course=True):
    """Unicycle n' = u cos psi + c_n, e' = u sin psi + c_e, psi' = r (r held over each step).

    Returns a list of (t_s, y1_m, s_m, s_dot_m_s) per step.
    """
    cn, ce = current_ne_m_s
    psi, n, e, t = heading_rad, north_m, east_m, 0.0
    history = []
    while t < duration_s - 1e-9:
        vn, ve = speed_m_s * math.cos(psi) + cn, speed_m_s * math.sin(psi) + ce
        if use_course:
            chi, ground = math.atan2(ve, vn), math.hypot(vn, ve)
        else:
            chi, ground = psi, speed_m_s
        out = update(n, e, chi, ground, path, s_m, GAINS)
        r = out.yaw_rate_ref_rad_s
        if abs(r) > 1e-12:  # exact integration of a constant-rate turn
            n += speed_m_s / r * (math.sin(psi + r * DT_S) - math.sin(psi)) + cn * DT_S
            e -= speed_m_s / r * (math.cos(psi + r * DT_S) - math.cos(psi)) - ce * DT_S
        else:
            n += (speed_m_s * math.cos(psi) + cn) * DT_S
            e += (speed_m_s * math.sin(psi) + ce) * DT_S
        psi += r * DT_S
        s_m = min(max(s_m + out.s_dot_m_s * DT_S, 0.0), path.length_m)
        t += DT_S
        history.append((t, out.y1_m, s_m, out.s_dot_m_s))
    return history


def circle(radius_m, laps):
    quarter_m = 0.5 * math.pi * radius_m
    return Path([Arc(k * quarter_m, quarter_m, (0.0, radius_m), radius_m, k * 0.5 * math.pi,
                     1.0 / radius_m) for k in range(4 * laps)])


LINE = build_path([(0.0, 0.0), (1000.0, 0.0)], [0.0, 0.0])


@pytest.mark.parametrize("heading_error_deg", [60.0, -60.0])
@pytest.mark.parametrize("speed_m_s", [0.3, 0.5, 0.7])
def test_converges_to_line_from_5_m_off_with_60_deg_heading_error(heading_error_deg, speed_m_s):
    hist = simulate(LINE, 0.0, 5.0, math.radians(heading_error_deg), speed_m_s, 60.0)
    assert abs(hist[0][1]) > 4.0
    assert abs(hist[-1][1]) < 0.01


def test_steady_cross_track_on_10_m_circle_is_below_2_cm():
    path = circle(10.0, laps=3)
    # Start 3 m outside the circle, 30 degrees off its tangent.
    hist = simulate(path, 0.0, -3.0, math.radians(30.0), 0.5, 300.0)
    steady = [abs(y1) for t, y1, s, _ in hist if t > 120.0]
    assert steady and max(steady) < 0.02
    assert hist[-1][2] < path.length_m  # still on the circle when measured


def test_lawnmower_is_tracked_to_the_end():
    wps = [(0, 0), (60, 0), (60, 20), (0, 20), (0, 40), (60, 40)]
    path = build_path(wps, [0, 10, 10, 10, 10, 0])
    hist = simulate(path, -2.0, 1.0, 0.0, 0.5, 600.0)
    assert hist[-1][2] == pytest.approx(path.length_m)
    assert max(abs(y1) for t, y1, s, _ in hist if t > 30.0 and s < path.length_m) < 0.05
    assert all(s_dot >= 0.0 for *_, s_dot in hist)


@pytest.mark.parametrize("current_ne_m_s", [(0.0, 0.1), (0.0, -0.1), (0.1, 0.0)])
def test_steady_current_is_rejected_using_course_and_ground_speed(current_ne_m_s):
    hist = simulate(LINE, 0.0, 5.0, math.radians(60.0), 0.5, 200.0, current_ne_m_s)
    assert max(abs(y1) for t, y1, *_ in hist if t > 100.0) < 0.02


def test_heading_instead_of_course_leaves_offset_in_cross_current():
    # Why the law takes course: with heading the crab angle shows up as a steady offset.
    hist = simulate(LINE, 0.0, 0.0, 0.0, 0.5, 200.0, (0.0, 0.1), use_course=False)
    assert abs(hist[-1][1]) > 0.1


def test_on_path_and_aligned_gives_feedforward_only():
    out = update(10.0, 0.0, 0.0, 0.5, LINE, 10.0, GAINS)
    assert out.yaw_rate_ref_rad_s == pytest.approx(0.0)
    assert out.s_dot_m_s == pytest.approx(0.5)
    path = circle(10.0, laps=1)
    n, e, h, k = path.sample(3.0)
    out = update(n, e, h, 0.5, path, 3.0, GAINS)
    assert out.yaw_rate_ref_rad_s == pytest.approx(0.5 * k)
    assert out.curvature_1_m == pytest.approx(0.1)


def test_right_of_path_turns_left_towards_it():
    out = update(10.0, 2.0, 0.0, 0.5, LINE, 10.0, GAINS)
    assert out.y1_m == pytest.approx(2.0)
    assert out.yaw_rate_ref_rad_s < 0.0


def test_theta_equal_delta_uses_the_cos_limit_continuously():
    y1 = 1.5
    delta = -GAINS.theta_a_rad * math.tanh(GAINS.k_delta_1_m * y1)
    at = update(10.0, y1, delta, 0.5, LINE, 10.0, GAINS)
    near = update(10.0, y1, delta + 1e-7, 0.5, LINE, 10.0, GAINS)
    assert math.isfinite(at.yaw_rate_ref_rad_s)
    assert at.yaw_rate_ref_rad_s == pytest.approx(near.yaw_rate_ref_rad_s, abs=1e-6)


def test_s_dot_is_never_negative_when_facing_backwards():
    out = update(10.0, 0.0, math.pi, 0.5, LINE, 10.0, GAINS)
    assert out.s_dot_m_s == 0.0
    hist = simulate(LINE, 10.0, 0.0, math.pi, 0.5, 120.0, s_m=10.0)
    assert all(s_dot >= 0.0 for *_, s_dot in hist)
    assert abs(hist[-1][1]) < 0.05


@pytest.mark.parametrize("kw", [dict(k1_1_s=0.0), dict(k2_1_s=-1.0), dict(gamma_1_m2=math.nan),
                                dict(theta_a_rad=2.0), dict(k_delta_1_m=0.0)])
def test_bad_gains_raise(kw):
    with pytest.raises(ValueError):
        LapierreGains(**{**dataclasses.asdict(GAINS), **kw})


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="ground speed"):
        update(0.0, 0.0, 0.0, -0.1, LINE, 0.0, GAINS)
    with pytest.raises(ValueError, match="finite"):
        update(math.nan, 0.0, 0.0, 0.5, LINE, 0.0, GAINS)
