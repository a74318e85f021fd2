"""MAVLink command protocol server: COMMAND_LONG / COMMAND_INT in, COMMAND_ACK out.

Protocol: https://mavlink.io/en/services/command.html. The vehicle implements
``CommandTarget``; this module only checks addressing and parameter values, calls the
target and builds the acknowledgement. ``COMMANDS`` is the one table of supported commands.

Reads:  COMMAND_LONG and COMMAND_INT messages handed to ``CommandServer.handle``.
Writes: the returned replies (COMMAND_ACK addressed to the sender, plus MESSAGE_INTERVAL
        for MAV_CMD_GET_MESSAGE_INTERVAL); calls into the CommandTarget.
Parameters: the server's MAVLink system and component ids; ACK_REPLAY_WINDOW_S and
        ACK_REPLAY_MAX_ENTRIES (how retransmissions are recognised).

Decisions:
- Invalid parameter values get MAV_RESULT_DENIED: this dialect's common.xml defines DENIED as
  "supported but one or more parameter values are invalid ... retrying will not work"; it has
  no MAV_RESULT for invalid parameters apart from that, and FAILED means execution failed.
- Only the parameters a command uses are checked for being finite. The spec lets senders put
  NaN in reserved parameters, so rejecting NaN there would refuse well-formed commands.
  REQUEST_MESSAGE's params 2..7 are message-specific and reach the target unchanged.
- A retransmission (COMMAND_LONG confirmation > 0) of a command this server answered less
  than ACK_REPLAY_WINDOW_S ago, from the same sender with the same parameters, is answered
  with the same replies without calling the target again: the sender lost our ack, so the
  command already ran (MISSION_START twice would restart the mission). Otherwise it runs.
- MAV_CMD_REQUEST_PROTOCOL_VERSION is not in the table (MAV_RESULT_UNSUPPORTED).

Pure: no sockets, no clocks; ``handle`` takes the simulated time.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from messages.dialect import MAVLINK_ID_MAX, SOURCE_SYSTEM_MIN, load

mav = load()

# MAV_CMD_COMPONENT_ARM_DISARM param2 value that forces arming/disarming (from common.xml's
# description of the parameter; the dialect has no enum entry for it).
ARM_FORCE_MAGIC = 21196

# MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN param6 value that forces a reboot while the vehicle is busy:
# ArduPilot's GCS_MAVLINK::handle_preflight_reboot accepts a reboot of an armed vehicle only
# with this value (its constant magic_force_reboot_value; the dialect has no enum entry for it).
REBOOT_FORCE_MAGIC = 20190226
# MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN param1 (autopilot action): 0 do nothing, 1 reboot; shutdown
# (2) and reboot into the bootloader (3) are not supported by this vehicle.
REBOOT_ACTION_NONE = 0
REBOOT_ACTION_REBOOT = 1
REBOOT_ACTION_MAX = 3

# MAVLink 2 message ids are 24-bit; mission item sequence numbers are uint16.
MAVLINK_MSG_ID_MAX = (1 << 24) - 1
MISSION_SEQ_MAX = (1 << 16) - 1
# MESSAGE_INTERVAL / SET_MESSAGE_INTERVAL interval_us values with a special meaning.
INTERVAL_DISABLE_US = -1
INTERVAL_DEFAULT_US = 0
# MESSAGE_INTERVAL.interval_us is int32.
INTERVAL_MAX_US = (1 << 31) - 1

# COMMAND_LONG/INT carry 7 parameters; REQUEST_MESSAGE passes params 2..7 to the target.
COMMAND_PARAMS = 7
REQUEST_MESSAGE_EXTRA_PARAMS = COMMAND_PARAMS - 1

# Retransmissions arrive within a sender's retry timeout (MAVProxy, QGC, MAVSDK: ~1-3 s).
ACK_REPLAY_WINDOW_S = 5.0
ACK_REPLAY_MAX_ENTRIES = 32

BROADCAST_ID = 0

_VALID_RESULTS = frozenset(k for k in mav.enums["MAV_RESULT"] if k != mav.MAV_RESULT_ENUM_END)
_COMMS_MODES = frozenset(k for k in mav.enums["MEDUSA_COMMS_MODE"] if k != mav.MEDUSA_COMMS_MODE_ENUM_END)


class CommandTarget(Protocol):
    """What the vehicle does for each command. Every method returns a MAV_RESULT and never raises."""

    def arm(self, force: bool) -> int: ...
    def disarm(self, force: bool) -> int: ...
    def start_mission(self, first: int, last: int) -> int: ...
    def pause(self) -> int: ...
    def resume(self) -> int: ...
    def set_mission_current(self, seq: int) -> int: ...
    def coop_start(self, start_time_s: float, formation_speed_per_s: float, comms_mode: int,
                   periodic_rate_hz: float) -> int: ...
    def set_message_interval(self, msg_id: int, interval_us: int) -> int: ...
    def reboot(self, force: bool) -> int:
        """Reboot the autopilot once the ACK is out (force: the caller overrides a refusal)."""
        ...
    def get_message_interval(self, msg_id: int) -> tuple[int, int]:
        """(MAV_RESULT, interval_us); interval_us as in MESSAGE_INTERVAL (-1 disabled, 0 unknown)."""
        ...
    def request_message(self, msg_id: int, params: tuple[float, ...]) -> int:
        """Queue one ``msg_id`` message (the vehicle sends it); params are command params 2..7."""
        ...


@dataclass(frozen=True)
class Command:
    """One received command, whichever message carried it."""

    command: int
    params: tuple[float, ...]  # param1..param7 (COMMAND_INT: x, y as floats)
    src_system: int
    src_component: int

    def p(self, index: int) -> float:
        """Parameter ``index`` counted from 1, as the spec numbers them."""
        return self.params[index - 1]


# A handler returns (MAV_RESULT, extra replies to send after the ack).
Outcome = tuple[int, list[Any]]


def _denied() -> Outcome:
    return mav.MAV_RESULT_DENIED, []


def _whole(value: float, lowest: int, highest: int) -> int | None:
    """``value`` as an int if it is a whole number in [lowest, highest], else None."""
    if not math.isfinite(value) or value != math.floor(value) or not lowest <= value <= highest:
        return None
    return int(value)


def _non_negative(value: float) -> bool:
    return math.isfinite(value) and value >= 0.0


# --- handlers: check the values, then call the target ------------------------------------------

def _arm_disarm(t: CommandTarget, c: Command) -> Outcome:
    arm = _whole(c.p(1), 0, 1)
    if arm is None:
        return _denied()
    force = c.p(2) == ARM_FORCE_MAGIC
    return (t.arm(force) if arm else t.disarm(force)), []


def _mission_start(t: CommandTarget, c: Command) -> Outcome:
    first, last = _whole(c.p(1), 0, MISSION_SEQ_MAX), _whole(c.p(2), 0, MISSION_SEQ_MAX)
    if first is None or last is None:
        return _denied()
    return t.start_mission(first, last), []


def _pause_continue(t: CommandTarget, c: Command) -> Outcome:
    cont = _whole(c.p(1), 0, 1)
    if cont is None:
        return _denied()
    return (t.resume() if cont else t.pause()), []


def _set_mission_current(t: CommandTarget, c: Command) -> Outcome:
    seq = _whole(c.p(1), 0, MISSION_SEQ_MAX)
    # param1 -1 and param2 1 ask for a mission reset, which this vehicle does not support.
    if seq is None or c.p(2) != 0.0:
        return _denied()
    return t.set_mission_current(seq), []


def _coop_start(t: CommandTarget, c: Command) -> Outcome:
    start_time_s, speed_per_s, rate_hz = c.p(1), c.p(2), c.p(4)
    mode = _whole(c.p(3), min(_COMMS_MODES), max(_COMMS_MODES))
    if mode not in _COMMS_MODES or not all(map(_non_negative, (start_time_s, speed_per_s, rate_hz))):
        return _denied()
    if mode == mav.MEDUSA_COMMS_MODE_PERIODIC and rate_hz == 0.0:
        return _denied()  # periodic at 0 Hz would never send
    return t.coop_start(start_time_s, speed_per_s, mode, rate_hz), []


def _reboot(t: CommandTarget, c: Command) -> Outcome:
    action = _whole(c.p(1), 0, REBOOT_ACTION_MAX)
    if action is None:
        return _denied()
    if action == REBOOT_ACTION_NONE:
        return mav.MAV_RESULT_ACCEPTED, []  # "do nothing" for the autopilot (params 2..: other parts)
    if action != REBOOT_ACTION_REBOOT:
        return mav.MAV_RESULT_UNSUPPORTED, []
    return t.reboot(c.p(6) == REBOOT_FORCE_MAGIC), []


def _set_message_interval(t: CommandTarget, c: Command) -> Outcome:
    msg_id = _whole(c.p(1), 0, MAVLINK_MSG_ID_MAX)
    interval = c.p(2)
    if msg_id is None or not math.isfinite(interval) or not INTERVAL_DISABLE_US <= interval <= INTERVAL_MAX_US:
        return _denied()
    # A GCS computes 1e6 / rate and sends a float: round to whole microseconds.
    interval_us = round(interval)
    if INTERVAL_DISABLE_US < interval < INTERVAL_DEFAULT_US:
        return _denied()
    return t.set_message_interval(msg_id, interval_us), []


def _get_message_interval(t: CommandTarget, c: Command) -> Outcome:
    msg_id = _whole(c.p(1), 0, MAVLINK_MSG_ID_MAX)
    if msg_id is None:
        return _denied()
    answer = t.get_message_interval(msg_id)
    if not (isinstance(answer, tuple) and len(answer) == 2):
        return mav.MAV_RESULT_FAILED, []
    result, interval_us = answer
    if result != mav.MAV_RESULT_ACCEPTED:
        return result, []  # checked like every target answer in CommandServer._execute
    if isinstance(interval_us, bool) or not isinstance(interval_us, int) \
            or not INTERVAL_DISABLE_US <= interval_us <= INTERVAL_MAX_US:
        return mav.MAV_RESULT_FAILED, []
    return result, [mav.MAVLink_message_interval_message(msg_id, interval_us)]


def _request_message(t: CommandTarget, c: Command) -> Outcome:
    msg_id = _whole(c.p(1), 0, MAVLINK_MSG_ID_MAX)
    if msg_id is None:
        return _denied()
    return t.request_message(msg_id, c.params[1:]), []


def _request_autopilot_capabilities(t: CommandTarget, c: Command) -> Outcome:
    # Deprecated for REQUEST_MESSAGE(AUTOPILOT_VERSION), but MAVProxy, QGC and MAVSDK send it.
    wanted = _whole(c.p(1), 0, 1)
    if wanted is None:
        return _denied()
    if not wanted:
        return mav.MAV_RESULT_ACCEPTED, []  # "do not request": nothing to do
    return t.request_message(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, (0.0,) * REQUEST_MESSAGE_EXTRA_PARAMS), []


@dataclass(frozen=True)
class Route:
    handler: Callable[[CommandTarget, Command], Outcome]
    uses: tuple[int, ...]  # parameter numbers (from 1) that must be finite before the handler runs


# The one table of supported commands. Anything else is MAV_RESULT_UNSUPPORTED.
COMMANDS: dict[int, Route] = {
    mav.MAV_CMD_COMPONENT_ARM_DISARM: Route(_arm_disarm, (1, 2)),
    mav.MAV_CMD_MISSION_START: Route(_mission_start, (1, 2)),
    mav.MAV_CMD_DO_PAUSE_CONTINUE: Route(_pause_continue, (1,)),
    mav.MAV_CMD_DO_SET_MISSION_CURRENT: Route(_set_mission_current, (1, 2)),
    mav.MAV_CMD_MEDUSA_COOP_START: Route(_coop_start, (1, 2, 3, 4)),
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: Route(_set_message_interval, (1, 2)),
    mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: Route(_reboot, (1,)),
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: Route(_get_message_interval, (1,)),
    mav.MAV_CMD_REQUEST_MESSAGE: Route(_request_message, (1,)),
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Route(_request_autopilot_capabilities, (1,)),
}


def _float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan  # a malformed field is a non-finite parameter: refused if used
    return float(value)


def _valid_result(result: Any) -> bool:
    return isinstance(result, int) and not isinstance(result, bool) and result in _VALID_RESULTS


def _same_params(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    # NaN in a reserved parameter is legal and must still match its retransmission.
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


def _check_id(label: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not SOURCE_SYSTEM_MIN <= value <= MAVLINK_ID_MAX:
        raise ValueError(f"{label} must be an int in {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}, got {value!r}")


@dataclass
class _Answered:
    params: tuple[float, ...]
    replies: list[Any]
    at_s: float


class CommandServer:
    """Answers COMMAND_LONG and COMMAND_INT addressed to this component with COMMAND_ACK."""

    def __init__(self, system_id: int, component_id: int, target: CommandTarget) -> None:
        _check_id("system_id", system_id)
        _check_id("component_id", component_id)
        self.system_id = system_id
        self.component_id = component_id
        self.target = target
        # (sender system, sender component, command) -> last answer, for retransmissions.
        self._answered: OrderedDict[tuple[int, int, int], _Answered] = OrderedDict()

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        """Replies to ``msg``: [COMMAND_ACK, ...] or [] if it is not a command for this component."""
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            params = tuple(_float(getattr(msg, f"param{i}", None)) for i in range(1, COMMAND_PARAMS + 1))
            retransmission = _float(getattr(msg, "confirmation", 0)) > 0
        elif kind == "COMMAND_INT":
            params = tuple(_float(getattr(msg, name, None))
                           for name in ("param1", "param2", "param3", "param4", "x", "y", "z"))
            retransmission = False  # COMMAND_INT has no confirmation field
        else:
            return []
        if not self._addressed_to_me(msg):
            return []
        command = getattr(msg, "command", None)
        if isinstance(command, bool) or not isinstance(command, int):
            return []
        cmd = Command(command, params, msg.get_srcSystem(), msg.get_srcComponent())
        key = (cmd.src_system, cmd.src_component, cmd.command)
        previous = self._answered.get(key)
        if retransmission and previous is not None and _same_params(previous.params, params) \
                and 0.0 <= now_s - previous.at_s <= ACK_REPLAY_WINDOW_S:
            return list(previous.replies)
        replies = self._execute(cmd)
        self._remember(key, _Answered(params, replies, now_s))
        return list(replies)

    def _addressed_to_me(self, msg: Any) -> bool:
        system = getattr(msg, "target_system", None)
        component = getattr(msg, "target_component", None)
        return system in (BROADCAST_ID, self.system_id) and component in (BROADCAST_ID, self.component_id)

    def _execute(self, cmd: Command) -> list[Any]:
        route = COMMANDS.get(cmd.command)
        if route is None:
            result, extra = mav.MAV_RESULT_UNSUPPORTED, []
        elif not all(math.isfinite(cmd.p(i)) for i in route.uses):
            result, extra = _denied()
        else:
            result, extra = route.handler(self.target, cmd)
            if not _valid_result(result):
                result, extra = mav.MAV_RESULT_FAILED, []  # a target bug must not put garbage on the wire
        ack = mav.MAVLink_command_ack_message(cmd.command, result, target_system=cmd.src_system,
                                              target_component=cmd.src_component)
        return [ack, *extra]

    def _remember(self, key: tuple[int, int, int], answer: _Answered) -> None:
        self._answered[key] = answer
        self._answered.move_to_end(key)
        while len(self._answered) > ACK_REPLAY_MAX_ENTRIES:
            self._answered.popitem(last=False)
