"""The survey record stream: a simulated side-scan sonar's pings, as the vehicle writes them
into its survey files and as anyone who fetched a file reads them back.

Reads:  survey file bytes (``iter_records``).
Writes: nothing; ``pack_record`` returns the bytes of one record and ``ping_payload`` the
        simulated sonar samples of one ping.
Parameters: none besides the function arguments; the layout constants below.

One record per ping, little-endian, ``RECORD_HEADER`` then the payload then a CRC-32:

    magic       4 s    b"SSS1"
    vehicle_id  u16    MAVLink system id of the vehicle that recorded it
    ping        u32    ping counter since the autopilot booted
    t_us        u64    simulated time of the ping, us
    north_m     f64    believed position (the navigation estimate), m, local frame
    east_m      f64
    heading_rad f32    believed heading, rad
    payload_len u16    bytes of payload that follow
    payload            port channel then starboard channel, uint8 intensity samples
    crc32       u32    zlib CRC-32 of everything above, so a reader can resynchronise

The payload is pseudo-random but deterministic: SHAKE-256 of (vehicle id, t_us), so the same
run writes the same bytes and no two pings (or vehicles) share a payload.  It stands in for
sonar data only in its volume: a few kB/s, which the 500 bit/s acoustic link could never carry.
"""

from __future__ import annotations

import hashlib
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

RECORD_MAGIC = b"SSS1"
RECORD_HEADER = struct.Struct("<4sHIQddfH")
RECORD_CRC = struct.Struct("<I")
#: Bytes a record takes besides its payload.
RECORD_OVERHEAD_BYTES = RECORD_HEADER.size + RECORD_CRC.size
_SEED = struct.Struct("<HQ")


@dataclass(frozen=True)
class SurveyRecord:
    vehicle_id: int
    ping: int
    t_us: int
    north_m: float
    east_m: float
    heading_rad: float
    payload: bytes


def ping_payload(vehicle_id: int, t_us: int, n_bytes: int) -> bytes:
    """The simulated sonar samples of one ping: deterministic in (vehicle_id, t_us)."""
    return hashlib.shake_256(_SEED.pack(vehicle_id, t_us)).digest(n_bytes)


def pack_record(record: SurveyRecord) -> bytes:
    head = RECORD_HEADER.pack(RECORD_MAGIC, record.vehicle_id, record.ping, record.t_us, record.north_m,
                              record.east_m, record.heading_rad, len(record.payload)) + record.payload
    return head + RECORD_CRC.pack(zlib.crc32(head))


def iter_records(data: bytes) -> Iterator[SurveyRecord]:
    """The records of a survey file, in order; ValueError at the first damaged one."""
    pos = 0
    while pos < len(data):
        if len(data) - pos < RECORD_OVERHEAD_BYTES:
            raise ValueError(f"record at byte {pos}: truncated header")
        magic, vid, ping, t_us, north_m, east_m, heading_rad, n = RECORD_HEADER.unpack_from(data, pos)
        if magic != RECORD_MAGIC:
            raise ValueError(f"record at byte {pos}: bad magic {magic!r}")
        end = pos + RECORD_HEADER.size + n
        if end + RECORD_CRC.size > len(data):
            raise ValueError(f"record at byte {pos}: truncated payload")
        (crc,) = RECORD_CRC.unpack_from(data, end)
        if crc != zlib.crc32(data[pos:end]):
            raise ValueError(f"record at byte {pos}: CRC mismatch")
        yield SurveyRecord(vid, ping, t_us, north_m, east_m, heading_rad, data[pos + RECORD_HEADER.size:end])
        pos = end + RECORD_CRC.size
