"""Mission manager: arming, the mission, progress along its path and the mission state machine.

States (the lockstep belief's MISSION_*): IDLE until a start, ACTIVE while the path is
followed (paused or not), COMPLETE at the end of the path. A plain start runs at once,
from the leg that leads to the asked item; a cooperative start waits, IDLE, until the
fleet's common start time. Loading or clearing a mission, and disarming, stop a running
mission. Every check that can refuse a start (no mission, not armed, a start time in the
past, a partial mission) is here and only here.

Progress s (m along the path) is advanced by the control task with what path following
gives it; each waypoint whose arc length s passes is reported (`ItemReached`), and the
mission completes within MIS_END_TOL_M of the end.

`vehicle_mission` is the one function that turns accepted mission items (QGC WPL 110 / the
MAVLink mission protocol) into the vehicle's mission: the ground link and the boot
mission of `autopilot.main` both use it.

Reads: commands, the control task's progress. Writes: events into the vehicle's outbox.
Rate: the control rate (CTRL_RATE_HZ), through the control task.
Parameters: MIS_SPEED_M_S (cruise speed when the mission sets none), MIS_END_TOL_M.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.mission.path import Path, build_path
from autopilot.mission.waypoints import mission_from_items, waypoint_seqs
from autopilot.params import ParamStore
from autopilot.scheduler import US_PER_S, Task
from autopilot.subsystems.base import ACCEPTED, CommandResult, ItemReached, Outbox, refused
from messages import lockstep as ls
from messages.geodesy import GeodeticOrigin
from messages.wpl import MissionItem

#: MAV_CMD_MISSION_START's last item 0: run to the end of the mission
WHOLE_MISSION = 0
#: where a start from item 0 or 1 begins: the first item after home
FIRST_ITEM = 1


@dataclass(frozen=True)
class VehicleMission:
    """A mission as the vehicle flies it: the path, its cruise speed, and where each item lies."""

    path: Path
    speed_m_s: float
    waypoint_seqs: tuple[int, ...]     # item seq of each waypoint of the path (item 0 is home)
    waypoint_s_m: tuple[float, ...]    # arc length at which each waypoint counts as passed
    item_count: int                    # items in the mission protocol's sense, home included


def vehicle_mission(items: Sequence[MissionItem], origin: GeodeticOrigin, cruise_speed_m_s: float) -> VehicleMission:
    """The vehicle's mission from accepted mission items; ValueError says why it cannot be flown."""
    m = mission_from_items(items, origin, cruise_speed_m_s)
    path = build_path(m.waypoints_ne_m, m.turn_radii_m)
    return VehicleMission(path, m.speed_m_s, tuple(waypoint_seqs(items)),
                          tuple(waypoint_arc_lengths_m(path, m.waypoints_ne_m)), len(items))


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


@dataclass(frozen=True)
class MissionStatus:
    armed: bool
    state: int                 # ls.MISSION_IDLE / ACTIVE / COMPLETE
    paused: bool
    loaded: bool               # a mission is loaded
    s_m: float                 # progress along the path
    path_length_m: float       # 0 without a mission


class MissionManager:
    def __init__(self, params: ParamStore, outbox: Outbox) -> None:
        self._params = params
        self._outbox = outbox
        self._armed = False
        self._paused = False
        self._state = ls.MISSION_IDLE
        self._mission: VehicleMission | None = None
        self._cruise_speed_m_s = params["MIS_SPEED_M_S"]
        self._s_m = 0.0
        self._s_initialised = False
        self._next_waypoint = 0
        self._start_at_s: float | None = None  # a cooperative start not yet reached
        self._now_s = 0.0
        self._resumed = False  # s is re-acquired after a reboot: the waypoints behind it were passed

    # ------------------------------------------------------------ queries
    @property
    def path(self) -> Path | None:
        return self._mission.path if self._mission is not None else None

    @property
    def path_length_m(self) -> float:
        return self._mission.path.length_m if self._mission is not None else 0.0

    @property
    def cruise_speed_m_s(self) -> float:
        return self._cruise_speed_m_s

    @property
    def s_m(self) -> float:
        return self._s_m

    @property
    def leg_index(self) -> int | None:
        """The leg the vehicle is on, 0-based (leg k runs from waypoint k to waypoint k + 1 of
        the path), counted by the waypoints passed; None without a mission of two waypoints."""
        if self._mission is None or len(self._mission.waypoint_s_m) < 2:
            return None
        return min(max(self._next_waypoint - 1, 0), len(self._mission.waypoint_s_m) - 2)

    def running(self) -> bool:
        """Armed, started and not paused: the state in which the tasks steer and talk."""
        return self._armed and not self._paused and self._state == ls.MISSION_ACTIVE

    def status(self) -> MissionStatus:
        return MissionStatus(self._armed, self._state, self._paused, self._mission is not None,
                             self._s_m, self.path_length_m)

    # ------------------------------------------------------------ commands
    def arm(self) -> CommandResult:
        self._armed = True
        self._outbox.info("armed")
        return ACCEPTED

    def disarm(self) -> CommandResult:
        """Thrusters off; a running mission stops (a new start begins it again)."""
        self._armed = False
        if self._state == ls.MISSION_ACTIVE:
            self._state = ls.MISSION_IDLE
        self._start_at_s = None
        self._paused = False
        self._outbox.info("disarmed")
        return ACCEPTED

    def load(self, mission: VehicleMission) -> CommandResult:
        """Replace the mission; a running mission stops and waits for a new start."""
        self._mission = mission
        self._cruise_speed_m_s = mission.speed_m_s
        self._s_m = 0.0
        self._s_initialised = False
        self._state = ls.MISSION_IDLE
        self._paused = False
        self._start_at_s = None
        self._next_waypoint = 0
        return ACCEPTED

    def clear(self) -> CommandResult:
        self._mission = None
        self._state = ls.MISSION_IDLE
        self._paused = False
        self._start_at_s = None
        return ACCEPTED

    def start_refusal(self, at_s: float | None = None) -> CommandResult:
        """Why a start (at simulated time ``at_s``, or now) cannot happen, or ACCEPTED."""
        if self._mission is None:
            return refused("no mission")
        if not self._armed:
            return refused("not armed")
        if at_s is not None and at_s < self._now_s:
            return refused(f"start time {at_s:.2f} s is in the past (now {self._now_s:.2f} s)")
        return ACCEPTED

    def start(self, first_seq: int = 0, last_seq: int = WHOLE_MISSION) -> CommandResult:
        """Run the mission from item ``first_seq`` (0 or 1: from the start) to its end."""
        verdict = self.start_refusal()
        if not verdict.accepted or self._mission is None:
            return verdict
        m = self._mission
        if last_seq not in (WHOLE_MISSION, m.item_count - 1) or not 0 <= first_seq < m.item_count:
            return refused("partial missions are not supported")
        self._next_waypoint = 0
        self._s_m = 0.0
        self._s_initialised = False
        for k, seq in enumerate(m.waypoint_seqs):
            if seq >= first_seq:
                break
            # Start on the leg that leads to item first_seq.
            self._next_waypoint = k + 1
            self._s_m = m.waypoint_s_m[k]
            self._s_initialised = True
        self._paused = False
        self._state = ls.MISSION_ACTIVE
        self._outbox.info(f"mission started at item {max(first_seq, FIRST_ITEM)}")
        return ACCEPTED

    def start_cooperative(self, start_s: float) -> CommandResult:
        """Run the mission from the start at simulated time ``start_s`` (the fleet's common start)."""
        verdict = self.start_refusal(start_s)
        if not verdict.accepted:
            return verdict
        self._wait_for_start(start_s)
        self._outbox.info(f"cooperative start at t={start_s:.2f} s")
        return ACCEPTED

    def _wait_for_start(self, start_s: float) -> None:
        """Idle until ``start_s``, progress to be taken from navigation at the first control step."""
        self._state = ls.MISSION_IDLE
        self._s_m = 0.0
        self._s_initialised = False
        self._next_waypoint = 0
        self._paused = False
        self._start_at_s = start_s

    def resume_cooperative(self, start_s: float) -> CommandResult:
        """After a reboot: the cooperative mission that started (or starts) at ``start_s`` runs
        on from where navigation puts the vehicle on the path, at the first control step."""
        if self._mission is None:
            return refused("no mission")
        self._armed = True
        self._wait_for_start(start_s)
        self._resumed = True
        self._outbox.info(f"resuming the cooperative mission started at t={start_s:.2f} s")
        return ACCEPTED

    def pause(self) -> CommandResult:
        if self._state != ls.MISSION_ACTIVE:
            return refused("no mission running")
        self._paused = True
        self._outbox.info("mission paused")
        return ACCEPTED

    def resume(self) -> CommandResult:
        if self._state != ls.MISSION_ACTIVE or not self._paused:
            return refused("mission is not paused")
        self._paused = False
        self._outbox.info("mission continued")
        return ACCEPTED

    # ------------------------------------------------- the control task's side
    def poll_start(self, t_s: float) -> None:
        """A cooperative start whose time has come begins now."""
        if self._start_at_s is not None and self._state == ls.MISSION_IDLE and t_s >= self._start_at_s:
            self._start_at_s = None
            self._state = ls.MISSION_ACTIVE
            self._outbox.info("cooperative mission running")

    def progress_m(self, north_m: float, east_m: float) -> float:
        """Progress s; on the first step of a start, the path point closest to the vehicle."""
        if not self._s_initialised and self._mission is not None:
            self._s_m = self._mission.path.closest_s(north_m, east_m)
            self._s_initialised = True
            if self._resumed:
                # Items behind the vehicle were reached before the reboot (and reported then).
                self._resumed = False
                m = self._mission
                while self._next_waypoint < len(m.waypoint_s_m) and m.waypoint_s_m[self._next_waypoint] < self._s_m:
                    self._next_waypoint += 1
        return self._s_m

    def advance(self, ds_m: float) -> bool:
        """Move s by ``ds_m`` along the path, report the waypoints passed; True once complete."""
        m = self._mission
        if m is None:
            return False
        self._s_m = min(m.path.length_m, max(0.0, self._s_m + ds_m))
        complete = self._s_m >= m.path.length_m - self._params["MIS_END_TOL_M"]
        while self._next_waypoint < len(m.waypoint_s_m) and (
                complete or self._s_m >= m.waypoint_s_m[self._next_waypoint]):
            self._outbox.post(ItemReached(m.waypoint_seqs[self._next_waypoint]))
            self._next_waypoint += 1
        if complete:
            self._state = ls.MISSION_COMPLETE
            self._outbox.info("mission complete")
        return complete

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return []  # progress moves with the control task (guidance)

    def on_tick(self, tick: ls.Tick) -> None:
        self._now_s = tick.t_us / US_PER_S

    def on_param_changed(self, name: str) -> None:
        pass
