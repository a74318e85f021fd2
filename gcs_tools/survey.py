"""Lawnmower survey planning for a formation of vehicles, and its QGC WPL mission files.

Reads: the survey geometry (number of legs, leg length, lane spacing, turn radius, start,
heading, side of the first turn) and each vehicle's lateral offset in the formation.
Writes: waypoint and turn-radius lists that :func:`autopilot.mission.path.build_path` turns
into the vehicle's path, their mission items (:func:`mission_items`) and
(:func:`write_formation_missions`) one QGC WPL 110 file per vehicle,
``vehicle_<i>.waypoints`` with i from 1.

Geometry.  The reference path starts at ``start_ne_m`` heading ``heading_rad``; its legs are
straight, ``leg_length_m`` long, alternate direction, and lie ``lane_spacing_m`` apart
across-track, the first lane change going to the side ``first_turn``.  Each U-turn is two
90-degree corners of radius R = ``turn_radius_m`` joined by a straight of
``lane_spacing_m - 2 R`` (a semicircle when the spacing is 2R).  The waypoints are the corners
(each R beyond the leg end), not the leg ends, so that build_path reproduces the legs exactly.

A vehicle's path is the parallel offset of the reference path by ``lateral_offset_m`` to the
RIGHT of the direction of travel, so its offset swaps side of the lane on every leg.  Its
fillets keep the reference centres: radius R - offset on right turns (the vehicle is on the
inside) and R + offset on left turns; an offset that reaches R on the inside of a turn
raises ValueError.  Because the corners are 90 degrees, every vehicle's legs keep the length
``leg_length_m`` and start and end abreast of the reference legs.

Mission items.  Item 0 is home (the first waypoint, current=1, at the origin's altitude), item
1 a MAV_CMD_DO_CHANGE_SPEED to the cruise speed (ground speed; throttle unchanged), then one
MAV_CMD_NAV_WAYPOINT per waypoint whose pass radius (param3) is the turn radius there: what
autopilot.mission.waypoints reads back into the same waypoints, radii and speed.

Safe formations.  Parallel offset paths stay ``|offset_i - offset_j|`` apart everywhere, so
write_formation_missions refuses two offsets closer than the hull beam plus its margin
(messages.hull.HullParams), which keeps the planned lanes clear of each other's hulls.

Parameters: only the function arguments.  Pure apart from the files write_formation_missions
writes.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence

from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin
from messages.hull import DEFAULT_HULL, HullParams, check_lateral_offsets
from messages.wpl import SPEED_NO_CHANGE, MissionItem, write_wpl

mav = load()

_TURN_SIDES = ("right", "left")


def plan_lawnmower(legs: int, leg_length_m: float, lane_spacing_m: float, turn_radius_m: float,
                   start_ne_m: tuple[float, float] = (0.0, 0.0), heading_rad: float = 0.0,
                   lateral_offset_m: float = 0.0, first_turn: str = "right",
                   ) -> tuple[list[tuple[float, float]], list[float]]:
    """Waypoints (north_m, east_m) and per-waypoint turn radii of one vehicle's lawnmower."""
    if isinstance(legs, bool) or not isinstance(legs, int) or legs < 1:
        raise ValueError(f"legs must be an int >= 1, got {legs!r}")
    values = {"leg_length_m": leg_length_m, "lane_spacing_m": lane_spacing_m,
              "turn_radius_m": turn_radius_m, "heading_rad": heading_rad,
              "lateral_offset_m": lateral_offset_m,
              "start north": start_ne_m[0], "start east": start_ne_m[1]}
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    if leg_length_m <= 0.0:
        raise ValueError(f"leg_length_m must be > 0, got {leg_length_m}")
    if turn_radius_m <= 0.0:
        raise ValueError(f"turn_radius_m must be > 0, got {turn_radius_m}")
    if lane_spacing_m < 2.0 * turn_radius_m:
        raise ValueError(f"lane_spacing_m {lane_spacing_m} is below twice the turn radius "
                         f"({2.0 * turn_radius_m} m): a U-turn of two fillets cannot fit")
    if first_turn not in _TURN_SIDES:
        raise ValueError(f"first_turn must be one of {_TURN_SIDES}, got {first_turn!r}")

    t_n, t_e = math.cos(heading_rad), math.sin(heading_rad)
    r_n, r_e = -t_e, t_n  # right of the first leg's direction
    across_sign = 1.0 if first_turn == "right" else -1.0
    offset = lateral_offset_m
    # The connecting legs all run across (along across_sign * right); their own right side is
    # -across_sign * t, which is where the offset moves them along the lanes.
    connect_along_m = -across_sign * offset

    def at(along_m: float, right_m: float) -> tuple[float, float]:
        return (start_ne_m[0] + along_m * t_n + right_m * r_n,
                start_ne_m[1] + along_m * t_e + right_m * r_e)

    def lane_right_m(k: int) -> float:
        # Odd lanes run backwards, so "right of travel" is -right there.
        return across_sign * k * lane_spacing_m + (offset if k % 2 == 0 else -offset)

    waypoints = [at(0.0, lane_right_m(0))]
    radii = [0.0]
    for k in range(legs - 1):
        is_right_turn = (k % 2 == 0) == (first_turn == "right")
        radius = turn_radius_m - offset if is_right_turn else turn_radius_m + offset
        if radius <= 0.0:
            side = "right" if is_right_turn else "left"
            raise ValueError(
                f"lateral offset {offset} m puts the vehicle on the inside of the {side} turn "
                f"after leg {k} at or beyond the turn radius {turn_radius_m} m")
        along = (leg_length_m + turn_radius_m if k % 2 == 0 else -turn_radius_m)
        along += connect_along_m
        waypoints.append(at(along, lane_right_m(k)))
        waypoints.append(at(along, lane_right_m(k + 1)))
        radii += [radius, radius]
    last = legs - 1
    waypoints.append(at(leg_length_m if last % 2 == 0 else 0.0, lane_right_m(last)))
    radii.append(0.0)
    return waypoints, radii


def mission_items(waypoints_ne_m: Sequence[tuple[float, float]], turn_radii_m: Sequence[float],
                  speed_m_s: float, origin: GeodeticOrigin) -> list[MissionItem]:
    """Items for a path: home (= first waypoint) at seq 0, DO_CHANGE_SPEED, waypoints.

    ValueError, before anything is built, on no waypoints, a radius count that differs, a
    radius that is not finite and >= 0, or a speed that is not finite and > 0.
    """
    radii = [float(r) for r in turn_radii_m]
    if not waypoints_ne_m:
        raise ValueError("a mission needs at least one waypoint")
    if len(radii) != len(waypoints_ne_m):
        raise ValueError(f"{len(waypoints_ne_m)} waypoints but {len(radii)} turn radii")
    if any(not (math.isfinite(r) and r >= 0.0) for r in radii):
        raise ValueError(f"turn radii must be finite and >= 0, got {radii}")
    if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise ValueError(f"mission speed must be > 0 m/s, got {speed_m_s}")
    geo = [origin.to_geodetic(float(n), float(e)) for n, e in waypoints_ne_m]
    items = [
        MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, current=1,
                    x=geo[0][0], y=geo[0][1], z=origin.alt_m),
        MissionItem(1, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED,
                    param1=float(mav.SPEED_TYPE_GROUNDSPEED), param2=speed_m_s,
                    param3=SPEED_NO_CHANGE),
    ]
    for k, ((lat, lon), radius) in enumerate(zip(geo, radii, strict=True)):
        items.append(MissionItem(k + 2, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 mav.MAV_CMD_NAV_WAYPOINT, param3=radius, x=lat, y=lon))
    return items


def write_formation_missions(out_dir: str | pathlib.Path, offsets_m: Sequence[float], *,
                             legs: int, leg_length_m: float, lane_spacing_m: float,
                             turn_radius_m: float, speed_m_s: float,
                             start_ne_m: tuple[float, float] = (0.0, 0.0),
                             heading_rad: float = 0.0, first_turn: str = "right",
                             origin: GeodeticOrigin = DEFAULT_ORIGIN, hull: HullParams = DEFAULT_HULL,
                             offsets_key: str = "offsets_m") -> list[pathlib.Path]:
    """Write ``vehicle_<i>.waypoints`` (i from 1, in the order of offsets_m) into out_dir.

    Every vehicle flies the same lawnmower at its own lateral offset, at speed_m_s.  All
    plans are validated before any file is written, among them that no two offsets are
    closer than the hull's beam plus its margin (messages.hull; the message names
    ``offsets_key``, the caller's name for the offsets).  Returns the file paths.
    """
    if not offsets_m:
        raise ValueError(f"{offsets_key} is empty: no vehicles to plan for")
    check_lateral_offsets(offsets_m, hull, offsets_key)
    missions = []
    for offset in offsets_m:
        wps, radii = plan_lawnmower(legs, leg_length_m, lane_spacing_m, turn_radius_m,
                                    start_ne_m, heading_rad, float(offset), first_turn)
        missions.append(mission_items(wps, radii, speed_m_s, origin))
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, items in enumerate(missions, start=1):
        path = out / f"vehicle_{i}.waypoints"
        write_wpl(items, path)
        paths.append(path)
    return paths
