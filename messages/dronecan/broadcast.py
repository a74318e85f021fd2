"""DroneCAN broadcast messages: payload objects <-> CAN frames, and their text form.

Reads:  ``can.Message`` frames fed one by one to ``TransferDecoder.feed``.
Writes: ``can.Message`` frames from ``encode_broadcast``; ``DecodedTransfer`` records;
        ``describe`` lines (for the candump tool).
Parameters: ``TransferDecoder(transfer_timeout_s=...)``, passed on to the reassembler.

Joins the two halves: ``dsdl_compiler`` turns payload objects into bytes and back, and
``transport`` turns bytes into frames and back. The data type id, the CRC seed and the length
bounds of each type come from dronecan's DSDL. A received type that holds a union (which the
compiler does not take) is read with dronecan's own codec, so a sniffer shows any message
dronecan knows; the stack itself sends only compiled types.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import can
import dronecan
from dronecan.dsdl.parser import CompoundType
from dronecan.transport import ArrayValue, CompoundValue, PrimitiveValue

from . import transport
from .dsdl_compiler import BYTE_BITS, CompoundSpec, DsdlPayload, compile_compound, payload_fields

__all__ = [
    "MAX_TRANSFER_BYTES",
    "Payload",
    "DecodedTransfer",
    "TransferDecoder",
    "encode_broadcast",
    "describe",
    "dronecan_fields",
]

#: Largest transfer reassembled: the longest message dronecan knows, plus the transfer CRC.
MAX_TRANSFER_BYTES = transport.CRC_BYTES + max(
    -(-dtype.get_max_bitlen() // BYTE_BITS)
    for (_, kind), dtype in dronecan.DATATYPES.items()
    if kind == CompoundType.KIND_MESSAGE
)

#: What DecodedTransfer.payload holds: a compiled payload, or a dronecan object for unions.
Payload = DsdlPayload | CompoundValue


# ---- per data type facts, cached --------------------------------------------------------


class _TypeInfo:
    __slots__ = ("compound", "name", "transfer_crc_seed", "max_payload_bytes", "codec")

    def __init__(self, compound: CompoundType) -> None:
        self.compound = compound
        self.name = compound.full_name
        self.transfer_crc_seed = compound.base_crc
        self.max_payload_bytes = -(-compound.get_max_bitlen() // BYTE_BITS)
        self.codec: CompoundSpec | None = compile_compound(compound)


_TYPE_INFO: dict[int, _TypeInfo | None] = {}


def _type_info(data_type_id: int) -> _TypeInfo | None:
    try:
        return _TYPE_INFO[data_type_id]
    except KeyError:
        pass
    compound = dronecan.DATATYPES.get((data_type_id, CompoundType.KIND_MESSAGE))
    info = None if compound is None else _TypeInfo(compound)
    _TYPE_INFO[data_type_id] = info
    return info


# ---- encoding -----------------------------------------------------------------------------


def encode_broadcast(
    payload: DsdlPayload,
    source_node_id: int,
    transfer_id: int,
    priority: int,
    timestamp_s: float,
) -> list[can.Message]:
    """Frames of one broadcast (message) transfer of ``payload`` from ``source_node_id``.

    ``payload`` is an object of a ``payload_class``; classic CAN frames with extended ids,
    laid out exactly as dronecan.transport.Transfer.to_frames lays them out.
    """
    if not isinstance(payload, DsdlPayload):
        raise ValueError(f"payload must be a DsdlPayload (see payload_class), got {type(payload).__name__}")
    compound = payload.dsdl_type
    body = payload._spec.encode(payload)
    data_type_id = compound.default_dtid
    if data_type_id is None:
        raise ValueError(f"{compound.full_name} has no default data type id")
    if len(body) + transport.CRC_BYTES > MAX_TRANSFER_BYTES:
        raise ValueError(f"{compound.full_name} payload of {len(body)} bytes is too long for one transfer")
    return transport.encode_frames(body, data_type_id, compound.base_crc, source_node_id, transfer_id, priority,
                                   timestamp_s)


# ---- decoding -----------------------------------------------------------------------------


class DecodedTransfer(NamedTuple):
    """One complete broadcast transfer. ``timestamp_s`` is that of its first frame.

    Immutable as a frozen dataclass is, and a fifth of its cost to make (one per transfer).
    """

    timestamp_s: float
    source_node_id: int
    data_type_id: int
    data_type_name: str
    transfer_id: int
    priority: int
    payload: Payload


class TransferDecoder(transport.Reassembler[DecodedTransfer]):
    """Reassembles and decodes DroneCAN broadcast transfers from a stream of CAN frames.

    ``feed(msg)`` takes one frame and returns the ``DecodedTransfer`` it completes, if any;
    it never raises on frame content. ``rejected`` counts what was thrown away, by reason:
    those of ``transport.Reassembler`` and wrong_length (bytes that are not a whole message
    of their type). ``transfers`` counts transfers decoded.
    """

    def __init__(self, transfer_timeout_s: float = transport.DEFAULT_TRANSFER_TIMEOUT_S) -> None:
        super().__init__(_type_info, MAX_TRANSFER_BYTES, transfer_timeout_s)
        self.transfers = 0

    def _deliver(
        self,
        t_s: float,
        source: int,
        data_type_id: int,
        info: _TypeInfo,
        transfer_id: int,
        priority: int,
        body: bytes | bytearray,
    ) -> DecodedTransfer | None:
        if len(body) > info.max_payload_bytes:
            self.rejected["wrong_length"] += 1
            return None
        payload: Payload
        if info.codec is not None:
            try:
                payload = info.codec.decode(body)
            except ValueError:
                self.rejected["wrong_length"] += 1
                return None
        else:
            payload = info.compound()
            try:
                rest = payload._unpack(_bits_from_bytes(body), True)
            except Exception:  # noqa: BLE001 - dronecan signals short or malformed data by raising
                self.rejected["wrong_length"] += 1
                return None
            if len(rest) >= BYTE_BITS or not _dronecan_arrays_within_bounds(payload):
                self.rejected["wrong_length"] += 1
                return None
        self.transfers += 1
        return DecodedTransfer(t_s, source, data_type_id, info.name, transfer_id, priority, payload)


# ---- dronecan objects (types with unions) -------------------------------------------------


def _bits_from_bytes(data: bytes | bytearray) -> str:
    if not data:
        return ""
    return format(int.from_bytes(data, "big"), f"0{len(data) * BYTE_BITS}b")


def _dronecan_arrays_within_bounds(value: CompoundValue) -> bool:
    # dronecan's unpacker accepts array counts beyond max_size; DSDL does not.
    for field in value._fields.values():
        if isinstance(field, ArrayValue):
            if len(field) > field._type.max_size:
                return False
            for item in field:
                if isinstance(item, CompoundValue) and not _dronecan_arrays_within_bounds(item):
                    return False
        elif isinstance(field, CompoundValue) and not _dronecan_arrays_within_bounds(field):
            return False
    return True


def dronecan_fields(value: CompoundValue) -> list[tuple[str, Any]]:
    """(name, value) of a dronecan object's fields but padding; of a union, the one set."""
    names = [n for n in value._fields if not n.startswith("_void_")]
    if value._is_union:
        names = [value._union_field or names[0]]
    out = []
    for name in names:
        field = value._fields[name]
        out.append((name, field.value if isinstance(field, PrimitiveValue) else field))
    return out


# ---- text -----------------------------------------------------------------------------------

_FLOAT_FORMAT = ".6g"


def _format_value(value: Any) -> str:
    if isinstance(value, DsdlPayload):
        return "{" + ", ".join(f"{n}={_format_value(v)}" for n, v in payload_fields(value)) + "}"
    if isinstance(value, CompoundValue):
        return "{" + ", ".join(f"{n}={_format_value(v)}" for n, v in dronecan_fields(value)) + "}"
    if isinstance(value, (list, ArrayValue)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if isinstance(value, float):
        return format(value, _FLOAT_FORMAT)
    return repr(value)


def describe(decoded: DecodedTransfer) -> str:
    """One line, e.g. ``uavcan.equipment.esc.RawCommand src=10 cmd=[1000, -2000]``."""
    payload = decoded.payload
    fields = payload_fields(payload) if isinstance(payload, DsdlPayload) else dronecan_fields(payload)
    parts = [decoded.data_type_name, f"src={decoded.source_node_id}"]
    parts.extend(f"{name}={_format_value(v)}" for name, v in fields)
    return " ".join(parts)
