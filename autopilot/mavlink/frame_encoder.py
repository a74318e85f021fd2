"""A lean MAVLink 2 encoder: unsigned frame bytes straight from a message's field values.

Reads:  a message class of the dialect (its Struct, field order, defaults, crc_extra).
Writes: nothing; ``frame`` returns bytes.
Parameters: none.

Why: pymavlink sends a frame by building a message object and packing it (a header object, a
bytearray grown four times, a CRC object); telemetry sends about 26 frames per vehicle-second,
and that was about a tenth of an autopilot's CPU. ``FrameEncoder.frame`` gives the same bytes
from the values alone, as pymavlink's ``MAVLink_message._pack`` makes them for an unsigned
MAVLink 2 frame:

* payload: the class's own Struct (``unpacker``) over the fields in wire order
  (``ordered_fieldnames``), missing trailing arguments taking the constructor's defaults;
  trailing zero bytes stripped, at least one byte kept;
* header: 0xFD, payload length, incompat flags 0, compat flags 0, sequence, system id,
  component id, message id (24 bits, little-endian);
* checksum: CRC-16/MCRF4XX of header (without the 0xFD) + payload + crc_extra, little-endian;
  computed with pymavlink's own CRC function when it has one (fastcrc), else with a table.

Signed frames and MAVLink 1 are not made here: the endpoint packs those with pymavlink, from
``message(values)``. Message classes with numeric array fields are not supported (pymavlink
flattens them; no telemetry stream has one): ``FrameEncoder`` refuses them with ValueError.
tests/test_frame_encoder.py holds the bytes to pymavlink's for every supported message type.
"""

from __future__ import annotations

import inspect
import operator
import re
from collections.abc import Callable, Sequence
from typing import Any

from messages.dialect import load

_mav = load()
#: A socket-less link: only its *_encode methods are used, which hold no link state.
_ENCODE_LINK = _mav.MAVLink(None)

#: CRC-16/MCRF4XX (reflected polynomial 0x8408, initial value 0xFFFF), as MAVLink's checksum.h.
CRC_INITIAL = 0xFFFF
_CRC_POLY_REFLECTED = 0x8408
_BITS_PER_BYTE = 8
_BYTE_MASK = 0xFF
MAVLINK2_MAGIC = b"\xfd"
#: The header's incompat and compat flags of an unsigned frame.
NO_FLAGS = 0
#: A repeated numeric code in a Struct format ("4f"): an array pymavlink packs flattened.
_NUMERIC_ARRAY = re.compile(r"\d+[^\ds]")
_MSG_ID_BYTES = 3
_CRC_BYTES = 2


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(_BYTE_MASK + 1):
        crc = byte
        for _ in range(_BITS_PER_BYTE):
            crc = (crc >> 1) ^ _CRC_POLY_REFLECTED if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc_mcrf4xx_table(data: bytes, crc: int = CRC_INITIAL) -> int:
    """CRC-16/MCRF4XX of ``data`` with a 256-entry table (the fallback without fastcrc)."""
    table = _CRC_TABLE
    for byte in data:
        crc = (crc >> _BITS_PER_BYTE) ^ table[(crc ^ byte) & _BYTE_MASK]
    return crc


#: pymavlink's CRC function (fastcrc) when it has one: the same checksum, faster.
crc_mcrf4xx: Callable[[bytes, int], int] = _mav.mcrf4xx or crc_mcrf4xx_table


class FrameEncoder:
    """Unsigned MAVLink 2 frames of one message type, from its field values.

    ``values`` are the constructor's arguments in order (``msg_class.fieldnames``); trailing
    ones with a default may be left out, as in the dialect's ``MAVLink.<name>_encode(*values)``."""

    __slots__ = ("_build", "msg_class", "msg_id", "_pack", "_to_wire", "_defaults", "_required",
                 "_field_count", "_id_bytes", "_crc_extra", "_crc")

    def __init__(self, msg_class: type, crc: Callable[[bytes, int], int] | None = None) -> None:
        if _NUMERIC_ARRAY.search(msg_class.unpacker.format):
            raise ValueError(f"{msg_class.msgname}: numeric array fields are not supported")
        # The dialect's *_encode method may give defaults its class does not have (HEARTBEAT's
        # mavlink_version); the builders call it, so its defaults are the ones that count.
        self._build = getattr(_ENCODE_LINK, f"{msg_class.msgname.lower()}_encode", msg_class)
        params = list(inspect.signature(self._build).parameters.values())
        names = [p.name for p in params]
        if names != list(msg_class.fieldnames):
            raise ValueError(f"{msg_class.msgname}: constructor arguments are not its fields")
        self.msg_class = msg_class
        self.msg_id: int = msg_class.id
        self._pack = msg_class.unpacker.pack
        wire_index = [names.index(name) for name in msg_class.ordered_fieldnames]
        # The identity order needs no reordering (and itemgetter of one index gives no tuple).
        self._to_wire = None if wire_index == list(range(len(names))) else operator.itemgetter(*wire_index)
        self._defaults = tuple(p.default for p in params if p.default is not p.empty)
        self._field_count = len(params)
        self._required = self._field_count - len(self._defaults)
        self._id_bytes = self.msg_id.to_bytes(_MSG_ID_BYTES, "little")
        self._crc_extra = bytes((msg_class.crc_extra,))
        self._crc = crc or crc_mcrf4xx

    def message(self, values: Sequence[Any]) -> Any:
        """The pymavlink message of these values (for signing, tests and fakes)."""
        return self._build(*values)

    def frame(self, values: tuple, seq: int, system_id: int, component_id: int) -> bytes:
        """The frame's bytes, exactly as pymavlink packs ``message(values)`` unsigned.

        Raises struct.error (as pymavlink's pack does) when a value does not fit its wire type."""
        if len(values) != self._field_count:
            values = values + self._defaults[len(values) - self._required:]
        if self._to_wire is not None:
            values = self._to_wire(values)
        payload = self._pack(*values).rstrip(b"\0") or b"\0"
        body = bytes((len(payload), NO_FLAGS, NO_FLAGS, seq, system_id, component_id)) + self._id_bytes + payload
        crc = self._crc(body + self._crc_extra, CRC_INITIAL)
        return MAVLINK2_MAGIC + body + crc.to_bytes(_CRC_BYTES, "little")

