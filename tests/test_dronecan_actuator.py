"""The actuator messages (messages.dronecan.actuator): our bytes are dronecan's, and round-trip."""

from __future__ import annotations

import math

import can
import dronecan
import pytest
from dronecan import transport as T
from dronecan.dsdl.parser import CompoundType

from messages import dronecan as dc
from messages.dronecan import transport

from .dronecan_reference import dronecan_decode, dronecan_frames

ARRAY_COMMAND_DTID = 1010
ACTUATOR_STATUS_DTID = 1011
PAN_NODE = 30
PAN_ACTUATOR_ID = 0
QUARTER_TURN_RAD = math.pi / 2
# Exactly halfway between two float16 values next to 1: libuavcan rounds it up, IEEE to even.
FLOAT16_TIE_RAD = 1.0 + 2.0 ** -11
FLOAT16_TIE_UP_RAD = 1.0 + 2.0 ** -10
FLOAT16_SUBNORMAL_RAD = 1e-5
FLOAT16_LARGEST = 65504.0

POSITIONS_RAD = [0.0, 0.1, -QUARTER_TURN_RAD, math.pi, FLOAT16_TIE_RAD, FLOAT16_SUBNORMAL_RAD, -FLOAT16_LARGEST]

_uavcan = dronecan.uavcan.equipment.actuator


def float16_rounded(x: float) -> float:
    """What a float16 field carries for x, by dronecan's (libuavcan's) rounding."""
    return T.f32_from_f16(T.f16_from_f32(x))


def same_float(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def wire(frames: list[can.Message]) -> list[tuple[int, bytes]]:
    return [(f.arbitration_id, bytes(f.data)) for f in frames]


def decode_one(frames: list[can.Message]) -> dc.DecodedTransfer:
    decoder = dc.TransferDecoder()
    out = [d for d in (decoder.feed(f) for f in frames) if d is not None]
    assert len(out) == 1 and not decoder.rejected
    return out[0]


def theirs_array_command(commands) -> object:
    return _uavcan.ArrayCommand(commands=[
        _uavcan.Command(actuator_id=a, command_type=t, command_value=v) for a, t, v in commands])


COMMAND_SETS = [
    [(PAN_ACTUATOR_ID, dc.COMMAND_TYPE_POSITION, p)] for p in POSITIONS_RAD
] + [
    [(PAN_ACTUATOR_ID, dc.COMMAND_TYPE_POSITION, 0.25), (1, dc.COMMAND_TYPE_SPEED, -0.5),
     (7, dc.COMMAND_TYPE_UNITLESS, 1.0), (255, dc.COMMAND_TYPE_PWM, 1500.0)],
    [(i, dc.COMMAND_TYPE_POSITION, i * 0.1 - 0.7) for i in range(15)],
]


@pytest.mark.parametrize("commands", COMMAND_SETS)
def test_array_command_bytes_are_dronecans_and_round_trip(commands) -> None:
    ours = dc.encode_broadcast(dc.actuator_array_command(commands), dc.AUTOPILOT_NODE_ID, 4,
                               dc.PRIORITY_ACTUATOR_COMMAND, 2.0)
    theirs = dronecan_frames(theirs_array_command(commands), dc.AUTOPILOT_NODE_ID, 4, dc.PRIORITY_ACTUATOR_COMMAND, 2.0)
    assert wire(ours) == wire(theirs)
    assert all((f.arbitration_id >> 8) & 0xFFFF == ARRAY_COMMAND_DTID for f in ours)

    decoded = decode_one(ours)
    assert decoded.data_type_name == dc.ARRAY_COMMAND_TYPE_NAME and decoded.data_type_id == ARRAY_COMMAND_DTID
    got = [(c.actuator_id, c.command_type, c.command_value) for c in decoded.payload.commands]
    assert got == [(a, t, float16_rounded(v)) for a, t, v in commands]
    # And dronecan reads our frames as the same message.
    back = dronecan_decode(ours)
    assert [(c.actuator_id, c.command_type, c.command_value) for c in back.commands] == got


def test_float16_rounding_is_libuavcans_not_ieee() -> None:
    ((_, _, tie),) = [(c.actuator_id, c.command_type, c.command_value) for c in decode_one(dc.encode_broadcast(
        dc.actuator_array_command([(0, dc.COMMAND_TYPE_POSITION, FLOAT16_TIE_RAD)]), 10, 0, 8, 0.0)).payload.commands]
    assert tie == FLOAT16_TIE_UP_RAD
    (point_one,) = decode_one(dc.encode_broadcast(
        dc.actuator_array_command([(0, dc.COMMAND_TYPE_POSITION, 0.1)]), 10, 0, 8, 0.0)).payload.commands
    assert point_one.command_value != 0.1 and abs(point_one.command_value - 0.1) < 2.0 ** -13


STATUS_VALUES = [
    (PAN_ACTUATOR_ID, 0.1, math.nan, math.nan, dc.POWER_RATING_PCT_UNKNOWN),
    (PAN_ACTUATOR_ID, -QUARTER_TURN_RAD, 0.75, -0.2, 40),
    (3, FLOAT16_TIE_RAD, FLOAT16_LARGEST, FLOAT16_SUBNORMAL_RAD, 0),
    (255, math.nan, math.nan, math.nan, 100),
]


@pytest.mark.parametrize("actuator_id, position, force, speed, pct", STATUS_VALUES)
def test_actuator_status_bytes_are_dronecans_and_round_trip(actuator_id, position, force, speed, pct) -> None:
    ours = dc.encode_broadcast(dc.actuator_status(actuator_id, position, force, speed, pct), PAN_NODE, 9,
                               dc.PRIORITY_ACTUATOR_STATUS, 3.0)
    ref = _uavcan.Status(actuator_id=actuator_id, position=position, force=force, speed=speed, power_rating_pct=pct)
    assert wire(ours) == wire(dronecan_frames(ref, PAN_NODE, 9, dc.PRIORITY_ACTUATOR_STATUS, 3.0))
    assert len(ours) == 2  # 8 bytes of payload: multi-frame, with the transfer CRC

    decoded = decode_one(ours)
    assert decoded.data_type_name == dc.ACTUATOR_STATUS_TYPE_NAME and decoded.data_type_id == ACTUATOR_STATUS_DTID
    p = decoded.payload
    assert p.actuator_id == actuator_id and p.power_rating_pct == pct
    for got, sent in ((p.position, position), (p.force, force), (p.speed, speed)):
        assert same_float(got, float16_rounded(sent))
    back = dronecan_decode(ours)
    assert all(same_float(getattr(back, n), getattr(p, n)) for n in ("position", "force", "speed"))


def test_unknown_fields_are_sent_as_libuavcans_nan() -> None:
    (first, _) = dc.encode_broadcast(dc.actuator_status(0, 0.0, math.nan, math.nan, dc.POWER_RATING_PCT_UNKNOWN),
                                     PAN_NODE, 0, dc.PRIORITY_ACTUATOR_STATUS, 0.0)
    # CRC (2), actuator_id (1), position (2), then force: NaN as 0x7FFF, low byte first.
    assert bytes(first.data[5:7]) == (T.f16_from_f32(math.nan)).to_bytes(2, "little") == b"\xff\x7f"


def test_constants_come_from_the_dsdl() -> None:
    assert dc.ACTUATOR_COMMANDS_MAX_LEN == 15 and dc.COMMAND_TYPE_POSITION == 1 and dc.POWER_RATING_PCT_UNKNOWN == 127
    assert dronecan.TYPENAMES[dc.ARRAY_COMMAND_TYPE_NAME].default_dtid == ARRAY_COMMAND_DTID
    assert dronecan.TYPENAMES[dc.ACTUATOR_STATUS_TYPE_NAME].default_dtid == ACTUATOR_STATUS_DTID
    assert dc.PRIORITY_RAW_COMMAND < dc.PRIORITY_ACTUATOR_COMMAND  # ESCs win arbitration


@pytest.mark.parametrize(
    "build",
    [
        lambda: dc.actuator_array_command([]),
        lambda: dc.actuator_array_command([(0, 1, 0.0)] * 16),
        lambda: dc.actuator_array_command([(256, 1, 0.0)]),
        lambda: dc.actuator_array_command([(0, 5, 0.0)]),
        lambda: dc.actuator_array_command([(0, True, 0.0)]),
        lambda: dc.actuator_array_command([(0, 1, math.nan)]),
        lambda: dc.actuator_array_command([(0, 1, math.inf)]),
        lambda: dc.actuator_array_command([(0, 1, 70000.0)]),
        lambda: dc.actuator_array_command([(0, 1)]),
        lambda: dc.actuator_array_command([5]),
        lambda: dc.actuator_status(-1, 0.0, 0.0, 0.0, 0),
        lambda: dc.actuator_status(0, 1e6, 0.0, 0.0, 0),
        lambda: dc.actuator_status(0, 0.0, "x", 0.0, 0),
        lambda: dc.actuator_status(0, 0.0, 0.0, 0.0, 101),
        lambda: dc.actuator_status(0, 0.0, 0.0, 0.0, 128),
    ],
)
def test_constructors_reject_bad_values(build) -> None:
    with pytest.raises(ValueError):
        build()


def _frame(dtid: int, node: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=(dc.PRIORITY_MEDIUM << 24) | (dtid << 8) | node, data=data,
                       is_extended_id=True, timestamp=1.0)


def test_malformed_actuator_transfers_are_counted_not_raised() -> None:
    decoder = dc.TransferDecoder()
    # Three bytes of ArrayCommand: not a whole 4-byte Command.
    assert decoder.feed(_frame(ARRAY_COMMAND_DTID, 10, b"\x00\x01\x00\xc0")) is None
    # Sixteen commands: one more than the type holds (valid CRC, so only the length is wrong).
    body = bytes(4 * 16)
    seed = dronecan.DATATYPES[(ARRAY_COMMAND_DTID, CompoundType.KIND_MESSAGE)].base_crc
    frames = dc.encode_broadcast(dc.actuator_array_command([(0, 1, 0.0)] * 15), 10, 2, 8, 1.0)
    for f in transport.encode_frames(body, ARRAY_COMMAND_DTID, seed, 10, 2, 8, 1.0):
        assert decoder.feed(f) is None
    # A Status with one bit flipped in its second frame.
    status = dc.encode_broadcast(dc.actuator_status(0, 0.5, 0.0, 0.0, 10), PAN_NODE, 1, 16, 1.0)
    status[1].data = bytes((status[1].data[0] ^ 1,)) + bytes(status[1].data[1:])
    assert [decoder.feed(f) for f in status] == [None, None]
    assert decoder.rejected == {"wrong_length": 2, "bad_crc": 1} and decoder.transfers == 0
    # The decoder still reads good ones afterwards.
    assert [d for d in map(decoder.feed, frames) if d is not None][0].payload.commands[14].actuator_id == 0
