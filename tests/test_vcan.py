"""Tests of the loopback UDP virtual CAN bus (sitl.vcan.udp_bus.LoopbackUdpBus)."""

from __future__ import annotations

import math
import socket
import struct
import time

import can
import pytest

from sitl.vcan import LoopbackUdpBus
from sitl.vcan.udp_bus import BROADCAST_ADDRESS, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE, HEADER, MAGIC, VERSION

from .vcan_ports import port  # noqa: F401 (a fixture)

BURST_FRAMES = 5000
# Kernel memory charged per queued small datagram on loopback is well under this.
KERNEL_BYTES_PER_DATAGRAM = 1024
RECV_TIMEOUT_S = 2.0
SHORT_TIMEOUT_S = 0.05




@pytest.fixture
def pair(port: int):
    a = LoopbackUdpBus(port)
    b = LoopbackUdpBus(port)
    yield a, b
    a.shutdown()
    b.shutdown()


def raw_sender() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    return sock


def datagram(
    sender_id: int = 0xABCDEF01,
    seq: int = 1,
    flags: int = FLAG_EXTENDED,
    arbitration_id: int = 0x1404060A,
    data: bytes = b"\x01\x02",
    dlc: int | None = None,
    timestamp: float = 3.25,
    magic: bytes = MAGIC,
    version: int = VERSION,
) -> bytes:
    dlc = len(data) if dlc is None else dlc
    return HEADER.pack(magic, version, flags, sender_id, seq, timestamp, arbitration_id, dlc) + data


def test_frames_cross_both_ways_with_sender_timestamps(pair) -> None:
    a, b = pair
    a.send(can.Message(arbitration_id=0x1404060A, data=b"\xe8\x0c\xc3\x80\xc7", is_extended_id=True, timestamp=12.5))
    b.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False, timestamp=0.125))

    got_b = b.recv_until(a.sender_id, 1, RECV_TIMEOUT_S)
    got_a = a.recv_until(b.sender_id, 1, RECV_TIMEOUT_S)

    assert len(got_b) == 1 and len(got_a) == 1
    msg = got_b[0]
    assert (msg.arbitration_id, msg.is_extended_id, bytes(msg.data), msg.dlc) == (
        0x1404060A, True, b"\xe8\x0c\xc3\x80\xc7", 5)
    assert msg.timestamp == 12.5
    assert msg.channel == str(a.port) and msg.is_rx
    back = got_a[0]
    assert (back.arbitration_id, back.is_extended_id, bytes(back.data), back.timestamp) == (
        0x123, False, b"\x01", 0.125)


def test_own_frames_are_not_received_by_default(pair) -> None:
    a, b = pair
    a.send(can.Message(arbitration_id=1, data=b"x", is_extended_id=True, timestamp=1.0))
    b.recv_until(a.sender_id, 1, RECV_TIMEOUT_S)
    # a saw its own frame arrive (its sequence count moves) but does not deliver it.
    assert a.recv_until(a.sender_id, 1, RECV_TIMEOUT_S) == []
    assert a.rx_count_from(a.sender_id) == 1
    assert a.recv(timeout=0.0) is None


def test_receive_own_messages_delivers_echo_marked_tx(port: int) -> None:
    with LoopbackUdpBus(port, receive_own_messages=True) as bus:
        bus.send(can.Message(arbitration_id=7, data=b"ab", is_extended_id=True, timestamp=2.0))
        echo = bus.recv_until(bus.sender_id, 1, RECV_TIMEOUT_S)
    assert len(echo) == 1 and bytes(echo[0].data) == b"ab" and not echo[0].is_rx


def test_burst_of_5000_frames_arrives_complete_and_in_order(pair) -> None:
    a, b = pair
    if b.rcvbuf_bytes < BURST_FRAMES * KERNEL_BYTES_PER_DATAGRAM:
        pytest.skip(f"kernel granted only {b.rcvbuf_bytes} B of receive buffer (net.core.rmem_max)")
    for i in range(BURST_FRAMES):
        a.send(can.Message(arbitration_id=i, data=i.to_bytes(4, "little"), is_extended_id=True, timestamp=1.0 + i))
    got = [m for m in b.recv_until(a.sender_id, a.tx_count, RECV_TIMEOUT_S)]
    assert a.tx_count == BURST_FRAMES
    assert [m.arbitration_id for m in got] == list(range(BURST_FRAMES))
    assert [int.from_bytes(m.data, "little") for m in got] == list(range(BURST_FRAMES))
    assert got[-1].timestamp == float(BURST_FRAMES)
    assert b.rx_gaps == 0 and b.rx_count_from(a.sender_id) == BURST_FRAMES


def test_recv_until_collects_all_senders_and_stops_at_count(port: int) -> None:
    a, b, c = LoopbackUdpBus(port), LoopbackUdpBus(port), LoopbackUdpBus(port)
    try:
        b.send(can.Message(arbitration_id=0x10, is_extended_id=True, timestamp=1.0))
        for k in range(3):
            a.send(can.Message(arbitration_id=0x20 + k, is_extended_id=True, timestamp=1.0))
        got = c.recv_until(a.sender_id, 2, RECV_TIMEOUT_S)
        assert [m.arbitration_id for m in got] == [0x10, 0x20, 0x21]
        assert c.rx_count_from(a.sender_id) == 2 and c.rx_count_from(b.sender_id) == 1
        assert c.recv_until(a.sender_id, 2, RECV_TIMEOUT_S) == []  # already there
        assert [m.arbitration_id for m in c.recv_until(a.sender_id, 3, RECV_TIMEOUT_S)] == [0x22]
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_recv_until_times_out(pair) -> None:
    a, b = pair
    a.send(can.Message(arbitration_id=1, is_extended_id=True, timestamp=1.0))
    with pytest.raises(TimeoutError):
        b.recv_until(a.sender_id, 2, SHORT_TIMEOUT_S)
    assert b.rx_count_from(a.sender_id) == 1


def test_drain_returns_queued_frames_without_blocking(pair) -> None:
    a, b = pair
    assert b.drain() == []
    for k in range(4):
        a.send(can.Message(arbitration_id=k, is_extended_id=True, timestamp=1.0))
    a.send(can.Message(arbitration_id=99, is_extended_id=True, timestamp=1.0))
    b.recv_until(a.sender_id, 1, RECV_TIMEOUT_S)  # first frame taken here
    # The kernel hands a broadcast to every bound socket in one pass, so once a has its own
    # echo of the last frame, b's copy is queued too.
    a.recv_until(a.sender_id, a.tx_count, RECV_TIMEOUT_S)
    drained = b.drain()
    assert [m.arbitration_id for m in drained] == [1, 2, 3, 99]
    assert b.drain() == []


def test_malformed_datagrams_are_counted_and_dropped(port: int) -> None:
    bad = [
        b"\x00" * 5,                                              # shorter than the header
        datagram(magic=b"XCAN"),                                  # wrong magic
        datagram(version=VERSION + 1),                            # unknown version
        datagram(data=b"123456789"),                              # 9 bytes on classic CAN
        datagram(data=b"1234", dlc=3),                            # dlc disagrees with length
        datagram(flags=FLAG_EXTENDED | 0x80),                     # unknown flag
        datagram(arbitration_id=1 << 29),                         # > 29-bit id
        datagram(flags=0, arbitration_id=0x800),                  # > 11-bit standard id
        datagram(timestamp=math.nan),                             # no usable time
        datagram(seq=0),                                          # sequence numbers start at 1
        datagram(flags=FLAG_EXTENDED | FLAG_REMOTE, data=b"\x01"),  # remote frame with data
        datagram(flags=FLAG_EXTENDED | FLAG_FD, data=b"0123456789"),  # 10 is not an FD length
    ]
    good = datagram(seq=1, data=b"\xaa")
    with LoopbackUdpBus(port) as bus, raw_sender() as raw:
        for d in bad:
            raw.sendto(d, (BROADCAST_ADDRESS, port))
        raw.sendto(good, (BROADCAST_ADDRESS, port))
        got = bus.recv(timeout=RECV_TIMEOUT_S)
        assert got is not None and bytes(got.data) == b"\xaa" and got.timestamp == 3.25
        assert bus.rx_rejected == len(bad)
        assert bus.recv(timeout=0.0) is None


def test_sequence_gaps_are_counted(port: int) -> None:
    with LoopbackUdpBus(port) as bus, raw_sender() as raw:
        for seq in (1, 2, 5):
            raw.sendto(datagram(sender_id=77, seq=seq), (BROADCAST_ADDRESS, port))
        got = bus.recv_until(77, 5, RECV_TIMEOUT_S)
    assert len(got) == 3
    assert bus.rx_count_from(77) == 5 and bus.rx_gaps == 2


def test_python_can_finds_the_backend_by_entry_point(port: int) -> None:
    with (can.Bus(interface="udp_loopback", channel=port) as rx,
          can.Bus(interface="udp_loopback", channel=str(port)) as tx):
        assert isinstance(rx, LoopbackUdpBus) and isinstance(tx, LoopbackUdpBus)
        tx.send(can.Message(arbitration_id=0x42, data=b"\x01\x02\x03", is_extended_id=True, timestamp=5.5))
        msg = rx.recv(timeout=RECV_TIMEOUT_S)
    assert msg is not None and msg.arbitration_id == 0x42 and msg.timestamp == 5.5


def test_zero_timestamp_is_stamped_with_host_time_at_send(pair) -> None:
    a, b = pair
    a.send(can.Message(arbitration_id=1, is_extended_id=True, timestamp=0.0))
    (msg,) = b.recv_until(a.sender_id, 1, RECV_TIMEOUT_S)
    assert abs(msg.timestamp - time.time()) < 60.0


def test_fd_and_remote_frames_round_trip(pair) -> None:
    a, b = pair
    a.send(can.Message(arbitration_id=0x100, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                       is_extended_id=True, timestamp=1.0))
    a.send(can.Message(arbitration_id=0x101, dlc=3, is_remote_frame=True, is_extended_id=False, timestamp=1.0))
    fd, remote = b.recv_until(a.sender_id, 2, RECV_TIMEOUT_S)
    assert fd.is_fd and fd.bitrate_switch and bytes(fd.data) == bytes(range(64)) and fd.dlc == 64
    assert remote.is_remote_frame and remote.dlc == 3 and not remote.is_extended_id


def test_filters_apply_to_recv_until(port: int) -> None:
    only_0x20 = [{"can_id": 0x20, "can_mask": 0xFF, "extended": True}]
    with LoopbackUdpBus(port) as tx, LoopbackUdpBus(port, can_filters=only_0x20) as rx:
        tx.send(can.Message(arbitration_id=0x10, is_extended_id=True, timestamp=1.0))
        tx.send(can.Message(arbitration_id=0x20, is_extended_id=True, timestamp=1.0))
        got = rx.recv_until(tx.sender_id, 2, RECV_TIMEOUT_S)
    assert [m.arbitration_id for m in got] == [0x20]


@pytest.mark.parametrize("channel", ["vcan0", 0, 70000, "", None, True])
def test_bad_channel_is_a_value_error(channel) -> None:
    with pytest.raises(ValueError):
        LoopbackUdpBus(channel)


@pytest.mark.parametrize(
    "msg",
    [
        can.Message(arbitration_id=1 << 29, is_extended_id=True),
        can.Message(arbitration_id=0x800, is_extended_id=False),
        can.Message(arbitration_id=1, data=b"123456789", is_extended_id=True),
        can.Message(arbitration_id=1, data=b"0123456789", is_fd=True, is_extended_id=True),
    ],
)
def test_bad_frames_are_refused_at_send(port: int, msg: can.Message) -> None:
    with LoopbackUdpBus(port) as bus:
        with pytest.raises(ValueError):
            bus.send(msg)
        assert bus.tx_count == 0


def test_shut_down_bus_refuses_io(port: int) -> None:
    bus = LoopbackUdpBus(port)
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, is_extended_id=True))
    with pytest.raises(can.CanOperationError):
        bus.recv(timeout=0.0)
    bus.shutdown()  # twice is harmless


def test_header_layout_is_fixed_little_endian() -> None:
    # The wire format other tools depend on: 27-byte header, little endian.
    assert HEADER.size == 27
    packed = datagram(sender_id=1, seq=2, arbitration_id=3, data=b"", timestamp=1.0)
    assert packed[:4] == MAGIC and packed[4] == VERSION
    assert struct.unpack_from("<IId", packed, 6) == (1, 2, 1.0)


def test_kernel_echo_filter_drops_only_our_own_frames(port: int) -> None:
    a = can.Bus(interface="udp_loopback", channel=port, drop_own_in_kernel=True)
    b = can.Bus(interface="udp_loopback", channel=port, drop_own_in_kernel=True)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    try:
        if not a.kernel_echo_filter:
            pytest.skip("this kernel has no socket filters")
        a.send(can.Message(arbitration_id=7, is_extended_id=True, timestamp=1.0))
        b.send(can.Message(arbitration_id=8, is_extended_id=True, timestamp=1.0))
        raw.sendto(b"\x00" * 5, ("127.255.255.255", port))  # too short to carry a sender id
        got = a.recv_until(b.sender_id, 1, RECV_TIMEOUT_S)
        assert [m.arbitration_id for m in got] == [8]       # b's frame, not our own
        # loopback delivery happens inside sendto, so the garbage is queued by now and still
        # reaches the parser, which counts it
        assert a.drain() == [] and a.rx_rejected == 1
        assert a.rx_count_from(a.sender_id) == 0
    finally:
        raw.close()
        a.shutdown()
        b.shutdown()


def test_extended_data_frame_parses_to_the_full_message(port: int) -> None:
    # The fast path for DroneCAN's frames gives the Message the general path builds.
    with LoopbackUdpBus(port) as bus:
        for seq, data in enumerate((b"", b"\x01", b"12345678"), start=1):
            got = bus._parse(datagram(seq=seq, data=data))
            want = can.Message(timestamp=3.25, arbitration_id=0x1404060A, is_extended_id=True, is_remote_frame=False,
                               is_error_frame=False, is_fd=False, bitrate_switch=False, error_state_indicator=False,
                               dlc=len(data), data=data, channel=bus.channel, is_rx=True)
            assert got is not None and got.equals(want)
            assert (got.channel, got.is_rx, type(got.data)) == (want.channel, want.is_rx, type(want.data))
        assert bus.rx_count == 3 and bus.rx_count_from(0xABCDEF01) == 3
