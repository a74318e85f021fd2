"""DSDL serialisers compiled from dronecan's parsed definitions: payload objects <-> bytes.

Reads:  the ``dronecan`` package's parsed DSDL types (``dronecan.TYPENAMES``), once per type
        on first use; payload bytes handed to ``CompoundSpec.decode``.
Writes: payload bytes from ``CompoundSpec.encode``; one payload class per message type
        (``payload_class``). No IO and no framing (that is ``transport``).
Parameters: none.

Everything about a data type (fields, bit lengths, cast modes, constants) comes from dronecan's
DSDL. dronecan's own value objects keep every field as a string of '0'/'1' characters, which
costs tens of microseconds per message; at fleet scale (tens of vehicles, 100x real time) that
is most of a core. So each DSDL type without unions is compiled once into a small bit-level
serialiser that follows dronecan's rules exactly: field order, little-endian bit chunks, tail
array optimisation, saturation, libuavcan's float16 rounding. Types with unions are not
compiled (``compile_compound`` returns None); the decoder reads those with dronecan's codec.
A compiled type of fixed fields (optionally ending in a tail-optimised array of fixed items)
also gets a one-pass codec (``flat_layout``), which ``encode`` and ``decode`` try first.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable
from typing import Any, ClassVar

import dronecan
from dronecan.dsdl.parser import ArrayType, CompoundType, PrimitiveType, VoidType

from .flat_layout import FlatFields, FlatLayout

__all__ = [
    "BYTE_BITS",
    "DsdlPayload",
    "PrimitiveSpec",
    "VoidSpec",
    "ArraySpec",
    "CompoundSpec",
    "compile_compound",
    "payload_class",
    "payload_fields",
    "field_spec",
    "int_range",
    "float16_bits",
    "BitReader",
    "BitWriter",
]

BYTE_BITS = 8
_BYTE_MASK = 0xFF

# ---- float16 as libuavcan converts it (dronecan.transport.f16_from_f32, without objects) --

_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_F16 = struct.Struct("<e")
_F16_BYTES = 2
_F16_BITS = 16
_F32_BITS = 32
_F32_INF_BITS = 255 << 23
_F16_INF_AS_F32_BITS = 31 << 23
_F16_MAGIC = _F32.unpack(_U32.pack(15 << 23))[0]
_F16_ROUND_MASK = ~0xFFF
_F32_SIGN = 0x80000000
_F16_NAN = 0x7FFF
_F16_INF = 0x7C00
_F16_MANTISSA_SHIFT = 13
_F16_SIGN_SHIFT = 16
_U16_MASK = 0xFFFF


def float16_bits(value: float) -> int:
    """The 16 bits libuavcan (and so dronecan) sends for ``value``; rounds as they do."""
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
        out = (bits >> _F16_MANTISSA_SHIFT) & _U16_MASK
    return out | (sign >> _F16_SIGN_SHIFT)


# ---- bit streams in DroneCAN order --------------------------------------------------------
# Fields are laid MSB first; a field wider than 8 bits goes low byte first, its top bits last.


class BitWriter:
    __slots__ = ("acc", "nbits")

    def __init__(self) -> None:
        self.acc = 0
        self.nbits = 0

    def put(self, u: int, n: int) -> None:
        acc = self.acc
        self.nbits += n
        while n > BYTE_BITS:
            acc = (acc << BYTE_BITS) | (u & _BYTE_MASK)
            u >>= BYTE_BITS
            n -= BYTE_BITS
        self.acc = (acc << n) | u

    def to_bytes(self) -> bytes:
        pad = -self.nbits % BYTE_BITS
        return (self.acc << pad).to_bytes((self.nbits + pad) // BYTE_BITS, "big")


class BitReader:
    __slots__ = ("big", "total", "pos")

    def __init__(self, data: bytes | bytearray) -> None:
        self.big = int.from_bytes(data, "big")
        self.total = len(data) * BYTE_BITS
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
        while n > BYTE_BITS:
            pos += BYTE_BITS
            u |= ((big >> (total - pos)) & _BYTE_MASK) << shift
            shift += BYTE_BITS
            n -= BYTE_BITS
        pos += n
        self.pos = pos
        return u | (((big >> (total - pos)) & ((1 << n) - 1)) << shift)


# ---- compiled field serialisers -------------------------------------------------------------


class PrimitiveSpec:
    """An int, float or bool field: its bit length, range and cast mode."""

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

    def pack(self, value: Any, w: BitWriter, tao: bool) -> None:
        w.put(self.to_bits(value), self.bitlen)

    def to_bits(self, value: Any) -> int:
        """The field's ``bitlen`` bits for ``value`` (saturated or truncated as DSDL says)."""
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
            if self.bitlen == _F16_BITS:
                u = float16_bits(x)
            elif self.bitlen == _F32_BITS:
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
        return u

    def unpack(self, r: BitReader, tao: bool) -> Any:
        return self.from_bits(r.get(self.bitlen))

    def from_bits(self, u: int) -> Any:
        """The field's value from its ``bitlen`` bits."""
        kind = self.kind
        if kind == PrimitiveType.KIND_UNSIGNED_INT:
            return u
        if kind == PrimitiveType.KIND_SIGNED_INT:
            return u - (self.mask + 1) if u & self.sign_bit else u
        if kind == PrimitiveType.KIND_FLOAT:
            if self.bitlen == _F16_BITS:
                return _F16.unpack(u.to_bytes(_F16_BYTES, "little"))[0]
            if self.bitlen == _F32_BITS:
                return _F32.unpack(_U32.pack(u))[0]
            return _F64.unpack(_U64.pack(u))[0]
        return bool(u)


class VoidSpec:
    """Padding bits: zeros out, ignored in."""

    __slots__ = ("bitlen", "min_bits")

    def __init__(self, dtype: VoidType) -> None:
        self.bitlen = dtype.bitlen
        self.min_bits = dtype.bitlen

    def pack(self, value: Any, w: BitWriter, tao: bool) -> None:
        w.put(0, self.bitlen)

    def unpack(self, r: BitReader, tao: bool) -> None:
        r.get(self.bitlen)


class ArraySpec:
    """A static or dynamic array of one compiled item type."""

    __slots__ = ("item", "dynamic", "max_size", "count_bits", "tao_capable", "min_bits", "name")

    def __init__(self, dtype: ArrayType, item: Any) -> None:
        self.item = item
        self.dynamic = dtype.mode == ArrayType.MODE_DYNAMIC
        self.max_size = dtype.max_size
        self.count_bits = dtype.max_size.bit_length()
        # DSDL tail array optimisation: a last dynamic array of items >= 1 byte has no length.
        self.tao_capable = dtype.value_type.get_min_bitlen() >= BYTE_BITS
        self.min_bits = 0 if self.dynamic else dtype.get_min_bitlen()
        self.name = dtype.get_normalized_definition()

    def default(self) -> list:
        if self.dynamic:
            return []
        return [self.item.default() for _ in range(self.max_size)]

    def pack(self, value: Any, w: BitWriter, tao: bool) -> None:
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

    def unpack(self, r: BitReader, tao: bool) -> list:
        item = self.item
        if self.dynamic and tao and self.tao_capable:
            out = []
            while r.remaining() >= BYTE_BITS:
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
    _spec: ClassVar[CompoundSpec]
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


class CompoundSpec:
    """A compiled message or nested type: its fields in order and its payload class ``cls``."""

    __slots__ = ("fields", "last", "cls", "min_bits", "flat")

    def __init__(self, dtype: CompoundType, fields: list[tuple[str | None, Any]]) -> None:
        self.fields = tuple(fields)
        self.last = len(fields) - 1
        self.min_bits = dtype.get_min_bitlen()
        names = tuple(n for n, _ in fields if n is not None)
        defaults = tuple((n, spec.default) for n, spec in fields if n is not None)
        namespace: dict[str, Any] = {
            "__slots__": names,
            "dsdl_type": dtype,
            "_spec": self,
            "_field_names": names,
            "_defaults": defaults,
            "__module__": __name__,
        }
        for const in dtype.constants:
            if const.name not in names and not const.name.startswith("_"):
                namespace[const.name] = const.value
        self.cls = type(dtype.full_name.rsplit(".", 1)[-1], (DsdlPayload,), namespace)
        #: the one-pass codec of a fixed layout, None for any other (see flat_layout)
        self.flat = _flat_layout(fields, self.cls)

    def default(self) -> DsdlPayload:
        return self.cls()

    def pack(self, value: Any, w: BitWriter, tao: bool) -> None:
        if type(value) is not self.cls:
            raise ValueError(f"expected a {self.cls.dsdl_type.full_name} payload, got {type(value).__name__}")
        last = self.last
        for i, (name, spec) in enumerate(self.fields):
            spec.pack(None if name is None else getattr(value, name), w, tao and i == last)

    def unpack(self, r: BitReader, tao: bool) -> DsdlPayload:
        obj = self.cls.__new__(self.cls)
        last = self.last
        for i, (name, spec) in enumerate(self.fields):
            v = spec.unpack(r, tao and i == last)
            if name is not None:
                setattr(obj, name, v)
        return obj

    def encode(self, payload: DsdlPayload) -> bytes:
        """The payload's bytes as a whole transfer carries them (tail array optimised)."""
        if self.flat is not None:
            try:
                body = self.flat.encode(payload)
            except (TypeError, ValueError, OverflowError):
                body = None  # the general encoder says what is wrong
            if body is not None:
                return body
        return self.encode_general(payload)

    def decode(self, body: bytes | bytearray) -> DsdlPayload:
        """The payload a whole transfer's bytes hold; ValueError if they are too short or long."""
        if self.flat is not None:
            payload = self.flat.decode(body)
            if payload is not None:
                return payload
        return self.decode_general(body)

    def encode_general(self, payload: DsdlPayload) -> bytes:
        """``encode`` without the flat fast path (the reference it is tested against)."""
        w = BitWriter()
        try:
            self.pack(payload, w, True)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"cannot encode {self.cls.dsdl_type.full_name}: {exc}") from exc
        return w.to_bytes()

    def decode_general(self, body: bytes | bytearray) -> DsdlPayload:
        """``decode`` without the flat fast path (the reference it is tested against)."""
        reader = BitReader(body)
        payload = self.unpack(reader, True)
        # Whole bytes left over mean the data was longer than the type; padding is < 1 byte.
        if reader.remaining() >= BYTE_BITS:
            raise ValueError(f"{reader.remaining()} bits left over after {self.cls.dsdl_type.full_name}")
        return payload


def _flat_fields(fields: list[tuple[str | None, Any]], cls: type | None) -> FlatFields | None:
    out = []
    for name, spec in fields:
        if isinstance(spec, VoidSpec):
            out.append((None, spec.bitlen, None, None, False))
        elif isinstance(spec, PrimitiveSpec):
            is_int = spec.kind in (PrimitiveType.KIND_UNSIGNED_INT, PrimitiveType.KIND_SIGNED_INT)
            out.append((name, spec.bitlen, spec.to_bits, None if is_int else spec.from_bits,
                        spec.kind == PrimitiveType.KIND_SIGNED_INT))
        else:
            return None
    return FlatFields(out, cls)


def _flat_layout(fields: list[tuple[str | None, Any]], cls: type) -> FlatLayout | None:
    """The one-pass codec of fixed fields of primitives, optionally ending in a tail-optimised
    array of primitives or of such fixed compounds; None for any other layout."""
    tail_name = None
    tail = None
    tail_max = 0
    if fields and isinstance(fields[-1][1], ArraySpec):
        tail_name, array = fields[-1]
        item = array.item
        if not (array.dynamic and array.tao_capable):
            return None
        if isinstance(item, CompoundSpec):
            if item.flat is None or item.flat.tail is not None:
                return None
            tail = item.flat.head
        else:
            tail = _flat_fields([(None, item)], None)  # a bare primitive: the item is its value
        if tail is None:
            return None
        tail_max = array.max_size
        fields = fields[:-1]
    head = _flat_fields(fields, cls)
    return None if head is None else FlatLayout(cls, head, tail_name, tail, tail_max)


# ---- the compiler -----------------------------------------------------------------------------

_COMPILED: dict[str, CompoundSpec | None] = {}


def _compile_type(dtype: Any) -> Any:
    if isinstance(dtype, PrimitiveType):
        return PrimitiveSpec(dtype)
    if isinstance(dtype, VoidType):
        return VoidSpec(dtype)
    if isinstance(dtype, ArrayType):
        item = _compile_type(dtype.value_type)
        return None if item is None else ArraySpec(dtype, item)
    if isinstance(dtype, CompoundType):
        return compile_compound(dtype)
    return None


def compile_compound(dtype: CompoundType) -> CompoundSpec | None:
    """The serialiser of a DSDL message or nested type, or None if it holds a union (cached)."""
    name = dtype.full_name
    if name in _COMPILED:
        return _COMPILED[name]
    # Nested field types are separate parse objects; only dronecan's registered one instantiates.
    dtype = dronecan.TYPENAMES.get(name, dtype)
    compiled = None
    if dtype.kind == CompoundType.KIND_MESSAGE and not dtype.union:
        fields: list[tuple[str | None, Any]] = []
        for field in dtype.fields:
            spec = _compile_type(field.type)
            if spec is None:
                break
            fields.append((None if isinstance(field.type, VoidType) else field.name, spec))
        else:
            compiled = CompoundSpec(dtype, fields)
    _COMPILED[name] = compiled
    return compiled


def payload_class(type_name: str) -> type[DsdlPayload]:
    """The payload class of a DSDL message type, e.g. ``payload_class('uavcan.equipment.esc.Status')``."""
    dtype = dronecan.TYPENAMES.get(type_name)
    if dtype is None or dtype.kind != CompoundType.KIND_MESSAGE:
        raise ValueError(f"{type_name!r} is not a DSDL message type known to dronecan")
    compiled = compile_compound(dtype)
    if compiled is None:
        raise ValueError(f"{type_name} contains a union, which the compiler does not take")
    return compiled.cls


def payload_fields(payload: DsdlPayload) -> list[tuple[str, Any]]:
    """(name, value) of every field of a payload but padding, in DSDL order."""
    return [(n, getattr(payload, n)) for n in payload._field_names]


def field_spec(cls: type[DsdlPayload], name: str) -> Any:
    """The compiled spec of field ``name`` of a payload class (its range, size, item spec)."""
    for field_name, spec in cls._spec.fields:
        if field_name == name:
            return spec
    raise KeyError(f"{cls.dsdl_type.full_name} has no field {name}")


def int_range(cls: type[DsdlPayload], name: str) -> tuple[int, int]:
    """(lowest, highest) value an integer field holds, from its DSDL bit length and sign."""
    spec = field_spec(cls, name)
    return int(spec.low), int(spec.high)
