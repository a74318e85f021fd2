"""dronecan's own codec as the reference the tests and benchmarks hold ours against.

Converts between our payload classes (messages.dronecan.dsdl_compiler) and dronecan's value
objects, and serialises and frames dronecan objects with dronecan's own code. The product
never needs these: it sends only compiled payloads.
"""

from __future__ import annotations

from typing import Any

import can
from dronecan import transport as T
from dronecan.transport import ArrayValue, CompoundValue

from messages.dronecan.broadcast import dronecan_fields
from messages.dronecan.dsdl_compiler import BYTE_BITS, DsdlPayload, payload_class, payload_fields


def to_dronecan(payload: DsdlPayload) -> CompoundValue:
    """The same message as a dronecan CompoundValue."""
    if not isinstance(payload, DsdlPayload):
        raise TypeError(f"expected a DsdlPayload, got {type(payload).__name__}")
    return payload.dsdl_type(**{name: _to_dronecan_value(v) for name, v in payload_fields(payload)})


def _to_dronecan_value(value: Any) -> Any:
    if isinstance(value, DsdlPayload):
        return to_dronecan(value)
    if isinstance(value, list):
        return [_to_dronecan_value(v) for v in value]
    return value


def from_dronecan(value: CompoundValue) -> DsdlPayload:
    """A dronecan message object as our payload class."""
    if not isinstance(value, CompoundValue):
        raise TypeError(f"expected a dronecan CompoundValue, got {type(value).__name__}")
    cls = payload_class(value._type.full_name)
    return cls(**{name: _from_dronecan_value(field) for name, field in dronecan_fields(value)})


def _from_dronecan_value(field: Any) -> Any:
    if isinstance(field, CompoundValue):
        return from_dronecan(field)
    if isinstance(field, ArrayValue):
        return [_from_dronecan_value(v) for v in field]
    return field


def dronecan_body(value: CompoundValue) -> bytes:
    """dronecan's serialisation of a message (tail array optimised), as bytes."""
    bits = value._pack(True)
    if not bits:
        return b""
    pad = -len(bits) % BYTE_BITS
    return int(bits + "0" * pad, 2).to_bytes((len(bits) + pad) // BYTE_BITS, "big")


def dronecan_frames(value: CompoundValue, source_node_id: int, transfer_id: int, priority: int,
                    timestamp_s: float) -> list[can.Message]:
    """dronecan.transport.Transfer's framing of a message, as python-can frames."""
    transfer = T.Transfer(transfer_id=transfer_id, source_node_id=source_node_id, payload=value,
                          transfer_priority=priority)
    return [can.Message(timestamp=timestamp_s, arbitration_id=f.message_id, is_extended_id=True, data=bytes(f.bytes))
            for f in transfer.to_frames()]


def dronecan_decode(frames: list[can.Message]) -> CompoundValue:
    """dronecan's reading of one transfer's frames (raises on any bad frame or CRC)."""
    dc_frames = [T.Frame(m.arbitration_id, bytearray(m.data), ts_monotonic=m.timestamp, ts_real=m.timestamp)
                 for m in frames]
    transfer = T.Transfer()
    transfer.from_frames(dc_frames)
    return transfer.payload
