"""Tests of autopilot.mission.waypoints: the autopilot's reading of mission items."""

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mission.waypoints import Mission, mission_from_items, waypoint_seqs
from messages.geodesy import DEFAULT_ORIGIN
from messages.wpl import MissionItem, read_wpl

from .test_wpl import GLOBAL, MAVPROXY_TEXT, REL, SPEED, WP, home, speed, wp


def test_mission_from_mavproxy_file_skips_home_and_uses_pass_radius_as_turn_radius():
    m = mission_from_items(read_wpl(MAVPROXY_TEXT), DEFAULT_ORIGIN, default_speed_m_s=0.3)
    assert m.speed_m_s == 0.5
    assert m.turn_radii_m == [0.0, 8.0, 0.0]
    assert len(m.waypoints_ne_m) == 3
    assert m.waypoints_ne_m[0] == pytest.approx((0.0, 0.0), abs=1e-6)
    north, east = m.waypoints_ne_m[1]
    assert north == pytest.approx(100.0, abs=0.5) and east == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("frame", [mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                   mavlink2.MAV_FRAME_GLOBAL_INT,
                                   mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT])
def test_all_global_frames_are_accepted_for_waypoints(frame):
    m = mission_from_items([home(), wp(1, 30.0, 40.0, frame=frame)], DEFAULT_ORIGIN, 0.4)
    assert m.waypoints_ne_m[0] == pytest.approx((30.0, 40.0), abs=1e-6)


def test_speed_is_last_set_before_first_waypoint():
    items = [home(), speed(1, 0.3), speed(2, 0.6), wp(3, 0, 0), speed(4, 0.9), wp(5, 10, 0)]
    assert mission_from_items(items, DEFAULT_ORIGIN, 0.4).speed_m_s == 0.6


def test_speed_falls_back_to_first_set_after_then_default():
    items = [home(), wp(1, 0, 0), speed(2, 0.7), speed(3, 0.2), wp(4, 10, 0)]
    assert mission_from_items(items, DEFAULT_ORIGIN, 0.4).speed_m_s == 0.7
    assert mission_from_items([home(), wp(1, 0, 0)], DEFAULT_ORIGIN, 0.4).speed_m_s == 0.4


def test_speed_minus_one_is_no_change_and_minus_two_is_default():
    items = [home(), speed(1, 0.6), speed(2, -1.0), wp(3, 0, 0)]
    assert mission_from_items(items, DEFAULT_ORIGIN, 0.4).speed_m_s == 0.6
    items = [home(), speed(1, 0.6), speed(2, -2.0), wp(3, 0, 0)]
    assert mission_from_items(items, DEFAULT_ORIGIN, 0.4).speed_m_s == 0.4


@pytest.mark.parametrize("bad, match", [
    (MissionItem(2, GLOBAL, mavlink2.MAV_CMD_NAV_LOITER_UNLIM, x=38.69, y=-9.22),
     "item 2 .*unsupported command"),
    (MissionItem(2, mavlink2.MAV_FRAME_LOCAL_NED, WP, x=1.0, y=2.0), "item 2 .*unsupported frame"),
    (MissionItem(2, REL, WP, param3=-5.0, x=38.69, y=-9.22), "item 2 .*turn radius"),
    (MissionItem(2, REL, WP, x=95.0, y=-9.22), "item 2 .*latitude"),
    (MissionItem(2, mavlink2.MAV_FRAME_MISSION, SPEED, param2=0.0), "item 2 .*speed"),
])
def test_unsupported_items_raise_naming_the_item(bad, match):
    with pytest.raises(ValueError, match=match):
        mission_from_items([home(), wp(1, 0, 0), bad], DEFAULT_ORIGIN, 0.4)


def test_mission_without_waypoints_or_home_raises():
    with pytest.raises(ValueError, match="no waypoints"):
        mission_from_items([home(), speed(1, 0.5)], DEFAULT_ORIGIN, 0.4)
    with pytest.raises(ValueError, match="empty"):
        mission_from_items([], DEFAULT_ORIGIN, 0.4)
    with pytest.raises(ValueError, match="home"):
        mission_from_items([speed(0, 0.5), wp(1, 0, 0)], DEFAULT_ORIGIN, 0.4)


@pytest.mark.parametrize("kw, match", [
    (dict(waypoints_ne_m=[], turn_radii_m=[], speed_m_s=0.5), "at least one"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[], speed_m_s=0.5), "turn radii"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[-1], speed_m_s=0.5), "turn radii"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[0], speed_m_s=0.0), "speed"),
])
def test_mission_validates(kw, match):
    with pytest.raises(ValueError, match=match):
        Mission(**kw)


def test_waypoint_seqs_are_the_items_of_the_path_in_order():
    items = [home(), speed(1, 0.5), wp(2, 0, 0), speed(3, 0.6), wp(4, 10, 0), wp(5, 10, 10)]
    seqs = waypoint_seqs(items)
    assert seqs == [2, 4, 5]
    assert len(seqs) == len(mission_from_items(items, DEFAULT_ORIGIN, 0.4).waypoints_ne_m)
