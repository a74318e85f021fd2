"""Tests of autopilot.mavlink.ftp_wire: the FTP payload header and the protocol's CRC-32."""

import struct

import numpy as np
import pytest

from autopilot.mavlink.ftp_wire import (
    HEADER_BYTES,
    MAX_DATA_BYTES,
    OP_ACK,
    OP_NAK,
    OP_READ_FILE,
    PAYLOAD_BYTES,
    FtpFrame,
    file_crc32,
    frame_of,
    ftp_message,
    mavftp_crc32,
    nak_data,
    seq_after,
    seq_distance,
)
from messages.dialect import load

mav = load()
SEED = 7
#: The reflected polynomial of CRC-32 (ISO 3309 / zlib), as MAVLink FTP uses it.
POLY_REFLECTED = 0xEDB88320


def crc32_bitwise(data: bytes, crc: int = 0) -> int:
    """MAVLink's CRC-32 from its definition: reflected 0xEDB88320, initial 0, no final XOR."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ POLY_REFLECTED if crc & 1 else crc >> 1
    return crc


def test_header_layout_matches_the_spec():
    frame = FtpFrame(0x1234, 5, OP_READ_FILE, 3, OP_NAK, True, 0xA0B0C0D0, b"abc")
    raw = frame.encode()
    assert len(raw) == PAYLOAD_BYTES and HEADER_BYTES == 12 and MAX_DATA_BYTES == 239
    assert struct.unpack_from("<HBBBBBBI", raw) == (0x1234, 5, OP_READ_FILE, 3, OP_NAK, 1, 0, 0xA0B0C0D0)
    assert raw[12:15] == b"abc" and raw[15:] == bytes(PAYLOAD_BYTES - 15)
    assert FtpFrame.decode(raw) == frame


def test_decode_cuts_data_to_size_and_refuses_a_short_payload():
    raw = FtpFrame(1, 0, OP_ACK, 2, data=b"xy").encode()[:-5] + b"zzzzz"
    assert FtpFrame.decode(raw).data == b"xy"
    assert FtpFrame.decode(raw[:HEADER_BYTES - 1]) is None
    with pytest.raises(ValueError):
        FtpFrame(1, 0, OP_ACK, 0, data=bytes(MAX_DATA_BYTES + 1)).encode()


def test_message_round_trip_through_mavlink2():
    frame = FtpFrame(65535, 255, OP_ACK, 4, OP_READ_FILE, False, 9, b"\x01\x02\x03\x04")
    packer = mav.MAVLink(None, srcSystem=3, srcComponent=1)
    (parsed,) = mav.MAVLink(None, 255, 190).parse_buffer(ftp_message(frame, 255, 190).pack(packer))
    assert (parsed.target_system, parsed.target_component, parsed.target_network) == (255, 190, 0)
    assert frame_of(parsed) == frame


def test_seq_wheel():
    assert seq_after(65535) == 0 and seq_after(10, 5) == 15 and seq_after(0, -1) == 65535
    assert seq_distance(2, 65534) == 4 and seq_distance(5, 5) == 0


def test_nak_data_carries_errno_only_for_fail_errno():
    assert nak_data(mav.MAV_FTP_ERR_FAILERRNO, 39) == bytes((2, 39))
    assert nak_data(mav.MAV_FTP_ERR_EOF, 39) == bytes((6,))


def test_crc32_is_the_mavlink_definition():
    rng = np.random.default_rng(SEED)
    for n in (0, 1, 7, 239, 4096):
        data = rng.bytes(n)
        assert mavftp_crc32(data) == crc32_bitwise(data)
    assert mavftp_crc32(b"123456789") == crc32_bitwise(b"123456789")
    # it is not zlib's (initial 0xFFFFFFFF, final XOR): the two differ
    import zlib
    assert mavftp_crc32(b"123456789") != zlib.crc32(b"123456789")


def test_crc32_continues_across_blocks_and_over_a_file(tmp_path):
    rng = np.random.default_rng(SEED + 1)
    data = rng.bytes(30_011)
    split = 10_007
    assert mavftp_crc32(data[split:], mavftp_crc32(data[:split])) == crc32_bitwise(data)
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    assert file_crc32(path) == mavftp_crc32(data)
    assert file_crc32(path, limit_bytes=split) == mavftp_crc32(data[:split])
