"""Tests of messages.wpl: QGC WPL 110 files, as vehicle, ground tool and launcher read them."""

import pytest
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink2

from messages.geodesy import DEFAULT_ORIGIN
from messages.wpl import MissionItem, format_wpl, read_wpl, write_wpl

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


def test_mission_item_validates_integer_fields():
    with pytest.raises(ValueError, match="seq"):
        MissionItem(-1, GLOBAL, WP)
    with pytest.raises(ValueError, match="current"):
        MissionItem(0, GLOBAL, WP, current=2)
