"""UAVCAN v0 (DroneCAN) broadcast transport: CAN ids, framing, reassembly, transfer CRC.

Reads:  ``can.Message`` frames (29-bit ids) fed one by one to ``Reassembler.feed``.
Writes: ``can.Message`` frames from ``encode_frames``; each complete transfer's payload bytes
        to the ``Reassembler`` subclass's ``_deliver`` (the decoder's).
Parameters: ``Reassembler(data_type, max_transfer_bytes, transfer_timeout_s)``: the data
        type lookup (what a type id stands for, with its transfer CRC seed; None for an
        unknown type), the longest transfer accepted, and the time (in the frames' own clock,
        simulated seconds in SITL) after which a multi-frame transfer that has not ended is
        dropped as truncated.

Knows no DSDL: payloads are bytes here. Framing follows UAVCAN v0 as dronecan's
``Transfer.to_frames`` does: the 29-bit id holds priority, data type id and source node; the
tail byte holds start, end, toggle and transfer id; a transfer longer than 7 bytes is split
over frames with the transfer CRC (CRC-16-CCITT seeded with the type's signature CRC) in
front. The reassembler keeps one session per (source node, data type id), as libcanard does,
checks toggle, transfer id, frame sizes and CRC, and counts everything it throws away in
``rejected`` by reason. It never raises on frame content.
"""

from __future__ import annotations

import binascii
import math
from collections import Counter
from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

import can

from .checks import check_int

__all__ = [
    "PRIORITY_HIGHEST",
    "PRIORITY_HIGH",
    "PRIORITY_MEDIUM",
    "PRIORITY_LOW",
    "PRIORITY_LOWEST",
    "TRANSFER_ID_MODULO",
    "DEFAULT_TRANSFER_TIMEOUT_S",
    "MAX_SESSIONS",
    "FRAME_PAYLOAD_BYTES",
    "CRC_BYTES",
    "DataType",
    "Reassembler",
    "encode_frames",
    "next_transfer_id",
    "crc16_ccitt",
]

# libcanard's priority levels (0 is the most urgent of 32).
PRIORITY_HIGHEST = 0
PRIORITY_HIGH = 8
PRIORITY_MEDIUM = 16
PRIORITY_LOW = 24
PRIORITY_LOWEST = 31

TRANSFER_ID_MODULO = 32
#: libcanard's receive transfer timeout, in seconds.
DEFAULT_TRANSFER_TIMEOUT_S = 2.0
#: Bound on sessions held at once, so garbage with many ids cannot grow memory without end.
MAX_SESSIONS = 1024

# ---- CAN id and tail byte layout -----------------------------------------------------------

_PRIORITY_SHIFT = 24
_PRIORITY_MASK = 0x1F
_DTID_SHIFT = 8
_DTID_MASK = 0xFFFF
_SERVICE_BIT = 0x80
_NODE_ID_MASK = 0x7F
_NODE_ID_MIN = 1
_NODE_ID_MAX = 127
_TAIL_START = 0x80
_TAIL_END = 0x40
_TAIL_TOGGLE = 0x20
_TAIL_TID_MASK = 0x1F
_CLASSIC_FRAME_BYTES = 8
#: Payload bytes of one classic frame: one of its 8 bytes is the tail.
FRAME_PAYLOAD_BYTES = _CLASSIC_FRAME_BYTES - 1
#: Bytes of the transfer CRC in front of a multi-frame transfer.
CRC_BYTES = 2
_BYTE_BITS = 8
_BYTE_MASK = 0xFF

# ---- CRC-16-CCITT (poly 0x1021, no reflection, no final xor) ---------------------------


def crc16_ccitt(data: bytes | bytearray, initial: int) -> int:
    """The DroneCAN transfer CRC (same result as dronecan.dsdl.common.crc16_from_bytes).

    The standard library's binascii.crc_hqx is this very CRC (the XMODEM/HQX one, seed
    given), in C: a tenth of the time of a table-driven loop in Python.
    """
    return binascii.crc_hqx(data, initial)


def next_transfer_id(transfer_id: int) -> int:
    """The transfer id that follows ``transfer_id`` (they count modulo 32)."""
    return (transfer_id + 1) % TRANSFER_ID_MODULO


# ---- framing --------------------------------------------------------------------------------


def encode_frames(
    body: bytes,
    data_type_id: int,
    transfer_crc_seed: int,
    source_node_id: int,
    transfer_id: int,
    priority: int,
    timestamp_s: float,
) -> list[can.Message]:
    """Frames of one broadcast transfer of payload bytes ``body`` from ``source_node_id``.

    Classic CAN, extended ids; a body over 7 bytes becomes a multi-frame transfer with the
    transfer CRC (seeded with ``transfer_crc_seed``, the type's signature CRC) in front,
    exactly as dronecan.transport.Transfer.to_frames lays it out.
    """
    source_node_id = check_int("source_node_id", source_node_id, _NODE_ID_MIN, _NODE_ID_MAX)
    transfer_id = check_int("transfer_id", transfer_id, 0, TRANSFER_ID_MODULO - 1)
    priority = check_int("priority", priority, 0, _PRIORITY_MASK)
    if type(data_type_id) is not int or not 0 <= data_type_id <= _DTID_MASK:
        # The type's own id, not a caller's argument: checked without check_int's cost.
        raise ValueError(f"data_type_id must be an integer in [0, {_DTID_MASK}], got {data_type_id!r}")
    if isinstance(timestamp_s, bool) or not isinstance(timestamp_s, (int, float)) or not math.isfinite(timestamp_s):
        raise ValueError(f"timestamp_s must be a finite number, got {timestamp_s!r}")

    can_id = (priority << _PRIORITY_SHIFT) | (data_type_id << _DTID_SHIFT) | source_node_id
    if len(body) <= FRAME_PAYLOAD_BYTES:
        tail = _TAIL_START | _TAIL_END | transfer_id
        return [can.Message(timestamp=timestamp_s, arbitration_id=can_id, is_extended_id=True,
                            data=body + bytes((tail,)))]

    crc = crc16_ccitt(body, transfer_crc_seed)
    stream = bytes((crc & _BYTE_MASK, crc >> _BYTE_BITS)) + body
    frames = []
    toggle = 0
    last_start = len(stream) - FRAME_PAYLOAD_BYTES
    for start in range(0, len(stream), FRAME_PAYLOAD_BYTES):
        tail = toggle | transfer_id
        if start == 0:
            tail |= _TAIL_START
        if start >= last_start:
            tail |= _TAIL_END
        chunk = stream[start:start + FRAME_PAYLOAD_BYTES] + bytes((tail,))
        frames.append(can.Message(timestamp=timestamp_s, arbitration_id=can_id, is_extended_id=True, data=chunk))
        toggle ^= _TAIL_TOGGLE
    return frames


# ---- reassembly -----------------------------------------------------------------------------


class DataType(Protocol):
    """What the reassembler needs to know of a data type: the seed of its transfer CRC."""

    @property
    def transfer_crc_seed(self) -> int: ...


class _Session:
    __slots__ = ("transfer_id", "priority", "start_s", "last_s", "next_toggle", "buffer")

    def __init__(self, transfer_id: int, priority: int, t_s: float, first: bytes | bytearray) -> None:
        self.transfer_id = transfer_id
        self.priority = priority
        self.start_s = t_s
        self.last_s = t_s
        self.next_toggle = _TAIL_TOGGLE
        self.buffer = bytearray(first)


_Delivered = TypeVar("_Delivered")


class Reassembler(Generic[_Delivered]):
    """Reassembles DroneCAN broadcast transfers from a stream of CAN frames.

    ``data_type(data_type_id)`` gives a known type (a ``DataType``) and None for an unknown
    one. A subclass says in ``_deliver`` what a complete transfer becomes (the decoder
    decodes its payload there, with no intermediate record on the hot path); ``feed``
    returns that. ``rejected`` counts what was thrown away, by
    reason: not_extended, remote_frame, error_frame, fd_frame, empty_frame, too_long,
    service, anonymous, bad_toggle, short_frame, no_start, bad_transfer_id, truncated,
    unknown_data_type, bad_crc, internal_error (and what a subclass adds).
    """

    def __init__(
        self,
        data_type: Callable[[int], DataType | None],
        max_transfer_bytes: int,
        transfer_timeout_s: float = DEFAULT_TRANSFER_TIMEOUT_S,
    ) -> None:
        if not (isinstance(transfer_timeout_s, (int, float)) and 0.0 < transfer_timeout_s < math.inf):
            raise ValueError(f"transfer_timeout_s must be positive and finite, got {transfer_timeout_s!r}")
        self.transfer_timeout_s = float(transfer_timeout_s)
        self.max_transfer_bytes = check_int("max_transfer_bytes", max_transfer_bytes, CRC_BYTES, 1 << 16)
        self.rejected: Counter[str] = Counter()
        self._data_type = data_type
        self._sessions: dict[tuple[int, int], _Session] = {}
        self._last_sweep_s = 0.0

    def feed(self, msg: can.Message) -> _Delivered | None:
        """Take one frame; return the transfer it completes, if any. Never raises on content."""
        try:
            return self._feed(msg)
        except Exception:  # noqa: BLE001 - a sniffer must survive any frame; counted, not hidden
            self.rejected["internal_error"] += 1
            return None

    def _feed(self, msg: can.Message) -> _Delivered | None:
        rejected = self.rejected
        if msg.is_error_frame:
            rejected["error_frame"] += 1
            return None
        if msg.is_remote_frame:
            rejected["remote_frame"] += 1
            return None
        if not msg.is_extended_id:
            rejected["not_extended"] += 1
            return None
        if msg.is_fd:
            rejected["fd_frame"] += 1
            return None
        data = msg.data
        size = len(data)
        if size == 0:
            rejected["empty_frame"] += 1
            return None
        if size > _CLASSIC_FRAME_BYTES:
            rejected["too_long"] += 1
            return None
        can_id = msg.arbitration_id
        if can_id & _SERVICE_BIT:
            rejected["service"] += 1
            return None
        source = can_id & _NODE_ID_MASK
        if source == 0:
            # Anonymous frames carry only 2 bits of the type id; nothing here sends them.
            rejected["anonymous"] += 1
            return None
        data_type_id = (can_id >> _DTID_SHIFT) & _DTID_MASK
        priority = (can_id >> _PRIORITY_SHIFT) & _PRIORITY_MASK
        tail = data[-1]
        transfer_id = tail & _TAIL_TID_MASK
        t_s = float(msg.timestamp)
        sessions = self._sessions

        if sessions and abs(t_s - self._last_sweep_s) >= self.transfer_timeout_s:
            self.expire(t_s)

        key = (source, data_type_id)
        if tail & _TAIL_START:
            if tail & _TAIL_TOGGLE:
                rejected["bad_toggle"] += 1
                return None
            if key in sessions:
                # A new transfer began before the old one ended.
                del sessions[key]
                rejected["truncated"] += 1
            if tail & _TAIL_END:
                return self._complete(t_s, source, data_type_id, transfer_id, priority, data[:-1], False)
            if size != _CLASSIC_FRAME_BYTES:
                rejected["short_frame"] += 1
                return None
            if len(sessions) >= MAX_SESSIONS:
                del sessions[next(iter(sessions))]
                rejected["truncated"] += 1
            sessions[key] = _Session(transfer_id, priority, t_s, data[:-1])
            return None

        session = sessions.get(key)
        if session is None:
            rejected["no_start"] += 1
            return None
        if t_s - session.last_s > self.transfer_timeout_s:
            del sessions[key]
            rejected["truncated"] += 1
            rejected["no_start"] += 1
            return None
        if transfer_id != session.transfer_id:
            rejected["bad_transfer_id"] += 1
            return None
        if (tail & _TAIL_TOGGLE) != session.next_toggle:
            del sessions[key]
            rejected["bad_toggle"] += 1
            return None
        end = tail & _TAIL_END
        if not end and size != _CLASSIC_FRAME_BYTES:
            del sessions[key]
            rejected["short_frame"] += 1
            return None
        session.buffer += data[:-1]
        session.next_toggle ^= _TAIL_TOGGLE
        session.last_s = t_s
        if len(session.buffer) > self.max_transfer_bytes:
            del sessions[key]
            rejected["too_long"] += 1
            return None
        if not end:
            return None
        del sessions[key]
        return self._complete(session.start_s, source, data_type_id, transfer_id, session.priority, session.buffer,
                              True)

    def _complete(
        self,
        t_s: float,
        source: int,
        data_type_id: int,
        transfer_id: int,
        priority: int,
        body: bytes | bytearray,
        multi_frame: bool,
    ) -> _Delivered | None:
        data_type = self._data_type(data_type_id)
        if data_type is None:
            self.rejected["unknown_data_type"] += 1
            return None
        if multi_frame:
            expected_crc = body[0] | (body[1] << _BYTE_BITS)
            body = body[CRC_BYTES:]
            if crc16_ccitt(body, data_type.transfer_crc_seed) != expected_crc:
                self.rejected["bad_crc"] += 1
                return None
        return self._deliver(t_s, source, data_type_id, data_type, transfer_id, priority, body)

    def _deliver(
        self,
        t_s: float,
        source: int,
        data_type_id: int,
        data_type: Any,
        transfer_id: int,
        priority: int,
        body: bytes | bytearray,
    ) -> _Delivered | None:
        """One complete transfer, CRC checked and removed; ``t_s`` is its first frame's time.

        ``data_type`` is what the lookup gave for ``data_type_id``. Returns what ``feed``
        returns, or None to drop the transfer (counting why in ``rejected``).
        """
        raise NotImplementedError

    def expire(self, now_s: float) -> int:
        """Drop multi-frame transfers idle for longer than the timeout; returns how many."""
        timeout_s = self.transfer_timeout_s
        stale = [key for key, s in self._sessions.items() if now_s - s.last_s > timeout_s]
        for key in stale:
            del self._sessions[key]
        if stale:
            self.rejected["truncated"] += len(stale)
        self._last_sweep_s = now_s
        return len(stale)

    @property
    def pending(self) -> int:
        """Multi-frame transfers started and not yet ended."""
        return len(self._sessions)
