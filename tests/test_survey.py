"""Tests of gcs_tools.survey: lawnmower planning for a formation and its mission files."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mission.path import Arc, Line, build_path
from autopilot.mission.waypoints import Mission, mission_from_items
from gcs_tools.survey import mission_items, plan_lawnmower, write_formation_missions
from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin
from messages.wpl import format_wpl, read_wpl

LEGS, LEG_M, SPACING_M, R_M = 5, 80.0, 20.0, 10.0


def lines(path):
    return [s for s in path.segments if isinstance(s, Line)]


@pytest.mark.parametrize("spacing_m", [SPACING_M, 32.0])
@pytest.mark.parametrize("heading_deg", [0.0, 37.0])
def test_legs_have_requested_length_spacing_and_alternate(spacing_m, heading_deg):
    h = math.radians(heading_deg)
    path = build_path(*plan_lawnmower(LEGS, LEG_M, spacing_m, R_M, (3.0, -4.0), h))
    assert path.point(0.0) == pytest.approx((3.0, -4.0))
    legs = [s for s in lines(path) if abs(math.remainder(s.heading_rad - h, math.pi)) < 1e-9]
    assert len(legs) == LEGS
    right = (-math.sin(h), math.cos(h))
    for k, leg in enumerate(legs):
        assert leg.length_m == pytest.approx(LEG_M)
        expected = h if k % 2 == 0 else h + math.pi
        assert math.cos(leg.heading_rad - expected) == pytest.approx(1.0)
        across = ((leg.start_ne_m[0] - 3.0) * right[0] + (leg.start_ne_m[1] + 4.0) * right[1])
        assert across == pytest.approx(k * spacing_m)  # first turn right: lanes to the right
    arcs = [s for s in path.segments if isinstance(s, Arc)]
    arcs_per_turn = 1 if spacing_m == 2 * R_M else 2  # semicircle, or two quarter circles
    assert len(arcs) == arcs_per_turn * (LEGS - 1)
    for i, arc in enumerate(arcs):
        turn = i // arcs_per_turn
        assert arc.radius_m == pytest.approx(R_M)
        assert arc.curvature_1_m * (-1) ** turn > 0.0  # right, left, right, ...


def test_first_turn_left_puts_lanes_to_the_left():
    path = build_path(*plan_lawnmower(2, LEG_M, SPACING_M, R_M, first_turn="left"))
    assert path.point(path.length_m) == pytest.approx((0.0, -SPACING_M))
    assert path.segments[1].curvature_1_m < 0.0


@pytest.mark.parametrize("offset_m", [3.0, -3.0, 7.5, -9.0])
@pytest.mark.parametrize("first_turn", ["right", "left"])
def test_offset_path_is_exactly_offset_from_the_reference_everywhere(offset_m, first_turn):
    ref = build_path(*plan_lawnmower(LEGS, LEG_M, SPACING_M, R_M, (10.0, 5.0), 0.4,
                                     first_turn=first_turn))
    veh = build_path(*plan_lawnmower(LEGS, LEG_M, SPACING_M, R_M, (10.0, 5.0), 0.4, offset_m,
                                     first_turn))
    kinds = {type(s) for s in veh.segments}
    assert kinds == {Line, Arc}
    for s in np.linspace(0.0, veh.length_m, 3001):
        n, e = veh.point(s)
        # Positive cross-track is to the right of travel, which is where the offset goes.
        assert ref.cross_track_m(n, e) == pytest.approx(offset_m, abs=1e-9)
    assert [s.length_m for s in lines(veh)] == pytest.approx([LEG_M] * LEGS)


def test_turn_radii_shrink_inside_and_grow_outside():
    wps, radii = plan_lawnmower(3, LEG_M, SPACING_M, R_M, lateral_offset_m=2.0)
    assert radii == pytest.approx([0.0, R_M - 2.0, R_M - 2.0, R_M + 2.0, R_M + 2.0, 0.0])
    assert len(wps) == len(radii)


def test_large_offset_is_fine_when_no_turn_has_it_inside():
    # One leg has no turn: any offset is just a parallel lane, to the right of travel.
    wps, radii = plan_lawnmower(1, LEG_M, SPACING_M, R_M, lateral_offset_m=50.0)
    assert wps == [pytest.approx((0.0, 50.0)), pytest.approx((LEG_M, 50.0))]
    assert radii == [0.0, 0.0]
    # An offset of R to the left is on the outside of the right turn: its radius doubles,
    # and the path stays exactly R left of the reference all the way round.
    wps, radii = plan_lawnmower(2, LEG_M, SPACING_M, R_M, lateral_offset_m=-R_M)
    assert radii == pytest.approx([0.0, 2 * R_M, 2 * R_M, 0.0])
    ref = build_path(*plan_lawnmower(2, LEG_M, SPACING_M, R_M))
    veh = build_path(wps, radii)
    assert veh.length_m == pytest.approx(2 * LEG_M + math.pi * (2 * R_M))  # legs, semicircle of 2R
    for s in np.linspace(0.0, veh.length_m, 501):
        assert ref.cross_track_m(*veh.point(s)) == pytest.approx(-R_M, abs=1e-9)


@pytest.mark.parametrize("kw, match", [
    (dict(legs=0), "legs"),
    (dict(legs=2.0), "legs"),
    (dict(leg_length_m=0.0), "leg_length_m"),
    (dict(turn_radius_m=0.0), "turn_radius_m"),
    (dict(lane_spacing_m=15.0), "twice the turn radius"),
    (dict(lateral_offset_m=R_M), "inside of the right turn"),
    (dict(lateral_offset_m=-R_M - 1.0), "inside of the left turn"),
    (dict(first_turn="up"), "first_turn"),
    (dict(heading_rad=math.nan), "heading_rad"),
])
def test_invalid_inputs_raise(kw, match):
    args = dict(legs=LEGS, leg_length_m=LEG_M, lane_spacing_m=SPACING_M, turn_radius_m=R_M)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        plan_lawnmower(**args)


def test_formation_files_read_back_into_the_same_missions(tmp_path):
    offsets = [-3.0, 0.0, 3.0]
    origin = GeodeticOrigin(38.70, -9.20)
    paths = write_formation_missions(tmp_path / "out", offsets, legs=4, leg_length_m=LEG_M,
                                     lane_spacing_m=SPACING_M, turn_radius_m=R_M,
                                     speed_m_s=0.5, heading_rad=0.3, origin=origin)
    assert [p.name for p in paths] == ["vehicle_1.waypoints", "vehicle_2.waypoints",
                                       "vehicle_3.waypoints"]
    for path, offset in zip(paths, offsets, strict=True):
        want = Mission(*plan_lawnmower(4, LEG_M, SPACING_M, R_M, heading_rad=0.3,
                                       lateral_offset_m=offset), 0.5)
        got = mission_from_items(read_wpl(path), origin, default_speed_m_s=0.3)
        assert got.speed_m_s == want.speed_m_s
        assert got.turn_radii_m == pytest.approx(want.turn_radii_m)
        assert len(got.waypoints_ne_m) == len(want.waypoints_ne_m)
        for g, w in zip(got.waypoints_ne_m, want.waypoints_ne_m, strict=True):
            assert g == pytest.approx(w, abs=1e-6)


def test_formation_writes_nothing_if_any_vehicle_is_infeasible(tmp_path):
    with pytest.raises(ValueError, match="inside"):
        write_formation_missions(tmp_path, [0.0, 12.0], legs=3, leg_length_m=LEG_M,
                                 lane_spacing_m=SPACING_M, turn_radius_m=R_M, speed_m_s=0.5,
                                 origin=DEFAULT_ORIGIN)
    assert list(tmp_path.iterdir()) == []


def test_mission_items_layout_and_the_autopilot_reads_them_back():
    waypoints, radii, speed_m_s = [(0.0, 0.0), (60.0, 0.0), (60.0, 20.0), (0.0, 20.0)], [0, 10, 10, 0], 0.55
    items = mission_items(waypoints, radii, speed_m_s, DEFAULT_ORIGIN)
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == mavlink2.MAV_CMD_NAV_WAYPOINT and items[0].current == 1
    assert (items[0].x, items[0].y) == (items[2].x, items[2].y)
    assert items[1].command == mavlink2.MAV_CMD_DO_CHANGE_SPEED and items[1].param2 == 0.55
    back = mission_from_items(read_wpl(format_wpl(items)), DEFAULT_ORIGIN, 0.3)
    assert back.speed_m_s == speed_m_s
    assert back.turn_radii_m == radii
    for got, want in zip(back.waypoints_ne_m, waypoints, strict=True):
        assert got == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize("waypoints, radii, speed_m_s, match", [
    ([], [], 0.5, "at least one"),
    ([(0, 0)], [], 0.5, "turn radii"),
    ([(0, 0)], [-1], 0.5, "turn radii"),
    ([(0, 0)], [math.inf], 0.5, "turn radii"),
    ([(0, 0)], [0], 0.0, "speed"),
    ([(0, 0)], [0], math.nan, "speed"),
])
def test_mission_items_refuse_what_the_autopilot_would_refuse(waypoints, radii, speed_m_s, match):
    with pytest.raises(ValueError, match=match):
        mission_items(waypoints, radii, speed_m_s, DEFAULT_ORIGIN)
    with pytest.raises(ValueError, match=match):
        Mission(waypoints, radii, speed_m_s)


def test_formation_with_a_bad_speed_writes_nothing(tmp_path):
    with pytest.raises(ValueError, match="speed"):
        write_formation_missions(tmp_path, [0.0], legs=2, leg_length_m=LEG_M, lane_spacing_m=SPACING_M,
                                 turn_radius_m=R_M, speed_m_s=0.0, origin=DEFAULT_ORIGIN)
    assert list(tmp_path.iterdir()) == []
