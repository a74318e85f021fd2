"""The flat (one-pass) DSDL codec gives the general codec's bytes and payloads exactly.

Over every compiled message type with a flat layout, random payloads (in and out of range,
NaN and infinities) encode to the same bytes, and random bodies (well formed, short, long,
garbage) decode to the same payload or to the same ValueError.
"""

from __future__ import annotations

import math
import random

import dronecan
import pytest
from dronecan.dsdl.parser import CompoundType, PrimitiveType

from messages.dronecan.dsdl_compiler import ArraySpec, CompoundSpec, PrimitiveSpec, compile_compound

CASES_PER_TYPE = 300
_FLOATS = (0.0, -0.0, 1.0, -2.5, 1e-8, 65504.0, 70000.0, -1e30, math.inf, -math.inf, math.nan, 3.3, 288.15)


def _flat_specs() -> list[CompoundSpec]:
    specs = []
    for (_, kind), dtype in sorted(dronecan.DATATYPES.items(), key=lambda kv: kv[1].full_name):
        if kind != CompoundType.KIND_MESSAGE:
            continue
        spec = compile_compound(dtype)
        if spec is not None and spec.flat is not None:
            specs.append(spec)
    return specs


def _random_value(spec, rng: random.Random):
    if isinstance(spec, PrimitiveSpec):
        if spec.kind == PrimitiveType.KIND_FLOAT:
            return rng.choice(_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e5, 1e5)
        if spec.kind == PrimitiveType.KIND_BOOLEAN:
            return rng.random() < 0.5
        low, high = int(spec.low), int(spec.high)
        if rng.random() < 0.1:
            return rng.choice((low - 1, high + 1, low - 1000, high + 1000))  # saturated or truncated
        return rng.randint(low, high)
    if isinstance(spec, ArraySpec):
        count = rng.randint(0, spec.max_size) if spec.dynamic else spec.max_size
        return [_random_value(spec.item, rng) for _ in range(count)]
    if isinstance(spec, CompoundSpec):
        return _random_payload(spec, rng)
    return None


def _random_payload(spec: CompoundSpec, rng: random.Random):
    payload = spec.cls()
    for name, field in spec.fields:
        if name is not None:
            setattr(payload, name, _random_value(field, rng))
    return payload


def _outcome(fn, arg):
    try:
        return "ok", fn(arg)
    except ValueError as exc:
        return "error", str(exc)


SPECS = _flat_specs()


def test_the_stack_types_have_flat_layouts():
    names = {spec.cls.dsdl_type.full_name for spec in SPECS}
    assert {"uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status", "uavcan.protocol.NodeStatus",
            "uavcan.equipment.actuator.ArrayCommand", "uavcan.equipment.actuator.Status"} <= names


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.cls.dsdl_type.full_name)
def test_flat_encode_equals_general(spec):
    rng = random.Random(spec.cls.dsdl_type.full_name)
    for _ in range(CASES_PER_TYPE):
        payload = _random_payload(spec, rng)
        assert _outcome(spec.encode, payload) == _outcome(spec.encode_general, payload)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.cls.dsdl_type.full_name)
def test_flat_decode_equals_general(spec):
    rng = random.Random("decode " + spec.cls.dsdl_type.full_name)
    max_bytes = -(-spec.cls.dsdl_type.get_max_bitlen() // 8)
    for _ in range(CASES_PER_TYPE):
        if rng.random() < 0.5:
            body = spec.encode_general(_random_payload(spec, rng))
            if body and rng.random() < 0.3:
                body = body[:rng.randrange(len(body))] if rng.random() < 0.5 else body + bytes([rng.randrange(256)])
        else:
            body = bytes(rng.randrange(256) for _ in range(rng.randint(0, max_bytes + 2)))
        fast, general = _outcome(spec.decode, body), _outcome(spec.decode_general, body)
        assert fast[0] == general[0]
        assert repr(fast[1]) == repr(general[1])
