"""MAVLink 2 signing of the acoustic coordination frames, with the fleet's shared key.

Anyone with a modem in the water can send MEDUSA_COORD_STATE in a neighbour's name; with a
fleet key every vehicle signs its coordination frames and accepts only frames signed with
that key (https://mavlink.io/en/guide/message_signing.html). Signing adds 13 bytes to the
20-byte frame: link id (1), timestamp (6), signature (6, SHA-256 of key + frame truncated
to 48 bits).

Send: the frame is signed by pymavlink's packer (``sign_packet``), on link id = the
vehicle's system id, with the timestamp of the vehicle's own clock in the signing unit
(10 us since 2015-01-01, the ground endpoint's epoch for simulated time,
autopilot/mavlink/endpoint.py), moved to at least the previous timestamp + 1 so that it
always moves forward, as the spec requires.

Receive (``check``), in this order, each failure under its own reason of
messages.coord_reject: no signature ("unsigned"); a signature that the key does not
reproduce ("bad_signature"); a valid signature whose timestamp is not newer than the last
one accepted on its stream (link id, system, component), or, on a stream not heard before,
more than a minute behind our clock, the spec's window for new streams ("replayed"). The
stream's timestamp moves only once the signature is good, so a forged frame with a
timestamp far ahead cannot lock the real sender out (pymavlink's own ``check_signature``
stores it before checking the hash).

Reads: frames and their reception time. Writes: nothing. Parameters: the 32-byte key, the
link id.
"""

from __future__ import annotations

import hashlib
import hmac
import struct

from autopilot.mavlink.endpoint import SIGNING_SIM_EPOCH_TICKS, SIGNING_TICK_US
from messages.dialect import load
from messages.signing_key import SIGNING_KEY_BYTES
from messages.units import US_PER_S

mav = load()

#: The signature block: link id (1 byte), timestamp (6 bytes, little endian), signature (6).
SIGNATURE_BLOCK_BYTES = mav.MAVLINK_SIGNATURE_BLOCK_LEN
_SIGNATURE_BYTES = 6
_TIMESTAMP_BYTES = 6
_INCOMPAT_FLAGS_OFFSET = 2
#: A stream not heard before is accepted only this far behind our clock (the spec's and
#: pymavlink's window).
NEW_STREAM_WINDOW_S = 60
NEW_STREAM_WINDOW_TICKS = NEW_STREAM_WINDOW_S * US_PER_S // SIGNING_TICK_US
LINK_ID_MODULUS = 256
_TIMESTAMP = struct.Struct("<Q")


def signing_ticks(t_us: int) -> int:
    """The signing timestamp (10 us ticks since 2015-01-01) of simulated time ``t_us``."""
    return SIGNING_SIM_EPOCH_TICKS + int(t_us) // SIGNING_TICK_US


def is_signed(frame: bytes) -> bool:
    return len(frame) > _INCOMPAT_FLAGS_OFFSET and bool(frame[_INCOMPAT_FLAGS_OFFSET] & mav.MAVLINK_IFLAG_SIGNED)


class CoordSigning:
    """One vehicle's signing state on the acoustic link: its sender side and every stream heard."""

    def __init__(self, key: bytes, link_id: int) -> None:
        if not isinstance(key, bytes) or len(key) != SIGNING_KEY_BYTES:
            raise ValueError(f"the acoustic signing key must be {SIGNING_KEY_BYTES} bytes")
        self._key = key
        self.link_id = int(link_id) % LINK_ID_MODULUS
        self._last_accepted: dict[tuple[int, int, int], int] = {}

    def prepare(self, packer, t_us: int) -> None:
        """Make ``packer`` (a pymavlink MAVLink) sign its next frame with the time ``t_us``."""
        s = packer.signing
        s.secret_key = self._key
        s.sign_outgoing = True
        s.link_id = self.link_id
        # pymavlink adds 1 after every signed frame, so max() keeps the timestamps increasing.
        s.timestamp = max(s.timestamp, signing_ticks(t_us))

    def check(self, frame: bytes, src_system: int, src_component: int, now_us: int) -> str | None:
        """None if ``frame`` (one whole parsed MAVLink 2 frame) is validly signed and new, else why not."""
        if not is_signed(frame) or len(frame) <= SIGNATURE_BLOCK_BYTES:
            return "unsigned"
        expected = hashlib.sha256(self._key + frame[:-_SIGNATURE_BYTES]).digest()[:_SIGNATURE_BYTES]
        if not hmac.compare_digest(expected, frame[-_SIGNATURE_BYTES:]):
            return "bad_signature"
        link_id = frame[-SIGNATURE_BLOCK_BYTES]
        stamp_start = len(frame) - SIGNATURE_BLOCK_BYTES + 1
        (timestamp,) = _TIMESTAMP.unpack(frame[stamp_start:stamp_start + _TIMESTAMP_BYTES] + b"\x00\x00")
        stream = (link_id, src_system, src_component)
        last = self._last_accepted.get(stream)
        if last is not None and timestamp <= last:
            return "replayed"
        if last is None and timestamp + NEW_STREAM_WINDOW_TICKS < signing_ticks(now_us):
            return "replayed"
        self._last_accepted[stream] = timestamp
        return None
