"""The vehicle's acoustic modem driver: coordination state out and in as MAVLink 2 frames.

The modem is a byte pipe with a small frame limit: the vehicle hands it whole MAVLink 2
frames and gets whole frames back, each stamped with its reception time, as a real modem
(EvoLogics S2C "instant messages", the WHOI Micro-Modem) delivers them. Each modem frame is
parsed on its own with the project's dialect; anything that is not exactly one valid
MEDUSA_COORD_STATE frame from another vehicle (bad CRC, an id from a foreign dialect, a
length that does not match, trailing bytes, a non-finite gamma, our own echo) is dropped and
counted by reason, never acted on.

With the fleet's acoustic signing key (``signing``, autopilot/links/acoustic_signing.py) every
frame sent is MAVLink 2 signed (33 bytes instead of 20), and a reception is accepted only if
it is validly signed with that key and newer than the last one from its sender: unsigned,
wrongly signed and replayed frames are counted under their own reasons. The reasons are
declared once in messages/coord_reject.py; the lockstep belief carries their counts to the
run's report.json.

Reads: modem receptions (messages.lockstep.ModemRx). Writes: frames for the modem (`take_outbox`).
Parameters: the system id (the MAVLink header carries the sender, so the message does not),
the acoustic signing key (None: unsigned, as before).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from autopilot.links.acoustic_signing import SIGNATURE_BLOCK_BYTES, CoordSigning
from messages import lockstep as ls
from messages.coord_reject import COORD_REJECT_REASONS
from messages.dialect import load

mav = load()

US_PER_S = 1_000_000
US_PER_MS = 1000
#: Largest coordination frame the acoustic link allows, in bytes. One unsigned MEDUSA_COORD_STATE
#: MAVLink 2 frame is 20 bytes; the cap sits well under the modem's 64-byte frame so that each
#: coordination broadcast keeps its airtime short. A signed frame adds the signature block.
COORD_FRAME_MAX_BYTES = 21
SIGNED_COORD_FRAME_MAX_BYTES = COORD_FRAME_MAX_BYTES + SIGNATURE_BLOCK_BYTES
UINT32_MODULUS = 1 << 32


@dataclass(frozen=True)
class CoordSample:
    sender_id: int
    gamma: float
    sampled_s: float   # when the sender sampled gamma (its clock; in SITL the shared clock)
    received_s: float  # when our modem finished receiving the frame


class AcousticLink:
    def __init__(self, system_id: int, signing_key: bytes | None = None) -> None:
        self.system_id = system_id
        self._packer = mav.MAVLink(None, srcSystem=system_id, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        # Link id per vehicle: its system id, so every sender's stream is its own.
        self._signing = CoordSigning(signing_key, system_id) if signing_key is not None else None
        self._frame_max_bytes = SIGNED_COORD_FRAME_MAX_BYTES if self._signing else COORD_FRAME_MAX_BYTES
        self._outbox: list[bytes] = []
        self.tx_frames = 0
        self.rx_frames = 0
        self.rx_rejected: Counter[str] = Counter()
        # rejected_counts() by reason, kept until the next refusal (the status of every tick
        # reads it, and refusals are rare)
        self._rejected_by_reason: tuple[int, ...] | None = None
        self.modem_status = ls.ModemStatus()

    # ------------------------------------------------------------------ send
    def send_coord_state(self, gamma: float, t_us: int) -> bytes:
        """Queue one MEDUSA_COORD_STATE for the modem; returns the frame."""
        time_boot_ms = (t_us // US_PER_MS) % UINT32_MODULUS
        if self._signing is not None:
            self._signing.prepare(self._packer, t_us)
        frame = bytes(mav.MAVLink_medusa_coord_state_message(time_boot_ms, gamma).pack(self._packer))
        if len(frame) > self._frame_max_bytes:  # the dialect fixes the size; this guards the cap
            raise AssertionError(f"MEDUSA_COORD_STATE frame is {len(frame)} bytes")
        self._outbox.append(frame)
        self.tx_frames += 1
        return frame

    def rejected_counts(self) -> tuple[int, ...]:
        """The refusals by reason, in the order of messages.coord_reject (for the lockstep belief)."""
        if self._rejected_by_reason is None:
            self._rejected_by_reason = tuple(self.rx_rejected[r] for r in COORD_REJECT_REASONS)
        return self._rejected_by_reason

    def rejected_total(self) -> int:
        """Every refusal since boot, whatever its reason."""
        return sum(self.rejected_counts())

    def take_outbox(self) -> tuple[bytes, ...]:
        out, self._outbox = tuple(self._outbox), []
        return out

    # --------------------------------------------------------------- receive
    def receive(self, rx: ls.ModemRx) -> CoordSample | None:
        """The coordination sample in one modem reception, or None (rejected and counted)."""
        reason, msg = self._parse(rx.data)
        if reason is None and self._signing is not None:
            reason = self._signing.check(rx.data, msg.get_srcSystem(), msg.get_srcComponent(), rx.rx_t_us)
        if reason is not None:
            self.rx_rejected[reason] += 1
            self._rejected_by_reason = None
            return None
        self.rx_frames += 1
        return CoordSample(msg.get_srcSystem(), float(msg.gamma), msg.time_boot_ms / 1000.0, rx.rx_t_us / US_PER_S)

    def _parse(self, data: bytes) -> tuple[str | None, object]:
        if not data or data[0] != mav.PROTOCOL_MARKER_V2:
            return "not_mavlink2", None
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(data) or []
        except mav.MAVError:
            return "malformed", None
        if parser.buf_len() != 0:
            return "wrong_length", None  # the length field promises more bytes than arrived
        if len(msgs) != 1:
            return ("wrong_length" if msgs else "malformed"), None
        msg = msgs[0]
        if isinstance(msg, mav.MAVLink_unknown):
            return "foreign_dialect", None  # an id this dialect does not define (CRC unverifiable)
        if isinstance(msg, mav.MAVLink_bad_data):
            return "bad_crc", None
        if msg.get_msgId() != mav.MAVLINK_MSG_ID_MEDUSA_COORD_STATE:
            return "other_message", None
        if msg.get_srcSystem() == self.system_id:
            return "own_frame", None
        if not math.isfinite(msg.gamma):
            return "bad_value", None
        return None, msg
