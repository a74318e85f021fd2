"""The vehicle's MAVLink 2 UDP endpoint: transport, message signing and the telemetry log.

Reads:  UDP datagrams on ``bind_address`` (loopback only; vehicle i on 127.0.0.1:(14600 + i)).
Writes: UDP datagrams to every peer that sent us a valid frame and to ``gcs_address``
        (127.0.0.1:14550, where a ground station sees every vehicle, told apart by system id);
        optionally a .tlog (``tlog_path``): for every frame sent and every frame accepted, an
        8-byte big-endian timestamp in microseconds since the Unix epoch, then the frame bytes
        exactly as on the wire.
Parameters: system_id, component_id, bind_address, gcs_address, signing_key (32 bytes or
        None), allow_unsigned (callback, see below), tlog_path, link_id; the constants below.

Time.  The vehicle has no wall clock: every call takes the simulated time ``now_us``. Wall-clock
dates are made by adding SIM_EPOCH_UNIX_S (2025-01-01 00:00 UTC) to the simulated time, for the
tlog timestamps and for the signing timestamp (10 us ticks since 2015-01-01 00:00 UTC). The
epoch lies in the past on purpose: pymavlink (and the spec) accept a new signed stream only if
its timestamp is at most one minute behind the receiver's, so a vehicle whose clock ran ahead of
a real-clock GCS would reject the GCS's first frames and never answer. With a past epoch the
GCS's first frame is accepted, and from then on our timestamp is at least the last timestamp seen
from a validly signed peer + 1 (the spec's rule for systems without a clock), so the GCS accepts
our replies. Frames we send before any GCS has been heard carry an old timestamp and a signing
GCS drops them; that is the price of having no clock.

Parsing.  MAVLink over UDP puts whole frames in a datagram, so each datagram is parsed on its
own, by one pymavlink parser per peer address (a bad datagram from one peer cannot corrupt
another's stream) with pymavlink's robust parsing. Bytes left over at the end of a datagram are
a truncated frame: counted as malformed and dropped. Bad CRC, bad length, unknown message id,
unknown incompat flags and garbage bytes are counted in ``counters.rx_malformed`` and never
raise. MAVLink 1 frames are accepted (counted in ``rx_mavlink1``) when signing is off, because
the spec asks MAVLink 2 systems to read both and a v1 HEARTBEAT costs nothing; with signing on
they are unsigned by construction and follow the unsigned rule. Everything we send is MAVLink 2.

Sending.  ``send`` packs a pymavlink message; ``send_fields`` takes a message's field values and,
unsigned, packs them with autopilot.mavlink.frame_encoder (the same bytes, without building the
message object: telemetry streams use it); signed, it builds the message and calls ``send``.

Signing (https://mavlink.io/en/guide/message_signing.html), with pymavlink's implementation:
with a 32-byte key everything we send is signed (pymavlink's ``sign_packet`` via ``pack``), and
received frames are checked with pymavlink's ``MAVLink.check_signature`` (timestamp per stream
(link id, system, component), one-minute window for new streams, SHA-256 truncated to 48 bits).
A frame with a bad signature is always dropped. An unsigned frame is dropped unless
``allow_unsigned(msg_id)`` returns True and the message is not in NEVER_UNSIGNED_IDS (commands,
mission, parameter, SET_* and signing messages can never pass unsigned, whatever the callback
says). ``allow_heartbeat_and_radio_status`` is the allow-list pymavlink's docs suggest.
Without a key the vehicle is unsigned and, as pymavlink does, signed frames from a GCS are
accepted as plain MAVLink 2 (their signature is not checked: we have no key to check it with).
pymavlink records a stream's timestamp before it checks the hash, so a forged frame with a huge
timestamp would lock the real sender out; the endpoint restores the stream's previous timestamp
when the check fails.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from autopilot.mavlink.frame_encoder import FrameEncoder
from messages.dialect import MAVLINK_ID_MAX, SOURCE_SYSTEM_MIN, load
from messages.ports import GCS_PORT, LOOPBACK_HOST, MAVLINK_PORT_BASE, mavlink_port
from messages.signing_key import SIGNING_KEY_BYTES
from messages.units import US_PER_S

_mav = load()

MAVLink_message = _mav.MAVLink_message

#: Where every vehicle streams telemetry unless told otherwise.
GCS_ADDRESS = (LOOPBACK_HOST, GCS_PORT)
#: autopilot/main.py's name for the port base (messages.ports holds the value).
VEHICLE_PORT_BASE = MAVLINK_PORT_BASE

#: Simulated time 0 is this date (2025-01-01 00:00:00 UTC); see the module docstring.
SIM_EPOCH_UNIX_S = 1_735_689_600
SIM_EPOCH_UNIX_US = SIM_EPOCH_UNIX_S * US_PER_S
#: The MAVLink signing epoch, 2015-01-01 00:00:00 UTC, and the timestamp tick.
SIGNING_EPOCH_UNIX_S = 1_420_070_400
SIGNING_TICK_US = 10
SIGNING_SIM_EPOCH_TICKS = (SIM_EPOCH_UNIX_S - SIGNING_EPOCH_UNIX_S) * US_PER_S // SIGNING_TICK_US
#: Bytes of the signature block: link id (1), timestamp (6), signature (6).
_SIGNATURE_LINK_ID_FROM_END = _mav.MAVLINK_SIGNATURE_BLOCK_LEN
_SIGNATURE_TIMESTAMP_FROM_END = 12
_SIGNATURE_TIMESTAMP_LEN_BYTES = 6
_INCOMPAT_FLAGS_OFFSET = 2

#: Largest UDP payload; a MAVLink frame is at most 280 bytes but a datagram may hold several.
MAX_DATAGRAM_BYTES = 65_535
#: Datagrams read per receive() call at most, so that a flood cannot stall the scheduler;
#: the rest stays in the kernel buffer for the next call.
MAX_DATAGRAMS_PER_RECEIVE = 1024
#: Peers (addresses we reply to) and per-address parsers kept; the least recently heard go first.
MAX_PEERS = 16
MAX_PARSERS = 32
#: The tlog is flushed at least this often (simulated time) so a killed process loses little.
TLOG_FLUSH_INTERVAL_US = US_PER_S  # 1 s
_TLOG_TIMESTAMP = struct.Struct(">Q")

LINK_ID_MAX = 255
#: The header's sequence number is a uint8 that wraps.
SEQ_MODULUS = 256

#: Messages that may pass unsigned through ``allow_heartbeat_and_radio_status``.
UNSIGNED_ALLOWED_IDS = frozenset({_mav.MAVLINK_MSG_ID_HEARTBEAT, _mav.MAVLINK_MSG_ID_RADIO_STATUS})
#: Name prefixes of messages that change the vehicle: never accepted unsigned when signing is on.
NEVER_UNSIGNED_PREFIXES = ("COMMAND_", "MISSION_", "PARAM_", "SET_", "SETUP_SIGNING", "MANUAL_CONTROL",
                           "RC_CHANNELS_OVERRIDE", "FILE_TRANSFER_PROTOCOL", "MEDUSA_")
NEVER_UNSIGNED_IDS = frozenset(
    msg_id for msg_id, cls in _mav.mavlink_map.items() if cls.msgname.startswith(NEVER_UNSIGNED_PREFIXES))

Address = tuple[str, int]


def allow_heartbeat_and_radio_status(msg_id: int) -> bool:
    """Allow-list for ``allow_unsigned``: only HEARTBEAT and RADIO_STATUS may be unsigned."""
    return msg_id in UNSIGNED_ALLOWED_IDS


@dataclass
class EndpointCounters:
    """What the endpoint saw and did. A received frame is counted in exactly one of rx_frames,
    rx_malformed, rx_rejected_unsigned and rx_rejected_bad_signature (a truncated tail counts
    once per datagram); rx_unsigned_allowed and rx_mavlink1 are parts of rx_frames."""

    rx_datagrams: int = 0
    rx_frames: int = 0                  # accepted frames (returned by receive)
    rx_malformed: int = 0               # bad CRC/length/flags, unknown id, garbage, truncated
    rx_rejected_unsigned: int = 0
    rx_rejected_bad_signature: int = 0  # wrong key, replayed or too old timestamp
    rx_unsigned_allowed: int = 0        # unsigned frames let through by allow_unsigned (in rx_frames)
    rx_mavlink1: int = 0                # MAVLink 1 frames accepted (in rx_frames)
    rx_socket_errors: int = 0           # e.g. ECONNREFUSED reported on recvfrom
    tx_frames: int = 0                  # frames packed and sent (one frame, several datagrams)
    tx_datagrams: int = 0
    tx_errors: int = 0                  # sendto failures, e.g. ECONNREFUSED when nobody listens
    tx_encode_errors: int = 0           # a message whose fields do not fit its wire types
    tlog_errors: int = 0


def _check_loopback(address: Any, what: str) -> Address:
    try:
        host, port = address
        if not ipaddress.IPv4Address(host).is_loopback:  # the socket is AF_INET
            raise ValueError
        port = int(port)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (loopback IPv4 host, port) pair, got {address!r}") from None
    return host, port


class MavlinkEndpoint:
    """One vehicle's MAVLink 2 UDP socket with per-peer parsing, signing and a tlog."""

    def __init__(self, system_id: int, component_id: int = _mav.MAV_COMP_ID_AUTOPILOT1, *,
                 bind_address: Address | None = None, gcs_address: Address | None = GCS_ADDRESS,
                 signing_key: bytes | None = None,
                 allow_unsigned: Callable[[int], bool] | None = None,
                 tlog_path: Path | None = None, link_id: int = 0) -> None:
        for name, value, lowest, highest in (("system_id", system_id, SOURCE_SYSTEM_MIN, MAVLINK_ID_MAX),
                                             ("component_id", component_id, SOURCE_SYSTEM_MIN, MAVLINK_ID_MAX),
                                             ("link_id", link_id, 0, LINK_ID_MAX)):
            if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value <= highest:
                raise ValueError(f"{name} must be an int in {lowest}..{highest}, got {value!r}")
        if signing_key is not None and (not isinstance(signing_key, bytes)
                                        or len(signing_key) != SIGNING_KEY_BYTES):
            raise ValueError(f"signing_key must be {SIGNING_KEY_BYTES} bytes or None")
        if bind_address is None:
            bind_address = (LOOPBACK_HOST, mavlink_port(system_id))
        bind_address = _check_loopback(bind_address, "bind_address")
        self.gcs_address = None if gcs_address is None else _check_loopback(gcs_address, "gcs_address")
        self.system_id = system_id
        self.component_id = component_id
        self.counters = EndpointCounters()
        self.peers: dict[Address, int] = {}
        self._parsers: dict[Address, Any] = {}
        self._allow_unsigned = allow_unsigned
        self._signing_key = signing_key
        # The transmit side: packs (and signs) our frames and holds this endpoint's signing state
        # (our timestamp and every peer stream's last timestamp), so rx checks and tx share it.
        self._tx = _mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        if signing_key is not None:
            self._tx.signing.secret_key = signing_key
            self._tx.signing.sign_outgoing = True
            self._tx.signing.link_id = link_id
        self._last_peer_timestamp = 0
        self._closed = False
        self._tlog: BinaryIO | None = None
        self._tlog_flushed_us = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            self._sock.bind(bind_address)
            # Most ticks nothing has arrived: a poll says so for less than the recvfrom that
            # would raise BlockingIOError. It also reports a pending socket error (POLLERR),
            # so an ECONNREFUSED is still read and counted by recvfrom as before.
            self._readable = select.poll()
            self._readable.register(self._sock, select.POLLIN)
            if tlog_path is not None:
                tlog_path = Path(tlog_path)
                tlog_path.parent.mkdir(parents=True, exist_ok=True)
                self._tlog = open(tlog_path, "ab")
        except BaseException:
            self._sock.close()
            raise

    # ----------------------------------------------------------------- status
    @property
    def local_address(self) -> Address:
        """The (host, port) the endpoint is bound to (useful when bound to port 0)."""
        return self._sock.getsockname()

    def fileno(self) -> int:
        """The socket's descriptor, for select() in a loop that waits for traffic."""
        return self._sock.fileno()

    @property
    def signing_enabled(self) -> bool:
        return self._signing_key is not None

    @property
    def signing_timestamp(self) -> int:
        """The signing timestamp (10 us ticks since 2015-01-01) the next signed frame carries."""
        return self._tx.signing.timestamp

    def link_age_us(self, now_us: int) -> int | None:
        """Simulated time since a valid frame was last accepted from any peer; None if never."""
        if not self.peers:
            return None
        return now_us - max(self.peers.values())

    # ---------------------------------------------------------------- receive
    def receive(self, now_us: int) -> list[MAVLink_message]:
        """Drain the socket without blocking; return the accepted messages in arrival order."""
        if self._closed:
            return []
        self._advance_signing_clock(now_us)
        out: list[MAVLink_message] = []
        if not self._readable.poll(0):
            self._maybe_flush_tlog(now_us)
            return out
        for _ in range(MAX_DATAGRAMS_PER_RECEIVE):
            try:
                data, address = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
            except BlockingIOError:
                break
            except OSError:
                # Linux may report an earlier ICMP port-unreachable (ECONNREFUSED) here.
                self.counters.rx_socket_errors += 1
                continue
            self.counters.rx_datagrams += 1
            if data:
                self._receive_datagram(data, address[:2], now_us, out)
        self._maybe_flush_tlog(now_us)
        return out

    def _parser_for(self, address: Address) -> Any:
        parser = self._parsers.pop(address, None)
        if parser is None:
            parser = _mav.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
            # Robust parsing turns every decoding error into a MAVLink_bad_data object.
            parser.robust_parsing = True
            if len(self._parsers) >= MAX_PARSERS:
                del self._parsers[next(iter(self._parsers))]
        self._parsers[address] = parser  # most recently used last
        return parser

    @staticmethod
    def _reset_parser(parser: Any) -> None:
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = _mav.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False

    def _receive_datagram(self, data: bytes, address: Address, now_us: int, out: list) -> None:
        parser = self._parser_for(address)
        try:
            msgs = parser.parse_buffer(data) or []
            truncated = parser.buf_len() > 0
        except Exception:  # pymavlink should not raise with robust parsing; never let it out
            msgs, truncated = [], True
        if truncated:
            self.counters.rx_malformed += 1
            self._reset_parser(parser)
        for msg in msgs:
            if isinstance(msg, (_mav.MAVLink_bad_data, _mav.MAVLink_unknown)):
                self.counters.rx_malformed += 1
            elif self._accept(msg):
                self.counters.rx_frames += 1
                self._note_peer(address, now_us)
                self._write_tlog(bytes(msg.get_msgbuf()), now_us)
                out.append(msg)

    def _accept(self, msg: MAVLink_message) -> bool:
        raw = msg.get_msgbuf()
        is_v2 = raw[0] == _mav.PROTOCOL_MARKER_V2
        signed = is_v2 and bool(raw[_INCOMPAT_FLAGS_OFFSET] & _mav.MAVLINK_IFLAG_SIGNED)
        if self._signing_key is None:
            if not is_v2:
                self.counters.rx_mavlink1 += 1
            return True
        if signed:
            if self._check_signature(raw, msg.get_srcSystem(), msg.get_srcComponent()):
                # The parser had no key, so tell the consumer the frame was validly signed.
                msg._signed = True
                msg._link_id = raw[-_SIGNATURE_LINK_ID_FROM_END]
                return True
            self.counters.rx_rejected_bad_signature += 1
            return False
        if self._unsigned_allowed(msg.get_msgId()):
            self.counters.rx_unsigned_allowed += 1
            if not is_v2:
                self.counters.rx_mavlink1 += 1
            return True
        self.counters.rx_rejected_unsigned += 1
        return False

    def _unsigned_allowed(self, msg_id: int) -> bool:
        if self._allow_unsigned is None or msg_id in NEVER_UNSIGNED_IDS:
            return False
        try:
            return bool(self._allow_unsigned(msg_id))
        except Exception:  # a faulty callback denies rather than crash the receive path
            return False

    def _check_signature(self, raw: bytearray, src_system: int, src_component: int) -> bool:
        stream = (raw[-_SIGNATURE_LINK_ID_FROM_END], src_system, src_component)
        streams = self._tx.signing.stream_timestamps
        previous = streams.get(stream)
        ok = self._tx.check_signature(bytearray(raw), src_system, src_component)
        if not ok:
            # pymavlink stored the (unauthenticated) timestamp before checking the hash.
            if previous is None:
                streams.pop(stream, None)
            else:
                streams[stream] = previous
            return False
        start = len(raw) - _SIGNATURE_TIMESTAMP_FROM_END
        timestamp = int.from_bytes(raw[start:start + _SIGNATURE_TIMESTAMP_LEN_BYTES], "little")
        self._last_peer_timestamp = max(self._last_peer_timestamp, timestamp)
        return True

    def _note_peer(self, address: Address, now_us: int) -> None:
        self.peers.pop(address, None)
        if len(self.peers) >= MAX_PEERS:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
        self.peers[address] = now_us

    # ------------------------------------------------------------------- send
    def send(self, msg: MAVLink_message, now_us: int) -> None:
        """Pack (and sign) ``msg`` once; send it to every peer and to the GCS address."""
        if self._closed:
            return
        self._advance_signing_clock(now_us)
        if self._signing_key is not None:
            # The spec's rule for clockless systems: beyond the last valid peer timestamp.
            self._tx.signing.timestamp = max(self._tx.signing.timestamp, self._last_peer_timestamp + 1)
        try:
            frame = bytes(msg.pack(self._tx))
        except Exception:  # struct.error / MAVError: a field out of its wire range
            self.counters.tx_encode_errors += 1
            return
        self._transmit(frame, now_us)

    def send_fields(self, encoder: FrameEncoder, values: tuple, now_us: int) -> None:
        """``send(encoder.message(values), now_us)``, the same bytes, without the message object
        when the frame is unsigned (the lean encoder); signed frames are packed by pymavlink."""
        if self._signing_key is not None:
            self.send(encoder.message(values), now_us)
            return
        if self._closed:
            return
        try:
            frame = encoder.frame(values, self._tx.seq, self.system_id, self.component_id)
        except Exception:  # struct.error: a field out of its wire range, as in send()
            self.counters.tx_encode_errors += 1
            return
        self._transmit(frame, now_us)

    def _transmit(self, frame: bytes, now_us: int) -> None:
        """One packed frame: to every peer and the GCS address, and into the tlog."""
        # MAVLink.pack does not advance the sequence number (MAVLink.send does); we do.
        self._tx.seq = (self._tx.seq + 1) % SEQ_MODULUS
        self.counters.tx_frames += 1
        destinations = list(self.peers)
        if self.gcs_address is not None and self.gcs_address not in self.peers:
            destinations.append(self.gcs_address)
        for address in destinations:
            try:
                self._sock.sendto(frame, address)
                self.counters.tx_datagrams += 1
            except OSError:
                # UDP is best effort: ECONNREFUSED (nobody listens, reported from an earlier
                # ICMP), EAGAIN/ENOBUFS (buffer full) all just lose this datagram.
                self.counters.tx_errors += 1
        self._write_tlog(frame, now_us)
        self._maybe_flush_tlog(now_us)

    def _advance_signing_clock(self, now_us: int) -> None:
        if self._signing_key is not None:
            sim_ticks = SIGNING_SIM_EPOCH_TICKS + max(0, now_us) // SIGNING_TICK_US
            self._tx.signing.timestamp = max(self._tx.signing.timestamp, sim_ticks)

    # ------------------------------------------------------------------- tlog
    def _write_tlog(self, frame: bytes, now_us: int) -> None:
        if self._tlog is None:
            return
        try:
            self._tlog.write(_TLOG_TIMESTAMP.pack(SIM_EPOCH_UNIX_US + max(0, now_us)) + frame)
        except (OSError, ValueError):
            self.counters.tlog_errors += 1

    def _maybe_flush_tlog(self, now_us: int) -> None:
        if self._tlog is not None and now_us - self._tlog_flushed_us >= TLOG_FLUSH_INTERVAL_US:
            self.flush()
            self._tlog_flushed_us = now_us

    def flush(self) -> None:
        """Write buffered tlog records to disk."""
        if self._tlog is None:
            return
        try:
            self._tlog.flush()
        except (OSError, ValueError):
            self.counters.tlog_errors += 1

    def close(self) -> None:
        """Close the socket and the tlog. Idempotent; send/receive do nothing afterwards."""
        if self._closed:
            return
        self._closed = True
        self._sock.close()
        if self._tlog is not None:
            self.flush()
            self._tlog.close()
            self._tlog = None

    def __enter__(self) -> MavlinkEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
