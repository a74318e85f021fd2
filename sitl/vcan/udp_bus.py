"""Virtual CAN bus over loopback UDP broadcast: a python-can backend (``udp_loopback``).

Reads:  UDP datagrams broadcast to ("127.255.255.255", channel) on the loopback interface,
        one CAN frame per datagram (format below).
Writes: one datagram per frame sent, to the same address and port.
Parameters: ``channel`` (the UDP port, int or numeric str), ``receive_own_messages``,
        ``rcvbuf_request_bytes``, ``sender_id`` (optional fixed id, default random),
        ``sim_time`` (timestamps are simulated time: zero is not replaced by host time),
        ``drop_own_in_kernel`` (a socket filter discards our own echoes before they are read),
        plus python-can's usual ``can_filters``. Unknown python-can config keys are ignored.

Every bus instance on a channel binds its own socket to the loopback broadcast address with
SO_REUSEADDR/SO_REUSEPORT, so each one receives every frame; nothing needs a kernel module or
root, and nothing leaves ``lo`` (no 0.0.0.0 bind, no multicast). Several processes on one host
share a bus this way, and python-can's own tools can sniff it
(``python -m can.logger -i udp_loopback -c 42001``).

Datagram layout, little endian, fixed 27-byte header then the data bytes:
    magic b"MCAN" | version u8 | flags u8 | sender_id u32 | seq u32 | timestamp f64 |
    arbitration_id u32 | dlc u8 | data (dlc bytes; none for remote frames)
flags: 1 extended id, 2 remote, 4 error frame, 8 CAN FD, 16 bitrate switch, 32 ESI.

Lockstep support: each bus instance has a random ``sender_id`` and numbers its frames from 1
(``seq``); a receiver tracks the highest seq seen per sender, so a lockstep peer that is told
"sender S has sent N frames" calls ``recv_until(S, N, timeout_s)`` and then knows it holds
every frame of that step. The timestamp carried is the sender's ``msg.timestamp`` (simulated
time in SITL), so runs stay deterministic; only a zero timestamp is replaced by host time, as
python-can backends do, unless the bus is opened with ``sim_time=True`` (SITL nodes), where t = 0
is simulated time like any other. Wall-clock timeouts here are transport timeouts, never simulated time.

Where the kernel has SocketCAN the same callers can use ``interface='socketcan',
channel='vcan0'`` instead; nothing here depends on being the only backend.
"""

from __future__ import annotations

import ctypes
import math
import os
import select
import socket
import struct
import sys
import threading
import time
from typing import Any

import can
from can.bus import BusABC, CanProtocol

from messages.ports import PORT_MAX, PORT_MIN

__all__ = [
    "LoopbackUdpBus",
    "BROADCAST_ADDRESS",
    "HEADER",
    "MAGIC",
    "VERSION",
    "FLAG_EXTENDED",
    "FLAG_REMOTE",
    "FLAG_ERROR",
    "FLAG_FD",
    "FLAG_BRS",
    "FLAG_ESI",
]

BROADCAST_ADDRESS = "127.255.255.255"
MAGIC = b"MCAN"
VERSION = 1
#: magic, version, flags, sender_id, seq, timestamp, arbitration_id, dlc
HEADER = struct.Struct("<4sBBIIdIB")

FLAG_EXTENDED = 0x01
FLAG_REMOTE = 0x02
FLAG_ERROR = 0x04
FLAG_FD = 0x08
FLAG_BRS = 0x10
FLAG_ESI = 0x20
_KNOWN_FLAGS = FLAG_EXTENDED | FLAG_REMOTE | FLAG_ERROR | FLAG_FD | FLAG_BRS | FLAG_ESI

CLASSIC_MAX_DATA_BYTES = 8
FD_MAX_DATA_BYTES = 64
_FD_VALID_LENGTHS = frozenset(range(9)) | {12, 16, 20, 24, 32, 48, 64}
_EXTENDED_ID_LIMIT = 1 << 29
_STANDARD_ID_LIMIT = 1 << 11
_U32_LIMIT = 1 << 32
_MAX_DATAGRAM_BYTES = HEADER.size + FD_MAX_DATA_BYTES
#: large enough that a burst of thousands of frames waits in the kernel rather than being lost
DEFAULT_RCVBUF_REQUEST_BYTES = 4 * 1024 * 1024

# SO_RCVBUFFORCE (Linux) lifts the rmem_max cap when the process may; absent elsewhere.
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", None)


def _parse_port(channel: Any) -> int:
    if isinstance(channel, bool):
        raise ValueError(f"udp_loopback channel must be a UDP port number, got {channel!r}")
    if isinstance(channel, int):
        port = channel
    elif isinstance(channel, str) and channel.strip().isdigit():
        port = int(channel.strip())
    else:
        raise ValueError(f"udp_loopback channel must be a UDP port number (int or numeric str), got {channel!r}")
    if not PORT_MIN <= port <= PORT_MAX:
        raise ValueError(f"udp_loopback channel {port} is not a UDP port in [{PORT_MIN}, {PORT_MAX}]")
    return port


# Classic BPF, as SO_ATTACH_FILTER takes it (linux/filter.h): op u16, jt u8, jf u8, k u32.
_SO_ATTACH_FILTER = 26
_BPF_INSN = struct.Struct("HBBI")
_BPF_LD_W_ABS = 0x00 | 0x00 | 0x20
_BPF_LD_W_LEN = 0x00 | 0x00 | 0x80
_BPF_JEQ_K = 0x05 | 0x10 | 0x00
_BPF_JGE_K = 0x05 | 0x30 | 0x00
_BPF_RET_K = 0x06
_BPF_ACCEPT = 0xFFFFFFFF
_BPF_DROP = 0
# A UDP socket's filter sees the datagram from its 8-byte UDP header on.
_UDP_HEADER_BYTES = 8
_SENDER_ID_OFFSET = _UDP_HEADER_BYTES + struct.calcsize("<4sBB")
_U32_BYTES = 4


def _drop_own_frames_in_kernel(sock: socket.socket, sender_id: int) -> bool:
    """Attach a socket filter that drops datagrams carrying our own sender id.

    Every frame a bus sends is broadcast back to it too; without this each one costs a
    receive and a header parse only to be discarded (a third of the world's receives).
    Datagrams too short to hold a sender id pass, so the parser still counts them as
    malformed. Returns False, and the parser's own check is used, where the kernel has no
    socket filters (not Linux) or refuses this one.
    """
    own_word = int.from_bytes(sender_id.to_bytes(_U32_BYTES, "little"), "big")  # BPF loads big-endian
    program = b"".join((
        _BPF_INSN.pack(_BPF_LD_W_LEN, 0, 0, 0),
        _BPF_INSN.pack(_BPF_JGE_K, 0, 3, _SENDER_ID_OFFSET + _U32_BYTES),   # too short: accept
        _BPF_INSN.pack(_BPF_LD_W_ABS, 0, 0, _SENDER_ID_OFFSET),
        _BPF_INSN.pack(_BPF_JEQ_K, 0, 1, own_word),
        _BPF_INSN.pack(_BPF_RET_K, 0, 0, _BPF_DROP),
        _BPF_INSN.pack(_BPF_RET_K, 0, 0, _BPF_ACCEPT),
    ))
    if sys.platform != "linux":
        return False
    code = ctypes.create_string_buffer(program, len(program))
    fprog = struct.pack("HL", len(program) // _BPF_INSN.size, ctypes.addressof(code))
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_ATTACH_FILTER, fprog)
    except OSError:
        return False
    return True  # the kernel copies the program: `code` may go


class LoopbackUdpBus(BusABC):
    """A CAN bus shared by every process on this host that opens the same channel (UDP port).

    Attributes for lockstep and diagnostics: ``sender_id``, ``tx_count``, ``rx_count``
    (frames delivered), ``rx_rejected`` (malformed datagrams dropped), ``rx_gaps`` (frames
    missing by sequence number), ``rcvbuf_bytes`` (receive buffer the kernel granted).
    """

    def __init__(
        self,
        channel: Any = None,
        can_filters: can.typechecking.CanFilters | None = None,
        receive_own_messages: bool = False,
        rcvbuf_request_bytes: int = DEFAULT_RCVBUF_REQUEST_BYTES,
        sender_id: int | None = None,
        fd: bool = False,
        sim_time: bool = False,
        drop_own_in_kernel: bool = False,
        **kwargs: Any,
    ) -> None:
        port = _parse_port(channel)
        if sender_id is None:
            sender_id = int.from_bytes(os.urandom(4), "little")
        elif not 0 <= sender_id < _U32_LIMIT:
            raise ValueError(f"sender_id must be a u32, got {sender_id}")
        if rcvbuf_request_bytes <= 0:
            raise ValueError(f"rcvbuf_request_bytes must be positive, got {rcvbuf_request_bytes}")

        self.port = port
        self.channel = str(port)
        self.channel_info = f"udp_loopback {BROADCAST_ADDRESS}:{port}"
        self.receive_own_messages = bool(receive_own_messages)
        # In SITL every timestamp is simulated time and t = 0 s is a real instant, so a zero
        # timestamp must not be replaced by host time there.
        self.sim_time = bool(sim_time)
        self.sender_id = sender_id
        self.tx_count = 0
        self.rx_count = 0
        self.rx_rejected = 0
        self.rx_gaps = 0
        self._rx_highest_seq: dict[int, int] = {}
        self._tx_lock = threading.Lock()
        self._address = (BROADCAST_ADDRESS, port)
        self._can_protocol = CanProtocol.CAN_FD if fd else CanProtocol.CAN_20

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self.rcvbuf_bytes = self._enlarge_rcvbuf(sock, rcvbuf_request_bytes)
            sock.bind(self._address)
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise can.CanInitializationError(f"cannot open udp_loopback bus on port {port}: {exc}") from exc
        self._sock = sock
        self._open = True
        #: whether the kernel drops our own frames before they reach us (see _drop_own_frames_in_kernel)
        # Opt-in: it also hides our own echoes from recv_until(own id), which a caller may use
        # to know that a broadcast has reached every socket.
        self.kernel_echo_filter = (bool(drop_own_in_kernel) and not self.receive_own_messages
                                   and _drop_own_frames_in_kernel(sock, self.sender_id))
        super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)

    @staticmethod
    def _enlarge_rcvbuf(sock: socket.socket, request_bytes: int) -> int:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, request_bytes)
        granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        # Linux reports double the accepted size; below the request means rmem_max capped it.
        if granted < request_bytes and _SO_RCVBUFFORCE is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, request_bytes)
                granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
            except OSError:
                pass  # unprivileged: keep what rmem_max allows
        return granted

    # ---- transmit -------------------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Broadcast one frame to every bus on this channel. Raises ValueError on a bad frame."""
        if not self._open:
            raise can.CanOperationError("udp_loopback bus is shut down")
        arbitration_id = msg.arbitration_id
        data = bytes(msg.data) if msg.data is not None else b""
        flags = 0
        if msg.is_extended_id:
            flags |= FLAG_EXTENDED
            if not 0 <= arbitration_id < _EXTENDED_ID_LIMIT:
                raise ValueError(f"extended arbitration id {arbitration_id:#x} does not fit in 29 bits")
        elif not msg.is_error_frame and not 0 <= arbitration_id < _STANDARD_ID_LIMIT:
            raise ValueError(f"standard arbitration id {arbitration_id:#x} does not fit in 11 bits")
        if msg.is_error_frame:
            flags |= FLAG_ERROR
            if not 0 <= arbitration_id < _EXTENDED_ID_LIMIT:
                raise ValueError(f"error frame id {arbitration_id:#x} does not fit in 29 bits")
        if msg.is_fd:
            flags |= FLAG_FD
            if msg.bitrate_switch:
                flags |= FLAG_BRS
            if msg.error_state_indicator:
                flags |= FLAG_ESI
            if msg.is_remote_frame:
                raise ValueError("CAN FD has no remote frames")
            if len(data) not in _FD_VALID_LENGTHS:
                raise ValueError(f"CAN FD frame cannot carry {len(data)} bytes")
            dlc = len(data)
        elif msg.is_remote_frame:
            flags |= FLAG_REMOTE
            dlc = msg.dlc
            data = b""
            if not 0 <= dlc <= CLASSIC_MAX_DATA_BYTES:
                raise ValueError(f"remote frame dlc {dlc} outside [0, {CLASSIC_MAX_DATA_BYTES}]")
        else:
            dlc = len(data)
            if dlc > CLASSIC_MAX_DATA_BYTES:
                raise ValueError(f"classic CAN frame cannot carry {dlc} bytes")
        # python-can convention: a message without a timestamp is stamped at send time.
        timestamp = msg.timestamp if (msg.timestamp or self.sim_time) else time.time()
        if not math.isfinite(timestamp):
            raise ValueError(f"frame timestamp must be finite, got {timestamp}")

        with self._tx_lock:
            seq = self.tx_count + 1
            if seq >= _U32_LIMIT:
                raise can.CanOperationError("udp_loopback sequence number exhausted")
            datagram = HEADER.pack(MAGIC, VERSION, flags, self.sender_id, seq, timestamp, arbitration_id, dlc) + data
            self._sendto(datagram, timeout)
            self.tx_count = seq

    def _sendto(self, datagram: bytes, timeout: float | None) -> None:
        try:
            self._sock.sendto(datagram, self._address)
            return
        except BlockingIOError:
            pass
        except OSError as exc:
            raise can.CanOperationError(f"udp_loopback send failed: {exc}") from exc
        # The send buffer is full: wait for room as a blocking backend would.
        _, writable, _ = select.select([], [self._sock], [], timeout)
        if not writable:
            raise can.CanOperationError("udp_loopback send timed out")
        try:
            self._sock.sendto(datagram, self._address)
        except OSError as exc:
            raise can.CanOperationError(f"udp_loopback send failed: {exc}") from exc

    # ---- receive --------------------------------------------------------------------------

    def _parse(self, datagram: bytes) -> can.Message | None:
        """Turn one datagram into a Message, or None if it is malformed or our own echo."""
        size = len(datagram)
        if size < HEADER.size:
            self.rx_rejected += 1
            return None
        magic, version, flags, sender_id, seq, timestamp, arbitration_id, dlc = HEADER.unpack_from(datagram)
        data_len = size - HEADER.size
        if magic != MAGIC or version != VERSION or flags & ~_KNOWN_FLAGS or seq == 0:
            self.rx_rejected += 1
            return None
        if flags == FLAG_EXTENDED:
            # A classic data frame with an extended id (every DroneCAN frame): the checks
            # below reduced to those that apply, and a Message with its default flags.
            if not (dlc == data_len <= CLASSIC_MAX_DATA_BYTES and arbitration_id < _EXTENDED_ID_LIMIT
                    and math.isfinite(timestamp)):
                self.rx_rejected += 1
                return None
            is_rx = self._admit(sender_id, seq)
            if is_rx is None:
                return None
            return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=True, dlc=dlc,
                               data=datagram[HEADER.size:], channel=self.channel, is_rx=is_rx)
        is_fd = bool(flags & FLAG_FD)
        is_remote = bool(flags & FLAG_REMOTE)
        is_extended = bool(flags & FLAG_EXTENDED)
        is_error = bool(flags & FLAG_ERROR)
        if is_fd:
            valid = not is_remote and dlc == data_len and data_len in _FD_VALID_LENGTHS
        elif is_remote:
            valid = data_len == 0 and dlc <= CLASSIC_MAX_DATA_BYTES and not flags & (FLAG_BRS | FLAG_ESI)
        else:
            valid = dlc == data_len <= CLASSIC_MAX_DATA_BYTES and not flags & (FLAG_BRS | FLAG_ESI)
        if valid:
            if is_extended or is_error:
                valid = arbitration_id < _EXTENDED_ID_LIMIT
            else:
                valid = arbitration_id < _STANDARD_ID_LIMIT
        if not valid or not math.isfinite(timestamp):
            self.rx_rejected += 1
            return None

        is_rx = self._admit(sender_id, seq)
        if is_rx is None:
            return None
        return can.Message(
            timestamp=timestamp,
            arbitration_id=arbitration_id,
            is_extended_id=is_extended,
            is_remote_frame=is_remote,
            is_error_frame=is_error,
            is_fd=is_fd,
            bitrate_switch=bool(flags & FLAG_BRS),
            error_state_indicator=bool(flags & FLAG_ESI),
            dlc=dlc,
            data=datagram[HEADER.size:],
            channel=self.channel,
            is_rx=is_rx,
        )

    def _admit(self, sender_id: int, seq: int) -> bool | None:
        """Note frame ``seq`` of ``sender_id`` (and any gap before it). None: our own echo, not
        delivered (receive_own_messages off); else the frame counts as delivered and the value
        is its ``is_rx`` (False for our own)."""
        highest = self._rx_highest_seq.get(sender_id, 0)
        if seq > highest:
            self.rx_gaps += seq - highest - 1
            self._rx_highest_seq[sender_id] = seq
        own = sender_id == self.sender_id
        if own and not self.receive_own_messages:
            return None
        self.rx_count += 1
        return not own

    def _recv_datagram(self, timeout: float | None, deadline: float | None) -> bytes | None:
        """One datagram, waiting at most until ``deadline`` (monotonic s); None on timeout."""
        if not self._open:
            raise can.CanOperationError("udp_loopback bus is shut down")
        while True:
            try:
                return self._sock.recv(_MAX_DATAGRAM_BYTES)
            except BlockingIOError:
                pass
            except OSError as exc:
                raise can.CanOperationError(f"udp_loopback receive failed: {exc}") from exc
            if timeout is None:
                wait_s = None
            else:
                wait_s = deadline - time.monotonic()
                if wait_s <= 0.0:
                    return None
            readable, _, _ = select.select([self._sock], [], [], wait_s)
            if not readable:
                return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            datagram = self._recv_datagram(timeout, deadline)
            if datagram is None:
                return None, False
            msg = self._parse(datagram)
            if msg is not None:
                return msg, False

    def rx_count_from(self, sender_id: int) -> int:
        """Frames received so far from ``sender_id``, by the highest sequence number seen."""
        return self._rx_highest_seq.get(sender_id, 0)

    def recv_until(self, sender_id: int, count: int, timeout_s: float) -> list[can.Message]:
        """Receive until frames 1..``count`` of ``sender_id`` have arrived (or been skipped).

        Returns every frame delivered meanwhile, from any sender, in arrival order (filters
        apply). Raises TimeoutError if ``timeout_s`` of wall time passes first.
        """
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        if timeout_s < 0:
            raise ValueError(f"timeout_s must be >= 0, got {timeout_s}")
        received: list[can.Message] = []
        deadline = time.monotonic() + timeout_s
        highest = self._rx_highest_seq
        while highest.get(sender_id, 0) < count:
            datagram = self._recv_datagram(timeout_s, deadline)
            if datagram is None:
                raise TimeoutError(
                    f"udp_loopback port {self.port}: got {highest.get(sender_id, 0)} of {count} frames "
                    f"from sender {sender_id:#010x} within {timeout_s} s"
                )
            msg = self._parse(datagram)
            if msg is not None and self._matches_filters(msg):
                received.append(msg)
        return received

    def drain(self) -> list[can.Message]:
        """Every frame already queued in the socket, without blocking (filters apply)."""
        if not self._open:
            raise can.CanOperationError("udp_loopback bus is shut down")
        received: list[can.Message] = []
        recv = self._sock.recv
        while True:
            try:
                datagram = recv(_MAX_DATAGRAM_BYTES)
            except BlockingIOError:
                return received
            except OSError as exc:
                raise can.CanOperationError(f"udp_loopback receive failed: {exc}") from exc
            msg = self._parse(datagram)
            if msg is not None and self._matches_filters(msg):
                received.append(msg)

    # ---- housekeeping ---------------------------------------------------------------------

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if getattr(self, "_open", False):
            self._open = False
            self._sock.close()
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        # Any free port is a channel; there is nothing to discover.
        return []
