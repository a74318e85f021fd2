"""Tests of autopilot.mission.wpl: QGC WPL 110 files and mission conversion."""

import pytest
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mission.geo import DEFAULT_ORIGIN
from autopilot.mission.wpl import (
    Mission,
    MissionItem,
    format_wpl,
    mission_from_items,
    mission_to_items,
    read_wpl,
    write_wpl,
)

WP = mavlink2.MAV_CMD_NAV_WAYPOINT
SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
GLOBAL = mavlink2.MAV_FRAME_GLOBAL
REL = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT

# As MAVProxy's "wp save" writes it (%f fields, home at 0 with current=1).
MAVPROXY_TEXT = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t38.693600\t-9.223200\t12.000000\t1\n"
    "# cruise\n"
    "1\t0\t3\t178\t1.000000\t0.500000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1\n"
    "\n"
    "2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t38.693600\t-9.223200\t0.000000\t1\n"
    "3\t0\t3\t16\t0.000000\t0.000000\t8.000000\t0.000000\t38.694500\t-9.223200\t0.000000\t1\n"
    "4\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t38.694500\t-9.222000\t0.000000\t1\n"
)


def home(**kw):
    return MissionItem(0, GLOBAL, WP, current=1, x=38.6936, y=-9.2232, **kw)


def wp(seq, north_m, east_m, radius_m=0.0, frame=REL):
    lat, lon = DEFAULT_ORIGIN.to_geodetic(north_m, east_m)
    return MissionItem(seq, frame, WP, param3=radius_m, x=lat, y=lon)


def speed(seq, speed_m_s):
    return MissionItem(seq, mavlink2.MAV_FRAME_MISSION, SPEED, param1=1.0, param2=speed_m_s)


def test_reads_mavproxy_text_with_comments_and_blank_lines():
    items = read_wpl(MAVPROXY_TEXT)
    assert [it.seq for it in items] == [0, 1, 2, 3, 4]
    assert items[0].current == 1 and items[0].z == 12.0
    assert items[1].command == SPEED and items[1].param2 == 0.5
    assert items[3].param3 == 8.0 and items[3].x == 38.6945


def test_format_then_parse_is_lossless():
    items = [home(), speed(1, 0.45), wp(2, 10.123456789, -3.3), wp(3, 100.0, 20.0, 7.5)]
    text = format_wpl(items)
    assert text.startswith("QGC WPL 110\n")
    assert all(len(line.split("\t")) == 12 for line in text.splitlines()[1:])
    assert read_wpl(text) == items


def test_write_and_read_file_by_str_and_pathlike(tmp_path):
    items = [home(), wp(1, 5.0, 5.0)]
    path = tmp_path / "m.waypoints"
    write_wpl(items, path)
    assert read_wpl(path) == items
    assert read_wpl(str(path)) == items


def test_written_file_loads_in_pymavlink_mavwp(tmp_path):
    items = [home(), speed(1, 0.6), wp(2, 0.0, 0.0), wp(3, 50.0, 0.0, 10.0)]
    path = tmp_path / "m.waypoints"
    write_wpl(items, path)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items)
    w = loader.wp(3)
    assert (w.command, w.frame, w.param3) == (WP, REL, 10.0)
    assert w.x == pytest.approx(items[3].x, abs=1e-9)


@pytest.mark.parametrize("text, match", [
    ("QGC WPL 120\n", "line 1: expected header"),
    ("", "line 1"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: expected 12 fields"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t2\t3\t1\n", "line 2: .*'abc'"),
    ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: command"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n\n2\t0\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n",
     "line 4: index 2 out of sequence"),
    ("QGC WPL 110\n0\t7\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: .*current"),
])
def test_malformed_text_raises_with_line_number(text, match):
    with pytest.raises(ValueError, match=match):
        read_wpl(text)


def test_format_rejects_non_sequential_items():
    with pytest.raises(ValueError, match="sequential"):
        format_wpl([home(), wp(2, 0.0, 0.0)])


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


def test_mission_to_items_layout_and_round_trip():
    m = Mission([(0.0, 0.0), (60.0, 0.0), (60.0, 20.0), (0.0, 20.0)], [0, 10, 10, 0], 0.55)
    items = mission_to_items(m, DEFAULT_ORIGIN)
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == WP and items[0].current == 1
    assert (items[0].x, items[0].y) == (items[2].x, items[2].y)
    assert items[1].command == SPEED and items[1].param2 == 0.55
    back = mission_from_items(read_wpl(format_wpl(items)), DEFAULT_ORIGIN, 0.3)
    assert back.speed_m_s == m.speed_m_s
    assert back.turn_radii_m == m.turn_radii_m
    for got, want in zip(back.waypoints_ne_m, m.waypoints_ne_m, strict=True):
        assert got == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize("kw, match", [
    (dict(waypoints_ne_m=[], turn_radii_m=[], speed_m_s=0.5), "at least one"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[], speed_m_s=0.5), "turn radii"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[-1], speed_m_s=0.5), "turn radii"),
    (dict(waypoints_ne_m=[(0, 0)], turn_radii_m=[0], speed_m_s=0.0), "speed"),
])
def test_mission_validates(kw, match):
    with pytest.raises(ValueError, match=match):
        Mission(**kw)


def test_mission_item_validates_integer_fields():
    with pytest.raises(ValueError, match="seq"):
        MissionItem(-1, GLOBAL, WP)
    with pytest.raises(ValueError, match="current"):
        MissionItem(0, GLOBAL, WP, current=2)
