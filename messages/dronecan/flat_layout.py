"""One-pass DSDL codec of fixed layouts: a transfer's bits as one big integer, per field shifts.

Reads and writes nothing: ``dsdl_compiler.CompoundSpec`` builds a ``FlatLayout`` for each
compiled type whose fields are fixed primitives (and padding), optionally ending in a
tail-optimised dynamic array of fixed items, and its ``encode`` and ``decode`` try it first.
Parameters: none.

Why: the stack's own types (esc RawCommand and Status, NodeStatus, actuator ArrayCommand and
Status) are all such layouts, so every field sits at a bit offset known in advance. Reading
the whole body as one integer and masking each field out of it avoids the bit reader's and
writer's call per field (a third of the general codec's time). The bit order is the general
codec's exactly: fields MSB first, a field wider than 8 bits low byte first and its top bits
last. Where data is malformed or of the wrong type the flat path returns None and the general
path decides (and raises); tests/test_dronecan_flat_layout.py checks that both give the same
bytes and payloads over every compiled type and random data.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["FlatFields", "FlatLayout"]

_BYTE_BITS = 8
_BYTE_MASK = 0xFF

#: (name or None, bit length, value -> bits or None for padding, bits -> value or None for an
#: int, whether an int is signed)
FieldBits = tuple[str | None, int, Callable[[Any], int] | None, Callable[[int], Any] | None, bool]


def _read_chunks(start_bit: int, bitlen: int) -> tuple[tuple[int, int, int], ...]:
    """(end bit counted from the item's first bit, mask, shift into the value) of each chunk."""
    # As the general bit reader: whole bytes low first, then the top bits.
    chunks = []
    end = start_bit
    out_shift = 0
    while bitlen > _BYTE_BITS:
        end += _BYTE_BITS
        chunks.append((end, _BYTE_MASK, out_shift))
        out_shift += _BYTE_BITS
        bitlen -= _BYTE_BITS
    chunks.append((end + bitlen, (1 << bitlen) - 1, out_shift))
    return tuple(chunks)


class FlatFields:
    """Fields at fixed bit offsets: of a payload class ``cls``, or (``cls`` None) one bare value."""

    __slots__ = ("bits", "cls", "write", "read")

    def __init__(self, fields: list[FieldBits], cls: type | None) -> None:
        self.cls = cls
        self.write = tuple((name, bitlen, to_bits) for name, bitlen, to_bits, _, _ in fields)
        read = []
        pos = 0
        for name, bitlen, to_bits, from_bits, signed in fields:
            if to_bits is not None:  # padding is skipped on reading
                # A signed int is converted here (two's complement), not by a call per field.
                sign_bit, modulus = (1 << (bitlen - 1), 1 << bitlen) if signed else (0, 0)
                read.append((name, _read_chunks(pos, bitlen), sign_bit, modulus, from_bits))
            pos += bitlen
        self.read = tuple(read)
        self.bits = pos

    def put(self, acc: int, value: Any) -> int:
        """``acc`` with this item's bits appended after its own."""
        cls = self.cls
        for name, n, to_bits in self.write:
            if to_bits is None:
                u = 0
            elif cls is None:
                u = to_bits(value)
            else:
                u = to_bits(getattr(value, name))
            while n > _BYTE_BITS:
                acc = (acc << _BYTE_BITS) | (u & _BYTE_MASK)
                u >>= _BYTE_BITS
                n -= _BYTE_BITS
            acc = (acc << n) | u
        return acc

    def get(self, big: int, base: int) -> Any:
        """The item whose first bit lies ``base`` bits above bit 0 of ``big``."""
        cls = self.cls
        obj = None if cls is None else cls.__new__(cls)
        for name, chunks, sign_bit, modulus, from_bits in self.read:
            u = 0
            for end, mask, shift in chunks:
                u |= ((big >> (base - end)) & mask) << shift
            if u & sign_bit:
                u -= modulus
            elif from_bits is not None:
                u = from_bits(u)
            if cls is None:
                return u
            setattr(obj, name, u)
        return obj


class FlatLayout:
    """Fixed ``head`` fields, then (if ``tail``) a tail-optimised array ``tail_name`` of them."""

    __slots__ = ("cls", "head", "tail_name", "tail", "tail_max")

    def __init__(self, cls: type, head: FlatFields, tail_name: str | None, tail: FlatFields | None,
                 tail_max: int) -> None:
        self.cls = cls
        self.head = head
        self.tail_name = tail_name
        self.tail = tail
        self.tail_max = tail_max

    def encode(self, payload: Any) -> bytes | None:
        """The payload's bytes, or None where the general encoder must judge (wrong types)."""
        if type(payload) is not self.cls:
            return None
        acc = self.head.put(0, payload)
        nbits = self.head.bits
        tail = self.tail
        if tail is not None:
            items = list(getattr(payload, self.tail_name))
            if len(items) > self.tail_max:
                return None
            item_cls = tail.cls
            for v in items:
                if item_cls is not None and type(v) is not item_cls:
                    return None
                acc = tail.put(acc, v)
            nbits += tail.bits * len(items)
        pad = -nbits % _BYTE_BITS
        return (acc << pad).to_bytes((nbits + pad) // _BYTE_BITS, "big")

    def decode(self, body: bytes | bytearray) -> Any:
        """The payload, or None where the general decoder must judge (malformed data)."""
        total = len(body) * _BYTE_BITS
        pos = self.head.bits
        if pos > total:
            return None
        big = int.from_bytes(body, "big")
        payload = self.head.get(big, total)
        tail = self.tail
        if tail is None:
            return payload if total - pos < _BYTE_BITS else None
        items = []
        item_bits = tail.bits
        while total - pos >= _BYTE_BITS:
            if len(items) == self.tail_max or pos + item_bits > total:
                return None
            items.append(tail.get(big, total - pos))
            pos += item_bits
        setattr(payload, self.tail_name, items)
        return payload
