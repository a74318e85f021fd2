"""MAVLink command server (autopilot/mavlink/command_server.py), over packed wire bytes."""

import math

import pytest

from autopilot.mavlink.command_server import (
    ACK_REPLAY_WINDOW_S,
    ARM_FORCE_MAGIC,
    COMMANDS,
    REBOOT_FORCE_MAGIC,
    CommandServer,
)
from messages.dialect import load

from .mavlink_wire import GCS_COMP, GCS_SYS, Wire

mav = load()
SYS, COMP = 2, 1
NAN = float("nan")


class RecordingTarget:
    """Test double for the vehicle: records every call, answers ``result``."""

    def __init__(self, result=mav.MAV_RESULT_ACCEPTED):
        self.calls = []
        self.result = result
        self.interval_us = 250_000

    def _record(self, *call):
        self.calls.append(call)
        return self.result

    def arm(self, force): return self._record("arm", force)
    def disarm(self, force): return self._record("disarm", force)
    def start_mission(self, first, last): return self._record("start_mission", first, last)
    def pause(self): return self._record("pause")
    def resume(self): return self._record("resume")
    def set_mission_current(self, seq): return self._record("set_mission_current", seq)

    def coop_start(self, start_time_s, formation_speed_per_s, comms_mode, periodic_rate_hz):
        return self._record("coop_start", start_time_s, formation_speed_per_s, comms_mode, periodic_rate_hz)

    def set_message_interval(self, msg_id, interval_us):
        return self._record("set_message_interval", msg_id, interval_us)

    def get_message_interval(self, msg_id):
        return self._record("get_message_interval", msg_id), self.interval_us

    def request_message(self, msg_id, params):
        return self._record("request_message", msg_id, tuple(params))

    def reboot(self, force): return self._record("reboot", force)




@pytest.fixture
def target():
    return RecordingTarget()


@pytest.fixture
def server(target):
    return CommandServer(SYS, COMP, target)


@pytest.fixture
def wire():
    return Wire(SYS, COMP)


def long(command, *params, target=(SYS, COMP), confirmation=0):
    p = (list(params) + [0.0] * 7)[:7]
    return mav.MAVLink_command_long_message(target[0], target[1], command, confirmation, *p)


def cint(command, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, target=(SYS, COMP)):
    return mav.MAVLink_command_int_message(target[0], target[1], mav.MAV_FRAME_GLOBAL, command, 0, 0,
                                           p1, p2, p3, p4, x, y, z)


def send(server, wire, msg, now_s=0.0):
    return wire.to_gcs(server.handle(wire.to_vehicle(msg), now_s))


def ack_of(replies):
    assert replies and replies[0].get_type() == "COMMAND_ACK"
    return replies[0]


C = mav
M = mav.MEDUSA_COMMS_MODE_PERIODIC

# (command, params, expected target call)
DISPATCH = [
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (1,), ("arm", False)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (1, ARM_FORCE_MAGIC), ("arm", True)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (0,), ("disarm", False)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (0, ARM_FORCE_MAGIC), ("disarm", True)),
    (C.MAV_CMD_MISSION_START, (0, 0), ("start_mission", 0, 0)),
    (C.MAV_CMD_MISSION_START, (2, 9), ("start_mission", 2, 9)),
    (C.MAV_CMD_DO_PAUSE_CONTINUE, (0,), ("pause",)),
    (C.MAV_CMD_DO_PAUSE_CONTINUE, (1,), ("resume",)),
    (C.MAV_CMD_DO_SET_MISSION_CURRENT, (4,), ("set_mission_current", 4)),
    (C.MAV_CMD_MEDUSA_COOP_START, (120.0, 0.002, M, 0.5), ("coop_start", 120.0, pytest.approx(0.002), M, 0.5)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0),
     ("coop_start", 0.0, 0.0, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (mav.MAVLINK_MSG_ID_MEDUSA_COORD_STATE, 500_000),
     ("set_message_interval", mav.MAVLINK_MSG_ID_MEDUSA_COORD_STATE, 500_000)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (mav.MAVLINK_MSG_ID_HEARTBEAT, -1), ("set_message_interval", 0, -1)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (mav.MAVLINK_MSG_ID_ATTITUDE, 0),
     ("set_message_interval", mav.MAVLINK_MSG_ID_ATTITUDE, 0)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (mav.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 30),
     ("set_message_interval", mav.MAVLINK_MSG_ID_ATTITUDE, 33333)),
    (C.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,),
     ("request_message", mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, (0.0,) * 6)),
    (C.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_MESSAGE_INTERVAL, 33, 0, 0, 0, 0, 1),
     ("request_message", mav.MAVLINK_MSG_ID_MESSAGE_INTERVAL, (33.0, 0.0, 0.0, 0.0, 0.0, 1.0))),
    (C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,),
     ("request_message", mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, (0.0,) * 6)),
    (C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1,), ("reboot", False)),
    (C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1, 0, 0, 0, 0, 1.0), ("reboot", False)),
    (C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1, 0, 0, 0, 0, REBOOT_FORCE_MAGIC), ("reboot", True)),
]


@pytest.mark.parametrize("command,params,call", DISPATCH)
def test_each_command_reaches_the_target_with_its_arguments_and_is_acked(server, target, wire, command, params, call):
    replies = send(server, wire, long(command, *params))
    assert target.calls == [call]
    ack = ack_of(replies)
    assert (ack.command, ack.result) == (command, mav.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)


def test_every_table_entry_is_exercised():
    # GET_MESSAGE_INTERVAL has its own tests below (it answers with a second message).
    assert {c for c, _, _ in DISPATCH} | {mav.MAV_CMD_GET_MESSAGE_INTERVAL} == set(COMMANDS)


def test_get_message_interval_acks_then_sends_message_interval(server, target, wire):
    replies = send(server, wire, long(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT))
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "MESSAGE_INTERVAL"]
    assert replies[0].result == mav.MAV_RESULT_ACCEPTED
    assert (replies[1].message_id, replies[1].interval_us) == (mav.MAVLINK_MSG_ID_HEARTBEAT, 250_000)
    assert target.calls == [("get_message_interval", mav.MAVLINK_MSG_ID_HEARTBEAT)]


def test_get_message_interval_refused_by_target_sends_no_message_interval(server, target, wire):
    target.result = mav.MAV_RESULT_DENIED
    replies = send(server, wire, long(mav.MAV_CMD_GET_MESSAGE_INTERVAL, 99999))
    assert [m.get_type() for m in replies] == ["COMMAND_ACK"] and replies[0].result == mav.MAV_RESULT_DENIED


def test_capabilities_request_with_param1_zero_asks_for_nothing(server, target, wire):
    assert ack_of(send(server, wire, long(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0))).result == \
        mav.MAV_RESULT_ACCEPTED
    assert target.calls == []


@pytest.mark.parametrize("command", [mav.MAV_CMD_REQUEST_PROTOCOL_VERSION, mav.MAV_CMD_NAV_WAYPOINT,
                                     mav.MAV_CMD_DO_SET_MODE, 60000])
def test_unknown_command_is_unsupported(server, target, wire, command):
    ack = ack_of(send(server, wire, long(command, 1)))
    assert (ack.command, ack.result) == (command, mav.MAV_RESULT_UNSUPPORTED)
    assert target.calls == []


@pytest.mark.parametrize("answer", [mav.MAV_RESULT_DENIED, mav.MAV_RESULT_TEMPORARILY_REJECTED,
                                    mav.MAV_RESULT_FAILED])
def test_target_answer_propagates_to_the_ack(server, target, wire, answer):
    target.result = answer
    assert ack_of(send(server, wire, long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1))).result == answer


@pytest.mark.parametrize("answer", [None, 2.0, True, 77, "ok"])
def test_garbage_target_answer_becomes_failed(server, target, wire, answer):
    target.result = answer
    assert ack_of(send(server, wire, long(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0))).result == mav.MAV_RESULT_FAILED


BAD = [
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (2,)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (0.5,)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,)),
    (C.MAV_CMD_COMPONENT_ARM_DISARM, (1, math.inf)),
    (C.MAV_CMD_MISSION_START, (-1, 0)),
    (C.MAV_CMD_MISSION_START, (0, 1.5)),
    (C.MAV_CMD_MISSION_START, (0, 70000)),
    (C.MAV_CMD_DO_PAUSE_CONTINUE, (3,)),
    (C.MAV_CMD_DO_PAUSE_CONTINUE, (NAN,)),
    (C.MAV_CMD_DO_SET_MISSION_CURRENT, (-1,)),
    (C.MAV_CMD_DO_SET_MISSION_CURRENT, (2, 1)),   # mission reset: not supported
    (C.MAV_CMD_DO_SET_MISSION_CURRENT, (2.5,)),
    (C.MAV_CMD_MEDUSA_COOP_START, (-1, 0, 0, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, -0.1, 0, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, 9, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, 1.5, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, 0, -2)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, M, 0)),  # periodic at 0 Hz
    (C.MAV_CMD_MEDUSA_COOP_START, (NAN, 0, 0, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, math.inf, 0, 0)),
    (C.MAV_CMD_MEDUSA_COOP_START, (0, 0, 0, NAN)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (0, -2)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (0, -0.5)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (-3, 1000)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (2.5, 1000)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (0, NAN)),
    (C.MAV_CMD_SET_MESSAGE_INTERVAL, (0, 1e12)),
    (C.MAV_CMD_GET_MESSAGE_INTERVAL, (NAN,)),
    (C.MAV_CMD_REQUEST_MESSAGE, (-1,)),
    (C.MAV_CMD_REQUEST_MESSAGE, (2.0 ** 25,)),
    (C.MAV_CMD_REQUEST_MESSAGE, (math.inf,)),
    (C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (2,)),
]


@pytest.mark.parametrize("command,params", BAD)
def test_bad_params_are_denied_without_calling_the_target(server, target, wire, command, params):
    ack = ack_of(send(server, wire, long(command, *params)))
    assert (ack.command, ack.result) == (command, mav.MAV_RESULT_DENIED)
    assert target.calls == []


def test_nan_in_reserved_params_is_tolerated(server, target, wire):
    replies = send(server, wire, long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, NAN, NAN, NAN, NAN, NAN))
    assert ack_of(replies).result == mav.MAV_RESULT_ACCEPTED and target.calls == [("arm", False)]


def test_command_int_uses_the_same_table(server, target, wire):
    ack = ack_of(send(server, wire, cint(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 3)))
    assert (ack.command, ack.result) == (mav.MAV_CMD_DO_SET_MISSION_CURRENT, mav.MAV_RESULT_ACCEPTED)
    send(server, wire, cint(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION, 1, 2, 3,
                            x=-90_000_000, y=1_800_000_000, z=7.5))
    assert target.calls == [("set_mission_current", 3),
                            ("request_message", mav.MAVLINK_MSG_ID_HOME_POSITION,
                             (1.0, 2.0, 3.0, -90_000_000.0, 1_800_000_000.0, 7.5))]
    assert ack_of(send(server, wire, cint(mav.MAV_CMD_MEDUSA_COOP_START, -5))).result == mav.MAV_RESULT_DENIED
    assert ack_of(send(server, wire, cint(mav.MAV_CMD_NAV_LOITER_UNLIM))).result == mav.MAV_RESULT_UNSUPPORTED


@pytest.mark.parametrize("to", [(SYS + 1, COMP), (SYS, COMP + 1), (SYS + 1, 0)])
def test_command_for_another_system_or_component_is_ignored(server, target, wire, to):
    assert send(server, wire, long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=to)) == []
    assert send(server, wire, cint(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=to)) == []
    assert target.calls == []


@pytest.mark.parametrize("to", [(0, 0), (SYS, 0), (0, COMP)])
def test_broadcast_command_is_executed_and_acked_to_the_sender(server, target, wire, to):
    ack = ack_of(send(server, wire, long(mav.MAV_CMD_MEDUSA_COOP_START, 10, 0, 0, 0, target=to)))
    assert ack.result == mav.MAV_RESULT_ACCEPTED and (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
    assert target.calls == [("coop_start", 10.0, 0.0, 0, 0.0)]


def test_ack_fields(server, wire):
    ack = ack_of(send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0)))
    assert ack.get_srcSystem() == SYS and ack.get_srcComponent() == COMP
    assert (ack.command, ack.result, ack.progress, ack.result_param2) == (mav.MAV_CMD_MISSION_START,
                                                                          mav.MAV_RESULT_ACCEPTED, 0, 0)
    assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)


def test_retransmission_is_reacked_without_running_the_command_twice(server, target, wire):
    first = send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0), now_s=10.0)
    again = send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0, confirmation=1), now_s=11.0)
    again2 = send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0, confirmation=2), now_s=12.0)
    assert target.calls == [("start_mission", 0, 0)]
    assert [(m.command, m.result) for m in first] == [(m.command, m.result) for m in again] == \
        [(m.command, m.result) for m in again2]


def test_retransmission_replays_extra_replies_too(server, target, wire):
    send(server, wire, long(mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0, NAN), now_s=1.0)
    replies = send(server, wire, long(mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0, NAN, confirmation=1), now_s=2.0)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "MESSAGE_INTERVAL"]
    assert len(target.calls) == 1


def test_retransmission_of_a_command_never_answered_is_executed(server, target, wire):
    ack = ack_of(send(server, wire, long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=1)))
    assert ack.result == mav.MAV_RESULT_ACCEPTED and target.calls == [("arm", False)]


def test_new_command_or_changed_params_or_late_retry_runs_again(server, target, wire):
    send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0), now_s=0.0)
    send(server, wire, long(mav.MAV_CMD_MISSION_START, 0, 0), now_s=0.5)                    # confirmation 0: new
    send(server, wire, long(mav.MAV_CMD_MISSION_START, 1, 0, confirmation=1), now_s=1.0)    # other params
    send(server, wire, long(mav.MAV_CMD_MISSION_START, 1, 0, confirmation=2),
         now_s=1.0 + ACK_REPLAY_WINDOW_S + 1.0)                                               # too late to be a retry
    assert target.calls == [("start_mission", 0, 0)] * 2 + [("start_mission", 1, 0)] * 2


def test_non_command_messages_are_ignored(server, target, wire):
    assert send(server, wire, mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)) == []
    assert target.calls == []


@pytest.mark.parametrize("ids", [(0, 1), (1, 0), (256, 1), (True, 1)])
def test_bad_construction_is_refused(target, ids):
    with pytest.raises(ValueError):
        CommandServer(*ids, target)


def test_reboot_actions_other_than_reboot_never_reach_the_target(server, target, wire):
    reboot = mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
    assert ack_of(send(server, wire, long(reboot, 0))).result == mav.MAV_RESULT_ACCEPTED      # do nothing
    assert ack_of(send(server, wire, long(reboot, 2))).result == mav.MAV_RESULT_UNSUPPORTED   # shutdown
    assert ack_of(send(server, wire, long(reboot, 3))).result == mav.MAV_RESULT_UNSUPPORTED   # bootloader
    assert ack_of(send(server, wire, long(reboot, 1.5))).result == mav.MAV_RESULT_DENIED
    assert ack_of(send(server, wire, long(reboot, NAN))).result == mav.MAV_RESULT_DENIED
    assert target.calls == []
