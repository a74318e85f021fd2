"""MAVLink FTP wire format (https://mavlink.io/en/services/ftp.html): the payload of
FILE_TRANSFER_PROTOCOL (message 110), its opcodes and NAK codes, and the protocol's CRC-32.

Reads:  FILE_TRANSFER_PROTOCOL messages (``frame_of``), and their MAVLink 2 frames
        (``decode_ftp_wire``); files on disk (``file_crc32``).
Writes: FILE_TRANSFER_PROTOCOL messages (``ftp_message``) and their MAVLink 2 frames
        (``pack_ftp_wire``); nothing is sent from here.
Parameters: none; the wire sizes are the constants below, the opcode and error numbers come
        from the generated dialect (MAV_FTP_OPCODE, MAV_FTP_ERR) and are not re-declared.

The 251-byte payload is a 12-byte little-endian header (seq u16, session u8, opcode u8,
size u8, req_opcode u8, burst_complete u8, padding u8, offset u32) and up to 239 data bytes.
The server (ftp_server.py) and the vehicle-to-vehicle client (ftp_client.py) share this
module, so both ends encode the header the same way.

CRC-32 as CalcFileCRC32 reports it (ArduPilot's ``crc_crc32``, PX4, MAVSDK): the reflected
polynomial 0xEDB88320 with initial value 0 and no final XOR.  zlib's crc32 is the same
register arithmetic with the initial value and the result both inverted, so
``mavftp_crc32(data, crc) == ~zlib.crc32(data, ~crc)``; that identity gives the C speed of
zlib, and tests/test_ftp_wire.py checks it against a bit-by-bit implementation.

The MAVLink 2 framing of message 110 (``pack_ftp_wire``, ``decode_ftp_wire``) is pymavlink's
own, written out for this one message: its generated ``pack`` indexes the 251-byte payload
one element at a time and its parser runs a byte-stream state machine, together most of the
optical link's cost per frame. Both give exactly what pymavlink gives (the same bytes, a
message equal in every attribute; tests/test_ftp_wire.py compares them over many frames)
and hand anything they do not cover (signing, a frame that is not one whole unsigned FTP
frame) back to pymavlink.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from messages.dialect import load

mav = load()

#: Bytes of the FILE_TRANSFER_PROTOCOL payload field.
PAYLOAD_BYTES = 251
#: seq, session, opcode, size, req_opcode, burst_complete, padding, offset.
HEADER = struct.Struct("<HBBBBBxI")
HEADER_BYTES = HEADER.size
#: Data bytes after the header (251 - 12).
MAX_DATA_BYTES = PAYLOAD_BYTES - HEADER_BYTES
#: seq is a u16 and wraps.
SEQ_MODULO = 1 << 16
#: session is a u8.
SESSION_MODULO = 1 << 8
#: offset and the file sizes the protocol carries are u32.
MAX_OFFSET = (1 << 32) - 1
#: MAVLink target_network: 0 is the local network, the only one this stack has.
TARGET_NETWORK_LOCAL = 0

_CRC_MASK = 0xFFFFFFFF
_CRC_BLOCK_BYTES = 1 << 16

# Opcodes (requests, then the two replies).
OP_NONE = mav.MAV_FTP_OPCODE_NONE
OP_TERMINATE_SESSION = mav.MAV_FTP_OPCODE_TERMINATESESSION
OP_RESET_SESSIONS = mav.MAV_FTP_OPCODE_RESETSESSION
OP_LIST_DIRECTORY = mav.MAV_FTP_OPCODE_LISTDIRECTORY
OP_OPEN_FILE_RO = mav.MAV_FTP_OPCODE_OPENFILERO
OP_READ_FILE = mav.MAV_FTP_OPCODE_READFILE
OP_CREATE_FILE = mav.MAV_FTP_OPCODE_CREATEFILE
OP_WRITE_FILE = mav.MAV_FTP_OPCODE_WRITEFILE
OP_REMOVE_FILE = mav.MAV_FTP_OPCODE_REMOVEFILE
OP_CREATE_DIRECTORY = mav.MAV_FTP_OPCODE_CREATEDIRECTORY
OP_REMOVE_DIRECTORY = mav.MAV_FTP_OPCODE_REMOVEDIRECTORY
OP_OPEN_FILE_WO = mav.MAV_FTP_OPCODE_OPENFILEWO
OP_TRUNCATE_FILE = mav.MAV_FTP_OPCODE_TRUNCATEFILE
OP_RENAME = mav.MAV_FTP_OPCODE_RENAME
OP_CALC_FILE_CRC32 = mav.MAV_FTP_OPCODE_CALCFILECRC
OP_BURST_READ_FILE = mav.MAV_FTP_OPCODE_BURSTREADFILE
OP_ACK = mav.MAV_FTP_OPCODE_ACK
OP_NAK = mav.MAV_FTP_OPCODE_NAK

# NAK codes (data[0] of a NAK; FailErrno carries the errno in data[1]).
ERR_FAIL = mav.MAV_FTP_ERR_FAIL
ERR_FAIL_ERRNO = mav.MAV_FTP_ERR_FAILERRNO
ERR_INVALID_DATA_SIZE = mav.MAV_FTP_ERR_INVALIDDATASIZE
ERR_INVALID_SESSION = mav.MAV_FTP_ERR_INVALIDSESSION
ERR_NO_SESSIONS_AVAILABLE = mav.MAV_FTP_ERR_NOSESSIONSAVAILABLE
ERR_EOF = mav.MAV_FTP_ERR_EOF
ERR_UNKNOWN_COMMAND = mav.MAV_FTP_ERR_UNKNOWNCOMMAND
ERR_FILE_EXISTS = mav.MAV_FTP_ERR_FILEEXISTS
ERR_FILE_PROTECTED = mav.MAV_FTP_ERR_FILEPROTECTED
ERR_FILE_NOT_FOUND = mav.MAV_FTP_ERR_FILENOTFOUND

#: errno values travel in one byte.
_ERRNO_MAX = 255


@dataclass(frozen=True)
class FtpFrame:
    """One FILE_TRANSFER_PROTOCOL payload, decoded.  ``data`` holds the bytes after the
    header up to ``size`` (fewer if ``size`` claims more than the payload has);
    ``next_byte`` is the payload byte right after them (0 if none), which tells whether a
    name ends where ``size`` says (it is not encoded: ``encode`` zero-fills)."""

    seq: int
    session: int
    opcode: int
    size: int = 0
    req_opcode: int = OP_NONE
    burst_complete: bool = False
    offset: int = 0
    data: bytes = b""
    next_byte: int = field(default=0, compare=False)

    def encode(self) -> bytes:
        """The 251-byte payload; the data beyond ``data`` is zero (so MAVLink 2 trims it)."""
        if len(self.data) > MAX_DATA_BYTES:
            raise ValueError(f"FTP data is at most {MAX_DATA_BYTES} bytes, got {len(self.data)}")
        header = HEADER.pack(self.seq % SEQ_MODULO, self.session % SESSION_MODULO, self.opcode,
                             self.size, self.req_opcode, 1 if self.burst_complete else 0,
                             self.offset)
        return (header + self.data).ljust(PAYLOAD_BYTES, b"\0")

    @classmethod
    def decode(cls, payload: bytes) -> FtpFrame | None:
        """The frame in ``payload``, or None if it is shorter than the header."""
        raw = bytes(payload)
        if len(raw) < HEADER_BYTES:
            return None
        seq, session, opcode, size, req_opcode, burst, offset = HEADER.unpack_from(raw)
        end = HEADER_BYTES + size
        return cls(seq, session, opcode, size, req_opcode, bool(burst), offset,
                   raw[HEADER_BYTES:end], raw[end] if end < len(raw) else 0)

    @property
    def nak_code(self) -> int | None:
        """data[0] of a NAK, None for anything else or a NAK without a code."""
        if self.opcode != OP_NAK or not self.data:
            return None
        return self.data[0]


def frame_of(msg: Any) -> FtpFrame | None:
    """The FTP frame of a FILE_TRANSFER_PROTOCOL message; None for other messages or a
    payload that is not a byte sequence of at least the header's length."""
    if msg.get_type() != "FILE_TRANSFER_PROTOCOL":
        return None
    payload = getattr(msg, "payload", None)
    try:
        raw = bytes(payload)
    except (TypeError, ValueError):
        return None
    return FtpFrame.decode(raw)


def ftp_message(frame: FtpFrame, target_system: int, target_component: int) -> Any:
    """FILE_TRANSFER_PROTOCOL carrying ``frame`` to (target_system, target_component)."""
    return mav.MAVLink_file_transfer_protocol_message(
        TARGET_NETWORK_LOCAL, target_system, target_component, frame.encode())


#: MAVLink 2 framing (the dialect's constants; the header layout is pymavlink's).
_FTP_MSG = mav.MAVLink_file_transfer_protocol_message
_FTP_MSG_ID = mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL
_FTP_CRC_EXTRA = bytes((_FTP_MSG.crc_extra,))
#: target_network, target_system, target_component, then the payload.
_FTP_MSG_BYTES = _FTP_MSG.unpacker.size
_MAV2_HEADER = struct.Struct("<BBBBBBBHB")
_MAV2_HEADER_BYTES = mav.HEADER_LEN_V2
_MAV2_CRC = struct.Struct("<H")
_MAV2_CRC_BYTES = _MAV2_CRC.size
_MAV2_FIXED_BYTES = _MAV2_HEADER_BYTES + _MAV2_CRC_BYTES
_MSG_ID_LOW_MASK = 0xFFFF
_MSG_ID_HIGH_SHIFT = 16
#: Bytes from the start of a frame that pymavlink's decode keeps as the message's _payload.
_PYMAVLINK_PAYLOAD_FROM = 6
_NUL_BYTE = b"\0"
#: What ``decode_ftp_wire`` answers for an FTP frame whose checksum is wrong.
BAD_CRC = "bad_crc"


def pack_ftp_wire(msg: Any, packer: Any) -> bytes | None:
    """The MAVLink 2 frame ``msg.pack(packer)`` gives for a FILE_TRANSFER_PROTOCOL message
    whose payload is 251 bytes (as ``ftp_message`` makes it), or None for anything else
    (another message, a payload of another type, signing on): pack that with pymavlink.
    Unlike pymavlink's pack it leaves the message as it was (nothing reads a sent
    message's buffers here)."""
    payload = getattr(msg, "payload", None)
    if type(msg) is not _FTP_MSG or type(payload) is not bytes or len(payload) != PAYLOAD_BYTES \
            or packer.signing.sign_outgoing:
        return None
    try:
        targets = bytes((msg.target_network, msg.target_system, msg.target_component))
    except (TypeError, ValueError):
        return None  # pymavlink raises its own error for these
    # MAVLink 2 drops the payload's trailing zeros but keeps at least one byte.
    body = (targets + payload).rstrip(_NUL_BYTE) or targets[:1]
    head = _MAV2_HEADER.pack(mav.PROTOCOL_MARKER_V2, len(body), 0, 0, packer.seq, packer.srcSystem,
                             packer.srcComponent, _FTP_MSG_ID & _MSG_ID_LOW_MASK, _FTP_MSG_ID >> _MSG_ID_HIGH_SHIFT)
    crc = mav.x25crc(head[1:] + body + _FTP_CRC_EXTRA).crc
    return head + body + _MAV2_CRC.pack(crc)


def decode_ftp_wire(data: bytes) -> Any:
    """What pymavlink's parser makes of ``data`` if it is exactly one unsigned MAVLink 2
    FILE_TRANSFER_PROTOCOL frame: the message (as ``MAVLink.decode`` builds it), or BAD_CRC
    if its checksum is wrong. None if ``data`` is not such a frame (or the dialect was told to
    ignore checksums): parse it with pymavlink."""
    n = len(data)
    if n < _MAV2_FIXED_BYTES or data[0] != mav.PROTOCOL_MARKER_V2 or n != data[1] + _MAV2_FIXED_BYTES \
            or mav.MAVLINK_IGNORE_CRC:
        return None
    _, mlen, incompat, compat, seq, src_system, src_component, id_low, id_high = _MAV2_HEADER.unpack_from(data)
    msg_id = id_low | id_high << _MSG_ID_HIGH_SHIFT
    if incompat != 0 or msg_id != _FTP_MSG_ID:
        return None
    (crc,) = _MAV2_CRC.unpack_from(data, n - _MAV2_CRC_BYTES)
    if crc != mav.x25crc(data[1:n - _MAV2_CRC_BYTES] + _FTP_CRC_EXTRA).crc:
        return BAD_CRC
    body = data[_MAV2_HEADER_BYTES:n - _MAV2_CRC_BYTES].ljust(_FTP_MSG_BYTES, _NUL_BYTE)
    msg = _FTP_MSG(body[0], body[1], body[2], list(body[3:_FTP_MSG_BYTES]))
    # The attributes pymavlink's decode sets besides the fields.
    msgbuf = bytearray(data)
    msg._signed = False
    msg._msgbuf = msgbuf
    msg._payload = msgbuf[_PYMAVLINK_PAYLOAD_FROM:n - _MAV2_CRC_BYTES]
    msg._crc = crc
    msg._header = mav.MAVLink_header(msg_id, incompat, compat, mlen, seq, src_system, src_component)
    return msg


def nak_data(code: int, errno: int | None = None) -> bytes:
    """NAK data: the error code, and for FailErrno the errno byte."""
    if code == ERR_FAIL_ERRNO and errno is not None:
        return bytes((code, min(max(errno, 0), _ERRNO_MAX)))
    return bytes((code,))


def seq_after(seq: int, steps: int = 1) -> int:
    """``seq`` advanced by ``steps`` on the u16 wheel."""
    return (seq + steps) % SEQ_MODULO


def seq_distance(later: int, earlier: int) -> int:
    """How many steps ``later`` is after ``earlier`` on the u16 wheel (0..65535)."""
    return (later - earlier) % SEQ_MODULO


def mavftp_crc32(data: bytes, crc: int = 0) -> int:
    """CRC-32 of ``data`` as MAVLink FTP computes it, continuing from ``crc`` (0 to start)."""
    return ~zlib.crc32(data, ~crc & _CRC_MASK) & _CRC_MASK


def file_crc32(path: Path, limit_bytes: int | None = None) -> int:
    """MAVLink FTP CRC-32 of a file (of its first ``limit_bytes`` if given), read in blocks."""
    crc = 0
    left = limit_bytes
    with open(path, "rb") as fh:
        while left is None or left > 0:
            want = _CRC_BLOCK_BYTES if left is None else min(_CRC_BLOCK_BYTES, left)
            block = fh.read(want)
            if not block:
                break
            crc = mavftp_crc32(block, crc)
            if left is not None:
                left -= len(block)
    return crc
