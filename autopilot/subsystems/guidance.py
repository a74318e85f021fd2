"""Guidance and control: path following, the surge and yaw-rate loops, thrust allocation.

The control task, once per control step: take the navigation estimate, let a cooperative
start whose time has come begin, and, while the mission runs, follow the path (Lapierre's
law moves the progress s), ask for the speed reference (the formation's when a
coordination session runs, else the mission's cruise speed; clamped to the surge
reference limits), close the surge and yaw-rate loops and split force and torque onto the
two thrusters. Otherwise the loops are reset and the thrusters commanded to zero. The
ESC link sends whatever the last step commanded.

Gains come only from `autopilot.law_config`, which reads them from the parameters.

Reads: the navigation estimate, the mission's path and progress, the speed reference.
Writes: the thruster command (`raw_command`), the mission's progress.
Rate: CTRL_RATE_HZ. Parameters: SPD_*, YAW_*, PF_* (through law_config), PF_MIN_GSPD_M_S.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from autopilot import law_config
from autopilot.control import allocation, inner_loops, path_following
from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry, VehicleModel
from autopilot.mission.path import Path
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from autopilot.subsystems.navigation import Navigation
from messages import lockstep as ls


class MissionProgress(Protocol):
    """The mission manager as guidance sees it."""

    @property
    def path(self) -> Path | None: ...
    @property
    def cruise_speed_m_s(self) -> float: ...
    @property
    def s_m(self) -> float: ...
    def running(self) -> bool: ...
    def poll_start(self, t_s: float) -> None: ...
    def progress_m(self, north_m: float, east_m: float) -> float: ...
    def advance(self, ds_m: float) -> bool: ...


class SpeedReference(Protocol):
    """Where a formation's speed comes from (the coordination session), if there is one."""

    def speed_reference(self, t_s: float, s_m: float) -> float | None:
        """Surge speed the formation asks for at progress ``s_m`` (m/s); None without a formation."""
        ...


@dataclass(frozen=True)
class ControlOutput:
    force_N: float = 0.0
    torque_N_m: float = 0.0
    raw: tuple[int, int] = (0, 0)   # RawCommand values (port, starboard)


@dataclass(frozen=True)
class GuidanceStatus:
    cross_track_m: float            # path following's y1 at the last step that followed the path


class GuidanceControl:
    def __init__(self, params: ParamStore, nav: Navigation, mission: MissionProgress,
                 speeds: SpeedReference) -> None:
        self._params = params
        self._nav = nav
        self._mission = mission
        self._speeds = speeds
        self.model = VehicleModel()
        self.calibration = ThrusterCalibration()
        self.geometry = ThrusterGeometry()
        self._surge = inner_loops.SurgeSpeedPI(law_config.surge_gains(params), self.model)
        self._yaw = law_config.yaw_rate_controller(params, self.model)
        self._speed_limits_m_s = law_config.speed_reference_limits_m_s(params, self.model)
        self._output = ControlOutput()
        self._cross_track_m = 0.0

    def raw_command(self) -> tuple[int, int]:
        """The thruster command of the last control step (what the ESC link sends)."""
        return self._output.raw

    def status(self) -> GuidanceStatus:
        return GuidanceStatus(self._cross_track_m)

    def control_task(self, t_s: float, dt_s: float) -> None:
        """Path following, then the inner loops, then thrust allocation."""
        est = self._nav.estimate(t_s)
        mission = self._mission
        mission.poll_start(t_s)
        path = mission.path
        if not mission.running() or path is None or not est.valid:
            self.idle()
            return
        s_m = mission.progress_m(est.north_m, est.east_m)
        course, ground_speed = est.course_rad, est.ground_speed_m_s
        if ground_speed < self._params["PF_MIN_GSPD_M_S"]:
            # Course over ground is meaningless when barely moving: steer on heading.
            course, ground_speed = est.psi_rad, max(est.u_m_s, 0.0)
        pf = path_following.update(est.north_m, est.east_m, course, ground_speed, path, s_m,
                                   law_config.lapierre_gains(self._params))
        self._cross_track_m = pf.y1_m
        if mission.advance(pf.s_dot_m_s * dt_s):
            self.idle()
            return
        speed_ref_m_s = self._speeds.speed_reference(t_s, mission.s_m)
        if speed_ref_m_s is None:
            speed_ref_m_s = mission.cruise_speed_m_s
        lo_m_s, hi_m_s = self._speed_limits_m_s
        speed_ref_m_s = min(hi_m_s, max(lo_m_s, speed_ref_m_s))
        force_N = self._surge.update(speed_ref_m_s, est.u_m_s, dt_s)
        torque_N_m = self._yaw.update(pf.yaw_rate_ref_rad_s, est.r_rad_s, est.u_m_s, dt_s)
        self._allocate(force_N, torque_N_m)

    def idle(self) -> None:
        """Loops reset, thrusters to zero (not running, or disarmed)."""
        self._surge.reset()
        self._yaw.reset()
        self._output = ControlOutput()

    def _allocate(self, force_N: float, torque_N_m: float) -> None:
        port_N, stbd_N = allocation.allocate(force_N, torque_N_m, self.geometry)
        raw = (
            allocation.percent_to_raw(allocation.thrust_to_percent(port_N, self.calibration)),
            allocation.percent_to_raw(allocation.thrust_to_percent(stbd_N, self.calibration)),
        )
        self._output = ControlOutput(force_N, torque_N_m, raw)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [Task("control", self._params["CTRL_RATE_HZ"], self.control_task)]

    def on_tick(self, tick: ls.Tick) -> None:
        pass

    def on_param_changed(self, name: str) -> None:
        """Surge and yaw-rate gains are designed at start; a new gain means a new controller."""
        if name.startswith("SPD_"):
            self._surge = inner_loops.SurgeSpeedPI(law_config.surge_gains(self._params), self.model)
            self._speed_limits_m_s = law_config.speed_reference_limits_m_s(self._params, self.model)
        elif name.startswith("YAW_"):
            self._yaw = law_config.yaw_rate_controller(self._params, self.model)
