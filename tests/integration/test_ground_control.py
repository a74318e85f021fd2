"""Ground control over real UDP sockets against running SITL vehicles.

Each test drives vehicles of a fleet started with no missions (``--no-mission``), as a
ground station would, through the project's ground-control client (gcs_tools), or through
raw pymavlink where a test must misbehave on purpose (an upload that stops half way,
garbage frames).
"""

from __future__ import annotations

import socket

import pytest

from autopilot.params import ParamStore
from gcs_tools.client import command
from gcs_tools.client import core as link
from gcs_tools.client import mission as mission_proto
from gcs_tools.client import param as param_proto
from messages.dialect import load
from messages.ports import LOOPBACK_HOST
from messages.units import DEG_E7_PER_DEG
from messages.wpl import MissionItem, read_wpl

from .fleet_helpers import BackgroundFleet, scenario

mav = load()
PF_K2_DEFAULT = ParamStore.definition("PF_K2").default
# The world runs at this multiple of real time while the test talks to it: fast enough
# for short tests, slow enough that every ground-station step has sim time to spare.
TEST_SPEEDUP = 10.0
LONG_RUN_S = 36000.0
STEP_TIMEOUT_S = 5.0
VEHICLE = 1
ARM = 1.0


def idle_fleet(tmp_path, **overrides):
    sc = scenario(vehicles=2, no_mission=True, speedup=TEST_SPEEDUP, duration_s=LONG_RUN_S, **overrides)
    return BackgroundFleet(sc, tmp_path / "run")


def planned_items(fleet, vehicle_id=VEHICLE) -> list[MissionItem]:
    return read_wpl(fleet.out_dir / "missions" / f"vehicle_{vehicle_id}.waypoints")


def connect(fleet, vehicle_id=VEHICLE, key=None):
    return link.vehicle_connection(vehicle_id, LOOPBACK_HOST, fleet.scenario.mavlink_port_base, signing_key=key)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    with idle_fleet(tmp_path_factory.mktemp("gc")) as f:
        yield f


def test_upload_download_and_clear_a_mission(fleet):
    items = planned_items(fleet)
    conn = connect(fleet)
    try:
        mission_proto.upload_mission(conn, VEHICLE, items, STEP_TIMEOUT_S)
        back = mission_proto.download_mission(conn, VEHICLE, STEP_TIMEOUT_S)
        assert len(back) == len(items)
        mission_proto.verify_mission(conn, VEHICLE, items, STEP_TIMEOUT_S)  # field by field, degE7/float32 aware
        mission_proto.clear_mission(conn, VEHICLE, STEP_TIMEOUT_S)
        assert mission_proto.download_mission(conn, VEHICLE, STEP_TIMEOUT_S) == []
    finally:
        conn.close()


def _with(item: MissionItem, **changes) -> MissionItem:
    fields = {k: getattr(item, k) for k in MissionItem.__dataclass_fields__}
    fields.update(changes)
    return MissionItem(**fields)


BAD_ITEMS = {
    "unsupported frame": (dict(frame=mav.MAV_FRAME_LOCAL_NED), "MAV_MISSION_UNSUPPORTED_FRAME"),
    "unsupported command": (dict(command=mav.MAV_CMD_NAV_LOITER_UNLIM), "MAV_MISSION_UNSUPPORTED"),
    "latitude out of range": (dict(x=95.0), "MAV_MISSION_INVALID_PARAM5_X"),
    "longitude out of range": (dict(y=-190.0), "MAV_MISSION_INVALID_PARAM6_Y"),
    "far from the origin": (dict(x=39.5), "MAV_MISSION_INVALID_PARAM5_X"),
    "negative turn radius": (dict(param3=-5.0), "MAV_MISSION_INVALID_PARAM3"),
}


@pytest.mark.parametrize("kind", sorted(BAD_ITEMS))
def test_a_bad_item_is_rejected_with_its_code_and_the_old_mission_stays(fleet, kind):
    changes, code = BAD_ITEMS[kind]
    good = planned_items(fleet)
    conn = connect(fleet)
    try:
        mission_proto.upload_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
        bad = list(good)
        bad[3] = _with(good[3], **changes)
        with pytest.raises(link.GcsError, match=code):
            mission_proto.upload_mission(conn, VEHICLE, bad, STEP_TIMEOUT_S)
        mission_proto.verify_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
    finally:
        conn.close()


def test_a_mission_too_large_for_the_vehicle_is_refused(fleet):
    good = planned_items(fleet)
    conn = connect(fleet)
    try:
        mission_proto.upload_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
        home = good[0]
        huge = [home] + [_with(good[2], seq=k) for k in range(1, 1200)]
        with pytest.raises(link.GcsError, match="MAV_MISSION_NO_SPACE"):
            mission_proto.upload_mission(conn, VEHICLE, huge, STEP_TIMEOUT_S)
        mission_proto.verify_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
    finally:
        conn.close()


def _recv(conn, kind, timeout_s=STEP_TIMEOUT_S):
    msg = conn.recv_match(type=kind, blocking=True, timeout=timeout_s)
    assert msg is not None, f"no {kind}"
    return msg


def test_an_upload_that_stops_half_way_is_cancelled_and_the_old_mission_stays(fleet):
    good = planned_items(fleet)
    conn = connect(fleet)
    try:
        mission_proto.upload_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
        conn.mav.mission_count_send(VEHICLE, mav.MAV_COMP_ID_AUTOPILOT1, len(good), mav.MAV_MISSION_TYPE_MISSION)
        first = _recv(conn, "MISSION_REQUEST_INT")
        assert first.seq == 0
        it = good[0]
        conn.mav.mission_item_int_send(VEHICLE, mav.MAV_COMP_ID_AUTOPILOT1, 0, it.frame, it.command, 0, 1,
                                       it.param1, it.param2, it.param3, it.param4,
                                       round(it.x * DEG_E7_PER_DEG), round(it.y * DEG_E7_PER_DEG), it.z,
                                       mav.MAV_MISSION_TYPE_MISSION)
        # Now the ground station goes silent: the vehicle asks again for item 1 after its
        # timeout, a few times, then gives up.
        re_requests = 0
        while True:
            msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=STEP_TIMEOUT_S)
            assert msg is not None, "the vehicle neither re-requested nor cancelled"
            if msg.get_type() == "MISSION_ACK":
                break
            assert msg.seq == 1
            re_requests += 1
        assert re_requests >= 1
        assert msg.type == mav.MAV_MISSION_OPERATION_CANCELLED
        mission_proto.verify_mission(conn, VEHICLE, good, STEP_TIMEOUT_S)
    finally:
        conn.close()


def test_commands_answer_with_the_protocol_result(fleet):
    conn = connect(fleet, vehicle_id=2)
    try:
        mission_proto.clear_mission(conn, 2, STEP_TIMEOUT_S)
        assert command.send_command(
            conn, 2, mav.MAV_CMD_COMPONENT_ARM_DISARM, [ARM], STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
        hb = _recv(conn, "HEARTBEAT")
        assert hb.type == mav.MAV_TYPE_SUBMARINE
        # not allowed now: there is no mission to start
        assert command.send_command(
            conn, 2, mav.MAV_CMD_MISSION_START, [0, 0], STEP_TIMEOUT_S) == mav.MAV_RESULT_DENIED
        assert command.send_command(
            conn, 2, mav.MAV_CMD_MEDUSA_COOP_START, [0, 0, 3, 0], STEP_TIMEOUT_S) == mav.MAV_RESULT_DENIED
        # a command this vehicle does not implement at all
        assert command.send_command(
            conn, 2, mav.MAV_CMD_DO_FLIGHTTERMINATION, [1], STEP_TIMEOUT_S) == mav.MAV_RESULT_UNSUPPORTED
        mission_proto.upload_mission(conn, 2, planned_items(fleet, 2), STEP_TIMEOUT_S)
        assert command.send_command(
            conn, 2, mav.MAV_CMD_MISSION_START, [0, 0], STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
        assert command.send_command(
            conn, 2, mav.MAV_CMD_DO_PAUSE_CONTINUE, [0], STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
        assert command.send_command(
            conn, 2, mav.MAV_CMD_DO_PAUSE_CONTINUE, [1], STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
        assert command.send_command(
            conn, 2, mav.MAV_CMD_COMPONENT_ARM_DISARM, [0], STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
    finally:
        conn.close()


def test_out_of_range_and_unknown_parameters_are_rejected(fleet):
    conn = connect(fleet)
    try:
        before = param_proto.get_param(conn, VEHICLE, "PF_K1", STEP_TIMEOUT_S)
        with pytest.raises(param_proto.ParamRejected):
            param_proto.set_param(conn, VEHICLE, "PF_K1", 1000.0, STEP_TIMEOUT_S)
        assert param_proto.get_param(conn, VEHICLE, "PF_K1", STEP_TIMEOUT_S) == before
        with pytest.raises(link.GcsError):
            param_proto.set_param(conn, VEHICLE, "NO_SUCH_PARAM", 1.0, STEP_TIMEOUT_S)
    finally:
        conn.close()


def test_garbage_and_bad_crc_frames_are_dropped_and_counted(fleet):
    conn = connect(fleet)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        before = _recv(conn, "SYS_STATUS").errors_comm
        good = mav.MAVLink_command_long_message(VEHICLE, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        frame = bytearray(good.pack(mav.MAVLink(None, srcSystem=255, srcComponent=190)))
        frame[-1] ^= 0xFF  # bad CRC
        port = fleet.port(VEHICLE)
        raw.sendto(bytes(frame), (LOOPBACK_HOST, port))
        raw.sendto(b"\xfd\x09garbage", (LOOPBACK_HOST, port))  # truncated
        deadline_frames = 0
        while True:
            status = _recv(conn, "SYS_STATUS")
            deadline_frames += 1
            if status.errors_comm >= before + 2 or deadline_frames > 10:
                break
        assert status.errors_comm >= before + 2
        # and the vehicle still answers
        assert param_proto.get_param(conn, VEHICLE, "PF_K1", STEP_TIMEOUT_S) > 0
    finally:
        raw.close()
        conn.close()


def test_a_parameter_set_persists_across_an_autopilot_restart(tmp_path):
    with idle_fleet(tmp_path) as f:
        conn = connect(f)
        try:
            assert param_proto.set_param(conn, VEHICLE, "PF_K2", 0.45, STEP_TIMEOUT_S) == pytest.approx(0.45)
        finally:
            conn.close()
    # The same run folder holds the vehicles' parameter files: a new autopilot reads them.
    with idle_fleet(tmp_path) as f:
        conn, other = connect(f), connect(f, vehicle_id=2)
        try:
            assert param_proto.get_param(conn, VEHICLE, "PF_K2", STEP_TIMEOUT_S) == pytest.approx(0.45)
            assert param_proto.get_param(other, 2, "PF_K2", STEP_TIMEOUT_S) == pytest.approx(PF_K2_DEFAULT)  # untouched
        finally:
            conn.close()
            other.close()


KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
QUICK_TIMEOUT_S = 1.0


def test_signed_vehicle_accepts_only_correctly_signed_commands(tmp_path):
    with idle_fleet(tmp_path, signing_key_hex=KEY.hex()) as f:
        for key in (None, WRONG_KEY):
            conn = connect(f, key=key)
            try:
                with pytest.raises(link.GcsError):
                    command.send_command(conn, VEHICLE, mav.MAV_CMD_COMPONENT_ARM_DISARM, [ARM], QUICK_TIMEOUT_S)
                with pytest.raises(link.GcsError):
                    param_proto.set_param(conn, VEHICLE, "PF_K2", 0.5, QUICK_TIMEOUT_S)
            finally:
                conn.close()
        conn = connect(f, key=KEY)
        try:
            assert command.send_command(conn, VEHICLE, mav.MAV_CMD_COMPONENT_ARM_DISARM, [ARM], STEP_TIMEOUT_S) \
                == mav.MAV_RESULT_ACCEPTED
            hb = _recv(conn, "HEARTBEAT")
            assert hb.get_signed()  # the vehicle signs what it sends
            assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
            assert param_proto.get_param(conn, VEHICLE, "PF_K2", STEP_TIMEOUT_S) == pytest.approx(PF_K2_DEFAULT)
        finally:
            conn.close()


def test_unsigned_vehicle_accepts_unsigned_commands(fleet):
    conn = connect(fleet, vehicle_id=2)
    try:
        assert command.send_command(conn, 2, mav.MAV_CMD_REQUEST_MESSAGE, [mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION],
                                STEP_TIMEOUT_S) == mav.MAV_RESULT_ACCEPTED
        version = _recv(conn, "AUTOPILOT_VERSION")
        for cap in ("MISSION_INT", "COMMAND_INT", "MAVLINK2"):
            assert version.capabilities & getattr(mav, f"MAV_PROTOCOL_CAPABILITY_{cap}"), cap
        hb = _recv(conn, "HEARTBEAT")
        assert not hb.get_signed()
    finally:
        conn.close()
