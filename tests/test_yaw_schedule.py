"""The yaw-rate LQR across the speed range: scheduled gains, their closed loops, and a 0.75 m/s mission."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot import law_config
from autopilot.control.inner_loops import (
    YawLqrSchedule,
    augmented_sway_yaw,
    design_yaw_rate_lqr,
    linearised_sway_yaw,
)
from autopilot.control.vehicle_model import VehicleModel
from autopilot.mission.path import build_path
from autopilot.params import ParamStore
from gcs_tools.survey import plan_lawnmower
from sitl.dynamics.thrusters import ThrusterParams

from .cascade_model import cascade_eigenvalues
from .closed_loop import run_mission

MODEL = VehicleModel()
REGISTRY = ParamStore()
LQR = law_config.yaw_rate_controller(REGISTRY, MODEL)
WEIGHTS = law_config.yaw_lqr_weights(REGISTRY)
CONTROL_PERIOD_S = 1.0 / REGISTRY["CTRL_RATE_HZ"]

#: The speeds the scheduled loop must serve, and a grid that falls between the design speeds.
SPEEDS_M_S = np.round(np.arange(0.2, 1.0 + 1e-9, 0.025), 3)
#: Every closed-loop pole decays at least this fast (a time constant of 20 s at most: the slowest
#: is the integrator's, kept gentle because the feed-forward already holds the steady turn).
POLE_MARGIN_1_S = 0.05
#: The interpolated gains place the poles within this fraction (and this absolute distance, for
#: the near-double pair whose split is sensitive) of the design at that very speed.
POLE_TOLERANCE = 0.05
POLE_ATOL_1_S = 0.02
#: Phase margin the yaw-rate loop keeps after the thrusters' delay and lag.
PHASE_MARGIN_DEG = 30.0
#: The whole steering cascade (path following around the yaw-rate loop) is stable with margin
#: up to 0.85 m/s; above about 0.9 m/s the full simulation limit-cycles with the paper's gains.
CASCADE_SPEEDS_M_S = np.round(np.arange(0.2, 0.85 + 1e-9, 0.05), 3)
CASCADE_MARGIN_1_S = 0.05
#: On the straights of a noise-free mission the yaw rate stays this steady (a loop that
#: limit-cycles behind the thruster delay swings by several tenths of a rad/s).
STEADY_YAW_RATE_STD_RAD_S = 0.05


def _closed_loop_poles(u_m_s: float, row: tuple[float, float, float]) -> np.ndarray:
    a, b = augmented_sway_yaw(MODEL, u_m_s)
    return np.sort_complex(np.linalg.eigvals(a - b @ np.array([row])))


@pytest.mark.parametrize("u_m_s", SPEEDS_M_S)
def test_scheduled_closed_loop_poles_stay_left_with_margin(u_m_s: float) -> None:
    poles = _closed_loop_poles(u_m_s, LQR.schedule.gains_at(u_m_s).row)
    assert poles.real.max() <= -POLE_MARGIN_1_S
    # What the schedule delivers is what an LQR designed at this very speed would.
    exact = _closed_loop_poles(u_m_s, design_yaw_rate_lqr(MODEL, u_m_s, WEIGHTS).row)
    assert np.allclose(poles, exact, rtol=POLE_TOLERANCE, atol=POLE_ATOL_1_S)


def test_one_design_at_half_a_metre_per_second_does_not_serve_a_metre_per_second() -> None:
    # Why the schedule: the 0.5 m/s design's poles at 1 m/s are far from the design there.
    fixed = design_yaw_rate_lqr(MODEL, 0.5, WEIGHTS).row
    exact = design_yaw_rate_lqr(MODEL, 1.0, WEIGHTS).row
    assert not np.allclose(_closed_loop_poles(1.0, fixed), _closed_loop_poles(1.0, exact),
                           rtol=POLE_TOLERANCE, atol=POLE_ATOL_1_S)


def _phase_margin_deg(u_m_s: float) -> float:
    """Phase margin of the yaw-rate loop broken at the torque input, thruster delay and lag included."""
    thrusters = ThrusterParams()
    k_v, k_r, k_z, _ = LQR.schedule.coefficients_at(u_m_s)
    a, b = linearised_sway_yaw(MODEL, u_m_s)
    delay_s = thrusters.delay_s + 0.5 * CONTROL_PERIOD_S
    omegas = np.logspace(-2, 1.5, 3000)
    loop = []
    for w in omegas:
        s = 1j * w
        v, r = np.linalg.solve(s * np.eye(2) - a, b[:, 0])
        loop.append((k_v * v + k_r * r + k_z * r / s) * np.exp(-delay_s * s) / (1 + s / thrusters.lag_pole_rad_s))
    loop = np.array(loop)
    crossing = np.flatnonzero((np.abs(loop[:-1]) >= 1.0) & (np.abs(loop[1:]) < 1.0))
    assert crossing.size == 1
    return float(180.0 + np.degrees(np.angle(loop[crossing[0]])))


@pytest.mark.parametrize("u_m_s", [0.2, 0.5, 0.75, 1.0])
def test_yaw_rate_loop_keeps_phase_margin_behind_the_thruster_delay(u_m_s: float) -> None:
    assert _phase_margin_deg(u_m_s) >= PHASE_MARGIN_DEG


@pytest.mark.parametrize("u_m_s", CASCADE_SPEEDS_M_S)
def test_path_following_cascade_is_stable_with_margin(u_m_s: float) -> None:
    eig = cascade_eigenvalues(u_m_s, law_config.lapierre_gains(REGISTRY), LQR, MODEL, CONTROL_PERIOD_S)
    assert eig.real.max() <= -CASCADE_MARGIN_1_S


def test_schedule_interpolates_between_designs_and_holds_beyond_them() -> None:
    low, high = design_yaw_rate_lqr(MODEL, 0.4, WEIGHTS), design_yaw_rate_lqr(MODEL, 0.8, WEIGHTS)
    schedule = YawLqrSchedule((low, high))
    assert schedule.coefficients_at(0.4) == pytest.approx(schedule.coefficients_at(0.1))
    assert schedule.gains_at(0.4).row == pytest.approx(low.row)
    assert schedule.gains_at(1.5).row == pytest.approx(high.row)
    mid = schedule.gains_at(0.6)
    assert mid.k_sway_N_s == pytest.approx(0.5 * (low.k_sway_N_s + high.k_sway_N_s))
    assert mid.k_feedforward_N_m_s == pytest.approx(0.5 * (low.k_feedforward_N_m_s + high.k_feedforward_N_m_s))


def test_controller_uses_the_gains_of_the_measured_speed() -> None:
    lqr = law_config.yaw_rate_controller(REGISTRY, MODEL)
    lqr.update(0.0, 0.0, 0.9, CONTROL_PERIOD_S)
    assert lqr.gains.row == pytest.approx(LQR.schedule.gains_at(0.9).row)
    assert lqr.gains.cruise_speed_m_s == 0.9


@pytest.mark.parametrize("designs", [(), "unordered", "mixed weights"])
def test_bad_schedules_are_refused(designs) -> None:
    a, b = design_yaw_rate_lqr(MODEL, 0.3, WEIGHTS), design_yaw_rate_lqr(MODEL, 0.6, WEIGHTS)
    other = design_yaw_rate_lqr(MODEL, 0.6, law_config.yaw_lqr_weights(ParamStore(overrides={"YAW_Q_R": 9.0})))
    chosen = {"unordered": (b, a), "mixed weights": (a, other)}.get(designs, ())
    with pytest.raises(ValueError):
        YawLqrSchedule(chosen)


def test_four_leg_mission_at_0_75_m_s_keeps_cross_track_within_a_decimetre() -> None:
    # The world's hull, thrusters and sensors (noise off) with the autopilot's filter and laws.
    waypoints, radii = plan_lawnmower(legs=4, leg_length_m=100.0, lane_spacing_m=20.0, turn_radius_m=10.0)
    result = run_mission(build_path(waypoints, radii), 0.75, REGISTRY)
    assert result.complete
    assert result.samples > 1000
    assert result.cross_track_rms_m <= 0.1
    assert result.yaw_rate_std_rad_s <= STEADY_YAW_RATE_STD_RAD_S
