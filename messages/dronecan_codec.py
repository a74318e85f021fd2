"""DroneCAN (UAVCAN v0) broadcast transfers over python-can messages, from dronecan's DSDL.

Reads:  ``can.Message`` frames (29-bit ids) fed one by one to ``TransferDecoder.feed``.
Writes: ``can.Message`` frames from ``encode_broadcast``; ``DecodedTransfer`` records.
Parameters: ``TransferDecoder(transfer_timeout_s=...)``, the time (in the frames' own clock,
        simulated seconds in SITL) after which a multi-frame transfer that has not ended is
        dropped as truncated.

Everything about a data type (fields, bit lengths, cast modes, data type id, the CRC seed of
its signature) comes from the ``dronecan`` package's parsed DSDL definitions. dronecan's own
value objects keep every field as a string of '0'/'1' characters, which costs 60-140 us per
message; at fleet scale (tens of vehicles, 100x real time) that is most of a core. So each
DSDL type without unions is compiled once, on first use, into a small bit-level serialiser
that follows dronecan's rules exactly (field order, little-endian bit chunks, tail array
optimisation, saturation, libuavcan's float16 rounding), with a light payload class per type
(``payload_class``). Tests check it byte for byte against ``dronecan.transport.Transfer``.
Types the compiler does not take (unions) and payloads built as dronecan objects go through
dronecan's own codec. ``to_dronecan`` / ``from_dronecan`` convert between the two forms.

Framing follows UAVCAN v0 as ``Transfer.to_frames`` does: the 29-bit id holds priority, data
type id and source node; the tail byte holds start, end, toggle and transfer id; a transfer
longer than 7 bytes is split over frames with the transfer CRC (CRC-16-CCITT seeded with the
type's signature CRC) in front. dronecan's node stack is not used.

The decoder keeps one reassembly session per (source node, data type id), as libcanard does,
checks toggle, transfer id, frame sizes and CRC, and counts everything it throws away in
``rejected`` by reason. It never raises on frame content.
"""

from __future__ import annotations

import math
import operator
import struct
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Optional, Sequence, Union

import can
import dronecan
from dronecan.dsdl.parser import ArrayType, CompoundType, PrimitiveType, VoidType
from dronecan.transport import ArrayValue, CompoundValue, PrimitiveValue

__all__ = [
    "AUTOPILOT_NODE_ID",
    "ESC_NODE_IDS",
    "RAW_COMMAND_MAX",
    "RAW_COMMAND_MIN",
    "RAW_COMMAND_MAX_LEN",
    "PRIORITY_HIGHEST",
    "PRIORITY_HIGH",
    "PRIORITY_MEDIUM",
    "PRIORITY_LOW",
    "PRIORITY_LOWEST",
    "PRIORITY_RAW_COMMAND",
    "PRIORITY_ESC_STATUS",
    "PRIORITY_NODE_STATUS",
    "TRANSFER_ID_MODULO",
    "DEFAULT_TRANSFER_TIMEOUT_S",
    "HEALTH_OK",
    "HEALTH_WARNING",
    "HEALTH_ERROR",
    "HEALTH_CRITICAL",
    "MODE_OPERATIONAL",
    "MODE_INITIALIZATION",
    "MODE_MAINTENANCE",
    "MODE_SOFTWARE_UPDATE",
    "MODE_OFFLINE",
    "DsdlPayload",
    "Payload",
    "DecodedTransfer",
    "TransferDecoder",
    "encode_broadcast",
    "next_transfer_id",
    "describe",
    "raw_command",
    "esc_status",
    "node_status",
    "payload_class",
    "to_dronecan",
    "from_dronecan",
    "crc16_ccitt",
]

# ---- node ids and priorities -------------------------------------------------------------

AUTOPILOT_NODE_ID = 10
ESC_NODE_IDS = (21, 22)

# libcanard's priority levels (0 is the most urgent of 32).
PRIORITY_HIGHEST = 0
PRIORITY_HIGH = 8
PRIORITY_MEDIUM = 16
PRIORITY_LOW = 24
PRIORITY_LOWEST = 31
# ArduPilot sends esc RawCommand one step above HIGH so it wins arbitration over actuators.
PRIORITY_RAW_COMMAND = PRIORITY_HIGH - 1
PRIORITY_ESC_STATUS = PRIORITY_MEDIUM
PRIORITY_NODE_STATUS = PRIORITY_LOW

TRANSFER_ID_MODULO = 32
# libcanard's receive transfer timeout.
DEFAULT_TRANSFER_TIMEOUT_S = 2.0

_RAW_COMMAND_NAME = "uavcan.equipment.esc.RawCommand"
_ESC_STATUS_NAME = "uavcan.equipment.esc.Status"
_NODE_STATUS_NAME = "uavcan.protocol.NodeStatus"

# ---- CAN id and tail byte layout (UAVCAN v0) ---------------------------------------------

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
_FRAME_PAYLOAD_BYTES = _CLASSIC_FRAME_BYTES - 1  # one byte is the tail
_CRC_BYTES = 2
_BYTE_BITS = 8
_BYTE_MASK = 0xFF
#: Largest transfer reassembled: the longest message dronecan knows, plus the transfer CRC.
MAX_TRANSFER_BYTES = _CRC_BYTES + max(
    -(-dtype.get_max_bitlen() // _BYTE_BITS)
    for (_, kind), dtype in dronecan.DATATYPES.items()
    if kind == CompoundType.KIND_MESSAGE
)
#: Bound on sessions held at once, so garbage with many ids cannot grow memory without end.
MAX_SESSIONS = 1024

# ---- CRC-16-CCITT (poly 0x1021, no reflection), table driven ---------------------------

_CRC_POLY = 0x1021
_CRC_TOP_BIT = 0x8000
_CRC_MASK = 0xFFFF


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(_BYTE_BITS):
            crc = ((crc << 1) ^ _CRC_POLY) if crc & _CRC_TOP_BIT else (crc << 1)
            crc &= _CRC_MASK
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16_ccitt(data: bytes | bytearray, initial: int) -> int:
    """The DroneCAN transfer CRC (same result as dronecan.dsdl.common.crc16_from_bytes)."""
    crc = initial
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & _CRC_MASK) ^ table[(crc >> 8) ^ byte]
    return crc


# ---- float16 as libuavcan converts it (dronecan.transport.f16_from_f32, without objects) --

_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_F16 = struct.Struct("<e")
_F32_INF_BITS = 255 << 23
_F16_INF_AS_F32_BITS = 31 << 23
_F16_MAGIC = _F32.unpack(_U32.pack(15 << 23))[0]
_F16_ROUND_MASK = ~0xFFF
_F32_SIGN = 0x80000000
_F16_NAN = 0x7FFF
_F16_INF = 0x7C00
_F16_MANTISSA_SHIFT = 13
_F16_SIGN_SHIFT = 16


def _f16_bits(value: float) -> int:
    bits = _U32.unpack(_F32.pack(value))[0]
    sign = bits & _F32_SIGN
    bits ^= sign
    if bits >= _F32_INF_BITS:
        out = _F16_NAN if bits > _F32_INF_BITS else _F16_INF
    else:
        bits &= _F16_ROUND_MASK
        scaled = _F32.unpack(_U32.pack(bits))[0] * _F16_MAGIC
        bits = _U32.unpack(_F32.pack(scaled))[0] - _F16_ROUND_MASK
        if bits > _F16_INF_AS_F32_BITS:
            bits = _F16_INF_AS_F32_BITS
        out = (bits >> _F16_MANTISSA_SHIFT) & 0xFFFF
    return out | (sign >> _F16_SIGN_SHIFT)


# ---- bit streams in DroneCAN order --------------------------------------------------------
# Fields are laid MSB first; a field wider than 8 bits goes low byte first, its top bits last.


class _BitWriter:
    __slots__ = ("acc", "nbits")

    def __init__(self) -> None:
        self.acc = 0
        self.nbits = 0

    def put(self, u: int, n: int) -> None:
        acc = self.acc
        self.nbits += n
        while n > _BYTE_BITS:
            acc = (acc << _BYTE_BITS) | (u & _BYTE_MASK)
            u >>= _BYTE_BITS
            n -= _BYTE_BITS
        self.acc = (acc << n) | u

    def to_bytes(self) -> bytes:
        pad = -self.nbits % _BYTE_BITS
        return (self.acc << pad).to_bytes((self.nbits + pad) // _BYTE_BITS, "big")


class _BitReader:
    __slots__ = ("big", "total", "pos")

    def __init__(self, data: bytes | bytearray) -> None:
        self.big = int.from_bytes(data, "big")
        self.total = len(data) * _BYTE_BITS
        self.pos = 0

    def remaining(self) -> int:
        return self.total - self.pos

    def get(self, n: int) -> int:
        pos = self.pos
        total = self.total
        if pos + n > total:
            raise ValueError(f"need {n} bits at bit {pos}, have {total - pos}")
        big = self.big
        u = 0
        shift = 0
        while n > _BYTE_BITS:
            pos += _BYTE_BITS
            u |= ((big >> (total - pos)) & _BYTE_MASK) << shift
            shift += _BYTE_BITS
            n -= _BYTE_BITS
        pos += n
        self.pos = pos
        return u | (((big >> (total - pos)) & ((1 << n) - 1)) << shift)


# ---- compiled DSDL serialisers --------------------------------------------------------------


class _Primitive:
    __slots__ = ("kind", "bitlen", "saturated", "low", "high", "mask", "sign_bit", "min_bits")

    def __init__(self, dtype: PrimitiveType) -> None:
        self.kind = dtype.kind
        self.bitlen = dtype.bitlen
        self.saturated = dtype.cast_mode == PrimitiveType.CAST_MODE_SATURATED
        self.low, self.high = dtype.value_range
        self.mask = (1 << dtype.bitlen) - 1
        self.sign_bit = 1 << (dtype.bitlen - 1)
        self.min_bits = dtype.bitlen

    def default(self) -> Any:
        if self.kind == PrimitiveType.KIND_FLOAT:
            return 0.0
        if self.kind == PrimitiveType.KIND_BOOLEAN:
            return False
        return 0

    def pack(self, value: Any, w: _BitWriter, tao: bool) -> None:
        kind = self.kind
        if kind == PrimitiveType.KIND_FLOAT:
            x = float(value)
            if self.saturated:
                # Saturation takes infinities to the type's limits, as dronecan's cast does.
                if x > self.high:
                    x = self.high
                elif x < self.low:
                    x = self.low
            elif x == x and (x > self.high or x < self.low):
                x = math.copysign(math.inf, x)
            if self.bitlen == 16:
                u = _f16_bits(x)
            elif self.bitlen == 32:
                u = _U32.unpack(_F32.pack(x))[0]
            else:
                u = _U64.unpack(_F64.pack(x))[0]
        elif kind == PrimitiveType.KIND_BOOLEAN:
            u = 1 if value else 0
        else:
            u = operator.index(value)
            if self.saturated:
                if u > self.high:
                    u = self.high
                elif u < self.low:
                    u = self.low
            u &= self.mask
        w.put(u, self.bitlen)

    def unpack(self, r: _BitReader, tao: bool) -> Any:
        u = r.get(self.bitlen)
        kind = self.kind
        if kind == PrimitiveType.KIND_UNSIGNED_INT:
            return u
        if kind == PrimitiveType.KIND_SIGNED_INT:
            return u - (self.mask + 1) if u & self.sign_bit else u
        if kind == PrimitiveType.KIND_FLOAT:
            if self.bitlen == 16:
                return _F16.unpack(u.to_bytes(2, "little"))[0]
            if self.bitlen == 32:
                return _F32.unpack(_U32.pack(u))[0]
            return _F64.unpack(_U64.pack(u))[0]
        return bool(u)


class _Void:
    __slots__ = ("bitlen", "min_bits")

    def __init__(self, dtype: VoidType) -> None:
        self.bitlen = dtype.bitlen
        self.min_bits = dtype.bitlen

    def pack(self, value: Any, w: _BitWriter, tao: bool) -> None:
        w.put(0, self.bitlen)

    def unpack(self, r: _BitReader, tao: bool) -> None:
        r.get(self.bitlen)


class _Array:
    __slots__ = ("item", "dynamic", "max_size", "count_bits", "tao_capable", "min_bits", "name")

    def __init__(self, dtype: ArrayType, item: Any) -> None:
        self.item = item
        self.dynamic = dtype.mode == ArrayType.MODE_DYNAMIC
        self.max_size = dtype.max_size
        self.count_bits = dtype.max_size.bit_length()
        # DSDL tail array optimisation: a last dynamic array of items >= 1 byte has no length.
        self.tao_capable = dtype.value_type.get_min_bitlen() >= _BYTE_BITS
        self.min_bits = 0 if self.dynamic else dtype.get_min_bitlen()
        self.name = dtype.get_normalized_definition()

    def default(self) -> list:
        if self.dynamic:
            return []
        return [self.item.default() for _ in range(self.max_size)]

    def pack(self, value: Any, w: _BitWriter, tao: bool) -> None:
        items = list(value)
        count = len(items)
        item = self.item
        if count > self.max_size or (not self.dynamic and count != self.max_size):
            raise ValueError(f"{self.name} cannot hold {count} items")
        if self.dynamic and tao and self.tao_capable:
            for v in items:
                item.pack(v, w, False)
            return
        if self.dynamic:
            w.put(count, self.count_bits)
        last = count - 1
        for i, v in enumerate(items):
            item.pack(v, w, tao and i == last)

    def unpack(self, r: _BitReader, tao: bool) -> list:
        item = self.item
        if self.dynamic and tao and self.tao_capable:
            out = []
            while r.remaining() >= _BYTE_BITS:
                if len(out) == self.max_size:
                    raise ValueError(f"{self.name} overflows")
                out.append(item.unpack(r, False))
            return out
        if self.dynamic:
            count = r.get(self.count_bits)
            if count > self.max_size:
                raise ValueError(f"{self.name} count {count} overflows")
        else:
            count = self.max_size
        last = count - 1
        return [item.unpack(r, tao and i == last) for i in range(count)]


class DsdlPayload:
    """Base of the payload class made for each DSDL message type (see ``payload_class``).

    Fields are plain attributes (ints, floats, bools, lists, nested payloads). Constructing
    with keywords leaves unnamed fields at zero or empty; out-of-range values saturate when
    encoded, as DSDL says. ``dsdl_type`` is the dronecan CompoundType it came from.
    """

    __slots__ = ()
    dsdl_type: ClassVar[CompoundType]
    _field_names: ClassVar[tuple[str, ...]]
    _defaults: ClassVar[tuple[tuple[str, Callable[[], Any]], ...]]

    def __init__(self, **fields: Any) -> None:
        for name, make_default in self._defaults:
            if name in fields:
                setattr(self, name, fields.pop(name))
            else:
                setattr(self, name, make_default())
        if fields:
            raise ValueError(f"{self.dsdl_type.full_name} has no field(s) {sorted(fields)}")

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={getattr(self, n)!r}" for n in self._field_names)
        return f"{self.dsdl_type.full_name}({body})"

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(getattr(self, n) == getattr(other, n) for n in self._field_names)

    __hash__ = None  # type: ignore[assignment]  # mutable


class _Compound:
    __slots__ = ("fields", "last", "cls", "min_bits")

    def __init__(self, dtype: CompoundType, fields: list[tuple[Optional[str], Any]]) -> None:
        self.fields = tuple(fields)
        self.last = len(fields) - 1
        self.min_bits = dtype.get_min_bitlen()
        names = tuple(n for n, _ in fields if n is not None)
        defaults = tuple((n, spec.default) for n, spec in fields if n is not None)
        namespace: dict[str, Any] = {
            "__slots__": names,
            "dsdl_type": dtype,
            "_field_names": names,
            "_defaults": defaults,
            "__module__": __name__,
        }
        for const in dtype.constants:
            if const.name not in names and not const.name.startswith("_"):
                namespace[const.name] = const.value
        self.cls = type(dtype.full_name.rsplit(".", 1)[-1], (DsdlPayload,), namespace)

    def default(self) -> DsdlPayload:
        return self.cls()

    def pack(self, value: Any, w: _BitWriter, tao: bool) -> None:
        if type(value) is not self.cls:
            raise ValueError(f"expected a {self.cls.dsdl_type.full_name} payload, got {type(value).__name__}")
        last = self.last
        for i, (name, spec) in enumerate(self.fields):
            spec.pack(None if name is None else getattr(value, name), w, tao and i == last)

    def unpack(self, r: _BitReader, tao: bool) -> DsdlPayload:
        obj = self.cls.__new__(self.cls)
        last = self.last
        for i, (name, spec) in enumerate(self.fields):
            v = spec.unpack(r, tao and i == last)
            if name is not None:
                setattr(obj, name, v)
        return obj


_COMPILED: dict[str, Optional[_Compound]] = {}


def _compile_type(dtype: Any) -> Any:
    """A serialiser for a DSDL type, or None where the compiler defers to dronecan (unions)."""
    if isinstance(dtype, PrimitiveType):
        return _Primitive(dtype)
    if isinstance(dtype, VoidType):
        return _Void(dtype)
    if isinstance(dtype, ArrayType):
        item = _compile_type(dtype.value_type)
        return None if item is None else _Array(dtype, item)
    if isinstance(dtype, CompoundType):
        return _compile_compound(dtype)
    return None


def _compile_compound(dtype: CompoundType) -> Optional[_Compound]:
    name = dtype.full_name
    if name in _COMPILED:
        return _COMPILED[name]
    # Nested field types are separate parse objects; only dronecan's registered one instantiates.
    dtype = dronecan.TYPENAMES.get(name, dtype)
    compiled = None
    if dtype.kind == CompoundType.KIND_MESSAGE and not dtype.union:
        fields: list[tuple[Optional[str], Any]] = []
        for field in dtype.fields:
            spec = _compile_type(field.type)
            if spec is None:
                break
            fields.append((None if isinstance(field.type, VoidType) else field.name, spec))
        else:
            compiled = _Compound(dtype, fields)
    _COMPILED[name] = compiled
    return compiled


def payload_class(type_name: str) -> type[DsdlPayload]:
    """The payload class of a DSDL message type, e.g. ``payload_class('uavcan.equipment.esc.Status')``."""
    dtype = dronecan.TYPENAMES.get(type_name)
    if dtype is None or dtype.kind != CompoundType.KIND_MESSAGE:
        raise ValueError(f"{type_name!r} is not a DSDL message type known to dronecan")
    compiled = _compile_compound(dtype)
    if compiled is None:
        raise ValueError(f"{type_name} contains a union; build it as a dronecan object instead")
    return compiled.cls


#: What encode_broadcast takes and DecodedTransfer.payload holds.
Payload = Union[DsdlPayload, CompoundValue]


def to_dronecan(payload: DsdlPayload) -> CompoundValue:
    """The same message as a dronecan CompoundValue (for dronecan tools, and for tests)."""
    if not isinstance(payload, DsdlPayload):
        raise ValueError(f"expected a DsdlPayload, got {type(payload).__name__}")
    kwargs = {}
    for name in payload._field_names:
        kwargs[name] = _to_dronecan_value(getattr(payload, name))
    return payload.dsdl_type(**kwargs)


def _to_dronecan_value(value: Any) -> Any:
    if isinstance(value, DsdlPayload):
        return to_dronecan(value)
    if isinstance(value, list):
        return [_to_dronecan_value(v) for v in value]
    return value


def from_dronecan(value: CompoundValue) -> DsdlPayload:
    """A dronecan message object as this module's payload class."""
    if not isinstance(value, CompoundValue):
        raise ValueError(f"expected a dronecan CompoundValue, got {type(value).__name__}")
    cls = payload_class(value._type.full_name)
    return cls(**{name: _from_dronecan_value(field) for name, field in _dronecan_fields(value)})


def _from_dronecan_value(field: Any) -> Any:
    if isinstance(field, CompoundValue):
        return from_dronecan(field)
    if isinstance(field, ArrayValue):
        return [_from_dronecan_value(v) for v in field]
    return field


def _dronecan_fields(value: CompoundValue) -> list[tuple[str, Any]]:
    names = [n for n in value._fields if not n.startswith("_void_")]
    if value._is_union:
        names = [value._union_field or names[0]]
    out = []
    for name in names:
        field = value._fields[name]
        out.append((name, field.value if isinstance(field, PrimitiveValue) else field))
    return out


# ---- bit strings <-> bytes, for dronecan's own codec ---------------------------------------


def _bytes_from_bits(bits: str) -> bytes:
    if not bits:
        return b""
    pad = -len(bits) % _BYTE_BITS
    return int(bits + "0" * pad, 2).to_bytes((len(bits) + pad) // _BYTE_BITS, "big")


def _bits_from_bytes(data: bytes | bytearray) -> str:
    if not data:
        return ""
    return format(int.from_bytes(data, "big"), f"0{len(data) * _BYTE_BITS}b")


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


# ---- per data type facts, cached --------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _TypeInfo:
    compound: CompoundType
    name: str
    base_crc: int
    max_payload_bytes: int
    codec: Optional[_Compound]


_TYPE_INFO: dict[int, Optional[_TypeInfo]] = {}


def _type_info(data_type_id: int) -> Optional[_TypeInfo]:
    try:
        return _TYPE_INFO[data_type_id]
    except KeyError:
        pass
    compound = dronecan.DATATYPES.get((data_type_id, CompoundType.KIND_MESSAGE))
    info = None
    if compound is not None:
        max_bytes = -(-compound.get_max_bitlen() // _BYTE_BITS)
        info = _TypeInfo(compound, compound.full_name, compound.base_crc, max_bytes, _compile_compound(compound))
    _TYPE_INFO[data_type_id] = info
    return info


# ---- encoding -----------------------------------------------------------------------------


def _check_int(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        number = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not low <= number <= high:
        raise ValueError(f"{name} = {number} outside [{low}, {high}]")
    return number


def next_transfer_id(transfer_id: int) -> int:
    """The transfer id that follows ``transfer_id`` (they count modulo 32)."""
    return (transfer_id + 1) % TRANSFER_ID_MODULO


def _payload_bytes(payload: Payload) -> tuple[CompoundType, bytes]:
    if isinstance(payload, DsdlPayload):
        compound = payload.dsdl_type
        codec = _compile_compound(compound)
        w = _BitWriter()
        try:
            codec.pack(payload, w, True)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"cannot encode {compound.full_name}: {exc}") from exc
        return compound, w.to_bytes()
    if isinstance(payload, CompoundValue):
        compound = payload._type
        if compound.kind != CompoundType.KIND_MESSAGE:
            raise ValueError(f"{compound.full_name} is not a message type (services are not broadcast)")
        return compound, _bytes_from_bits(payload._pack(True))
    raise ValueError(f"payload must be a DSDL message object, got {type(payload).__name__}")


def encode_broadcast(
    payload: Payload,
    source_node_id: int,
    transfer_id: int,
    priority: int,
    timestamp_s: float,
) -> list[can.Message]:
    """Frames of one broadcast (message) transfer of ``payload`` from ``source_node_id``.

    Classic CAN, extended ids; payloads over 7 bytes become a multi-frame transfer with the
    transfer CRC in front, exactly as dronecan.transport.Transfer.to_frames lays them out.
    """
    compound, body = _payload_bytes(payload)
    data_type_id = compound.default_dtid
    if data_type_id is None:
        raise ValueError(f"{compound.full_name} has no default data type id")
    source_node_id = _check_int("source_node_id", source_node_id, _NODE_ID_MIN, _NODE_ID_MAX)
    transfer_id = _check_int("transfer_id", transfer_id, 0, TRANSFER_ID_MODULO - 1)
    priority = _check_int("priority", priority, 0, _PRIORITY_MASK)
    if isinstance(timestamp_s, bool) or not isinstance(timestamp_s, (int, float)) or not math.isfinite(timestamp_s):
        raise ValueError(f"timestamp_s must be a finite number, got {timestamp_s!r}")

    can_id = (priority << _PRIORITY_SHIFT) | (data_type_id << _DTID_SHIFT) | source_node_id
    if len(body) <= _FRAME_PAYLOAD_BYTES:
        tail = _TAIL_START | _TAIL_END | transfer_id
        return [can.Message(timestamp=timestamp_s, arbitration_id=can_id, is_extended_id=True, data=body + bytes((tail,)))]
    if len(body) + _CRC_BYTES > MAX_TRANSFER_BYTES:
        raise ValueError(f"{compound.full_name} payload of {len(body)} bytes is too long for one transfer")

    crc = crc16_ccitt(body, compound.base_crc)
    stream = bytes((crc & _BYTE_MASK, crc >> _BYTE_BITS)) + body
    frames = []
    toggle = 0
    last_start = len(stream) - _FRAME_PAYLOAD_BYTES
    for start in range(0, len(stream), _FRAME_PAYLOAD_BYTES):
        tail = toggle | transfer_id
        if start == 0:
            tail |= _TAIL_START
        if start >= last_start:
            tail |= _TAIL_END
        chunk = stream[start:start + _FRAME_PAYLOAD_BYTES] + bytes((tail,))
        frames.append(can.Message(timestamp=timestamp_s, arbitration_id=can_id, is_extended_id=True, data=chunk))
        toggle ^= _TAIL_TOGGLE
    return frames


# ---- decoding -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DecodedTransfer:
    """One complete broadcast transfer. ``timestamp_s`` is that of its first frame."""

    timestamp_s: float
    source_node_id: int
    data_type_id: int
    data_type_name: str
    transfer_id: int
    priority: int
    payload: Payload


class _Session:
    __slots__ = ("transfer_id", "priority", "start_s", "last_s", "next_toggle", "buffer")

    def __init__(self, transfer_id: int, priority: int, t_s: float, first: bytes | bytearray) -> None:
        self.transfer_id = transfer_id
        self.priority = priority
        self.start_s = t_s
        self.last_s = t_s
        self.next_toggle = _TAIL_TOGGLE
        self.buffer = bytearray(first)


class TransferDecoder:
    """Reassembles and decodes DroneCAN broadcast transfers from a stream of CAN frames.

    ``rejected`` counts what was thrown away, by reason: not_extended, remote_frame,
    error_frame, fd_frame, empty_frame, too_long, service, anonymous, bad_toggle,
    short_frame, no_start, bad_transfer_id, truncated, unknown_data_type, bad_crc,
    wrong_length. ``transfers`` counts transfers decoded.
    """

    def __init__(self, transfer_timeout_s: float = DEFAULT_TRANSFER_TIMEOUT_S) -> None:
        if not (isinstance(transfer_timeout_s, (int, float)) and 0.0 < transfer_timeout_s < math.inf):
            raise ValueError(f"transfer_timeout_s must be positive and finite, got {transfer_timeout_s!r}")
        self.transfer_timeout_s = float(transfer_timeout_s)
        self.rejected: Counter[str] = Counter()
        self.transfers = 0
        self._sessions: dict[tuple[int, int], _Session] = {}
        self._last_sweep_s = 0.0

    def feed(self, msg: can.Message) -> Optional[DecodedTransfer]:
        """Take one frame; return the transfer it completes, if any. Never raises on content."""
        try:
            return self._feed(msg)
        except Exception:  # noqa: BLE001 - a sniffer must survive any frame; counted, not hidden
            self.rejected["internal_error"] += 1
            return None

    def _feed(self, msg: can.Message) -> Optional[DecodedTransfer]:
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
        if len(session.buffer) > MAX_TRANSFER_BYTES:
            del sessions[key]
            rejected["too_long"] += 1
            return None
        if not end:
            return None
        del sessions[key]
        return self._complete(session.start_s, source, data_type_id, transfer_id, session.priority, session.buffer, True)

    def _complete(
        self,
        t_s: float,
        source: int,
        data_type_id: int,
        transfer_id: int,
        priority: int,
        body: bytes | bytearray,
        multi_frame: bool,
    ) -> Optional[DecodedTransfer]:
        rejected = self.rejected
        info = _type_info(data_type_id)
        if info is None:
            rejected["unknown_data_type"] += 1
            return None
        if multi_frame:
            expected_crc = body[0] | (body[1] << _BYTE_BITS)
            body = body[_CRC_BYTES:]
            if crc16_ccitt(body, info.base_crc) != expected_crc:
                rejected["bad_crc"] += 1
                return None
        if len(body) > info.max_payload_bytes:
            rejected["wrong_length"] += 1
            return None
        payload: Payload
        if info.codec is not None:
            reader = _BitReader(body)
            try:
                payload = info.codec.unpack(reader, True)
            except ValueError:
                rejected["wrong_length"] += 1
                return None
            # Whole bytes left over mean the data was longer than the type; padding is < 1 byte.
            if reader.remaining() >= _BYTE_BITS:
                rejected["wrong_length"] += 1
                return None
        else:
            payload = info.compound()
            try:
                rest = payload._unpack(_bits_from_bytes(body), True)
            except Exception:  # noqa: BLE001 - dronecan signals short or malformed data by raising
                rejected["wrong_length"] += 1
                return None
            if len(rest) >= _BYTE_BITS or not _dronecan_arrays_within_bounds(payload):
                rejected["wrong_length"] += 1
                return None
        self.transfers += 1
        return DecodedTransfer(t_s, source, data_type_id, info.name, transfer_id, priority, payload)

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


# ---- text -----------------------------------------------------------------------------------

_FLOAT_FORMAT = ".6g"


def _format_value(value: Any) -> str:
    if isinstance(value, DsdlPayload):
        return "{" + ", ".join(f"{n}={_format_value(getattr(value, n))}" for n in value._field_names) + "}"
    if isinstance(value, CompoundValue):
        return "{" + ", ".join(f"{n}={_format_value(v)}" for n, v in _dronecan_fields(value)) + "}"
    if isinstance(value, (list, ArrayValue)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if isinstance(value, float):
        return format(value, _FLOAT_FORMAT)
    return repr(value)


def describe(decoded: DecodedTransfer) -> str:
    """One line, e.g. ``uavcan.equipment.esc.RawCommand src=10 cmd=[1000, -2000]``."""
    payload = decoded.payload
    if isinstance(payload, DsdlPayload):
        fields = [(n, getattr(payload, n)) for n in payload._field_names]
    else:
        fields = _dronecan_fields(payload)
    parts = [decoded.data_type_name, f"src={decoded.source_node_id}"]
    parts.extend(f"{name}={_format_value(v)}" for name, v in fields)
    return " ".join(parts)


# ---- constructors used by the autopilot and the ESC models ------------------------------

_RawCommand = payload_class(_RAW_COMMAND_NAME)
_EscStatus = payload_class(_ESC_STATUS_NAME)
_NodeStatus = payload_class(_NODE_STATUS_NAME)


def _field_spec(cls: type[DsdlPayload], name: str) -> Any:
    for field_name, spec in _compile_compound(cls.dsdl_type).fields:
        if field_name == name:
            return spec
    raise KeyError(f"{cls.dsdl_type.full_name} has no field {name}")


def _int_range(cls: type[DsdlPayload], name: str) -> tuple[int, int]:
    spec = _field_spec(cls, name)
    return int(spec.low), int(spec.high)


_CMD_SPEC = _field_spec(_RawCommand, "cmd")
RAW_COMMAND_MIN, RAW_COMMAND_MAX = int(_CMD_SPEC.item.low), int(_CMD_SPEC.item.high)
RAW_COMMAND_MAX_LEN = _CMD_SPEC.max_size

HEALTH_OK = _NodeStatus.HEALTH_OK
HEALTH_WARNING = _NodeStatus.HEALTH_WARNING
HEALTH_ERROR = _NodeStatus.HEALTH_ERROR
HEALTH_CRITICAL = _NodeStatus.HEALTH_CRITICAL
MODE_OPERATIONAL = _NodeStatus.MODE_OPERATIONAL
MODE_INITIALIZATION = _NodeStatus.MODE_INITIALIZATION
MODE_MAINTENANCE = _NodeStatus.MODE_MAINTENANCE
MODE_SOFTWARE_UPDATE = _NodeStatus.MODE_SOFTWARE_UPDATE
MODE_OFFLINE = _NodeStatus.MODE_OFFLINE

_U32_RANGE = _int_range(_EscStatus, "error_count")
_RPM_RANGE = _int_range(_EscStatus, "rpm")
_POWER_PCT_RANGE = _int_range(_EscStatus, "power_rating_pct")
_ESC_INDEX_RANGE = _int_range(_EscStatus, "esc_index")
_FLOAT16_MAX = float(_field_spec(_EscStatus, "voltage").high)
_UPTIME_RANGE = _int_range(_NodeStatus, "uptime_sec")
_HEALTH_RANGE = _int_range(_NodeStatus, "health")
_MODE_RANGE = _int_range(_NodeStatus, "mode")
_SUB_MODE_RANGE = _int_range(_NodeStatus, "sub_mode")
_VENDOR_CODE_RANGE = _int_range(_NodeStatus, "vendor_specific_status_code")


def raw_command(cmd: Sequence[int]) -> DsdlPayload:
    """uavcan.equipment.esc.RawCommand; each command in [RAW_COMMAND_MIN, RAW_COMMAND_MAX]."""
    values = list(cmd)
    if not 1 <= len(values) <= RAW_COMMAND_MAX_LEN:
        raise ValueError(f"RawCommand needs 1..{RAW_COMMAND_MAX_LEN} commands, got {len(values)}")
    for i, v in enumerate(values):
        if type(v) is not int or not RAW_COMMAND_MIN <= v <= RAW_COMMAND_MAX:
            values[i] = _check_int(f"cmd[{i}]", v, RAW_COMMAND_MIN, RAW_COMMAND_MAX)
    msg = _RawCommand.__new__(_RawCommand)
    msg.cmd = values
    return msg


def _float16_field(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    # NaN is DroneCAN's "unknown"; anything else must fit a float16.
    if not (x != x or -_FLOAT16_MAX <= x <= _FLOAT16_MAX):
        raise ValueError(f"{name} = {x} does not fit a float16 (|x| <= {_FLOAT16_MAX})")
    return x


def esc_status(
    esc_index: int,
    rpm: int,
    voltage_V: float,
    current_A: float,
    temperature_K: float,
    power_rating_pct: int,
    error_count: int,
) -> DsdlPayload:
    """uavcan.equipment.esc.Status. Float fields may be NaN (unknown), as DroneCAN allows."""
    msg = _EscStatus.__new__(_EscStatus)
    msg.error_count = _check_int("error_count", error_count, *_U32_RANGE)
    msg.voltage = _float16_field("voltage_V", voltage_V)
    msg.current = _float16_field("current_A", current_A)
    msg.temperature = _float16_field("temperature_K", temperature_K)
    msg.rpm = _check_int("rpm", rpm, *_RPM_RANGE)
    msg.power_rating_pct = _check_int("power_rating_pct", power_rating_pct, *_POWER_PCT_RANGE)
    msg.esc_index = _check_int("esc_index", esc_index, *_ESC_INDEX_RANGE)
    return msg


def node_status(
    uptime_sec: int,
    health: int,
    mode: int,
    sub_mode: int = 0,
    vendor_specific_status_code: int = 0,
) -> DsdlPayload:
    """uavcan.protocol.NodeStatus (see the HEALTH_* and MODE_* constants)."""
    msg = _NodeStatus.__new__(_NodeStatus)
    msg.uptime_sec = _check_int("uptime_sec", uptime_sec, *_UPTIME_RANGE)
    msg.health = _check_int("health", health, *_HEALTH_RANGE)
    msg.mode = _check_int("mode", mode, *_MODE_RANGE)
    msg.sub_mode = _check_int("sub_mode", sub_mode, *_SUB_MODE_RANGE)
    msg.vendor_specific_status_code = _check_int(
        "vendor_specific_status_code", vendor_specific_status_code, *_VENDOR_CODE_RANGE
    )
    return msg
