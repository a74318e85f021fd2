"""The lean MAVLink 2 encoder gives exactly pymavlink's bytes (autopilot.mavlink.frame_encoder).

Every message type of the dialect it supports, over many random field values (zeros included,
so that the trailing-zero truncation is exercised), with pymavlink's CRC and the table CRC; and
the endpoint's send_fields puts the same bytes on the wire and in the tlog as send, signed or not.
"""

from __future__ import annotations

import random
import re
import socket
import struct

import pytest

from autopilot.mavlink.endpoint import MavlinkEndpoint
from autopilot.mavlink.frame_encoder import (
    CRC_INITIAL,
    FrameEncoder,
    crc_mcrf4xx_table,
)
from messages.dialect import load

mav = load()

SAMPLES_PER_TYPE = 40
SYSTEM_ID = 7
COMPONENT_ID = mav.MAV_COMP_ID_AUTOPILOT1
#: (low, high) of each integer Struct code
_INT_RANGES = {"b": (-(1 << 7), (1 << 7) - 1), "B": (0, (1 << 8) - 1), "h": (-(1 << 15), (1 << 15) - 1),
               "H": (0, (1 << 16) - 1), "i": (-(1 << 31), (1 << 31) - 1), "I": (0, (1 << 32) - 1),
               "q": (-(1 << 63), (1 << 63) - 1), "Q": (0, (1 << 64) - 1)}
_CODE = re.compile(r"(\d*)([a-zA-Z?])")
_ZERO_CHANCE = 0.4


def supported_classes() -> list[type]:
    out = []
    for cls in mav.mavlink_map.values():
        try:
            FrameEncoder(cls)
        except ValueError:
            continue
        out.append(cls)
    return out


def random_value(count: str, code: str, rng: random.Random):
    if rng.random() < _ZERO_CHANCE:
        return b"" if code == "s" else 0
    if code == "s":
        return bytes(rng.randrange(1, 256) for _ in range(rng.randrange(0, int(count) + 1)))
    if code in "fd":
        return rng.choice([rng.uniform(-1e6, 1e6), rng.gauss(0.0, 1.0), float("nan"), float("inf"), 1e-40])
    low, high = _INT_RANGES[code]
    return rng.choice([rng.randint(low, high), low, high])


def random_values(cls: type, rng: random.Random) -> tuple:
    codes = _CODE.findall(cls.unpacker.format.lstrip("<"))
    by_name = {name: random_value(count, code, rng)
               for name, (count, code) in zip(cls.ordered_fieldnames, codes, strict=True)}
    return tuple(by_name[name] for name in cls.fieldnames)


def pymavlink_frame(msg, seq: int) -> bytes:
    link = mav.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
    link.seq = seq
    return bytes(msg.pack(link))


def test_every_stream_message_is_supported():
    from autopilot.mavlink.telemetry import DEFAULT_STREAM_RATES_HZ

    names = {cls.msgname for cls in supported_classes()}
    assert set(DEFAULT_STREAM_RATES_HZ) <= names
    assert "STATUSTEXT" in names and "AUTOPILOT_VERSION" not in names  # uint8_t[8] arrays


@pytest.mark.parametrize("crc", [None, crc_mcrf4xx_table], ids=["default_crc", "table_crc"])
def test_frames_equal_pymavlink_for_random_values(crc):
    rng = random.Random(20261220)
    checked = 0
    for cls in supported_classes():
        encoder = FrameEncoder(cls, crc)
        for _ in range(SAMPLES_PER_TYPE):
            values = random_values(cls, rng)
            seq = rng.randrange(256)
            assert encoder.frame(values, seq, SYSTEM_ID, COMPONENT_ID) == pymavlink_frame(cls(*values), seq), \
                (cls.msgname, values)
            checked += 1
    assert checked > 100 * SAMPLES_PER_TYPE


def test_defaults_fill_left_out_trailing_arguments():
    encoder = FrameEncoder(mav.MAVLink_heartbeat_message)
    values = (mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, 1, 2, mav.MAV_STATE_ACTIVE)
    expected = pymavlink_frame(mav.MAVLink(None).heartbeat_encode(*values), 5)
    assert encoder.frame(values, 5, SYSTEM_ID, COMPONENT_ID) == expected
    assert encoder.message(values).mavlink_version == expected[-3]  # the payload's last byte
    current = FrameEncoder(mav.MAVLink_mission_current_message)  # the class's own defaults
    assert current.frame((3,), 1, SYSTEM_ID, COMPONENT_ID) == pymavlink_frame(
        mav.MAVLink_mission_current_message(3), 1)


def test_an_all_zero_payload_keeps_one_byte():
    encoder = FrameEncoder(mav.MAVLink_mission_current_message)
    frame = encoder.frame((0, 0, 0, 0), 0, SYSTEM_ID, COMPONENT_ID)
    assert frame[1] == 1
    assert frame == pymavlink_frame(mav.MAVLink_mission_current_message(0, 0, 0, 0), 0)


def test_out_of_range_values_raise_as_pymavlink_does():
    encoder = FrameEncoder(mav.MAVLink_mission_current_message)
    with pytest.raises(struct.error):
        encoder.frame((1 << 16, 0, 0, 0), 0, SYSTEM_ID, COMPONENT_ID)
    with pytest.raises(struct.error):
        pymavlink_frame(mav.MAVLink_mission_current_message(1 << 16, 0, 0, 0), 0)


def test_numeric_arrays_are_refused():
    with pytest.raises(ValueError, match="array"):
        FrameEncoder(mav.MAVLink_autopilot_version_message)


def test_table_crc_is_mcrf4xx():
    # The standard check value of CRC-16/MCRF4XX.
    assert crc_mcrf4xx_table(b"123456789", CRC_INITIAL) == 0x6F91


# ------------------------------------------------------------ MavlinkEndpoint.send_fields
SIGNING_KEY = bytes(range(32))
LINK_ID = 3
RECV_TIMEOUT_S = 2.0
MAX_DATAGRAM_BYTES = 65_535


@pytest.fixture
def listener():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(RECV_TIMEOUT_S)
    yield sock
    sock.close()


@pytest.mark.parametrize("key", [None, SIGNING_KEY], ids=["unsigned", "signed"])
def test_send_fields_puts_the_same_bytes_on_the_wire_and_in_the_tlog_as_send(listener, tmp_path, key):
    def endpoint(name: str) -> MavlinkEndpoint:
        return MavlinkEndpoint(SYSTEM_ID, bind_address=("127.0.0.1", 0), gcs_address=listener.getsockname(),
                               signing_key=key, link_id=LINK_ID, tlog_path=tmp_path / f"{name}.tlog")

    by_message, by_fields = endpoint("message"), endpoint("fields")
    sent = [(mav.MAVLink_heartbeat_message, (mav.MAV_TYPE_SUBMARINE, 0, 1, 2, 3)),  # mavlink_version defaulted
            (mav.MAVLink_attitude_message, (1234, 0.0, 0.0, 1.5, 0.0, 0.0, -0.25)),
            (mav.MAVLink_mission_current_message, (0, 0, 0, 0)),
            (mav.MAVLink_statustext_message, (mav.MAV_SEVERITY_INFO, b"hello", 0, 0))]
    try:
        for i, (cls, values) in enumerate(sent * 3):
            encoder = FrameEncoder(cls)
            by_message.send(encoder.message(values), i * 1000)
            expected = listener.recv(MAX_DATAGRAM_BYTES)
            by_fields.send_fields(encoder, values, i * 1000)
            assert listener.recv(MAX_DATAGRAM_BYTES) == expected
        bad = FrameEncoder(mav.MAVLink_heartbeat_message)
        by_fields.send_fields(bad, (mav.MAV_TYPE_SUBMARINE, 0, 0, -1, 0), 0)  # custom_mode is uint32
        assert by_fields.counters.tx_encode_errors == 1
        assert by_fields.counters.tx_frames == by_message.counters.tx_frames == len(sent) * 3
    finally:
        by_message.close()
        by_fields.close()
    assert (tmp_path / "fields.tlog").read_bytes() == (tmp_path / "message.tlog").read_bytes()
