"""Tests of the DroneCAN compiler, transport and codec (messages.dronecan), against dronecan itself."""

from __future__ import annotations

import math
import random

import can
import dronecan
import pytest
from dronecan import transport as T
from dronecan.dsdl.common import crc16_from_bytes
from dronecan.dsdl.parser import CompoundType, PrimitiveType

from messages import dronecan as dc
from messages.dronecan import dsdl_compiler as compiler
from messages.dronecan import transport

from .dronecan_reference import dronecan_body, dronecan_decode, dronecan_frames, from_dronecan, to_dronecan

RAW_COMMAND_DTID = 1030
ESC_STATUS_DTID = 1034
NODE_STATUS_DTID = 341
TRIALS_PER_TYPE = 4
FUZZ_FRAMES = 20000
FUZZ_SEED = 20240611
ESC_NODE = dc.ESC_NODE_IDS[0]


def feed_all(decoder: dc.TransferDecoder, frames: list[can.Message]) -> list[dc.DecodedTransfer]:
    return [d for d in (decoder.feed(f) for f in frames) if d is not None]


def with_timestamp(frames: list[can.Message], t_s: float) -> list[can.Message]:
    for f in frames:
        f.timestamp = t_s
    return frames


def reference_frames(payload, node: int, tid: int, priority: int) -> list[tuple[int, bytes]]:
    """dronecan.transport.Transfer's framing of the same message."""
    ref = T.Transfer(transfer_id=tid, source_node_id=node, payload=to_dronecan(payload), transfer_priority=priority)
    return [(f.message_id, bytes(f.bytes)) for f in ref.to_frames()]


def status_frames(tid: int = 3, t_s: float = 1.0, node: int = ESC_NODE) -> list[can.Message]:
    return dc.encode_broadcast(dc.esc_status(1, -1200, 12.5, 3.5, 300.0, 50, 3), node, tid, dc.PRIORITY_ESC_STATUS, t_s)


def frame(can_id: int, data: bytes, t_s: float = 1.0, **kw) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=kw.pop("is_extended_id", True), timestamp=t_s,
                       **kw)


def message_id(dtid: int, node: int, priority: int = dc.PRIORITY_MEDIUM) -> int:
    return (priority << 24) | (dtid << 8) | node


# ---- round trips ----------------------------------------------------------------------------


def test_raw_command_frame_is_the_documented_one_and_round_trips() -> None:
    frames = dc.encode_broadcast(dc.raw_command([1000, -2000]), dc.AUTOPILOT_NODE_ID, 7, 20, 4.5)
    assert len(frames) == 1
    f = frames[0]
    assert f.is_extended_id and f.arbitration_id == 0x1404060A
    assert bytes(f.data) == bytes.fromhex("E80CC380C7")
    assert f.timestamp == 4.5

    (decoded,) = feed_all(dc.TransferDecoder(), frames)
    assert decoded.data_type_name == "uavcan.equipment.esc.RawCommand"
    assert (decoded.source_node_id, decoded.data_type_id, decoded.transfer_id, decoded.priority) == (
        10, RAW_COMMAND_DTID, 7, 20)
    assert decoded.timestamp_s == 4.5
    assert list(decoded.payload.cmd) == [1000, -2000]
    assert dc.describe(decoded) == "uavcan.equipment.esc.RawCommand src=10 cmd=[1000, -2000]"


def test_raw_command_extremes_and_full_length_round_trip() -> None:
    cmd = [dc.RAW_COMMAND_MAX, dc.RAW_COMMAND_MIN, 0, -1] * 5
    frames = dc.encode_broadcast(dc.raw_command(cmd), dc.AUTOPILOT_NODE_ID, 31, dc.PRIORITY_RAW_COMMAND, 1.0)
    assert len(frames) == 6  # 35 bytes + CRC over 7-byte frames
    (decoded,) = feed_all(dc.TransferDecoder(), frames)
    assert decoded.payload.cmd == cmd


def test_esc_status_is_multi_frame_and_round_trips() -> None:
    status = dc.esc_status(esc_index=1, rpm=-1200, voltage_V=12.5, current_A=3.5, temperature_K=300.0,
                           power_rating_pct=50, error_count=3)
    frames = dc.encode_broadcast(status, ESC_NODE, 3, dc.PRIORITY_ESC_STATUS, 2.0)
    assert [len(f.data) for f in frames] == [8, 8, 3]
    assert [f.data[-1] for f in frames] == [0x80 | 3, 0x20 | 3, 0x40 | 3]  # start, toggle, end
    assert [(f.arbitration_id, bytes(f.data)) for f in frames] == reference_frames(
        status, ESC_NODE, 3, dc.PRIORITY_ESC_STATUS)

    decoder = dc.TransferDecoder()
    assert decoder.feed(frames[0]) is None and decoder.feed(frames[1]) is None
    decoded = decoder.feed(frames[2])
    assert decoded is not None and decoded.data_type_id == ESC_STATUS_DTID
    p = decoded.payload
    assert (p.esc_index, p.rpm, p.voltage, p.current, p.temperature, p.power_rating_pct, p.error_count) == (
        1, -1200, 12.5, 3.5, 300.0, 50, 3)
    assert decoder.pending == 0 and not decoder.rejected


def test_node_status_round_trips() -> None:
    ns = dc.node_status(uptime_sec=123456, health=dc.HEALTH_WARNING, mode=dc.MODE_OPERATIONAL)
    frames = dc.encode_broadcast(ns, ESC_NODE, 0, dc.PRIORITY_NODE_STATUS, 3.0)
    assert len(frames) == 1 and len(frames[0].data) == 8
    assert [(f.arbitration_id, bytes(f.data)) for f in frames] == reference_frames(
        ns, ESC_NODE, 0, dc.PRIORITY_NODE_STATUS)
    (decoded,) = feed_all(dc.TransferDecoder(), frames)
    assert decoded.data_type_id == NODE_STATUS_DTID
    assert (decoded.payload.uptime_sec, decoded.payload.health, decoded.payload.mode) == (123456, 1, 0)


def test_constants_come_from_the_dsdl() -> None:
    assert (dc.RAW_COMMAND_MIN, dc.RAW_COMMAND_MAX, dc.RAW_COMMAND_MAX_LEN) == (-8192, 8191, 20)
    assert dc.AUTOPILOT_NODE_ID == 10 and dc.ESC_NODE_IDS == (21, 22)
    assert (dc.HEALTH_OK, dc.HEALTH_CRITICAL, dc.MODE_OFFLINE) == (0, 3, 7)


def test_interleaved_transfers_from_two_escs_reassemble_separately() -> None:
    a = status_frames(tid=1, node=dc.ESC_NODE_IDS[0])
    b = status_frames(tid=9, node=dc.ESC_NODE_IDS[1])
    decoder = dc.TransferDecoder()
    out = feed_all(decoder, [a[0], b[0], a[1], b[1], b[2], a[2]])
    assert [(d.source_node_id, d.transfer_id) for d in out] == [(22, 9), (21, 1)]
    assert not decoder.rejected


def test_transfer_id_wraps_modulo_32() -> None:
    assert dc.next_transfer_id(30) == 31 and dc.next_transfer_id(31) == 0


def test_transport_reassembles_bytes_of_any_type_it_is_given_a_crc_seed_for() -> None:
    seed, dtid = 0x1234, 500

    class Known:
        transfer_crc_seed = seed

    class Collect(transport.Reassembler[tuple]):
        def _deliver(self, t_s, source, data_type_id, data_type, transfer_id, priority, body):
            return bytes(body), source, data_type_id, transfer_id

    reassembler = Collect(lambda d: Known() if d == dtid else None, max_transfer_bytes=64)
    for body in (b"", bytes(range(7)), bytes(range(8)), bytes(range(40))):
        frames = transport.encode_frames(body, dtid, seed, 5, 3, dc.PRIORITY_MEDIUM, 1.0)
        assert len(frames) == (1 if len(body) <= 7 else -(-(len(body) + 2) // 7))
        out = [t for t in map(reassembler.feed, frames) if t is not None]
        assert out == [(body, 5, dtid, 3)]
    # Another seed is another CRC; a type without one is unknown.
    for f in transport.encode_frames(bytes(20), dtid, seed ^ 1, 5, 4, dc.PRIORITY_MEDIUM, 1.0):
        reassembler.feed(f)
    reassembler.feed(transport.encode_frames(b"\x01", dtid + 1, seed, 5, 4, dc.PRIORITY_MEDIUM, 1.0)[0])
    assert reassembler.rejected == {"bad_crc": 1, "unknown_data_type": 1}
    # Longer than the bound given: dropped as it grows.
    for f in transport.encode_frames(bytes(70), dtid, seed, 5, 5, dc.PRIORITY_MEDIUM, 1.0):
        assert reassembler.feed(f) is None
    assert reassembler.rejected["too_long"] == 1


# ---- the compiled codec against dronecan, over every message type ----------------------


def random_value(spec, rng: random.Random):
    if isinstance(spec, compiler.PrimitiveSpec):
        if spec.kind == PrimitiveType.KIND_FLOAT:
            if spec.bitlen == 16 and rng.random() < 0.5:
                return T.f32_from_f16(rng.getrandbits(16))  # incl. NaN, inf
            return rng.uniform(-1e5, 1e5)  # beyond float16 range too: saturation
        if spec.kind == PrimitiveType.KIND_BOOLEAN:
            return rng.random() < 0.5
        return rng.randint(int(spec.low), int(spec.high))
    if isinstance(spec, compiler.ArraySpec):
        n = rng.randint(0, spec.max_size) if spec.dynamic else spec.max_size
        return [random_value(spec.item, rng) for _ in range(n)]
    obj = spec.cls()
    for name, field_spec in spec.fields:
        if name is not None:
            setattr(obj, name, random_value(field_spec, rng))
    return obj


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dc.DsdlPayload):
        return type(a) is type(b) and all(same(x, y) for (_, x), (_, y) in
                                          zip(compiler.payload_fields(a), compiler.payload_fields(b), strict=True))
    return a == b


def message_types() -> list[CompoundType]:
    return sorted(
        (t for (_, kind), t in dronecan.DATATYPES.items() if kind == CompoundType.KIND_MESSAGE),
        key=lambda t: t.default_dtid,
    )


def test_compiled_codec_matches_dronecan_for_every_message_type() -> None:
    rng = random.Random(FUZZ_SEED)
    compiled = 0
    for dtype in message_types():
        codec = compiler.compile_compound(dtype)
        if codec is None:
            continue
        compiled += 1
        for trial in range(TRIALS_PER_TYPE):
            payload = random_value(codec, rng)
            tid = trial % dc.TRANSFER_ID_MODULO
            frames = dc.encode_broadcast(payload, 42, tid, dc.PRIORITY_MEDIUM, 1.0)
            ref = T.Transfer(transfer_id=tid, source_node_id=42, payload=to_dronecan(payload),
                             transfer_priority=dc.PRIORITY_MEDIUM).to_frames()
            want = [(r.message_id, bytes(r.bytes)) for r in ref]
            assert [(f.arbitration_id, bytes(f.data)) for f in frames] == want, dtype.full_name
            decoder = dc.TransferDecoder()
            (decoded,) = feed_all(decoder, frames)
            theirs = T.Transfer()
            theirs.from_frames(ref)
            assert same(decoded.payload, from_dronecan(theirs.payload)), dtype.full_name
    assert compiled >= 90  # all but the few with unions


def test_received_types_with_unions_are_read_with_dronecan_objects() -> None:
    indication_type = dronecan.TYPENAMES["uavcan.protocol.enumeration.Indication"]
    assert compiler.compile_compound(indication_type) is None
    with pytest.raises(ValueError):
        dc.payload_class("uavcan.protocol.enumeration.Indication")
    msg = indication_type(parameter_name="THR_MAX")
    msg.value.integer_value = 5
    frames = dronecan_frames(msg, 42, 1, dc.PRIORITY_LOW, 1.0)
    assert len(frames) > 1  # so the transfer CRC is checked too
    (decoded,) = feed_all(dc.TransferDecoder(), frames)
    assert decoded.payload.parameter_name.decode() == "THR_MAX"
    assert "integer_value=5" in dc.describe(decoded)
    # The transport frames any body as dronecan does, whatever made the bytes.
    ours = transport.encode_frames(dronecan_body(msg), indication_type.default_dtid, indication_type.base_crc,
                                   42, 1, dc.PRIORITY_LOW, 1.0)
    assert [(f.arbitration_id, bytes(f.data)) for f in ours] == [(f.arbitration_id, bytes(f.data)) for f in frames]


def test_the_encoder_takes_only_compiled_payloads() -> None:
    ours = dc.esc_status(0, 500, 16.0, 2.0, 310.0, 20, 0)
    theirs = to_dronecan(ours)
    with pytest.raises(ValueError):
        dc.encode_broadcast(theirs, 21, 5, 16, 1.0)  # type: ignore[arg-type]
    assert from_dronecan(theirs) == ours
    assert from_dronecan(dronecan_decode(dc.encode_broadcast(ours, 21, 5, 16, 1.0))) == ours


def test_crc_matches_dronecan() -> None:
    rng = random.Random(FUZZ_SEED)
    assert dc.crc16_ccitt(b"123456789", 0xFFFF) == 0x29B1
    for _ in range(2000):
        data = rng.randbytes(rng.randint(0, 40))
        seed = rng.getrandbits(16)
        assert dc.crc16_ccitt(data, seed) == crc16_from_bytes(data, initial=seed)
        assert dc.crc16_ccitt(bytearray(data), seed) == crc16_from_bytes(data, initial=seed)


def test_float16_rounding_matches_libuavcan() -> None:
    rng = random.Random(FUZZ_SEED)
    values = [0.0, -0.0, 1.0, 65504.0, 65519.0, 65520.0, 1e-8, 6.1e-5, 5.96e-8, math.inf, -math.inf, math.nan]
    values += [rng.uniform(-70000.0, 70000.0) for _ in range(500)] + [rng.uniform(-1.0, 1.0) for _ in range(500)]
    for v in values:
        assert compiler.float16_bits(v) == T.f16_from_f32(v), v


# ---- garbage is counted and never raises ---------------------------------------------------


def test_unknown_data_type_is_counted() -> None:
    decoder = dc.TransferDecoder()
    assert decoder.feed(frame(message_id(999, 30), b"\x01\xc0")) is None
    assert decoder.rejected["unknown_data_type"] == 1


def test_start_without_end_is_truncated_when_a_new_transfer_starts() -> None:
    decoder = dc.TransferDecoder()
    first = status_frames(tid=1)
    decoder.feed(first[0])
    out = feed_all(decoder, status_frames(tid=2))
    assert [d.transfer_id for d in out] == [2]
    assert decoder.rejected["truncated"] == 1


def test_start_without_end_is_truncated_after_the_timeout() -> None:
    decoder = dc.TransferDecoder(transfer_timeout_s=0.5)
    late = status_frames(tid=1, t_s=10.0)
    decoder.feed(late[0])
    decoder.feed(with_timestamp([late[1]], 10.6)[0])  # too late to continue
    assert decoder.rejected["truncated"] == 1 and decoder.rejected["no_start"] == 1
    # An idle half transfer of another node is swept once time moves on.
    decoder.feed(status_frames(tid=4, t_s=11.0, node=22)[0])
    feed_all(decoder, dc.encode_broadcast(dc.node_status(1, 0, 0), 21, 0, 24, 12.0))
    assert decoder.pending == 0 and decoder.rejected["truncated"] == 2


def test_bad_crc_is_counted() -> None:
    frames = status_frames()
    data = bytearray(frames[1].data)
    data[0] ^= 0x01
    frames[1].data = data
    decoder = dc.TransferDecoder()
    assert feed_all(decoder, frames) == []
    assert decoder.rejected["bad_crc"] == 1


def test_bad_toggle_is_counted() -> None:
    frames = status_frames()
    decoder = dc.TransferDecoder()
    assert feed_all(decoder, [frames[0], frames[2]]) == []  # skipped the middle frame
    assert decoder.rejected["bad_toggle"] == 1


def test_wrong_lengths_are_counted() -> None:
    decoder = dc.TransferDecoder()
    # Status squeezed into one frame: 7 of its 14 bytes.
    decoder.feed(frame(message_id(ESC_STATUS_DTID, 21), bytes(7) + b"\xc0"))
    # RawCommand with 1 byte: not even one 14-bit command.
    decoder.feed(frame(message_id(RAW_COMMAND_DTID, 10), b"\x01\xc1"))
    # Status with a spare 7 bytes at the end, correct CRC.
    body = bytes(14) + bytes(7)
    crc = dc.crc16_ccitt(body, dronecan.DATATYPES[(ESC_STATUS_DTID, CompoundType.KIND_MESSAGE)].base_crc)
    stream = bytes((crc & 0xFF, crc >> 8)) + body
    chunks = [stream[i:i + 7] for i in range(0, len(stream), 7)]
    tails = [0x80 | 2] + [(0x20 if i % 2 else 0) | 2 for i in range(1, len(chunks))]
    tails[-1] |= 0x40
    esc_status_id = message_id(ESC_STATUS_DTID, 21)
    feed_all(decoder, [frame(esc_status_id, c + bytes((t,))) for c, t in zip(chunks, tails, strict=True)])
    assert decoder.rejected["wrong_length"] == 3 and decoder.transfers == 0


def test_frames_that_are_not_broadcast_transfers_are_counted() -> None:
    decoder = dc.TransferDecoder()
    decoder.feed(frame(0x123, b"\x01\xc0", is_extended_id=False))
    decoder.feed(frame(message_id(NODE_STATUS_DTID, 21) | 0x80, b"\x01\xc0"))       # service bit
    decoder.feed(frame(message_id(NODE_STATUS_DTID, 0), b"\x01\xc0"))               # anonymous
    decoder.feed(frame(message_id(NODE_STATUS_DTID, 21), b""))                      # no tail byte
    node_status_id = message_id(NODE_STATUS_DTID, 21)
    decoder.feed(can.Message(arbitration_id=node_status_id, is_extended_id=True, is_remote_frame=True, dlc=1))
    decoder.feed(can.Message(is_error_frame=True))
    decoder.feed(can.Message(arbitration_id=node_status_id, is_extended_id=True, is_fd=True, data=bytes(12)))
    assert decoder.rejected == {"not_extended": 1, "service": 1, "anonymous": 1, "empty_frame": 1,
                                "remote_frame": 1, "error_frame": 1, "fd_frame": 1}


def test_continuations_without_start_and_wrong_transfer_id_are_counted() -> None:
    frames = status_frames(tid=3)
    decoder = dc.TransferDecoder()
    decoder.feed(frames[1])
    assert decoder.rejected["no_start"] == 1
    other = status_frames(tid=4)
    decoder.feed(frames[0])
    decoder.feed(other[1])
    assert decoder.rejected["bad_transfer_id"] == 1
    # The right frames still complete the transfer.
    assert feed_all(decoder, frames[1:])[0].transfer_id == 3


def test_short_middle_frame_is_counted() -> None:
    frames = status_frames()
    frames[1].data = frames[1].data[:4] + frames[1].data[-1:]
    frames[1].dlc = 5
    decoder = dc.TransferDecoder()
    assert feed_all(decoder, frames) == []
    assert decoder.rejected["short_frame"] == 1


def test_random_frames_never_raise() -> None:
    rng = random.Random(FUZZ_SEED)
    decoder = dc.TransferDecoder()
    known = (RAW_COMMAND_DTID, ESC_STATUS_DTID, NODE_STATUS_DTID)
    t_s = 0.0
    for i in range(FUZZ_FRAMES):
        t_s += rng.expovariate(100.0)
        if i % 2:
            can_id = rng.getrandbits(29)
        else:  # known types, so reassembly and decoding paths get exercised too
            can_id = (message_id(rng.choice(known), rng.randint(0, 127), rng.randint(0, 31))
                      | (rng.random() < 0.05) * 0x80)
        data = rng.randbytes(rng.randint(0, 8))
        decoder.feed(can.Message(arbitration_id=can_id, data=data, is_extended_id=rng.random() < 0.95, timestamp=t_s))
    assert "internal_error" not in decoder.rejected
    assert sum(decoder.rejected.values()) > FUZZ_FRAMES // 2
    assert decoder.rejected["unknown_data_type"] > 0 and decoder.rejected["wrong_length"] > 0
    assert decoder.pending <= dc.MAX_SESSIONS


def test_non_message_input_is_counted_not_raised() -> None:
    decoder = dc.TransferDecoder()
    assert decoder.feed(None) is None  # type: ignore[arg-type]
    assert decoder.rejected["internal_error"] == 1


# ---- bad input to the encoder and constructors ----------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"source_node_id": 0},
        {"source_node_id": 128},
        {"transfer_id": 32},
        {"transfer_id": -1},
        {"priority": 32},
        {"timestamp_s": math.nan},
        {"source_node_id": 1.5},
    ],
)
def test_encode_rejects_bad_arguments(kwargs) -> None:
    args = {"payload": dc.raw_command([0]), "source_node_id": 10, "transfer_id": 0, "priority": 7, "timestamp_s": 0.0}
    args.update(kwargs)
    with pytest.raises(ValueError):
        dc.encode_broadcast(**args)


def test_encode_rejects_non_payloads() -> None:
    with pytest.raises(ValueError):
        dc.encode_broadcast(b"\x01", 10, 0, 7, 0.0)  # type: ignore[arg-type]
    too_many = dc.payload_class("uavcan.equipment.esc.RawCommand")(cmd=[0] * 21)
    with pytest.raises(ValueError):
        dc.encode_broadcast(too_many, 10, 0, 7, 0.0)


@pytest.mark.parametrize(
    "build",
    [
        lambda: dc.raw_command([]),
        lambda: dc.raw_command([0] * 21),
        lambda: dc.raw_command([8192]),
        lambda: dc.raw_command([-8193]),
        lambda: dc.raw_command([1.5]),
        lambda: dc.esc_status(32, 0, 12.0, 1.0, 300.0, 0, 0),
        lambda: dc.esc_status(0, 1 << 17, 12.0, 1.0, 300.0, 0, 0),
        lambda: dc.esc_status(0, 0, 70000.0, 1.0, 300.0, 0, 0),
        lambda: dc.esc_status(0, 0, 12.0, math.inf, 300.0, 0, 0),
        lambda: dc.esc_status(0, 0, 12.0, 1.0, 300.0, 128, 0),
        lambda: dc.esc_status(0, 0, 12.0, 1.0, 300.0, 0, -1),
        lambda: dc.node_status(-1, 0, 0),
        lambda: dc.node_status(0, 4, 0),
        lambda: dc.node_status(0, 0, 8),
        lambda: dc.payload_class("uavcan.equipment.esc.RawCommand")(bogus=1),
        lambda: dc.payload_class("no.such.Type"),
    ],
)
def test_constructors_reject_bad_values(build) -> None:
    with pytest.raises(ValueError):
        build()


def test_unknown_float_is_nan_and_survives() -> None:
    frames = dc.encode_broadcast(dc.esc_status(0, 0, math.nan, 1.0, 300.0, 0, 0), 21, 0, 16, 0.0)
    (decoded,) = feed_all(dc.TransferDecoder(), frames)
    assert math.isnan(decoded.payload.voltage) and decoded.payload.current == 1.0


def test_bad_decoder_timeout_is_a_value_error() -> None:
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError):
            dc.TransferDecoder(transfer_timeout_s=bad)
