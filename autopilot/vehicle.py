"""The autopilot's vehicle logic: navigation, mission progress, control and ESC output.

Each method here is one task of the table in `autopilot.main`; this class holds the
state they share and nothing about how time arrives. It wraps the pure laws
(`autopilot.control.*`, `autopilot.nav.filter`) with the parameter store.

Reads: sensor readings (`ingest_reading`), ESC status (through `EscLink`).
Writes: DroneCAN RawCommand through `EscLink`; the belief record for the run log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TextIO

from autopilot import law_config
from autopilot.control import allocation, inner_loops, path_following
from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry, VehicleModel
from autopilot.coop.session import CoopCommand
from autopilot.coop.session import CoopSession
from autopilot.links.acoustic_link import AcousticLink
from autopilot.links.esc_link import EscLink
from autopilot.mission.path import Path, build_path
from autopilot.mission.wpl import Mission
from autopilot.nav.filter import NavEstimate, NavFilter, NavFilterParams
from autopilot.params import ParamStore
from pymavlink.dialects.v20 import common as mavlink2

from messages import lockstep as ls

SEVERITY_INFO = mavlink2.MAV_SEVERITY_INFO


@dataclass
class ControlOutput:
    force_N: float = 0.0
    torque_N_m: float = 0.0
    raw: tuple[int, int] = (0, 0)


class Vehicle:
    def __init__(self, params: ParamStore, esc: EscLink,
                 acoustic: AcousticLink | None = None, coop_log: TextIO | None = None) -> None:
        self.params = params
        self.esc = esc
        self.acoustic = acoustic if acoustic is not None else AcousticLink(params.get_int("SYSID_THISMAV"))
        self.coop_log = coop_log
        self.coop_session: CoopSession | None = None
        self.model = VehicleModel()
        self.calibration = ThrusterCalibration()
        self.geometry = ThrusterGeometry()
        self.nav = NavFilter(NavFilterParams())
        self.surge = inner_loops.SurgeSpeedPI(law_config.surge_gains(self.params), self.model)
        self.yaw = law_config.yaw_rate_controller(self.params, self.model)
        self.output = ControlOutput()
        self.path: Path | None = None
        self.speed_m_s = params["MIS_SPEED_M_S"]
        self.s_m = 0.0
        self.s_initialised = False
        self.mission_state = ls.MISSION_IDLE
        self.cross_track_m = 0.0
        self.estimate: NavEstimate | None = None
        self.readings_rejected = 0
        self.armed = False
        self.paused = False
        self.coop: CoopCommand | None = None
        self.speed_ref_m_s = self.speed_m_s
        # Item seq of each path waypoint (item 0 is home) and the arc length where it is passed.
        self.waypoint_seqs: list[int] = []
        self.waypoint_s_m: list[float] = []
        self.next_waypoint = 0
        #: item seqs reached since the ground link last looked (MISSION_ITEM_REACHED)
        self.reached_seqs: list[int] = []
        #: (MAV_SEVERITY, text) events for STATUSTEXT
        self.events: list[tuple[int, str]] = []
        self.t_s = 0.0
        #: indexes of the ESCs whose status is overdue (esc_monitor_task)
        self.esc_lost: list[int] = []

    # ------------------------------------------------------------ mission
    def load_mission(self, mission: Mission, waypoint_seqs: list[int] | None = None) -> None:
        """Replace the mission; a running mission stops and waits for a new start."""
        self.path = build_path(mission.waypoints_ne_m, mission.turn_radii_m)
        self.speed_m_s = mission.speed_m_s
        self.s_m = 0.0
        self.s_initialised = False
        self.mission_state = ls.MISSION_IDLE
        self.paused = False
        self.coop = None
        n_wp = len(mission.waypoints_ne_m)
        self.waypoint_seqs = list(waypoint_seqs) if waypoint_seqs is not None else list(range(1, n_wp + 1))
        self.waypoint_s_m = waypoint_arc_lengths_m(self.path, mission.waypoints_ne_m)
        self.next_waypoint = 0

    def clear_mission(self) -> None:
        self.path = None
        self.mission_state = ls.MISSION_IDLE
        self.paused = False
        self.coop = None
        self.waypoint_seqs = []
        self.waypoint_s_m = []

    def start_mission(self, first_seq: int = 0) -> None:
        """Run the mission from item ``first_seq`` (0 or 1: from the start)."""
        if self.path is None:
            raise RuntimeError("no mission loaded")
        if not self.armed:
            raise RuntimeError("not armed")
        self.next_waypoint = 0
        self.s_m = 0.0
        self.s_initialised = False
        for k, seq in enumerate(self.waypoint_seqs):
            if seq >= first_seq:
                break
            # Start on the leg that leads to item first_seq.
            self.next_waypoint = k + 1
            self.s_m = self.waypoint_s_m[k]
            self.s_initialised = True
        self.paused = False
        self.mission_state = ls.MISSION_ACTIVE
        self.events.append((SEVERITY_INFO, f"mission started at item {max(first_seq, 1)}"))

    def start_cooperative(self, coop: CoopCommand) -> None:
        """Arm the cooperative start: the mission runs from the start at ``coop.start_time_s``
        with its speed set by the coordination law (ValueError for parameters it refuses)."""
        if self.path is None:
            raise RuntimeError("no mission loaded")
        if not self.armed:
            raise RuntimeError("not armed")
        self.coop_session = CoopSession(self.params.get_int("SYSID_THISMAV"), self.params, coop, self.path.length_m,
                                        self.speed_m_s, self.acoustic, self.coop_log)
        self.coop = coop
        self.mission_state = ls.MISSION_IDLE
        self.s_m = 0.0
        self.s_initialised = False
        self.next_waypoint = 0
        self.paused = False
        self.events.append((SEVERITY_INFO, f"cooperative start at t={coop.start_time_s:.2f} s"))

    def pause(self) -> None:
        if self.mission_state != ls.MISSION_ACTIVE:
            raise RuntimeError("no mission running")
        self.paused = True
        self.events.append((SEVERITY_INFO, "mission paused"))

    def resume(self) -> None:
        if self.mission_state != ls.MISSION_ACTIVE or not self.paused:
            raise RuntimeError("mission is not paused")
        self.paused = False
        self.events.append((SEVERITY_INFO, "mission continued"))

    def arm(self) -> None:
        self.armed = True
        self.events.append((SEVERITY_INFO, "armed"))

    def disarm(self) -> None:
        """Thrusters off; a running mission stops (a new start begins it again)."""
        self.armed = False
        if self.mission_state == ls.MISSION_ACTIVE:
            self.mission_state = ls.MISSION_IDLE
        self.coop = None
        self.paused = False
        self._idle()
        self.events.append((SEVERITY_INFO, "disarmed"))

    def ingest_acoustic(self, rx: ls.ModemRx) -> None:
        """A frame the acoustic modem received: a neighbour's coordination state, or refused."""
        sample = self.acoustic.receive(rx)
        if sample is not None and self.coop_session is not None:
            self.coop_session.on_sample(sample)

    # ---------------------------------------------------------- sensors
    def ingest_reading(self, r: ls.SensorSample) -> None:
        t_s = r.t_us * 1e-6
        if isinstance(r, ls.PositionSample):
            self.nav.update_position(t_s, r.north_m, r.east_m)
        elif isinstance(r, ls.HeadingSample):
            self.nav.update_heading(t_s, r.heading_rad)
        elif isinstance(r, ls.SurgeSpeedSample):
            self.nav.update_surge_speed(t_s, r.surge_speed_m_s)
        elif isinstance(r, ls.YawRateSample):
            self.nav.update_yaw_rate(t_s, r.yaw_rate_rad_s)
        else:
            self.readings_rejected += 1

    # ------------------------------------------------------------ tasks
    def control_task(self, t_s: float, dt_s: float) -> None:
        """Path following, then the inner loops, then thrust allocation."""
        est = self.nav.estimate(t_s)
        self.estimate = est
        self.t_s = t_s
        if self.coop is not None and self.mission_state == ls.MISSION_IDLE and t_s >= self.coop.start_time_s:
            self.mission_state = ls.MISSION_ACTIVE
            self.events.append((SEVERITY_INFO, "cooperative mission running"))
        if not self.mission_running() or self.path is None or not est.valid:
            self._idle()
            return
        path = self.path
        if not self.s_initialised:
            self.s_m = path.closest_s(est.north_m, est.east_m)
            self.s_initialised = True
        course, ground_speed = est.course_rad, est.ground_speed_m_s
        if ground_speed < self.params["PF_MIN_GSPD_M_S"]:
            # Course over ground is meaningless when barely moving: steer on heading.
            course, ground_speed = est.psi_rad, max(est.u_m_s, 0.0)
        pf = path_following.update(est.north_m, est.east_m, course, ground_speed, path, self.s_m, law_config.lapierre_gains(self.params))
        self.s_m = min(path.length_m, max(0.0, self.s_m + pf.s_dot_m_s * dt_s))
        self.cross_track_m = pf.y1_m
        complete = self.s_m >= path.length_m - self.params["MIS_END_TOL_M"]
        while self.next_waypoint < len(self.waypoint_s_m) and (
                complete or self.s_m >= self.waypoint_s_m[self.next_waypoint]):
            self.reached_seqs.append(self.waypoint_seqs[self.next_waypoint])
            self.next_waypoint += 1
        if complete:
            self.mission_state = ls.MISSION_COMPLETE
            self.events.append((SEVERITY_INFO, "mission complete"))
            self._idle()
            return
        speed_ref_m_s = self.speed_m_s
        if self.coop is not None and self.coop_session is not None:
            speed_ref_m_s = self.coop_session.speed_reference(t_s, self.s_m)
        lo_m_s, hi_m_s = law_config.speed_reference_limits_m_s(self.params)
        speed_ref_m_s = min(hi_m_s, max(lo_m_s, speed_ref_m_s))
        self.speed_ref_m_s = speed_ref_m_s
        force_N = self.surge.update(speed_ref_m_s, est.u_m_s, dt_s)
        torque_N_m = self.yaw.update(pf.yaw_rate_ref_rad_s, est.r_rad_s, est.u_m_s, dt_s)
        self._allocate(force_N, torque_N_m)

    def mission_running(self) -> bool:
        """Armed, started and not paused: the state in which the tasks steer and talk."""
        return self.armed and not self.paused and self.mission_state == ls.MISSION_ACTIVE

    def etc_check_task(self, t_s: float, dt_s: float) -> None:
        """Event-triggered communication: broadcast gamma when the trigger function is >= 0."""
        if self.coop_session is not None and self.coop is not None and self.mission_running():
            self.coop_session.check_trigger(t_s)

    def esc_command_task(self, t_s: float, dt_s: float) -> None:
        self.esc.send_raw_command(list(self.output.raw), t_s)

    def esc_monitor_task(self, t_s: float, dt_s: float) -> None:
        # ESCs silent for longer than ESC_STATUS_TMO_S: SYS_STATUS and HEARTBEAT report them (CRITICAL).
        self.esc_lost = [
            k for k in range(2)
            if k not in self.esc.esc or t_s - self.esc.esc[k].t_s > self.params["ESC_STATUS_TMO_S"]
        ]

    def on_param_changed(self, name: str) -> None:
        """A parameter was set over MAVLink: rebuild what was derived from it at start."""
        if name.startswith("SPD_"):
            self.surge = inner_loops.SurgeSpeedPI(law_config.surge_gains(self.params), self.model)
        elif name.startswith("YAW_"):
            self.yaw = law_config.yaw_rate_controller(self.params, self.model)

    # ----------------------------------------------------------- helpers
    def belief(self) -> ls.Belief:
        e = self.estimate
        return ls.Belief(
            north_m=e.north_m if e else 0.0,
            east_m=e.east_m if e else 0.0,
            psi_rad=e.psi_rad if e else 0.0,
            u_m_s=e.u_m_s if e else 0.0,
            s_m=self.s_m,
            path_length_m=self.path.length_m if self.path else 0.0,
            cross_track_m=self.cross_track_m,
            mission_state=self.mission_state,
        )

    def _idle(self) -> None:
        self.surge.reset()
        self.yaw.reset()
        self.output = ControlOutput()

    def _allocate(self, force_N: float, torque_N_m: float) -> None:
        port_N, stbd_N = allocation.allocate(force_N, torque_N_m, self.geometry)
        raw = (
            allocation.percent_to_raw(allocation.thrust_to_percent(port_N, self.calibration)),
            allocation.percent_to_raw(allocation.thrust_to_percent(stbd_N, self.calibration)),
        )
        self.output = ControlOutput(force_N, torque_N_m, raw)


def waypoint_arc_lengths_m(path: Path, waypoints_ne_m: list[tuple[float, float]]) -> list[float]:
    """Arc length at which each waypoint counts as passed: its closest point on the path.

    A filleted corner is passed at the middle of its arc. The search for waypoint k starts
    from waypoint k-1's arc length, so a lawnmower's neighbouring lanes are never confused.
    """
    out: list[float] = []
    s_prev = 0.0
    for k, (n, e) in enumerate(waypoints_ne_m):
        if k == 0:
            s = 0.0
        elif k == len(waypoints_ne_m) - 1:
            s = path.length_m
        else:
            leg_m = math.hypot(n - waypoints_ne_m[k - 1][0], e - waypoints_ne_m[k - 1][1])
            s = path.closest_s(n, e, s_hint=s_prev + leg_m / 2, window_m=leg_m)
        out.append(max(s, s_prev))
        s_prev = out[-1]
    return out


def wrap_pi(a_rad: float) -> float:
    return math.atan2(math.sin(a_rad), math.cos(a_rad))
