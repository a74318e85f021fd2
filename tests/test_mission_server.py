"""Tests of autopilot.mavlink.mission_server: the MAVLink mission protocol, vehicle side.

A pymavlink packer plays the GCS.  Every message to the server is packed by the GCS and
parsed by the vehicle, and every reply packed by the vehicle and parsed by the GCS, so the
wire encoding of each message is exercised.
"""

import math
import struct

import pytest

from autopilot.mavlink.mission_server import MAX_MISSION_RANGE_M, MISSION_TOTAL_NO_MISSION, MissionServer
from autopilot.mission.waypoints import mission_from_items
from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN
from messages.wpl import MissionItem, parse_wpl

mav = load()

VEHICLE = (3, mav.MAV_COMP_ID_AUTOPILOT1)
GCS = (255, 190)
OTHER_GCS = (254, 190)
TIMEOUT_S = 1.5
RETRIES = 5
DEFAULT_SPEED_M_S = 0.5
MISSION = mav.MAV_MISSION_TYPE_MISSION
WP = mav.MAV_CMD_NAV_WAYPOINT
SPEED = mav.MAV_CMD_DO_CHANGE_SPEED
REL_INT = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
METRES_PER_DEG_LAT = 111_000.0

# MAVProxy-style mission: home at 0 (current=1), a speed item, waypoints.  Coordinates have
# 7 decimals and params are float32-exact, so the wire carries them without loss.
WPL_TEXT = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t38.6936000\t-9.2232000\t12.0\t1\n"
    "1\t0\t2\t178\t1\t0.5\t-1\t0\t0\t0\t0\t1\n"
    "2\t0\t3\t16\t0\t0\t0\t0\t38.6936000\t-9.2232000\t0\t1\n"
    "3\t0\t3\t16\t0\t0\t8\t0\t38.6945123\t-9.2232000\t0\t1\n"
    "4\t0\t6\t16\t0\t0\t0\t0\t38.6945123\t-9.2220457\t0\t1\n"
)
MISSION_ITEMS = parse_wpl(WPL_TEXT)
OLD_ITEMS = parse_wpl(
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t38.6936\t-9.2232\t0\t1\n"
    "1\t0\t3\t16\t0\t0\t0\t0\t38.6940\t-9.2232\t0\t1\n"
)


def f32(value):
    """The value a float32 wire field carries."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def validate(items):
    try:
        mission_from_items(items, DEFAULT_ORIGIN, DEFAULT_SPEED_M_S)
    except ValueError as exc:
        return str(exc)
    return None


class Link:
    """Both ends of the wire: GCS and vehicle packers/parsers."""

    def __init__(self):
        self.vehicle_out = mav.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self.vehicle_in = mav.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self.gcs = {}

    def _gcs(self, src):
        if src not in self.gcs:
            self.gcs[src] = (mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1]),
                             mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
        return self.gcs[src]

    @staticmethod
    def _through(msg, packer, parser):
        parsed = parser.parse_buffer(msg.pack(packer))
        assert parsed is not None and len(parsed) == 1
        out = parsed[0]
        assert out.get_type() == msg.get_type()
        for name, ftype in zip(msg.fieldnames, msg.fieldtypes, strict=True):
            sent, got = getattr(msg, name), getattr(out, name)
            if ftype == "float":
                sent = f32(sent)
            if isinstance(sent, float) and math.isnan(sent):
                assert math.isnan(got), name
            else:
                assert got == sent, name
        return out

    def to_vehicle(self, msg, src=GCS):
        return self._through(msg, self._gcs(src)[0], self.vehicle_in)

    def to_gcs(self, msg, src=GCS):
        return self._through(msg, self.vehicle_out, self._gcs(src)[1])


@pytest.fixture
def link():
    return Link()


@pytest.fixture
def server():
    return MissionServer(VEHICLE[0], VEHICLE[1], DEFAULT_ORIGIN, validate,
                         retry_timeout_s=TIMEOUT_S, max_retries=RETRIES)


def send(server, link, msg, now_s=0.0, src=GCS):
    replies = server.handle(link.to_vehicle(msg, src), now_s)
    return [link.to_gcs(r, src) for r in replies]


def poll(server, link, now_s, src=GCS):
    return [link.to_gcs(r, src) for r in server.poll(now_s)]


def count_msg(n, target=VEHICLE, mission_type=MISSION):
    return mav.MAVLink_mission_count_message(target[0], target[1], n, mission_type)


def item_int(item, target=VEHICLE, mission_type=MISSION, x=None, y=None):
    located = item.command == WP
    return mav.MAVLink_mission_item_int_message(
        target[0], target[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        round(item.x * 1e7) if x is None and located else (int(item.x) if x is None else x),
        round(item.y * 1e7) if y is None and located else (int(item.y) if y is None else y),
        item.z, mission_type)


def item_float(item, target=VEHICLE):
    return mav.MAVLink_mission_item_message(
        target[0], target[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, MISSION)


def assert_request(reply, seq, to=GCS):
    assert reply.get_type() == "MISSION_REQUEST_INT"
    assert (reply.target_system, reply.target_component) == to
    assert reply.seq == seq and reply.mission_type == MISSION


def assert_ack(reply, result, to=GCS):
    assert reply.get_type() == "MISSION_ACK"
    assert (reply.target_system, reply.target_component) == to
    assert reply.type == result


def upload(server, link, items, make=item_int, now_s=0.0, src=GCS):
    """Upload items answering each request; returns the final replies."""
    replies = send(server, link, count_msg(len(items)), now_s, src)
    for item in items:
        assert_request(replies[-1], item.seq, src)
        replies = send(server, link, make(item), now_s, src)
    return replies


def loaded(link, items=OLD_ITEMS):
    s = MissionServer(VEHICLE[0], VEHICLE[1], DEFAULT_ORIGIN, validate,
                      retry_timeout_s=TIMEOUT_S, max_retries=RETRIES)
    assert_ack(upload(s, link, items)[-1], mav.MAV_MISSION_ACCEPTED)
    return s


# ------------------------------------------------------------------ upload
def test_upload_with_mission_item_int_stores_items_in_degrees(server, link):
    replies = upload(server, link, MISSION_ITEMS)
    assert len(replies) == 1
    assert_ack(replies[0], mav.MAV_MISSION_ACCEPTED)
    assert server.items == MISSION_ITEMS  # degE7 / 1e7 gives back the 7-decimal degrees
    assert server.items[3].x == 38.6945123 and server.items[4].y == -9.2220457
    assert server.generation == 1 and server.current_seq == 0
    assert server.mission_state == mav.MISSION_STATE_NOT_STARTED


def test_upload_with_legacy_mission_item_is_requested_with_request_int(server, link):
    replies = upload(server, link, MISSION_ITEMS, make=item_float)
    assert_ack(replies[-1], mav.MAV_MISSION_ACCEPTED)
    assert [(it.x, it.y) for it in server.items] == [(f32(it.x), f32(it.y)) for it in MISSION_ITEMS]
    assert [it.command for it in server.items] == [it.command for it in MISSION_ITEMS]
    assert server.generation == 1


def test_count_zero_clears_the_mission(link):
    server = loaded(link)
    assert_ack(send(server, link, count_msg(0))[0], mav.MAV_MISSION_ACCEPTED)
    assert server.items == [] and server.generation == 2


def test_count_larger_than_max_items_is_no_space(link):
    server = loaded(link)
    reply = send(server, link, count_msg(server.max_items + 1))
    assert_ack(reply[0], mav.MAV_MISSION_NO_SPACE)
    assert server.items == OLD_ITEMS and server.generation == 1


def test_duplicate_item_is_ignored(server, link):
    send(server, link, count_msg(len(MISSION_ITEMS)))
    send(server, link, item_int(MISSION_ITEMS[0]))
    send(server, link, item_int(MISSION_ITEMS[1]))
    assert send(server, link, item_int(MISSION_ITEMS[1])) == []
    assert send(server, link, item_int(MISSION_ITEMS[0])) == []
    for item in MISSION_ITEMS[2:]:
        replies = send(server, link, item_int(item))
    assert_ack(replies[-1], mav.MAV_MISSION_ACCEPTED)
    assert server.items == MISSION_ITEMS


def test_out_of_sequence_item_re_requests_expected_then_gives_invalid_sequence(link):
    server = loaded(link)
    send(server, link, count_msg(len(MISSION_ITEMS)))
    send(server, link, item_int(MISSION_ITEMS[0]))
    for _ in range(RETRIES):
        replies = send(server, link, item_int(MISSION_ITEMS[3]))
        assert len(replies) == 1
        assert_request(replies[0], 1)
    assert_ack(send(server, link, item_int(MISSION_ITEMS[3]))[0], mav.MAV_MISSION_INVALID_SEQUENCE)
    assert server.items == OLD_ITEMS and server.generation == 1


def test_upload_stopped_half_way_re_requests_at_timeout_then_cancels(link):
    server = loaded(link)
    t0 = 100.0
    send(server, link, count_msg(len(MISSION_ITEMS)), t0)
    send(server, link, item_int(MISSION_ITEMS[0]), t0)
    send(server, link, item_int(MISSION_ITEMS[1]), t0)  # then the GCS goes quiet
    assert poll(server, link, t0 + TIMEOUT_S - 0.01) == []
    for k in range(1, RETRIES + 1):
        replies = poll(server, link, t0 + k * TIMEOUT_S)
        assert len(replies) == 1
        assert_request(replies[0], 2)
        assert poll(server, link, t0 + k * TIMEOUT_S + 0.1) == []
    replies = poll(server, link, t0 + (RETRIES + 1) * TIMEOUT_S)
    assert len(replies) == 1
    assert_ack(replies[0], mav.MAV_MISSION_OPERATION_CANCELLED)
    assert server.items == OLD_ITEMS and server.generation == 1
    assert poll(server, link, t0 + 100.0) == []
    # A late item after the give-up is refused, not stored.
    assert_ack(send(server, link, item_int(MISSION_ITEMS[2]), t0 + 101.0)[0], mav.MAV_MISSION_ERROR)
    assert server.items == OLD_ITEMS


def test_item_answering_re_request_resets_the_retry_count(server, link):
    send(server, link, count_msg(len(MISSION_ITEMS)), 0.0)
    now = 0.0
    for item in MISSION_ITEMS:
        for _ in range(RETRIES):  # every item needs all the re-requests: still fine
            now += TIMEOUT_S
            assert_request(poll(server, link, now)[0], item.seq)
        replies = send(server, link, item_int(item), now)
    assert_ack(replies[-1], mav.MAV_MISSION_ACCEPTED)


def test_new_count_from_same_gcs_restarts_upload(link):
    server = loaded(link)
    send(server, link, count_msg(len(MISSION_ITEMS)))
    send(server, link, item_int(MISSION_ITEMS[0]))
    assert_request(send(server, link, count_msg(len(MISSION_ITEMS)))[0], 0)
    assert_ack(upload(server, link, MISSION_ITEMS)[-1], mav.MAV_MISSION_ACCEPTED)
    assert server.items == MISSION_ITEMS and server.generation == 2


def test_other_gcs_is_denied_while_an_upload_runs(link):
    server = loaded(link)
    send(server, link, count_msg(len(MISSION_ITEMS)))
    for msg in (count_msg(2), item_int(MISSION_ITEMS[0]),
                mav.MAVLink_mission_clear_all_message(VEHICLE[0], VEHICLE[1], MISSION),
                mav.MAVLink_mission_request_list_message(VEHICLE[0], VEHICLE[1], MISSION)):
        assert_ack(send(server, link, msg, src=OTHER_GCS)[0], mav.MAV_MISSION_DENIED, to=OTHER_GCS)
    assert server.items == OLD_ITEMS
    for item in MISSION_ITEMS:
        replies = send(server, link, item_int(item))
    assert_ack(replies[-1], mav.MAV_MISSION_ACCEPTED)


def test_gcs_ack_during_upload_cancels_it_and_keeps_old_mission(link):
    server = loaded(link)
    send(server, link, count_msg(len(MISSION_ITEMS)))
    send(server, link, item_int(MISSION_ITEMS[0]))
    cancel = mav.MAVLink_mission_ack_message(VEHICLE[0], VEHICLE[1],
                                             mav.MAV_MISSION_OPERATION_CANCELLED, MISSION)
    assert send(server, link, cancel) == []
    assert poll(server, link, 10 * TIMEOUT_S) == []
    assert server.items == OLD_ITEMS and server.generation == 1


def test_lost_final_ack_is_repeated_when_gcs_resends_last_item(server, link):
    upload(server, link, MISSION_ITEMS)
    replies = send(server, link, item_int(MISSION_ITEMS[-1]))
    assert_ack(replies[0], mav.MAV_MISSION_ACCEPTED)
    assert server.generation == 1


def _bad(seq, **changes):
    base = MISSION_ITEMS[seq]
    fields = {k: getattr(base, k) for k in base.__dataclass_fields__}
    fields.update(changes)
    return MissionItem(**fields)


FAR_LAT_DEG = 38.6936 + 1.1 * MAX_MISSION_RANGE_M / METRES_PER_DEG_LAT
FAR_LON_DEG = -9.2232 + 1.5 * MAX_MISSION_RANGE_M / METRES_PER_DEG_LAT


@pytest.mark.parametrize("name, msg_for, result", [
    ("waypoint in local frame",
     lambda: item_int(_bad(2, frame=mav.MAV_FRAME_LOCAL_NED)), mav.MAV_MISSION_UNSUPPORTED_FRAME),
    ("speed in body frame",
     lambda: item_int(_bad(1, frame=mav.MAV_FRAME_BODY_FRD)), mav.MAV_MISSION_UNSUPPORTED_FRAME),
    ("land command", lambda: item_int(_bad(2, command=mav.MAV_CMD_NAV_LAND)),
     mav.MAV_MISSION_UNSUPPORTED),
    ("latitude beyond 90", lambda: item_int(_bad(2), x=910_000_000), mav.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude beyond 180", lambda: item_int(_bad(2), y=-1_810_000_000),
     mav.MAV_MISSION_INVALID_PARAM6_Y),
    ("latitude too far from origin", lambda: item_int(_bad(2, x=FAR_LAT_DEG)),
     mav.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude too far from origin", lambda: item_int(_bad(2, y=FAR_LON_DEG)),
     mav.MAV_MISSION_INVALID_PARAM6_Y),
    ("legacy NaN latitude", lambda: item_float(_bad(2, x=math.nan)), mav.MAV_MISSION_INVALID_PARAM5_X),
    ("legacy infinite longitude", lambda: item_float(_bad(2, y=math.inf)),
     mav.MAV_MISSION_INVALID_PARAM6_Y),
    ("negative turn radius", lambda: item_int(_bad(3, param3=-1.0)), mav.MAV_MISSION_INVALID_PARAM3),
    ("NaN turn radius", lambda: item_int(_bad(3, param3=math.nan)), mav.MAV_MISSION_INVALID_PARAM3),
    ("zero speed", lambda: item_int(_bad(1, param2=0.0)), mav.MAV_MISSION_INVALID_PARAM2),
    ("NaN speed", lambda: item_int(_bad(1, param2=math.nan)), mav.MAV_MISSION_INVALID_PARAM2),
    ("fence item", lambda: item_int(_bad(2), mission_type=mav.MAV_MISSION_TYPE_FENCE),
     mav.MAV_MISSION_UNSUPPORTED),
])
def test_bad_item_is_refused_with_its_code_and_old_mission_kept(link, name, msg_for, result):
    server = loaded(link)
    msg = msg_for()
    send(server, link, count_msg(len(MISSION_ITEMS)))
    for item in MISSION_ITEMS[:msg.seq]:
        send(server, link, item_int(item))
    replies = send(server, link, msg)
    assert_ack(replies[-1], result)
    assert replies[0].get_type() == "STATUSTEXT" and f"item {msg.seq}" in replies[0].text
    assert server.items == OLD_ITEMS and server.generation == 1
    assert poll(server, link, 10 * TIMEOUT_S) == []  # the upload is over


def test_invalid_current_flag_is_refused(link):
    server = loaded(link)
    send(server, link, count_msg(2))
    msg = item_int(MISSION_ITEMS[0])
    msg.current = 2
    assert_ack(send(server, link, msg)[-1], mav.MAV_MISSION_INVALID)
    assert server.items == OLD_ITEMS


def test_home_item_far_away_is_accepted(server, link):
    # GCSs without a position send home (0, 0); the home item is not on the path.
    items = [_bad(0, x=0.0, y=0.0)] + MISSION_ITEMS[1:]
    assert_ack(upload(server, link, items)[-1], mav.MAV_MISSION_ACCEPTED)
    assert server.items[0].x == 0.0


def test_validate_error_acks_error_and_keeps_old_mission(link):
    server = loaded(link)
    items = MISSION_ITEMS[:2]  # home and a speed item: no waypoint to follow
    replies = upload(server, link, items)
    assert_ack(replies[-1], mav.MAV_MISSION_ERROR)
    assert replies[0].get_type() == "STATUSTEXT" and "no waypoints" in replies[0].text
    assert server.items == OLD_ITEMS and server.generation == 1


def test_validator_that_raises_gives_error_not_exception(link):
    def broken(items):
        raise RuntimeError("boom")
    server = MissionServer(VEHICLE[0], VEHICLE[1], DEFAULT_ORIGIN, broken)
    assert_ack(upload(server, link, MISSION_ITEMS)[-1], mav.MAV_MISSION_ERROR)
    assert server.items == []


def test_fence_upload_is_unsupported_and_count_zero_accepted(link):
    server = loaded(link)
    assert_ack(send(server, link, count_msg(3, mission_type=mav.MAV_MISSION_TYPE_FENCE))[0],
               mav.MAV_MISSION_UNSUPPORTED)
    assert_ack(send(server, link, count_msg(0, mission_type=mav.MAV_MISSION_TYPE_RALLY))[0],
               mav.MAV_MISSION_ACCEPTED)
    assert server.items == OLD_ITEMS and server.generation == 1


# ------------------------------------------------------------------ download
def download(server, link, request_cls, now_s=0.0):
    replies = send(server, link, mav.MAVLink_mission_request_list_message(
        VEHICLE[0], VEHICLE[1], MISSION), now_s)
    assert len(replies) == 1 and replies[0].get_type() == "MISSION_COUNT"
    assert (replies[0].target_system, replies[0].target_component) == GCS
    got = []
    for seq in range(replies[0].count):
        (reply,) = send(server, link, request_cls(VEHICLE[0], VEHICLE[1], seq, MISSION), now_s)
        assert reply.seq == seq and (reply.target_system, reply.target_component) == GCS
        got.append(reply)
    ack = mav.MAVLink_mission_ack_message(VEHICLE[0], VEHICLE[1], mav.MAV_MISSION_ACCEPTED, MISSION)
    assert send(server, link, ack, now_s) == []
    return got


def decode(msg):
    scale = 1e7 if msg.get_type() == "MISSION_ITEM_INT" and msg.command == WP else 1.0
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                       msg.param1, msg.param2, msg.param3, msg.param4,
                       msg.x / scale, msg.y / scale, msg.z)


def test_download_round_trip_gives_the_wpl_items_back(server, link):
    upload(server, link, MISSION_ITEMS)
    got = download(server, link, mav.MAVLink_mission_request_int_message)
    assert all(m.get_type() == "MISSION_ITEM_INT" for m in got)
    assert [decode(m) for m in got] == MISSION_ITEMS == server.items
    assert poll(server, link, 100.0) == []  # the GCS's ACK ended the download


def test_download_with_legacy_request_answers_mission_item(server, link):
    upload(server, link, MISSION_ITEMS, make=item_float)
    got = download(server, link, mav.MAVLink_mission_request_message)
    assert all(m.get_type() == "MISSION_ITEM" for m in got)
    assert [decode(m) for m in got] == server.items


def test_download_requests_in_any_order_are_served(server, link):
    upload(server, link, MISSION_ITEMS)
    send(server, link, mav.MAVLink_mission_request_list_message(VEHICLE[0], VEHICLE[1], MISSION))
    for seq in (2, 0, 1, 4, 3):
        (reply,) = send(server, link, mav.MAVLink_mission_request_int_message(
            VEHICLE[0], VEHICLE[1], seq, MISSION))
        assert decode(reply) == MISSION_ITEMS[seq]


def test_download_resends_count_until_requested_then_cancels(server, link):
    upload(server, link, MISSION_ITEMS)
    send(server, link, mav.MAVLink_mission_request_list_message(VEHICLE[0], VEHICLE[1], MISSION))
    assert poll(server, link, TIMEOUT_S / 2) == []
    for k in range(1, RETRIES + 1):
        (reply,) = poll(server, link, k * TIMEOUT_S)
        assert reply.get_type() == "MISSION_COUNT" and reply.count == len(MISSION_ITEMS)
    assert_ack(poll(server, link, (RETRIES + 1) * TIMEOUT_S)[0], mav.MAV_MISSION_OPERATION_CANCELLED)


def test_download_without_final_ack_ends_silently_after_last_item(server, link):
    upload(server, link, MISSION_ITEMS)
    send(server, link, mav.MAVLink_mission_request_list_message(VEHICLE[0], VEHICLE[1], MISSION))
    for seq in range(len(MISSION_ITEMS)):
        send(server, link, mav.MAVLink_mission_request_int_message(VEHICLE[0], VEHICLE[1], seq, MISSION))
    replies = [r for k in range(1, RETRIES + 3) for r in poll(server, link, k * TIMEOUT_S)]
    assert replies == []
    # No transaction is left: another GCS may upload.
    assert_request(send(server, link, count_msg(2), src=OTHER_GCS)[0], 0, to=OTHER_GCS)


def test_request_out_of_range_is_invalid_sequence(server, link):
    upload(server, link, MISSION_ITEMS)
    reply = send(server, link, mav.MAVLink_mission_request_int_message(
        VEHICLE[0], VEHICLE[1], len(MISSION_ITEMS), MISSION))
    assert_ack(reply[0], mav.MAV_MISSION_INVALID_SEQUENCE)


def test_fence_and_rally_download_is_an_empty_plan(server, link):
    upload(server, link, MISSION_ITEMS)
    for plan in (mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):
        (reply,) = send(server, link, mav.MAVLink_mission_request_list_message(
            VEHICLE[0], VEHICLE[1], plan))
        assert reply.get_type() == "MISSION_COUNT" and reply.count == 0
        assert reply.mission_type == plan


# ------------------------------------------------------------------ clear, current, reached
def test_clear_all_empties_mission_and_bumps_generation(link):
    server = loaded(link)
    server.set_current(1)
    reply = send(server, link, mav.MAVLink_mission_clear_all_message(VEHICLE[0], VEHICLE[1], MISSION))
    assert_ack(reply[0], mav.MAV_MISSION_ACCEPTED)
    assert server.items == [] and server.generation == 2 and server.current_seq == 0
    assert server.mission_state == mav.MISSION_STATE_NO_MISSION
    assert server.current_message().total == MISSION_TOTAL_NO_MISSION


def test_set_current_in_range_replies_mission_current(server, link):
    upload(server, link, MISSION_ITEMS)
    (reply,) = send(server, link, mav.MAVLink_mission_set_current_message(VEHICLE[0], VEHICLE[1], 3))
    assert reply.get_type() == "MISSION_CURRENT"
    assert reply.seq == 3 and reply.total == len(MISSION_ITEMS) - 1
    assert reply.mission_state == mav.MISSION_STATE_NOT_STARTED
    assert server.current_seq == 3


def test_set_current_out_of_range_sends_statustext_and_changes_nothing(server, link):
    upload(server, link, MISSION_ITEMS)
    server.set_current(2)
    (reply,) = send(server, link, mav.MAVLink_mission_set_current_message(
        VEHICLE[0], VEHICLE[1], len(MISSION_ITEMS)))
    assert reply.get_type() == "STATUSTEXT" and reply.severity == mav.MAV_SEVERITY_WARNING
    assert server.current_seq == 2
    assert server.set_current(-1) is False and server.set_current(len(MISSION_ITEMS)) is False
    assert server.set_current(4) is True and server.current_seq == 4


def test_reached_reports_item_and_advances_current(server, link):
    upload(server, link, MISSION_ITEMS)
    reached, current = [link.to_gcs(m) for m in server.reached(2)]
    assert reached.get_type() == "MISSION_ITEM_REACHED" and reached.seq == 2
    assert current.get_type() == "MISSION_CURRENT" and current.seq == 3
    assert current.mission_state == mav.MISSION_STATE_ACTIVE
    last = len(MISSION_ITEMS) - 1
    _, current = [link.to_gcs(m) for m in server.reached(last)]
    assert current.seq == last and current.mission_state == mav.MISSION_STATE_COMPLETE
    assert server.reached(last + 1) == [] and server.current_seq == last


# ------------------------------------------------------------------ addressing, robustness
def test_wrong_target_system_is_ignored(link):
    server = loaded(link)
    other = (VEHICLE[0] + 1, VEHICLE[1])
    for msg in (count_msg(2, target=other), item_int(MISSION_ITEMS[0], target=other),
                mav.MAVLink_mission_clear_all_message(other[0], other[1], MISSION),
                mav.MAVLink_mission_set_current_message(other[0], other[1], 1),
                mav.MAVLink_mission_request_list_message(other[0], other[1], MISSION),
                mav.MAVLink_mission_request_int_message(other[0], other[1], 0, MISSION),
                count_msg(0, target=(0, 0)),  # broadcast writes are not accepted
                mav.MAVLink_mission_clear_all_message(0, 0, MISSION),
                count_msg(0, target=(VEHICLE[0], VEHICLE[1] + 1))):
        assert send(server, link, msg) == []
    assert server.items == OLD_ITEMS and server.generation == 1


def test_broadcast_request_list_is_answered(link):
    server = loaded(link)
    (reply,) = send(server, link, mav.MAVLink_mission_request_list_message(0, 0, MISSION))
    assert reply.get_type() == "MISSION_COUNT" and reply.count == len(OLD_ITEMS)


def test_unrelated_message_gets_no_reply(server, link):
    heartbeat = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    assert send(server, link, heartbeat) == []
