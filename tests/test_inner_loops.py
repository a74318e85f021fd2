"""Tests of the surge PI and yaw-rate LQR against the nonlinear MEDUSA model.

The plant is integrated here with explicit Euler at PLANT_DT_S while the controllers run at
CONTROL_DT_S with a zero-order hold, as the autopilot's 10 Hz task would drive them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import law_config
from autopilot.control.allocation import allocate, percent_to_thrust, thrust_to_percent
from autopilot.control.inner_loops import (
    SurgePiGains,
    SurgeSpeedPI,
    YawLqrSchedule,
    YawLqrWeights,
    YawRateLqr,
    augmented_sway_yaw,
    design_yaw_rate_lqr,
    linearised_sway_yaw,
)
from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry, VehicleModel
from autopilot.params import ParamStore

PLANT_DT_S = 0.01
CONTROL_DT_S = 0.1
STEPS_PER_CONTROL = round(CONTROL_DT_S / PLANT_DT_S)
CRUISE_SPEED_M_S = 0.5
THRUSTER_DELAY_S = 0.345
THRUSTER_POLE_RAD_S = 7.2115

MODEL = VehicleModel()
REGISTRY = ParamStore()
SURGE_GAINS = law_config.surge_gains(REGISTRY)
WEIGHTS = law_config.yaw_lqr_weights(REGISTRY)
YAW_LIMIT_N_M = REGISTRY["YAW_TMAX_NM"]


def registry_yaw() -> YawRateLqr:
    """The yaw-rate controller the vehicle builds from its default parameters (scheduled)."""
    return law_config.yaw_rate_controller(REGISTRY, MODEL)


def fixed_yaw(cruise_speed_m_s: float) -> YawRateLqr:
    """A single LQR design at one cruise speed (a schedule of one), with the registry's weights."""
    schedule = YawLqrSchedule((design_yaw_rate_lqr(MODEL, cruise_speed_m_s, WEIGHTS),))
    return YawRateLqr(schedule, MODEL, YAW_LIMIT_N_M)


def _surge_step(duration_s: float, u_ref_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    pi = SurgeSpeedPI(SURGE_GAINS, MODEL)
    u = 0.0
    force = 0.0
    n = round(duration_s / PLANT_DT_S)
    t = np.arange(n) * PLANT_DT_S
    us = np.empty(n)
    for k in range(n):
        if k % STEPS_PER_CONTROL == 0:
            force = pi.update(u_ref_m_s, u, CONTROL_DT_S)
        du, _, _ = MODEL.accelerations(u, 0.0, 0.0, force, 0.0, 0.0)
        u += du * PLANT_DT_S
        us[k] = u
    return t, us


def _yaw_step(duration_s: float, r_ref_rad_s: float, with_thruster_dynamics: bool) -> tuple[np.ndarray, np.ndarray]:
    lqr = registry_yaw()
    u, v, r = CRUISE_SPEED_M_S, 0.0, 0.0
    torque = 0.0
    delay_line = [0.0] * round(THRUSTER_DELAY_S / PLANT_DT_S)
    applied = 0.0
    n = round(duration_s / PLANT_DT_S)
    t = np.arange(n) * PLANT_DT_S
    rs = np.empty(n)
    for k in range(n):
        if k % STEPS_PER_CONTROL == 0:
            torque = lqr.update(r_ref_rad_s, r, u, CONTROL_DT_S)
        if with_thruster_dynamics:
            delay_line.append(torque)
            applied += PLANT_DT_S * THRUSTER_POLE_RAD_S * (delay_line.pop(0) - applied)
        else:
            applied = torque
        # Surge held at the cruise speed so that the test isolates the yaw loop.
        hold_N = MODEL.surge_drag_force_N(u) - MODEL.m_v_kg * v * r
        du, dv, dr = MODEL.accelerations(u, v, r, hold_N, 0.0, applied)
        u += du * PLANT_DT_S
        v += dv * PLANT_DT_S
        r += dr * PLANT_DT_S
        rs[k] = r
    return t, rs


def test_surge_step_settles_within_2_percent_without_overshoot() -> None:
    u_ref = 0.5
    t, us = _surge_step(60.0, u_ref)
    assert us.max() <= 1.10 * u_ref
    # The real vehicles' ki gives a slow integrator pole (about 0.03 rad/s); 45 s covers its tail.
    assert np.all(np.abs(us[t >= 45.0] - u_ref) <= 0.02 * u_ref)
    assert abs(us[-1] - u_ref) <= 0.02 * u_ref


def test_surge_pi_feedforward_holds_steady_speed_without_integral() -> None:
    pi = SurgeSpeedPI(SURGE_GAINS, MODEL)
    force = pi.update(0.5, 0.5, CONTROL_DT_S)
    assert force == pytest.approx(27.5 * 0.5 * 0.5)
    assert pi.integral_m == 0.0


def test_yaw_rate_step_settles_within_5_percent() -> None:
    r_ref = 0.1
    t, rs = _yaw_step(15.0, r_ref, with_thruster_dynamics=False)
    assert np.all(np.abs(rs[t >= 5.0] - r_ref) <= 0.05 * r_ref)


def test_yaw_rate_step_settles_with_thruster_delay_and_lag() -> None:
    r_ref = 0.1
    t, rs = _yaw_step(20.0, r_ref, with_thruster_dynamics=True)
    assert rs.max() < 1.5 * r_ref
    assert np.all(np.abs(rs[t >= 8.0] - r_ref) <= 0.05 * r_ref)


@pytest.mark.parametrize("cruise_speed_m_s", [0.0, 0.3, 0.5, 0.7, 1.6, -0.3])
def test_lqr_stabilises_linearised_closed_loop(cruise_speed_m_s: float) -> None:
    gains = design_yaw_rate_lqr(MODEL, cruise_speed_m_s, WEIGHTS)
    a, b = augmented_sway_yaw(MODEL, cruise_speed_m_s)
    k = np.array([gains.row])
    eig = np.linalg.eigvals(a - b @ k)
    assert np.all(eig.real < 0.0)
    assert gains.cruise_speed_m_s == cruise_speed_m_s


def test_lqr_feedforward_is_steady_state_inversion() -> None:
    gains = design_yaw_rate_lqr(MODEL, CRUISE_SPEED_M_S, WEIGHTS)
    a, b = linearised_sway_yaw(MODEL, CRUISE_SPEED_M_S)
    r_ref = 0.2
    # Steady sway from dv = 0 at r = r_ref, then the torque that holds dr = 0 there.
    v_ss = -a[0, 1] * r_ref / a[0, 0]
    n_ss = -(a[1, 0] * v_ss + a[1, 1] * r_ref) / b[1, 0]
    torque_with_zero_integral = (gains.k_feedforward_N_m_s * r_ref - gains.k_sway_N_s * v_ss
                                 - gains.k_yaw_rate_N_m_s * r_ref)
    assert torque_with_zero_integral == pytest.approx(n_ss, rel=1e-9)


def test_sway_predictor_converges_to_linear_steady_sway() -> None:
    lqr = registry_yaw()
    r, u = 0.1, CRUISE_SPEED_M_S
    for _ in range(200):
        lqr.update(r, r, u, CONTROL_DT_S)
    expected = MODEL.m_u_kg * u * r / MODEL.yv_N_s_m
    assert lqr.sway_estimate_m_s == pytest.approx(expected, rel=1e-6)


def test_set_schedule_changes_gains_and_keeps_state() -> None:
    lqr = fixed_yaw(0.3)
    lqr.update(0.1, 0.05, 1.0, CONTROL_DT_S)
    integral, sway = lqr.integral_rad, lqr.sway_estimate_m_s
    lqr.set_schedule(YawLqrSchedule((design_yaw_rate_lqr(MODEL, 1.0, WEIGHTS),)))
    assert lqr.gains.k_sway_N_s == pytest.approx(design_yaw_rate_lqr(MODEL, 1.0, WEIGHTS).k_sway_N_s)
    assert lqr.gains.k_sway_N_s != pytest.approx(design_yaw_rate_lqr(MODEL, 0.3, WEIGHTS).k_sway_N_s)
    assert (lqr.integral_rad, lqr.sway_estimate_m_s) == (integral, sway)


def test_surge_output_saturates_at_limit() -> None:
    gains = SURGE_GAINS
    pi = SurgeSpeedPI(gains, MODEL)
    assert pi.update(20.0, 0.0, CONTROL_DT_S) == gains.output_limit_N
    assert pi.update(-20.0, 0.0, CONTROL_DT_S) == -gains.output_limit_N


def test_yaw_output_saturates_at_limit() -> None:
    lqr = registry_yaw()
    assert lqr.output_limit_N_m == YAW_LIMIT_N_M
    assert lqr.update(10.0, 0.0, CRUISE_SPEED_M_S, CONTROL_DT_S) == YAW_LIMIT_N_M
    assert lqr.update(-10.0, 0.0, CRUISE_SPEED_M_S, CONTROL_DT_S) == -YAW_LIMIT_N_M


def test_surge_anti_windup_error_reverses_quickly_after_long_saturation() -> None:
    gains = SURGE_GAINS
    pi = SurgeSpeedPI(gains, MODEL)
    u = 0.0
    force = 0.0
    # 2 minutes asking for 2 m/s, beyond what 60 N can reach (about 1.48 m/s): saturated throughout.
    saturated_ref, reachable_ref = 2.0, 1.0
    saturated_steps = round(120.0 / PLANT_DT_S)
    reversal_s = None
    for k in range(saturated_steps + round(20.0 / PLANT_DT_S)):
        u_ref = saturated_ref if k < saturated_steps else reachable_ref
        if k % STEPS_PER_CONTROL == 0:
            force = pi.update(u_ref, u, CONTROL_DT_S)
            if k < saturated_steps:
                assert force == gains.output_limit_N
        du, _, _ = MODEL.accelerations(u, 0.0, 0.0, force, 0.0, 0.0)
        u += du * PLANT_DT_S
        if k >= saturated_steps and u < reachable_ref and reversal_s is None:
            reversal_s = (k - saturated_steps) * PLANT_DT_S
    # A plain integrator would have stored about 60 m of error (60 N more), pinning the output
    # on the limit for a minute; the frozen one lets the speed come down at once.
    assert pi.integral_m * gains.ki_N_m < 1.0
    assert reversal_s is not None and reversal_s < 10.0


def test_yaw_anti_windup_leaves_saturation_as_soon_as_error_reverses() -> None:
    lqr = registry_yaw()
    # Yaw held at zero (measured r = 0, so the sway predictor stays at rest) while asked for 0.3 rad/s.
    for _ in range(6000):
        out = lqr.update(0.3, 0.0, CRUISE_SPEED_M_S, CONTROL_DT_S)
    assert out == lqr.output_limit_N_m
    assert lqr.gains.k_integral_N_m_per_rad * lqr.integral_rad <= lqr.output_limit_N_m
    out = lqr.update(0.3, 0.35, CRUISE_SPEED_M_S, CONTROL_DT_S)
    assert out < lqr.output_limit_N_m


def test_reset_clears_integrators() -> None:
    pi = SurgeSpeedPI(SURGE_GAINS, MODEL)
    lqr = registry_yaw()
    for _ in range(10):
        pi.update(0.5, 0.4, CONTROL_DT_S)
        lqr.update(0.1, 0.05, CRUISE_SPEED_M_S, CONTROL_DT_S)
    assert pi.integral_m != 0.0 and lqr.integral_rad != 0.0 and lqr.sway_estimate_m_s != 0.0
    pi.reset()
    lqr.reset()
    assert pi.integral_m == 0.0 and lqr.integral_rad == 0.0 and lqr.sway_estimate_m_s == 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_inputs_raise(bad: float) -> None:
    pi = SurgeSpeedPI(SURGE_GAINS, MODEL)
    lqr = registry_yaw()
    with pytest.raises(ValueError):
        pi.update(bad, 0.0, CONTROL_DT_S)
    with pytest.raises(ValueError):
        lqr.update(0.1, bad, 0.5, CONTROL_DT_S)
    with pytest.raises(ValueError):
        design_yaw_rate_lqr(MODEL, bad, WEIGHTS)


def test_negative_dt_and_bad_gains_raise() -> None:
    with pytest.raises(ValueError):
        SurgeSpeedPI(SURGE_GAINS, MODEL).update(0.5, 0.0, -0.1)
    with pytest.raises(ValueError):
        SurgePiGains(kp_N_s_m=1.0, ki_N_m=1.0, output_limit_N=0.0)
    with pytest.raises(ValueError):
        YawLqrWeights(sway_s2_m2=0.0, yaw_rate_s2_rad2=1.0, integral_1_rad2=0.1, torque_1_N2_m2=0.0)
    with pytest.raises(ValueError):
        YawRateLqr(registry_yaw().schedule, MODEL, output_limit_N_m=0.0)
    with pytest.raises(ValueError):
        VehicleModel(nr_N_m_s=4.14)


def test_full_chain_turn_through_allocation_and_thruster_dynamics() -> None:
    """Both loops, allocation and the thrust curve in the loop: a steady 0.1 rad/s turn at 0.5 m/s."""
    geometry, calib = ThrusterGeometry(), ThrusterCalibration()
    pi = SurgeSpeedPI(SURGE_GAINS, MODEL)
    lqr = registry_yaw()
    u, v, r = CRUISE_SPEED_M_S, 0.0, 0.0
    delay = [(0.0, 0.0)] * round(THRUSTER_DELAY_S / PLANT_DT_S)
    port = stbd = 0.0
    thrusts = (0.0, 0.0)
    r_ref, u_ref = 0.1, CRUISE_SPEED_M_S
    n = round(60.0 / PLANT_DT_S)
    rs, us = np.empty(n), np.empty(n)
    for k in range(n):
        if k % STEPS_PER_CONTROL == 0:
            force = pi.update(u_ref, u, CONTROL_DT_S)
            torque = lqr.update(r_ref, r, u, CONTROL_DT_S)
            cmd = allocate(force, torque, geometry)
            thrusts = tuple(percent_to_thrust(thrust_to_percent(f, calib), calib) for f in cmd)
        delay.append(thrusts)
        late = delay.pop(0)
        port += PLANT_DT_S * THRUSTER_POLE_RAD_S * (late[0] - port)
        stbd += PLANT_DT_S * THRUSTER_POLE_RAD_S * (late[1] - stbd)
        x_N = port + stbd
        n_N_m = -geometry.port_y_m * port - geometry.starboard_y_m * stbd
        du, dv, dr = MODEL.accelerations(u, v, r, x_N, 0.0, n_N_m)
        u += du * PLANT_DT_S
        v += dv * PLANT_DT_S
        r += dr * PLANT_DT_S
        rs[k], us[k] = r, u
    tail = slice(round(40.0 / PLANT_DT_S), None)
    assert np.all(np.abs(rs[tail] - r_ref) <= 0.05 * r_ref)
    assert np.all(np.abs(us[tail] - u_ref) <= 0.05 * u_ref)
