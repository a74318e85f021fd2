"""QGC WPL 110 mission files and their conversion to a path-following mission.

Reads: QGC WPL 110 text (the format of MAVProxy ``wp load``/``wp save`` and QGroundControl's
legacy export): a header line ``QGC WPL 110``, then one tab-separated line per item,
``index current frame command param1 param2 param3 param4 x y z autocontinue``.  Blank lines
and lines starting with ``#`` (MAVProxy's comments) are skipped.
Writes: the same text, floats in shortest round-trip form so that nothing is lost.

Mission semantics (:func:`mission_from_items`):

* Item 0 is the home position, as MAVProxy treats it (and as QGC writes it, with current=1):
  it must be a MAV_CMD_NAV_WAYPOINT (Mission Planner's command 0 is accepted too) and it is
  not part of the path.
* MAV_CMD_NAV_WAYPOINT in frames MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT and their
  _INT variants: x = latitude, y = longitude in degrees (in a file the _INT frames also carry
  degrees; degE7 is the wire encoding, handled by the mission protocol), z is ignored (a
  surface/constant-depth vehicle), param3 (pass radius) is the TURN RADIUS of the fillet at
  that waypoint, param1 (hold), param2 (acceptance radius) and param4 (yaw) are ignored.
* MAV_CMD_DO_CHANGE_SPEED (same frames or MAV_FRAME_MISSION): param2 is the speed in m/s;
  -1 means no change and -2 the default speed, as MAVLink defines.  One cruise speed per
  mission for now: the last speed set before the first waypoint, else the first speed set
  after it, else ``default_speed_m_s``.  Later speed changes are ignored.
* Any other command or frame raises ValueError naming the item.

Command and frame numbers come from pymavlink's generated common dialect, never re-declared.
Parameters: none besides the function arguments.  Pure apart from read_wpl/write_wpl file IO.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Sequence

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mission.geo import GeodeticOrigin

WPL_HEADER = "QGC WPL 110"
_FIELDS_PER_LINE = 12

_GLOBAL_FRAMES = frozenset((
    mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
))
_COMMAND_FRAMES = _GLOBAL_FRAMES | {mavlink2.MAV_FRAME_MISSION}
#: Mission Planner writes its home item with command 0; MAVProxy maps it to NAV_WAYPOINT.
_MISSION_PLANNER_HOME_COMMAND = 0
_SPEED_NO_CHANGE = -1.0
_SPEED_DEFAULT = -2.0


@dataclass(frozen=True)
class MissionItem:
    """One mission item, as in MAVLink MISSION_ITEM (x, y in degrees for global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def __post_init__(self) -> None:
        for name in ("seq", "frame", "command", "current", "autocontinue"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"MissionItem.{name} must be a non-negative int, got {value!r}")
        if self.current not in (0, 1) or self.autocontinue not in (0, 1):
            raise ValueError(f"item {self.seq}: current and autocontinue must be 0 or 1")


def _parse_int(text: str, line_no: int, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value.is_integer():
            raise ValueError(f"line {line_no}: {name} {text!r} is not an integer") from None
        return int(value)


def _parse_float(text: str, line_no: int, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"line {line_no}: {name} {text!r} is not a number") from None


def parse_wpl(text: str) -> list[MissionItem]:
    """Parse QGC WPL 110 text; ValueError with the line number on any malformed line."""
    items: list[MissionItem] = []
    header_seen = False
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not header_seen:
            if line != WPL_HEADER:
                raise ValueError(f"line {line_no}: expected header {WPL_HEADER!r}, got {line!r}")
            header_seen = True
            continue
        if not line or line.startswith("#"):
            continue
        f = line.split()
        if len(f) != _FIELDS_PER_LINE:
            raise ValueError(f"line {line_no}: expected {_FIELDS_PER_LINE} fields, "
                             f"got {len(f)}")
        seq = _parse_int(f[0], line_no, "index")
        if seq != len(items):
            raise ValueError(f"line {line_no}: index {seq} out of sequence, "
                             f"expected {len(items)}")
        ints = [_parse_int(f[i], line_no, name)
                for i, name in ((1, "current"), (2, "frame"), (3, "command"), (11, "autocontinue"))]
        floats = [_parse_float(f[i], line_no, f"field {i + 1}") for i in range(4, 11)]
        try:
            items.append(MissionItem(seq, ints[1], ints[2], ints[0], ints[3], *floats))
        except ValueError as exc:
            raise ValueError(f"line {line_no}: {exc}") from None
    if not header_seen:
        raise ValueError(f"line 1: empty file, expected header {WPL_HEADER!r}")
    return items


def read_wpl(path_or_text: str | os.PathLike[str]) -> list[MissionItem]:
    """Read a QGC WPL 110 file.

    A ``str`` that is blank, holds a newline or starts with ``QGC WPL`` is parsed as the
    file's content; any other ``str`` or ``PathLike`` is a file name.
    """
    if isinstance(path_or_text, str) and (
            not path_or_text.strip() or "\n" in path_or_text
            or path_or_text.lstrip().startswith("QGC WPL")):
        return parse_wpl(path_or_text)
    with open(path_or_text, encoding="utf-8") as fh:
        return parse_wpl(fh.read())


def _fmt_float(value: float) -> str:
    return repr(float(value))


def format_wpl(items: Sequence[MissionItem]) -> str:
    """QGC WPL 110 text for items (which must be numbered 0, 1, 2, ...)."""
    lines = [WPL_HEADER]
    for k, it in enumerate(items):
        if it.seq != k:
            raise ValueError(f"item at position {k} has seq {it.seq}: items must be sequential")
        lines.append("\t".join([
            str(it.seq), str(it.current), str(it.frame), str(it.command),
            *(_fmt_float(v) for v in (it.param1, it.param2, it.param3, it.param4,
                                      it.x, it.y, it.z)),
            str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def write_wpl(items: Sequence[MissionItem], path: str | os.PathLike[str]) -> None:
    """Write items to ``path`` as a QGC WPL 110 file."""
    text = format_wpl(items)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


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
            if speed == _SPEED_NO_CHANGE:
                continue
            if speed == _SPEED_DEFAULT:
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


def mission_to_items(mission: Mission, origin: GeodeticOrigin) -> list[MissionItem]:
    """Items for ``mission``: home (= first waypoint) at seq 0, DO_CHANGE_SPEED, waypoints."""
    geo = [origin.to_geodetic(n, e) for n, e in mission.waypoints_ne_m]
    items = [
        MissionItem(0, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT, current=1,
                    x=geo[0][0], y=geo[0][1], z=origin.alt_m),
        MissionItem(1, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_CHANGE_SPEED,
                    param1=float(mavlink2.SPEED_TYPE_GROUNDSPEED), param2=mission.speed_m_s,
                    param3=_SPEED_NO_CHANGE),
    ]
    for k, ((lat, lon), radius) in enumerate(zip(geo, mission.turn_radii_m)):
        items.append(MissionItem(k + 2, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 mavlink2.MAV_CMD_NAV_WAYPOINT, param3=radius, x=lat, y=lon))
    return items
