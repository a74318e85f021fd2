"""In-process closed loop for control tests: the world's truth models driven by the autopilot's laws.

The plant is the SITL world's own (sitl.dynamics.medusa at the physics rate, the thruster bank
with its delay, dead zone, lag and saturation, the navigation sensors at their rates); the
vehicle side is the autopilot's navigation filter and the chain of its control task (Lapierre
path following, surge PI, scheduled yaw-rate LQR, allocation, the thrust curve and the
DroneCAN raw quantisation), configured from a ParamStore through autopilot.law_config.
No processes, no sockets, simulated time only; the sensor noise is seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autopilot import law_config
from autopilot.control import allocation, inner_loops, path_following
from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry, VehicleModel
from autopilot.mission.path import Path
from autopilot.nav.filter import NavFilter, NavFilterParams
from autopilot.params import ParamStore
from sitl.devices.nav_sensors import NavSensorParams, NavSensorSuite, SensorKind
from sitl.dynamics import medusa
from sitl.dynamics.thrusters import ThrusterBank, ThrusterParams, body_wrench

PHYSICS_DT_S = 0.01
US_PER_S = 1_000_000
#: Cross-track statistics start this long after the start, as the fleet's run log does.
SETTLE_S = 30.0


@dataclass
class MissionResult:
    complete: bool
    duration_s: float
    cross_track_rms_m: float
    cross_track_max_m: float
    samples: int
    #: Standard deviation of the true yaw rate on the straight segments: a steady track has little.
    yaw_rate_std_rad_s: float


def _ingest(nav: NavFilter, t_s: float, kind: SensorKind, values: tuple[float, ...]) -> None:
    if kind is SensorKind.POSITION:
        nav.update_position(t_s, *values)
    elif kind is SensorKind.HEADING:
        nav.update_heading(t_s, values[0])
    elif kind is SensorKind.SURGE_SPEED:
        nav.update_surge_speed(t_s, values[0])
    else:
        nav.update_yaw_rate(t_s, values[0])


def run_mission(path: Path, speed_m_s: float, params: ParamStore, noise: bool = False, seed: int = 1,
                yaw: inner_loops.YawRateLqr | None = None, max_duration_s: float = 2000.0) -> MissionResult:
    """Fly ``path`` from rest at its start at mission speed ``speed_m_s``.

    ``yaw`` replaces the registry's yaw-rate controller (to compare designs). Cross-track error is
    the truth's distance from the path, counted on straight segments after SETTLE_S.
    """
    model, geometry, calib = VehicleModel(), ThrusterGeometry(), ThrusterCalibration()
    surge = inner_loops.SurgeSpeedPI(law_config.surge_gains(params), model)
    yaw = law_config.yaw_rate_controller(params, model) if yaw is None else yaw
    thrusters = ThrusterBank(1, ThrusterParams(), PHYSICS_DT_S)
    control_period_us = round(US_PER_S / params["CTRL_RATE_HZ"])
    physics_us = round(PHYSICS_DT_S * US_PER_S)
    dt_s = control_period_us / US_PER_S
    lo_m_s, hi_m_s = law_config.speed_reference_limits_m_s(params, model)
    end_tol_m = params["MIS_END_TOL_M"]

    n0, e0, heading0, _ = path.sample(0.0)
    state = np.array([n0, e0, heading0, 0.0, 0.0, 0.0])
    thrust = np.zeros((1, 2))
    no_current = np.zeros(2)
    sensors = NavSensorSuite(replace(NavSensorParams(), noise_enabled=noise), np.random.default_rng(seed))
    nav = NavFilter(NavFilterParams())
    s_m: float | None = None
    errors: list[float] = []
    yaw_rates: list[float] = []
    t_us = 0
    complete = False
    while t_us < max_duration_s * US_PER_S:
        for reading in sensors.sample(t_us, state):
            _ingest(nav, reading.t_us / US_PER_S, reading.kind, reading.values)
        est = nav.estimate(t_us / US_PER_S)
        if t_us % control_period_us == 0 and est.valid:
            if s_m is None:
                s_m = path.closest_s(est.north_m, est.east_m)
            course, ground = est.course_rad, est.ground_speed_m_s
            if ground < params["PF_MIN_GSPD_M_S"]:
                course, ground = est.psi_rad, max(est.u_m_s, 0.0)
            pf = path_following.update(est.north_m, est.east_m, course, ground, path, s_m,
                                       law_config.lapierre_gains(params))
            s_m = min(path.length_m, max(0.0, s_m + pf.s_dot_m_s * dt_s))
            if s_m >= path.length_m - end_tol_m:
                complete = True
                break
            u_ref = min(hi_m_s, max(lo_m_s, speed_m_s))
            force_N = surge.update(u_ref, est.u_m_s, dt_s)
            torque_N_m = yaw.update(pf.yaw_rate_ref_rad_s, est.r_rad_s, est.u_m_s, dt_s)
            for k, thrust_N in enumerate(allocation.allocate(force_N, torque_N_m, geometry)):
                raw = allocation.percent_to_raw(allocation.thrust_to_percent(thrust_N, calib))
                thrusters.set_command_percent(0, k, allocation.raw_to_percent(raw), t_us)
            if t_us >= SETTLE_S * US_PER_S:
                n, e, _, _, _, r = state.tolist()
                s_truth = path.closest_s(n, e, s_hint=s_m)
                if 0.0 < s_truth < path.length_m and path.is_straight(s_truth):
                    errors.append(path.cross_track_m(n, e, s_hint=s_truth))
                    yaw_rates.append(r)
        state = medusa.step(state, body_wrench(thrust, ThrusterParams())[0], no_current, PHYSICS_DT_S,
                            medusa.MedusaParams())
        thrust = thrusters.step(t_us)
        t_us += physics_us
    err = np.array(errors) if errors else np.array([math.nan])
    return MissionResult(complete, t_us / US_PER_S, float(np.sqrt(np.mean(err ** 2))),
                         float(np.max(np.abs(err))), len(errors), float(np.std(yaw_rates)) if yaw_rates else math.nan)
