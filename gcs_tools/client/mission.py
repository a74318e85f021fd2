"""Ground side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

Reads:  the vehicle's replies on ``conn`` (see :mod:`gcs_tools.client.core`).
Writes: the mission requests and items to the vehicle on ``conn``; nothing on disk.
Parameters: ``timeout_s``, the budget of one protocol step (see core).

* Upload: MISSION_COUNT -> MISSION_REQUEST_INT / legacy MISSION_REQUEST (both answered with
  MISSION_ITEM_INT, as the spec says) -> MISSION_ACK; re-requests answered again;
  MISSION_ACK with an error ends the upload (GcsError names the MAV_MISSION_RESULT and the
  item).
* Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item
  (MISSION_ITEM_INT or legacy MISSION_ITEM accepted) -> our MISSION_ACK.
* MISSION_CLEAR_ALL -> MISSION_ACK.
* In MISSION_ITEM_INT, x/y of global frames are degE7 (common.xml makes the non-_INT global
  frames the synonyms of the _INT ones), of local frames metres * 1e4, of any other frame
  the plain integer param5/param6.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from gcs_tools.client.core import (
    DEFAULT_TIMEOUT_S,
    FLOAT32_MAX,
    TARGET_COMPONENT,
    GcsError,
    Peer,
    enum_name,
    f32,
    mav,
    same_float,
)
from messages.units import DEG_E7_PER_DEG
from messages.wpl import MissionItem

MISSION_TYPE = mav.MAV_MISSION_TYPE_MISSION
LOCAL_E4_PER_M = 1e4
_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1
_UINT8_MAX, _UINT16_MAX = 2 ** 8 - 1, 2 ** 16 - 1


def _frames(*names: str) -> frozenset[int]:
    return frozenset(getattr(mav, n) for n in names if hasattr(mav, n))


GLOBAL_FRAMES = _frames("MAV_FRAME_GLOBAL", "MAV_FRAME_GLOBAL_INT", "MAV_FRAME_GLOBAL_RELATIVE_ALT",
                        "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT", "MAV_FRAME_GLOBAL_TERRAIN_ALT",
                        "MAV_FRAME_GLOBAL_TERRAIN_ALT_INT")
LOCAL_FRAMES = _frames("MAV_FRAME_LOCAL_NED", "MAV_FRAME_LOCAL_ENU", "MAV_FRAME_LOCAL_OFFSET_NED",
                       "MAV_FRAME_BODY_NED", "MAV_FRAME_BODY_OFFSET_NED", "MAV_FRAME_BODY_FRD",
                       "MAV_FRAME_LOCAL_FRD", "MAV_FRAME_LOCAL_FLU")


def _mission_ack_error(ack: Any, system_id: int, doing: str) -> GcsError:
    return GcsError(f"vehicle {system_id} refused {doing}: "
                    f"{enum_name('MAV_MISSION_RESULT', ack.type)}")


# --------------------------------------------------------------------------- mission items


def _check_f32(item: MissionItem, name: str) -> float:
    value = float(getattr(item, name))
    if math.isfinite(value) and abs(value) > FLOAT32_MAX:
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
        want, got = f32(float(getattr(expected, name))), float(getattr(msg, name))
        if not same_float(want, got):
            diffs.append(f"{name} {want!r} != {got!r} (float32)")
    return diffs


# --------------------------------------------------------------------------- mission protocol


def upload_mission(conn: Any, system_id: int, items: Sequence[MissionItem],
                   timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """Upload ``items`` (numbered 0..n-1) with the mission protocol; GcsError unless ACCEPTED."""
    peer = Peer(conn, system_id, timeout_s)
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

    last_sent: int | None = None  # None: MISSION_COUNT is the last thing sent
    requested: set[int] = set()
    send_count()
    deadline = peer.now_s() + peer.timeout_s
    next_resend = peer.now_s() + peer.resend_s
    types = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]

    def ours(msg: Any) -> bool:
        return getattr(msg, "mission_type", MISSION_TYPE) == MISSION_TYPE

    while True:
        msg = peer.recv(types, min(deadline, next_resend), ours)
        now = peer.now_s()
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
    peer = Peer(conn, system_id, timeout_s)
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
    for expected, msg in zip(items, got, strict=True):
        diffs = _differences(expected, msg)
        if diffs:
            raise GcsError(f"vehicle {system_id}: downloaded {_item_label(expected)} differs "
                           f"from the upload: {'; '.join(diffs)}")


def clear_mission(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """MISSION_CLEAR_ALL; GcsError unless the vehicle ACKs MAV_MISSION_ACCEPTED."""
    peer = Peer(conn, system_id, timeout_s)
    peer.drain()
    ack = peer.request(
        lambda _attempt: conn.mav.mission_clear_all_send(system_id, TARGET_COMPONENT, MISSION_TYPE),
        ["MISSION_ACK"], lambda m: getattr(m, "mission_type", MISSION_TYPE) == MISSION_TYPE,
        "MISSION_CLEAR_ALL")
    if ack.type != mav.MAV_MISSION_ACCEPTED:
        raise _mission_ack_error(ack, system_id, "to clear the mission")
