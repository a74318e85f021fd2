"""The autopilot's meaning of a mission: waypoints, turn radii and a cruise speed to follow.

Reads: MAVLink mission items (messages.wpl.MissionItem, as a QGC WPL 110 file or the mission
protocol gives them) and the geodetic origin of the local frame.
Writes: a :class:`Mission` in local north/east metres, which autopilot.mission.path turns into
the path the vehicle follows, and the item seq of each of its waypoints (MISSION_CURRENT).

How items are read (:func:`mission_from_items`):

* Item 0 is the home position, as MAVProxy treats it (and as QGC writes it, with current=1):
  it must be a MAV_CMD_NAV_WAYPOINT (Mission Planner's command 0 is accepted too) and it is
  not part of the path.
* MAV_CMD_NAV_WAYPOINT in frames MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT and their
  _INT variants: x = latitude, y = longitude in degrees, z is ignored (a surface/constant-depth
  vehicle), param3 (pass radius) is the TURN RADIUS of the fillet at that waypoint, param1
  (hold), param2 (acceptance radius) and param4 (yaw) are ignored.
* MAV_CMD_DO_CHANGE_SPEED (same frames or MAV_FRAME_MISSION): param2 is the speed in m/s;
  SPEED_NO_CHANGE and SPEED_DEFAULT are MAVLink's reserved values.  One cruise speed per
  mission for now: the last speed set before the first waypoint, else the first speed set
  after it, else ``default_speed_m_s``.  Later speed changes are ignored.
* Any other command or frame raises ValueError naming the item.

Command and frame numbers come from pymavlink's generated common dialect, never re-declared.
Parameters: none besides the function arguments (the caller passes MIS_SPEED_M_S as the
default speed).  Pure: no IO.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from messages.geodesy import GeodeticOrigin
from messages.wpl import SPEED_DEFAULT, SPEED_NO_CHANGE, MissionItem

_GLOBAL_FRAMES = frozenset((
    mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
))
_COMMAND_FRAMES = _GLOBAL_FRAMES | {mavlink2.MAV_FRAME_MISSION}
#: Mission Planner writes its home item with command 0; MAVProxy maps it to NAV_WAYPOINT.
_MISSION_PLANNER_HOME_COMMAND = 0


@dataclass
class Mission:
    """A path-following mission in local NED: waypoints, one turn radius each, cruise speed.

    The lists are normalised to lists of floats, so missions built from tuples compare equal.
    """

    waypoints_ne_m: list[tuple[float, float]]
    turn_radii_m: list[float]
    speed_m_s: float

    def __post_init__(self) -> None:
        self.waypoints_ne_m = [(float(n), float(e)) for n, e in self.waypoints_ne_m]
        self.turn_radii_m = [float(r) for r in self.turn_radii_m]
        if not self.waypoints_ne_m:
            raise ValueError("a mission needs at least one waypoint")
        if len(self.turn_radii_m) != len(self.waypoints_ne_m):
            raise ValueError(f"{len(self.waypoints_ne_m)} waypoints but "
                             f"{len(self.turn_radii_m)} turn radii")
        if any(not (math.isfinite(r) and r >= 0.0) for r in self.turn_radii_m):
            raise ValueError(f"turn radii must be finite and >= 0, got {self.turn_radii_m}")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0.0):
            raise ValueError(f"mission speed must be > 0 m/s, got {self.speed_m_s}")


def _item_name(item: MissionItem) -> str:
    return f"item {item.seq} (command {item.command}, frame {item.frame})"


def mission_from_items(items: Sequence[MissionItem], origin: GeodeticOrigin,
                       default_speed_m_s: float) -> Mission:
    """Mission in the local frame of ``origin`` from QGC/MAVProxy items (item 0 = home)."""
    if not items:
        raise ValueError("empty mission: expected at least a home item")
    home = items[0]
    if home.command not in (mavlink2.MAV_CMD_NAV_WAYPOINT, _MISSION_PLANNER_HOME_COMMAND):
        raise ValueError(f"{_item_name(home)}: item 0 is home and must be a NAV_WAYPOINT")
    waypoints: list[tuple[float, float]] = []
    radii: list[float] = []
    speed_before_first_wp: float | None = None
    speed_after_first_wp: float | None = None
    for item in items[1:]:
        if item.command == mavlink2.MAV_CMD_NAV_WAYPOINT:
            if item.frame not in _GLOBAL_FRAMES:
                raise ValueError(f"{_item_name(item)}: unsupported frame for a waypoint")
            try:
                waypoints.append(origin.to_local_ne(item.x, item.y))
            except ValueError as exc:
                raise ValueError(f"{_item_name(item)}: {exc}") from None
            radius = item.param3
            if not (math.isfinite(radius) and radius >= 0.0):
                raise ValueError(f"{_item_name(item)}: pass radius (turn radius) must be "
                                 f">= 0 m, got {radius}")
            radii.append(radius)
        elif item.command == mavlink2.MAV_CMD_DO_CHANGE_SPEED:
            if item.frame not in _COMMAND_FRAMES:
                raise ValueError(f"{_item_name(item)}: unsupported frame for DO_CHANGE_SPEED")
            speed = item.param2
            if speed == SPEED_NO_CHANGE:
                continue
            if speed == SPEED_DEFAULT:
                speed = default_speed_m_s
            elif not (math.isfinite(speed) and speed > 0.0):
                raise ValueError(f"{_item_name(item)}: speed must be > 0 m/s, got {speed}")
            if not waypoints:
                speed_before_first_wp = speed
            elif speed_after_first_wp is None:
                speed_after_first_wp = speed
        else:
            raise ValueError(f"{_item_name(item)}: unsupported command")
    if not waypoints:
        raise ValueError("mission has no waypoints after the home item")
    if speed_before_first_wp is not None:
        speed = speed_before_first_wp
    elif speed_after_first_wp is not None:
        speed = speed_after_first_wp
    else:
        speed = default_speed_m_s
    return Mission(waypoints, radii, speed)


def waypoint_seqs(items: Sequence[MissionItem]) -> list[int]:
    """Item seq of each waypoint of the path that ``mission_from_items`` builds, in order."""
    return [it.seq for it in items[1:] if it.command == mavlink2.MAV_CMD_NAV_WAYPOINT]
