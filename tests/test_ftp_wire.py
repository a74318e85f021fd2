"""Tests of autopilot.mavlink.ftp_wire: the FTP payload header, the protocol's CRC-32, and the
direct MAVLink 2 framing of message 110 against pymavlink's."""

import struct

import numpy as np
import pytest

from autopilot.mavlink.ftp_wire import (
    BAD_CRC,
    HEADER_BYTES,
    MAX_DATA_BYTES,
    OP_ACK,
    OP_NAK,
    OP_READ_FILE,
    PAYLOAD_BYTES,
    FtpFrame,
    decode_ftp_wire,
    file_crc32,
    frame_of,
    ftp_message,
    mavftp_crc32,
    nak_data,
    pack_ftp_wire,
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


#: Random FTP messages compared with pymavlink's framing.
WIRE_CASES = 3000


def _random_ftp_message(rng: np.random.Generator):
    """An FTP message of ftp_message's kind, with data of any length (trailing zeros too)."""
    n = int(rng.integers(0, MAX_DATA_BYTES + 1))
    data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    if rng.random() < 0.2:
        data = data[: n // 2] + bytes(n - n // 2)  # zeros at the end, trimmed on the wire
    frame = FtpFrame(int(rng.integers(0, 1 << 16)), int(rng.integers(0, 256)), int(rng.integers(0, 256)),
                     int(rng.integers(0, 256)), int(rng.integers(0, 256)), bool(rng.integers(0, 2)),
                     int(rng.integers(0, 1 << 32)), data)
    msg = ftp_message(frame, int(rng.integers(0, 256)), int(rng.integers(0, 256)))
    if rng.random() < 0.05:
        msg = ftp_message(FtpFrame(0, 0, 0), 0, 0)  # all zeros: one byte of payload is kept
    return msg


def _packer(rng: np.random.Generator):
    packer = mav.MAVLink(None, srcSystem=int(rng.integers(1, 256)), srcComponent=int(rng.integers(0, 256)))
    packer.seq = int(rng.integers(0, 256))
    return packer


def _attributes(msg) -> dict:
    return {k: (bytes(v) if isinstance(v, bytearray) else v) for k, v in vars(msg).items() if k != "_header"} \
        | {"header": vars(msg.get_header())}


def test_pack_ftp_wire_gives_pymavlinks_bytes():
    rng = np.random.default_rng(SEED)
    for _ in range(WIRE_CASES):
        msg, packer = _random_ftp_message(rng), _packer(rng)
        assert pack_ftp_wire(msg, packer) == bytes(msg.pack(packer))


def test_pack_ftp_wire_leaves_other_messages_and_signing_to_pymavlink():
    packer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    assert pack_ftp_wire(mav.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3), packer) is None
    listed = mav.MAVLink_file_transfer_protocol_message(0, 1, 1, list(FtpFrame(0, 0, 0).encode()))
    assert pack_ftp_wire(listed, packer) is None  # a decoded message's payload is a list
    packer.signing.sign_outgoing = True
    assert pack_ftp_wire(ftp_message(FtpFrame(0, 0, 0), 1, 1), packer) is None


def test_decode_ftp_wire_builds_the_message_pymavlink_decodes():
    rng = np.random.default_rng(SEED + 1)
    for _ in range(WIRE_CASES):
        wire = bytes(_random_ftp_message(rng).pack(_packer(rng)))
        ours = decode_ftp_wire(wire)
        theirs = mav.MAVLink(None).parse_buffer(wire)[0]
        assert type(ours) is type(theirs) and _attributes(ours) == _attributes(theirs)


def test_decode_ftp_wire_leaves_what_it_does_not_cover_to_pymavlink():
    packer = mav.MAVLink(None, srcSystem=3, srcComponent=1)
    wire = bytes(ftp_message(FtpFrame(1, 2, OP_READ_FILE, 4, data=b"abcd"), 2, 1).pack(packer))
    assert decode_ftp_wire(wire[:-1]) is None and decode_ftp_wire(wire + b"\0") is None
    assert decode_ftp_wire(wire[:-1] + bytes([wire[-1] ^ 1])) is BAD_CRC
    assert decode_ftp_wire(bytes(mav.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3).pack(packer))) is None
    signed = bytearray(wire)
    signed[2] = mav.MAVLINK_IFLAG_SIGNED
    assert decode_ftp_wire(bytes(signed)) is None
    assert decode_ftp_wire(b"") is None and decode_ftp_wire(b"\xfe" + wire[1:]) is None


def test_decode_ftp_wire_cuts_an_overlong_payload_as_pymavlink_does():
    """A length byte of 255 (one byte beyond the message): pymavlink drops the extra byte."""
    wire = bytes(ftp_message(FtpFrame(1, 2, OP_ACK, MAX_DATA_BYTES, data=b"\x07" * MAX_DATA_BYTES), 2, 1)
                 .pack(mav.MAVLink(None, srcSystem=3, srcComponent=1)))
    body = wire[mav.HEADER_LEN_V2:-2] + b"\x09"
    head = bytes([wire[0], len(body)]) + wire[2:mav.HEADER_LEN_V2]
    crc = mav.x25crc(head[1:] + body + bytes((mav.MAVLink_file_transfer_protocol_message.crc_extra,))).crc
    longer = head + body + struct.pack("<H", crc)
    theirs = mav.MAVLink(None).parse_buffer(longer)[0]
    assert _attributes(decode_ftp_wire(longer)) == _attributes(theirs)
