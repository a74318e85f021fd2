"""Ground side of the MAVLink parameter protocol (https://mavlink.io/en/services/parameter.html).

Reads:  PARAM_VALUEs (and, for integer zero, AUTOPILOT_VERSION) from the vehicle on ``conn``.
Writes: PARAM_REQUEST_READ, PARAM_REQUEST_LIST and PARAM_SET to the vehicle on ``conn``;
        nothing on disk (``values_of`` gives what messages.param_file.format_param_file writes).
Parameters: ``timeout_s``, the budget of one protocol step (see :mod:`gcs_tools.client.core`).

PARAM_REQUEST_READ / PARAM_REQUEST_LIST / PARAM_SET -> PARAM_VALUE.  A PARAM_SET whose echo
carries another value (the old one) is a rejection (ParamRejected).  Integer types:
bytewise encoding per the spec, or C cast (ArduPilot style) when the value shows it or the
vehicle's AUTOPILOT_VERSION capabilities say so.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from gcs_tools.client.command import request_message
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
from messages.units import BITS_PER_BYTE

_PARAM_ID_MAX_CHARS = 16
#: PARAM_REQUEST_READ by name sets param_index to -1.
_PARAM_INDEX_BY_NAME = -1


class ParamRejected(GcsError):
    """The PARAM_VALUE echo of a PARAM_SET carries another value than the one set."""


# (bytes, signed) of the integer types that fit the 4-byte param_value bytewise.
_INT_LAYOUT = {
    mav.MAV_PARAM_TYPE_UINT8: (1, False), mav.MAV_PARAM_TYPE_INT8: (1, True),
    mav.MAV_PARAM_TYPE_UINT16: (2, False), mav.MAV_PARAM_TYPE_INT16: (2, True),
    mav.MAV_PARAM_TYPE_UINT32: (4, False), mav.MAV_PARAM_TYPE_INT32: (4, True),
}
ENCODING_FLOAT, ENCODING_C_CAST, ENCODING_BYTEWISE = "float", "c_cast", "bytewise"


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


def _bytewise_int(raw: float, param_type: int) -> int | None:
    """The integer bytewise-encoded in raw, or None if raw is not a clean bytewise value."""
    size, signed = _INT_LAYOUT[param_type]
    bits = _bits(raw)
    width = size * BITS_PER_BYTE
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
        if math.isfinite(value) and abs(value) > FLOAT32_MAX:
            raise GcsError(f"{name}: {value} does not fit a float32")
        return value
    size, signed = _INT_LAYOUT[param_type]
    width = size * BITS_PER_BYTE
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
    peer = Peer(conn, system_id, timeout_s)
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


def _vehicle_param_encoding(peer: Peer) -> str | None:
    """C cast or bytewise from AUTOPILOT_VERSION.capabilities; None if it does not say."""
    try:
        msg = request_message(peer, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, ["AUTOPILOT_VERSION"],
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
    return same_float(f32(a), f32(b))


def set_param(conn: Any, system_id: int, name: str, value: float,
              timeout_s: float = DEFAULT_TIMEOUT_S, current: ParamValue | None = None) -> float:
    """PARAM_SET ``name`` = ``value``; returns the value the vehicle echoes.

    ``current`` (from read_param/fetch_params) gives the type and old value; without it the
    parameter is read first.  ParamRejected if the echo carries another value.
    """
    value = float(value)
    if current is None:
        current = read_param(conn, system_id, name, timeout_s)
    peer = Peer(conn, system_id, timeout_s)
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
    deadline = peer.now_s() + peer.timeout_s
    next_resend = peer.now_s() + peer.resend_s
    other: ParamValue | None = None
    while True:
        msg = peer.recv(["PARAM_VALUE"], min(deadline, next_resend), lambda m: m.param_id == name)
        now = peer.now_s()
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
    peer = Peer(conn, system_id, timeout_s)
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
        msg = peer.recv(["PARAM_VALUE"], peer.now_s() + peer.resend_s)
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
    """(name, value) pairs, for messages.param_file.format_param_file."""
    return [(p.name, p.value) for p in params]
