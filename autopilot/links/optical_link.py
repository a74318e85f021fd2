"""The vehicle's optical modem driver: MAVLink 2 frames out and in over the optical modem.

The optical modem, like the acoustic one (acoustic_link.py), is a frame pipe: the vehicle
hands it whole MAVLink 2 frames and gets whole frames back, each stamped with its reception
time. It is a broadcast medium (whoever is in the beam decodes a frame), so a frame is
taken only if it is exactly one valid frame of the project dialect, from another vehicle,
of a message the optical link carries (FILE_TRANSFER_PROTOCOL, and HEARTBEAT as the
keep-alive) and, for FTP, addressed to this system. Anything else (bad CRC, an id from a
foreign dialect, a length that does not match or trailing bytes, another message, our own
echo, an FTP frame for another vehicle) is dropped and counted by reason, never acted on
and never raised.

Reads: the optical modem's receptions and status (messages.lockstep.ModemRx, ModemStatus).
Writes: frames for the modem (`take_outbox`, handed to the world in DONE.optical_tx).
Rate: per received frame; per message sent.
Parameters: the system id (the MAVLink header carries the sender).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

from autopilot.mavlink.ftp_wire import BAD_CRC, decode_ftp_wire, pack_ftp_wire
from messages import lockstep as ls
from messages.dialect import load

mav = load()

US_PER_S = 1_000_000
#: Messages the optical link carries: bulk data, and the keep-alive.
CARRIED_MESSAGES = frozenset((mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, mav.MAVLINK_MSG_ID_HEARTBEAT))
#: Messages that name their receiver (target_system) and so must name us.
ADDRESSED_MESSAGES = frozenset((mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,))


@dataclass(frozen=True)
class OpticalRx:
    """One message taken from the optical link."""

    sender_id: int
    msg: Any
    received_s: float  # when our modem finished receiving the frame
    frame_bytes: int


class OpticalLink:
    def __init__(self, system_id: int, component_id: int = mav.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self._packer = mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._outbox: list[bytes] = []
        self.tx_frames = 0
        self.tx_bytes = 0
        self.rx_frames = 0
        self.rx_bytes = 0
        self.rx_rejected: Counter[str] = Counter()
        self.modem_status = ls.ModemStatus()

    # ------------------------------------------------------------------ send
    def send(self, msg: Any) -> int:
        """Queue one message for the modem; returns the frame's length in bytes."""
        # FTP frames, nearly all the traffic, are framed directly (the same bytes).
        frame = pack_ftp_wire(msg, self._packer)
        if frame is None:
            frame = bytes(msg.pack(self._packer))
        self._outbox.append(frame)
        self.tx_frames += 1
        self.tx_bytes += len(frame)
        return len(frame)

    def take_outbox(self) -> tuple[bytes, ...]:
        out, self._outbox = tuple(self._outbox), []
        return out

    # --------------------------------------------------------------- receive
    def receive(self, rx: ls.ModemRx) -> OpticalRx | None:
        """The message in one modem reception, or None (rejected and counted)."""
        try:
            reason, msg = self._parse(rx.data)
        except Exception:  # noqa: BLE001 - a frame from the water never stops the vehicle
            reason, msg = "malformed", None
        if reason is not None:
            self.rx_rejected[reason] += 1
            return None
        self.rx_frames += 1
        self.rx_bytes += len(rx.data)
        return OpticalRx(msg.get_srcSystem(), msg, rx.rx_t_us / US_PER_S, len(rx.data))

    def _parse(self, data: bytes) -> tuple[str | None, Any]:
        if not data or data[0] != mav.PROTOCOL_MARKER_V2:
            return "not_mavlink2", None
        # One whole FTP frame, nearly all the traffic, is decoded directly (the same message).
        msg = decode_ftp_wire(data)
        if msg is BAD_CRC:
            return "bad_crc", None
        if msg is None:
            reason, msg = self._parse_any(data)
            if reason is not None:
                return reason, None
        return self._check(msg)

    @staticmethod
    def _parse_any(data: bytes) -> tuple[str | None, Any]:
        """The one message of ``data`` by pymavlink's parser, or why there is none."""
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
        return None, msg

    def _check(self, msg: Any) -> tuple[str | None, Any]:
        """Whether the optical link takes a valid message of the dialect."""
        msg_id = msg.get_msgId()
        if msg_id not in CARRIED_MESSAGES:
            return "other_message", None
        if msg.get_srcSystem() == self.system_id:
            return "own_frame", None
        if msg_id in ADDRESSED_MESSAGES and msg.target_system != self.system_id:
            return "not_for_us", None
        return None, msg
