"""Ground-side MAVLink protocol client: mission, parameter and command protocols, one vehicle
at a time, over a pymavlink connection (``messages.dialect.connection``, udpout to it).

Reads:  replies from the vehicle on ``conn`` (only those whose header system id is the
        vehicle's and, where the message has one, whose target system is 0 or ours).
Writes: requests to the vehicle on ``conn``; nothing on disk.
Parameters: ``timeout_s`` of every call is the budget of ONE protocol step (one expected
        reply): within it the request is sent up to 1 + RESEND_RETRIES times, evenly
        spaced, as the MAVLink services ask (resend on timeout, about 5 retries).  A step
        that gets no reply raises GcsError naming the vehicle, the step and the last
        STATUSTEXT it sent.

Specs followed (https://mavlink.io/en/services/...):

* mission.html: upload MISSION_COUNT -> MISSION_REQUEST_INT / legacy MISSION_REQUEST (both
  answered with MISSION_ITEM_INT, as the spec says) -> MISSION_ACK; re-requests answered
  again; MISSION_ACK with an error ends the upload (GcsError names the MAV_MISSION_RESULT and
  the item).  Download MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item
  (MISSION_ITEM_INT or legacy MISSION_ITEM accepted) -> our MISSION_ACK.  MISSION_CLEAR_ALL.
  In MISSION_ITEM_INT, x/y of global frames are degE7 (common.xml makes the non-_INT global
  frames the synonyms of the _INT ones), of local frames metres * 1e4, of any other frame
  the plain integer param5/param6.
* command.html: COMMAND_LONG resent with confirmation + 1 until its COMMAND_ACK; after
  MAV_RESULT_IN_PROGRESS the step restarts without resending.
* parameter.html: PARAM_REQUEST_READ / PARAM_REQUEST_LIST / PARAM_SET -> PARAM_VALUE.  A
  PARAM_SET whose echo carries another value (the old one) is a rejection (ParamRejected).
  Integer types: bytewise encoding per the spec, or C cast (ArduPilot style) when the value
  shows it or the vehicle's AUTOPILOT_VERSION capabilities say so.

This is a ground tool: wall-clock waits (time.monotonic) are fine here.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

from autopilot.mission.wpl import MissionItem
from messages.dialect import connection as mav_connection
from messages.dialect import load

mav = load()

__all__ = [
    "GcsError", "ParamRejected", "ParamValue", "DEFAULT_TIMEOUT_S", "RESEND_RETRIES",
    "upload_mission", "download_mission", "verify_mission", "clear_mission",
    "send_command", "read_boot_time_ms", "fleet_start_time_s", "coop_start",
    "coop_start_results", "get_param", "read_param", "set_param", "fetch_params",
    "encode_mission_item", "decode_mission_item", "enum_name", "param_equal", "values_of",
    "vehicle_connection", "DEFAULT_HOST", "DEFAULT_PORT_BASE",
]

#: Where vehicle i answers: UDP DEFAULT_HOST:(DEFAULT_PORT_BASE + i).
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT_BASE = 14600
DEFAULT_SOURCE_SYSTEM = 255
SOURCE_COMPONENT = mav.MAV_COMP_ID_MISSIONPLANNER
PORT_MAX = 65535
#: Default budget of one protocol step (one expected reply), s.
DEFAULT_TIMEOUT_S = 3.0
#: Resends of a request within one step (the MAVLink services recommend 5 retries).
RESEND_RETRIES = 5
#: The component we address: the vehicle's autopilot.
TARGET_COMPONENT = mav.MAV_COMP_ID_AUTOPILOT1
MISSION_TYPE = mav.MAV_MISSION_TYPE_MISSION

DEG_E7_PER_DEG = 1e7
LOCAL_E4_PER_M = 1e4
_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1
_UINT8_MAX, _UINT16_MAX = 2 ** 8 - 1, 2 ** 16 - 1
_FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
_CONFIRMATION_MAX = 255
_PARAM_ID_MAX_CHARS = 16
#: PARAM_REQUEST_READ by name sets param_index to -1.
_PARAM_INDEX_BY_NAME = -1
#: Messages drained per drain() call at most, so a fast telemetry stream cannot stall us.
_DRAIN_MAX_MESSAGES = 10_000
_MS_PER_S = 1000.0


def _frames(*names: str) -> frozenset[int]:
    return frozenset(getattr(mav, n) for n in names if hasattr(mav, n))


GLOBAL_FRAMES = _frames("MAV_FRAME_GLOBAL", "MAV_FRAME_GLOBAL_INT", "MAV_FRAME_GLOBAL_RELATIVE_ALT",
                        "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT", "MAV_FRAME_GLOBAL_TERRAIN_ALT",
                        "MAV_FRAME_GLOBAL_TERRAIN_ALT_INT")
LOCAL_FRAMES = _frames("MAV_FRAME_LOCAL_NED", "MAV_FRAME_LOCAL_ENU", "MAV_FRAME_LOCAL_OFFSET_NED",
                       "MAV_FRAME_BODY_NED", "MAV_FRAME_BODY_OFFSET_NED", "MAV_FRAME_BODY_FRD",
                       "MAV_FRAME_LOCAL_FRD", "MAV_FRAME_LOCAL_FLU")


class GcsError(Exception):
    """A vehicle did not answer, refused something, or the request cannot be sent."""


class ParamRejected(GcsError):
    """The PARAM_VALUE echo of a PARAM_SET carries another value than the one set."""


def enum_name(enum: str, value: int) -> str:
    """The dialect's name of ``value`` in ``enum`` (e.g. MAV_RESULT_DENIED), else the number."""
    entry = mav.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum} {value}"


# --------------------------------------------------------------------------- plumbing


class _Peer:
    """One vehicle on one connection: filtered receive, STATUSTEXT capture, resend timing."""

    def __init__(self, conn: Any, system_id: int, timeout_s: float) -> None:
        if isinstance(system_id, bool) or not isinstance(system_id, int) or not 1 <= system_id <= 255:
            raise GcsError(f"vehicle id must be an int in 1..255, got {system_id!r}")
        if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
            raise GcsError(f"timeout must be a positive number of seconds, got {timeout_s!r}")
        self.conn = conn
        self.system_id = system_id
        self.timeout_s = float(timeout_s)
        self.resend_s = self.timeout_s / (1 + RESEND_RETRIES)
        self.last_text: Optional[str] = None
        self.own_system = conn.mav.srcSystem

    def drain(self) -> None:
        """Drop replies left over from earlier exchanges (resends answered twice)."""
        for _ in range(_DRAIN_MAX_MESSAGES):
            msg = self.conn.recv_msg()
            if msg is None:
                return
            self._note_text(msg)

    def _note_text(self, msg: Any) -> None:
        if msg.get_type() == "STATUSTEXT" and msg.get_srcSystem() == self.system_id:
            self.last_text = msg.text

    def _for_us(self, msg: Any) -> bool:
        if msg.get_srcSystem() != self.system_id:
            return False
        target = getattr(msg, "target_system", 0)
        return target in (0, self.own_system)

    def recv(self, types: Sequence[str], deadline_s: float,
             accept: Optional[Callable[[Any], bool]] = None) -> Optional[Any]:
        """Next message of ``types`` from the vehicle passing ``accept``, or None at deadline."""
        wanted = list(types) + ["STATUSTEXT"]
        while True:
            remaining = deadline_s - time.monotonic()
            if remaining <= 0.0:
                return None
            msg = self.conn.recv_match(type=wanted, blocking=True, timeout=remaining)
            if msg is None:
                continue  # recv_match may return early; the loop re-checks the deadline
            self._note_text(msg)
            if msg.get_type() not in types or not self._for_us(msg):
                continue
            if accept is None or accept(msg):
                return msg

    def error(self, what: str) -> GcsError:
        text = f"vehicle {self.system_id} did not answer {what} within {self.timeout_s:g} s"
        if self.last_text:
            text += f" (its last STATUSTEXT: {self.last_text!r})"
        return GcsError(text)

    def request(self, send: Callable[[int], None], types: Sequence[str],
                accept: Callable[[Any], bool], what: str) -> Any:
        """Send (attempt 0, 1, ...) every resend_s until an accepted reply; GcsError at timeout."""
        deadline = time.monotonic() + self.timeout_s
        attempt = 0
        while True:
            send(attempt)
            attempt += 1
            msg = self.recv(types, min(deadline, time.monotonic() + self.resend_s), accept)
            if msg is not None:
                return msg
            if time.monotonic() >= deadline:
                raise self.error(what)


def vehicle_connection(system_id: int, host: str = DEFAULT_HOST, port_base: int = DEFAULT_PORT_BASE,
                       source_system: int = DEFAULT_SOURCE_SYSTEM,
                       signing_key: Optional[bytes] = None) -> Any:
    """udpout connection to vehicle ``system_id`` at host:(port_base + id), signing if a
    32-byte key is given, announced with one GCS HEARTBEAT.  GcsError on a bad id or port."""
    if isinstance(system_id, bool) or not isinstance(system_id, int) or not 1 <= system_id <= 255:
        raise GcsError(f"unknown vehicle {system_id!r}: ids are 1..255")
    port = port_base + system_id
    if not 0 < port <= PORT_MAX:
        raise GcsError(f"vehicle {system_id}: port {port} (port base + id) is not a UDP port")
    try:
        conn = mav_connection(f"udpout:{host}:{port}", source_system=source_system,
                              source_component=SOURCE_COMPONENT)
    except (OSError, ValueError) as exc:
        raise GcsError(f"cannot open a link to vehicle {system_id}: {exc}") from None
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True)
    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
    return conn


def _pairs(conns: Mapping[int, Any] | Iterable[tuple[int, Any]]) -> list[tuple[int, Any]]:
    """(system id, connection) pairs from a mapping or an iterable of pairs."""
    return list(conns.items()) if isinstance(conns, Mapping) else list(conns)


def _mission_ack_error(ack: Any, system_id: int, doing: str) -> GcsError:
    return GcsError(f"vehicle {system_id} refused {doing}: "
                    f"{enum_name('MAV_MISSION_RESULT', ack.type)}")


# --------------------------------------------------------------------------- mission items


def _f32(value: float) -> float:
    """value as the float32 the wire carries (NaN stays NaN)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _check_f32(item: MissionItem, name: str) -> float:
    value = float(getattr(item, name))
    if math.isfinite(value) and abs(value) > _FLOAT32_MAX:
        raise GcsError(f"item {item.seq}: {name} {value} does not fit a float32")
    return value


def _int_coordinate(item: MissionItem, name: str) -> int:
    value = float(getattr(item, name))
    if item.frame in GLOBAL_FRAMES:
        scaled, unit = value * DEG_E7_PER_DEG, "degE7"
    elif item.frame in LOCAL_FRAMES:
        scaled, unit = value * LOCAL_E4_PER_M, "m * 1e4"
    else:
        if not (math.isfinite(value) and value.is_integer()):
            raise GcsError(f"item {item.seq}: {name} {value} must be an integer in frame "
                           f"{enum_name('MAV_FRAME', item.frame)} (MISSION_ITEM_INT has int32 x, y)")
        scaled, unit = value, "int"
    if not math.isfinite(scaled) or not _INT32_MIN <= round(scaled) <= _INT32_MAX:
        raise GcsError(f"item {item.seq}: {name} {value} is not finite or out of the int32 "
                       f"range as {unit}")
    return int(round(scaled))


def encode_mission_item(item: MissionItem) -> dict[str, Any]:
    """The MISSION_ITEM_INT fields of ``item`` (x, y scaled to int32); GcsError if it can't be sent."""
    if item.command > _UINT16_MAX or item.frame > _UINT8_MAX or item.seq > _UINT16_MAX:
        raise GcsError(f"item {item.seq}: command, frame or seq out of its MAVLink field range")
    fields = {"seq": item.seq, "frame": item.frame, "command": item.command,
              "current": item.current, "autocontinue": item.autocontinue}
    for name in ("param1", "param2", "param3", "param4", "z"):
        fields[name] = _check_f32(item, name)
    fields["x"] = _int_coordinate(item, "x")
    fields["y"] = _int_coordinate(item, "y")
    return fields


def decode_mission_item(msg: Any) -> MissionItem:
    """MissionItem (x, y in degrees for global frames) of a MISSION_ITEM_INT or MISSION_ITEM."""
    x, y = float(msg.x), float(msg.y)
    if msg.get_type() == "MISSION_ITEM_INT":
        if msg.frame in GLOBAL_FRAMES:
            x, y = msg.x / DEG_E7_PER_DEG, msg.y / DEG_E7_PER_DEG
        elif msg.frame in LOCAL_FRAMES:
            x, y = msg.x / LOCAL_E4_PER_M, msg.y / LOCAL_E4_PER_M
    try:
        return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                           msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
    except ValueError as exc:
        raise GcsError(f"vehicle sent an invalid mission item: {exc}") from None


def _item_label(item: MissionItem) -> str:
    return (f"item {item.seq} ({enum_name('MAV_CMD', item.command)}, "
            f"frame {enum_name('MAV_FRAME', item.frame)})")


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _differences(expected: MissionItem, msg: Any) -> list[str]:
    """Fields where the downloaded ``msg`` differs from ``expected`` after wire rounding."""
    diffs = []
    for name in ("seq", "frame", "command", "autocontinue"):
        if getattr(expected, name) != getattr(msg, name):
            diffs.append(f"{name} {getattr(expected, name)} != {getattr(msg, name)}")
    floats = ["param1", "param2", "param3", "param4", "z"]
    if msg.get_type() == "MISSION_ITEM_INT":
        wire = encode_mission_item(expected)
        for name in ("x", "y"):
            if wire[name] != getattr(msg, name):
                diffs.append(f"{name} {wire[name]} != {getattr(msg, name)} (int32 on the wire)")
    else:
        floats += ["x", "y"]  # legacy MISSION_ITEM: everything is a float32
    for name in floats:
        want, got = _f32(float(getattr(expected, name))), float(getattr(msg, name))
        if not _same(want, got):
            diffs.append(f"{name} {want!r} != {got!r} (float32)")
    return diffs


# --------------------------------------------------------------------------- mission protocol


def upload_mission(conn: Any, system_id: int, items: Sequence[MissionItem],
                   timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """Upload ``items`` (numbered 0..n-1) with the mission protocol; GcsError unless ACCEPTED."""
    peer = _Peer(conn, system_id, timeout_s)
    wires = []
    for k, item in enumerate(items):
        if item.seq != k:
            raise GcsError(f"item at position {k} has seq {item.seq}: items must be numbered 0, 1, ...")
        wires.append(encode_mission_item(item))  # every item is checked before anything is sent
    count = len(items)
    peer.drain()

    def send_count() -> None:
        conn.mav.mission_count_send(system_id, TARGET_COMPONENT, count, MISSION_TYPE)

    def send_item(seq: int) -> None:
        w = wires[seq]
        conn.mav.mission_item_int_send(
            system_id, TARGET_COMPONENT, w["seq"], w["frame"], w["command"], w["current"],
            w["autocontinue"], w["param1"], w["param2"], w["param3"], w["param4"],
            w["x"], w["y"], w["z"], MISSION_TYPE)

    last_sent: Optional[int] = None  # None: MISSION_COUNT is the last thing sent
    requested: set[int] = set()
    send_count()
    deadline = time.monotonic() + peer.timeout_s
    next_resend = time.monotonic() + peer.resend_s
    types = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]

    def ours(msg: Any) -> bool:
        return getattr(msg, "mission_type", MISSION_TYPE) == MISSION_TYPE

    while True:
        msg = peer.recv(types, min(deadline, next_resend), ours)
        now = time.monotonic()
        if msg is None:
            if now >= deadline:
                waiting = ("MISSION_COUNT" if last_sent is None else
                           f"MISSION_ITEM_INT {last_sent} (no next request or MISSION_ACK)")
                raise peer.error(f"the mission upload after {waiting}")
            # Resend what the vehicle has not answered: harmless if it was only the reply
            # that got lost, since the spec drops out-of-sequence items.
            send_count() if last_sent is None else send_item(last_sent)
            next_resend = now + peer.resend_s
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type != mav.MAV_MISSION_ACCEPTED:
                where = ("at MISSION_COUNT" if last_sent is None
                         else f"at {_item_label(items[last_sent])}")
                raise GcsError(f"vehicle {system_id} rejected the mission: "
                               f"{enum_name('MAV_MISSION_RESULT', msg.type)} {where}")
            if len(requested) != count:
                raise GcsError(f"vehicle {system_id} accepted the mission after requesting only "
                               f"{len(requested)} of its {count} items")
            return
        seq = msg.seq
        if not 0 <= seq < count:
            continue  # not an item of this mission: nothing sensible to send back
        send_item(seq)
        requested.add(seq)
        last_sent = seq
        deadline = now + peer.timeout_s
        next_resend = now + peer.resend_s


def _download_raw(conn: Any, system_id: int, timeout_s: float) -> list[Any]:
    peer = _Peer(conn, system_id, timeout_s)
    peer.drain()

    def ours(msg: Any) -> bool:
        return getattr(msg, "mission_type", MISSION_TYPE) == MISSION_TYPE

    reply = peer.request(
        lambda _attempt: conn.mav.mission_request_list_send(system_id, TARGET_COMPONENT, MISSION_TYPE),
        ["MISSION_COUNT", "MISSION_ACK"], ours, "MISSION_REQUEST_LIST")
    if reply.get_type() == "MISSION_ACK":
        raise _mission_ack_error(reply, system_id, "the mission download")
    items = []
    for seq in range(reply.count):
        def is_item(msg: Any, seq: int = seq) -> bool:
            # Out-of-sequence items are dropped (and the expected one re-requested).
            return ours(msg) and (msg.get_type() == "MISSION_ACK" or msg.seq == seq)

        got = peer.request(
            lambda _attempt, seq=seq: conn.mav.mission_request_int_send(
                system_id, TARGET_COMPONENT, seq, MISSION_TYPE),
            ["MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"], is_item,
            f"MISSION_REQUEST_INT {seq} of {reply.count}")
        if got.get_type() == "MISSION_ACK":
            raise _mission_ack_error(got, system_id, f"the download of item {seq}")
        items.append(got)
    conn.mav.mission_ack_send(system_id, TARGET_COMPONENT, mav.MAV_MISSION_ACCEPTED, MISSION_TYPE)
    return items


def download_mission(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> list[MissionItem]:
    """The vehicle's mission, item by item; GcsError if it does not answer or refuses."""
    return [decode_mission_item(m) for m in _download_raw(conn, system_id, timeout_s)]


def verify_mission(conn: Any, system_id: int, items: Sequence[MissionItem],
                   timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """Download the mission and compare it with ``items`` (float32/degE7 rounding aware).

    ``current`` is not compared: on download it tells the vehicle's progress, not the plan.
    """
    got = _download_raw(conn, system_id, timeout_s)
    if len(got) != len(items):
        raise GcsError(f"vehicle {system_id} holds {len(got)} mission items, expected {len(items)}")
    for expected, msg in zip(items, got):
        diffs = _differences(expected, msg)
        if diffs:
            raise GcsError(f"vehicle {system_id}: downloaded {_item_label(expected)} differs "
                           f"from the upload: {'; '.join(diffs)}")


def clear_mission(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """MISSION_CLEAR_ALL; GcsError unless the vehicle ACKs MAV_MISSION_ACCEPTED."""
    peer = _Peer(conn, system_id, timeout_s)
    peer.drain()
    ack = peer.request(
        lambda _attempt: conn.mav.mission_clear_all_send(system_id, TARGET_COMPONENT, MISSION_TYPE),
        ["MISSION_ACK"], lambda m: getattr(m, "mission_type", MISSION_TYPE) == MISSION_TYPE,
        "MISSION_CLEAR_ALL")
    if ack.type != mav.MAV_MISSION_ACCEPTED:
        raise _mission_ack_error(ack, system_id, "to clear the mission")


# --------------------------------------------------------------------------- command protocol


def _command_params(params: Sequence[float]) -> list[float]:
    values = [float(p) for p in params]
    if len(values) > 7:
        raise GcsError(f"a command has at most 7 parameters, got {len(values)}")
    for v in values:
        if math.isfinite(v) and abs(v) > _FLOAT32_MAX:
            raise GcsError(f"command parameter {v} does not fit a float32")
    return values + [0.0] * (7 - len(values))


def send_command(conn: Any, system_id: int, command: int, params: Sequence[float] = (),
                 timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
    """COMMAND_LONG until its COMMAND_ACK; returns the final MAV_RESULT.  GcsError on timeout."""
    peer = _Peer(conn, system_id, timeout_s)
    p = _command_params(params)
    peer.drain()

    def send(attempt: int) -> None:
        conn.mav.command_long_send(system_id, TARGET_COMPONENT, command,
                                   min(attempt, _CONFIRMATION_MAX), *p)

    def is_ack(msg: Any) -> bool:
        return msg.command == command

    what = f"{enum_name('MAV_CMD', command)} (COMMAND_LONG)"
    ack = peer.request(send, ["COMMAND_ACK"], is_ack, what)
    while ack.result == mav.MAV_RESULT_IN_PROGRESS:
        # The command arrived and runs: wait for its final ACK, no more resends.
        ack = peer.recv(["COMMAND_ACK"], time.monotonic() + peer.timeout_s, is_ack)
        if ack is None:
            raise peer.error(f"the final COMMAND_ACK of {what} after MAV_RESULT_IN_PROGRESS")
    return int(ack.result)


def _request_message(peer: _Peer, message_id: int, types: Sequence[str],
                     accept: Callable[[Any], bool], what: str) -> Any:
    """MAV_CMD_REQUEST_MESSAGE until a message of ``types`` arrives; stops early on a refusal."""
    conn, system_id = peer.conn, peer.system_id
    deadline = time.monotonic() + peer.timeout_s
    attempt = 0
    refusal: Optional[int] = None

    def wanted(msg: Any) -> bool:
        if msg.get_type() == "COMMAND_ACK":
            return msg.command == mav.MAV_CMD_REQUEST_MESSAGE
        return accept(msg)

    while True:
        if refusal is None:
            conn.mav.command_long_send(system_id, TARGET_COMPONENT, mav.MAV_CMD_REQUEST_MESSAGE,
                                       min(attempt, _CONFIRMATION_MAX), message_id, 0, 0, 0, 0, 0, 0)
            attempt += 1
        msg = peer.recv(list(types) + ["COMMAND_ACK"],
                        min(deadline, time.monotonic() + peer.resend_s), wanted)
        if msg is not None and msg.get_type() != "COMMAND_ACK":
            return msg
        if msg is not None and msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
            refusal = msg.result  # keep listening: telemetry may still carry what we need
        if time.monotonic() >= deadline:
            err = peer.error(what)
            if refusal is not None:
                err = GcsError(f"{err} (MAV_CMD_REQUEST_MESSAGE: {enum_name('MAV_RESULT', refusal)})")
            raise err


def read_boot_time_ms(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
    """The vehicle's time_boot_ms: from SYSTEM_TIME (asked with MAV_CMD_REQUEST_MESSAGE) or any
    telemetry message carrying time_boot_ms, whichever comes first."""
    peer = _Peer(conn, system_id, timeout_s)
    peer.drain()
    types = ["SYSTEM_TIME", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
             "MEDUSA_COORD_STATE"]
    msg = _request_message(peer, mav.MAVLINK_MSG_ID_SYSTEM_TIME, types, lambda m: True,
                           "a request for SYSTEM_TIME (time_boot_ms)")
    return int(msg.time_boot_ms)


def fleet_start_time_s(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], delay_s: float,
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> float:
    """max over the vehicles of their boot clock, plus ``delay_s``: a common start time, s.

    conns: system id -> connection (or (id, connection) pairs).  The clocks are read one
    after the other, so the max is the freshest reading."""
    pairs = _pairs(conns)
    if not pairs:
        raise GcsError("no vehicles given")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise GcsError(f"start delay must be >= 0 s, got {delay_s}")
    latest_ms = max(read_boot_time_ms(c, sid, timeout_s) for sid, c in pairs)
    return latest_ms / _MS_PER_S + delay_s


def _coop_params(start_time_s: float, formation_speed: float, comms_mode: int,
                 periodic_rate_hz: float) -> list[float]:
    if not (math.isfinite(start_time_s) and start_time_s >= 0.0):
        raise GcsError(f"start time must be >= 0 s, got {start_time_s}")
    if not (math.isfinite(formation_speed) and formation_speed >= 0.0):
        raise GcsError(f"formation speed must be >= 0 1/s, got {formation_speed}")
    if comms_mode not in mav.enums["MEDUSA_COMMS_MODE"] or comms_mode == mav.MEDUSA_COMMS_MODE_ENUM_END:
        raise GcsError(f"unknown MEDUSA_COMMS_MODE {comms_mode}")
    if comms_mode == mav.MEDUSA_COMMS_MODE_PERIODIC:
        if not (math.isfinite(periodic_rate_hz) and periodic_rate_hz > 0.0):
            raise GcsError(f"periodic comms need a rate > 0 Hz, got {periodic_rate_hz}")
    else:
        periodic_rate_hz = 0.0  # ignored by the vehicles in the other modes
    return [start_time_s, formation_speed, float(comms_mode), periodic_rate_hz]


def coop_start_results(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], start_time_s: float, formation_speed: float = 0.0,
                       comms_mode: int = mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
                       periodic_rate_hz: float = 0.0, timeout_s: float = DEFAULT_TIMEOUT_S,
                       ) -> dict[int, int | GcsError]:
    """MAV_CMD_MEDUSA_COOP_START to every vehicle; its MAV_RESULT, or the GcsError, per id."""
    params = _coop_params(start_time_s, formation_speed, comms_mode, periodic_rate_hz)
    results: dict[int, int | GcsError] = {}
    for system_id, conn in _pairs(conns):
        try:
            results[system_id] = send_command(conn, system_id, mav.MAV_CMD_MEDUSA_COOP_START,
                                              params, timeout_s)
        except GcsError as exc:  # the others still get the command
            results[system_id] = exc
    return results


def coop_start(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], start_time_s: float, formation_speed: float = 0.0,
               comms_mode: int = mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
               periodic_rate_hz: float = 0.0, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """Start the cooperative mission on every vehicle (conns: system id -> connection, or
    (id, connection) pairs) at
    ``start_time_s`` on the shared clock (0 = now).  GcsError naming every vehicle that did not
    answer or accept; all vehicles are tried first."""
    results = coop_start_results(conns, start_time_s, formation_speed, comms_mode,
                                 periodic_rate_hz, timeout_s)
    failures = [f"vehicle {sid}: {r}" if isinstance(r, GcsError)
                else f"vehicle {sid}: {enum_name('MAV_RESULT', r)}"
                for sid, r in results.items()
                if isinstance(r, GcsError) or r != mav.MAV_RESULT_ACCEPTED]
    if failures:
        raise GcsError("MAV_CMD_MEDUSA_COOP_START failed: " + "; ".join(failures))


# --------------------------------------------------------------------------- parameter protocol

_FLOAT_TYPES = frozenset((mav.MAV_PARAM_TYPE_REAL32, mav.MAV_PARAM_TYPE_REAL64))
# (bytes, signed) of the integer types that fit the 4-byte param_value bytewise.
_INT_LAYOUT = {
    mav.MAV_PARAM_TYPE_UINT8: (1, False), mav.MAV_PARAM_TYPE_INT8: (1, True),
    mav.MAV_PARAM_TYPE_UINT16: (2, False), mav.MAV_PARAM_TYPE_INT16: (2, True),
    mav.MAV_PARAM_TYPE_UINT32: (4, False), mav.MAV_PARAM_TYPE_INT32: (4, True),
}
ENCODING_FLOAT, ENCODING_C_CAST, ENCODING_BYTEWISE = "float", "c_cast", "bytewise"
_BITS_PER_BYTE = 8


@dataclass(frozen=True)
class ParamValue:
    """One PARAM_VALUE, decoded: ``value`` is the number; ``encoding`` how it was carried."""

    name: str
    value: float
    param_type: int
    encoding: str
    index: int
    count: int
    raw: float


def _bits(raw: float) -> int:
    return struct.unpack("<I", struct.pack("<f", raw))[0]


def _bytewise_int(raw: float, param_type: int) -> Optional[int]:
    """The integer bytewise-encoded in raw, or None if raw is not a clean bytewise value."""
    size, signed = _INT_LAYOUT[param_type]
    bits = _bits(raw)
    width = size * _BITS_PER_BYTE
    value = bits & ((1 << width) - 1)
    if size < 4 and bits >> width:
        return None  # bytes beyond the type are set: not a union of this type
    if signed and value >> (width - 1):
        value -= 1 << width
    return value


def _decode_param(msg: Any) -> ParamValue:
    raw, ptype = float(msg.param_value), msg.param_type
    encoding, value = ENCODING_FLOAT, raw
    if ptype in _INT_LAYOUT:
        # C cast (ArduPilot) gives integral floats, bytewise (the spec) gives tiny denormals or
        # NaNs for small integers; 0 reads the same both ways.
        if math.isfinite(raw) and raw.is_integer() and raw != 0.0:
            encoding = ENCODING_C_CAST
        else:
            as_int = _bytewise_int(raw, ptype)
            encoding = ENCODING_BYTEWISE if as_int is not None else ENCODING_C_CAST
            value = float(as_int) if as_int is not None else raw
    return ParamValue(msg.param_id, value, ptype, encoding, msg.param_index, msg.param_count, raw)


def _encode_param(value: float, param_type: int, encoding: str, name: str) -> float:
    if param_type not in _INT_LAYOUT:
        if math.isfinite(value) and abs(value) > _FLOAT32_MAX:
            raise GcsError(f"{name}: {value} does not fit a float32")
        return value
    size, signed = _INT_LAYOUT[param_type]
    width = size * _BITS_PER_BYTE
    low, high = (-(1 << (width - 1)), (1 << (width - 1)) - 1) if signed else (0, (1 << width) - 1)
    if not (math.isfinite(value) and value.is_integer() and low <= value <= high):
        raise GcsError(f"{name} is an integer parameter ({enum_name('MAV_PARAM_TYPE', param_type)}): "
                       f"{value:g} is not an integer in {low}..{high}")
    if encoding == ENCODING_C_CAST:
        return float(value)
    bits = int(value) & ((1 << width) - 1)
    return struct.unpack("<f", struct.pack("<I", bits))[0]


def _check_name(name: str) -> bytes:
    if not isinstance(name, str) or not name or len(name) > _PARAM_ID_MAX_CHARS or not name.isascii():
        raise GcsError(f"parameter name must be 1..{_PARAM_ID_MAX_CHARS} ASCII characters, got {name!r}")
    return name.encode("ascii")


def read_param(conn: Any, system_id: int, name: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> ParamValue:
    """PARAM_REQUEST_READ by name; the decoded PARAM_VALUE.  GcsError if none comes."""
    peer = _Peer(conn, system_id, timeout_s)
    param_id = _check_name(name)
    peer.drain()
    msg = peer.request(
        lambda _attempt: conn.mav.param_request_read_send(system_id, TARGET_COMPONENT, param_id,
                                                          _PARAM_INDEX_BY_NAME),
        ["PARAM_VALUE"], lambda m: m.param_id == name,
        f"PARAM_REQUEST_READ {name} (unknown parameter?)")
    return _decode_param(msg)


def get_param(conn: Any, system_id: int, name: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> float:
    """The value of parameter ``name``."""
    return read_param(conn, system_id, name, timeout_s).value


def _vehicle_param_encoding(peer: _Peer) -> Optional[str]:
    """C cast or bytewise from AUTOPILOT_VERSION.capabilities; None if it does not say."""
    try:
        msg = _request_message(peer, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, ["AUTOPILOT_VERSION"],
                               lambda m: True, "a request for AUTOPILOT_VERSION")
    except GcsError:
        return None
    if msg.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
        return ENCODING_C_CAST
    if msg.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
        return ENCODING_BYTEWISE
    return None


def _equal_on_wire(a: float, b: float, param_type: int) -> bool:
    if param_type in _INT_LAYOUT:
        return a == b
    return _same(_f32(a), _f32(b))


def set_param(conn: Any, system_id: int, name: str, value: float,
              timeout_s: float = DEFAULT_TIMEOUT_S, current: Optional[ParamValue] = None) -> float:
    """PARAM_SET ``name`` = ``value``; returns the value the vehicle echoes.

    ``current`` (from read_param/fetch_params) gives the type and old value; without it the
    parameter is read first.  ParamRejected if the echo carries another value.
    """
    value = float(value)
    if current is None:
        current = read_param(conn, system_id, name, timeout_s)
    peer = _Peer(conn, system_id, timeout_s)
    param_id = _check_name(name)
    encoding = current.encoding
    if current.param_type in _INT_LAYOUT and current.raw == 0.0:
        # Zero reads the same in both integer encodings: ask the vehicle; the spec's bytewise
        # otherwise (a C-cast vehicle then refuses the tiny float instead of misreading it).
        encoding = _vehicle_param_encoding(peer) or ENCODING_BYTEWISE
    wire = _encode_param(value, current.param_type, encoding, name)
    peer.drain()

    def send() -> None:
        conn.mav.param_set_send(system_id, TARGET_COMPONENT, param_id, wire, current.param_type)

    send()
    deadline = time.monotonic() + peer.timeout_s
    next_resend = time.monotonic() + peer.resend_s
    other: Optional[ParamValue] = None
    while True:
        msg = peer.recv(["PARAM_VALUE"], min(deadline, next_resend), lambda m: m.param_id == name)
        now = time.monotonic()
        if msg is not None:
            echo = _decode_param(msg)
            if _equal_on_wire(echo.value, value, current.param_type):
                return echo.value
            if other is None:
                # Could be a late answer to an earlier read: give the real echo one resend
                # interval to arrive before calling it a rejection.
                deadline = min(deadline, now + peer.resend_s)
            other = echo
            continue
        if now >= deadline:
            if other is None:
                raise peer.error(f"PARAM_SET {name}")
            kept = "kept" if _equal_on_wire(other.value, current.value, current.param_type) else "set"
            text = f"vehicle {system_id} rejected {name} = {value:g}: it {kept} {other.value:g}"
            if peer.last_text:
                text += f" (STATUSTEXT: {peer.last_text!r})"
            raise ParamRejected(text)
        if other is None:
            send()
        next_resend = now + peer.resend_s


def fetch_params(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> dict[str, ParamValue]:
    """Every parameter (PARAM_REQUEST_LIST; missing indices re-read one by one), by name."""
    peer = _Peer(conn, system_id, timeout_s)
    peer.drain()
    first = peer.request(
        lambda _attempt: conn.mav.param_request_list_send(system_id, TARGET_COMPONENT),
        ["PARAM_VALUE"], lambda m: True, "PARAM_REQUEST_LIST")
    count = first.param_count
    by_index: dict[int, ParamValue] = {}

    def keep(msg: Any) -> None:
        if 0 <= msg.param_index < count:
            by_index[msg.param_index] = _decode_param(msg)

    keep(first)
    # The list streams in; a pause of one resend interval ends it.
    while len(by_index) < count:
        msg = peer.recv(["PARAM_VALUE"], time.monotonic() + peer.resend_s)
        if msg is None:
            break
        keep(msg)
    for index in range(count):
        if index in by_index:
            continue
        msg = peer.request(
            lambda _attempt, index=index: conn.mav.param_request_read_send(
                system_id, TARGET_COMPONENT, b"", index),
            ["PARAM_VALUE"], lambda m, index=index: m.param_index == index,
            f"PARAM_REQUEST_READ of parameter index {index} of {count}")
        keep(msg)
    return {p.name: p for p in sorted(by_index.values(), key=lambda p: p.index)}


def param_equal(param: ParamValue, value: float) -> bool:
    """True if setting ``value`` would not change ``param`` (compared as the wire carries it)."""
    return _equal_on_wire(param.value, float(value), param.param_type)


def values_of(params: Iterable[ParamValue]) -> list[tuple[str, float]]:
    """(name, value) pairs, for autopilot.params.format_param_file."""
    return [(p.name, p.value) for p in params]
