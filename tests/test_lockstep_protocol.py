"""Lockstep frames round-trip and malformed ones are refused."""

import math
import socket
import struct

import pytest

from messages import lockstep as ls
from messages.coord_reject import COORD_REJECT_REASONS, counts_by_reason


def roundtrip(frame: bytes):
    return ls.decode(frame[4:])


def test_tick_roundtrip():
    t = ls.Tick(7, 1_230_000, 99, 12, (ls.PositionSample(1_220_000, north_m=1.5, east_m=-2.25),
                                       ls.HeadingSample(1_225_000, heading_rad=0.5),
                                       ls.SurgeSpeedSample(1_226_000, surge_speed_m_s=0.48),
                                       ls.YawRateSample(1_227_000, yaw_rate_rad_s=-0.03)))
    assert roundtrip(ls.encode_tick(t)) == t


def test_each_reading_decodes_to_its_own_named_fields():
    t = ls.Tick(1, 2, 3, 4, (ls.PositionSample(10, north_m=3.0, east_m=-4.0), ls.YawRateSample(11, yaw_rate_rad_s=0.2)))
    pos, rate = roundtrip(ls.encode_tick(t)).readings
    assert isinstance(pos, ls.PositionSample) and (pos.t_us, pos.north_m, pos.east_m) == (10, 3.0, -4.0)
    assert isinstance(rate, ls.YawRateSample) and rate.yaw_rate_rad_s == 0.2


def test_reading_wire_layout_is_kind_time_and_two_doubles():
    """The typed samples keep the wire of protocol version 2: kind u8, t_us u64, two f64."""
    frame = ls.encode_tick(ls.Tick(1, 2, 3, 4, (ls.PositionSample(1_000, north_m=1.25, east_m=-0.5),
                                                ls.HeadingSample(2_000, heading_rad=0.75))))
    header = struct.calcsize("<IBIQIIH")
    reading = struct.Struct("<BQdd")
    first = reading.unpack_from(frame, header)
    second = reading.unpack_from(frame, header + reading.size)
    assert first == (ls.SENSOR_POSITION, 1_000, 1.25, -0.5)
    assert second == (ls.SENSOR_HEADING, 2_000, 0.75, 0.0)


def test_unknown_sensor_kind_is_a_protocol_error():
    frame = bytearray(ls.encode_tick(ls.Tick(1, 2, 3, 4, (ls.HeadingSample(5, heading_rad=0.1),))))
    frame[4 + struct.calcsize("<BIQIIH")] = 99  # the reading's kind byte
    with pytest.raises(ls.ProtocolError, match="sensor kind 99"):
        ls.decode(bytes(frame[4:]))


def test_done_roundtrip():
    d = ls.Done(3, 41, ls.Belief(1.0, 2.0, 0.1, 0.5, 10.0, 400.0, -0.2, ls.MISSION_ACTIVE))
    assert roundtrip(ls.encode_done(d)) == d


def test_tick_and_done_carry_acoustic_modem_frames():
    t = ls.Tick(8, 2_000_000, 99, 12, (ls.YawRateSample(1_990_000, yaw_rate_rad_s=0.01),),
                (ls.ModemRx(1_950_000, b"\xfd\x08frame one"), ls.ModemRx(1_960_000, b"")),
                ls.ModemStatus(queue_len=2, sent=10, dropped=1))
    assert roundtrip(ls.encode_tick(t)) == t
    d = ls.Done(4, 41, ls.Belief(), (b"\xfd\x08abc", b"second"))
    assert roundtrip(ls.encode_done(d)) == d


def _cut_after(payload: bytes, marker: bytes, extra: int = 0) -> bytes:
    return payload[:payload.index(marker) + len(marker) + extra]


@pytest.mark.parametrize("payload", [
    ls.encode_done(ls.Done(1, 1, ls.Belief(), (b"abcdef",)))[4:-1],           # optical tx count missing
    _cut_after(ls.encode_done(ls.Done(1, 1, ls.Belief(), (b"abcdef",)))[4:], b"abcdef"[:3]),  # frame cut short
    _cut_after(ls.encode_tick(ls.Tick(1, 2, 3, 4, (), (ls.ModemRx(5, b"xyz"),)))[4:], b"xyz", 3),  # status cut
])
def test_truncated_modem_frames_raise_protocol_error(payload):
    with pytest.raises(ls.ProtocolError):
        ls.decode(payload)


OPTICAL_BELIEF = ls.Belief(1.0, 2.0, 0.1, 0.5, 10.0, 400.0, -0.2, ls.MISSION_ACTIVE, optical_partner=2,
                           align_state=3, files_completed=4, bytes_delivered=5_000_000_000,
                           bytes_corrupted=6, bytes_lost=7, resumes=8)


def test_tick_and_done_carry_the_optical_modem_and_the_optical_belief():
    t = ls.Tick(9, 3_000_000, 99, 12, (), (ls.ModemRx(2_950_000, b"acoustic"),),
                ls.ModemStatus(1, 2, 3),
                optical_rx=(ls.ModemRx(2_990_000, b"\xfd" + bytes(range(200))), ls.ModemRx(2_992_300, b"x")),
                optical_power=(ls.OpticalPower(2_950_000, -33.4), ls.OpticalPower(3_000_000, -60.0)),
                optical_status=ls.ModemStatus(queue_len=5, sent=600, dropped=7))
    assert roundtrip(ls.encode_tick(t)) == t
    d = ls.Done(5, 41, OPTICAL_BELIEF, (b"acoustic",), (b"optical one", b"optical two"))
    assert roundtrip(ls.encode_done(d)) == d


def test_todays_callers_need_not_know_the_optical_fields():
    d = roundtrip(ls.encode_done(ls.Done(6, 1, ls.Belief(1.0, 2.0, 0.1, 0.5, 10.0, 400.0, -0.2, ls.MISSION_ACTIVE),
                                         (b"a",))))
    assert d.optical_tx == () and d.belief.optical_partner == 0 and d.belief.resumes == 0
    t = roundtrip(ls.encode_tick(ls.Tick(1, 2, 3, 4, ())))
    assert (t.optical_rx, t.optical_power, t.optical_status) == ((), (), ls.ModemStatus())


def test_non_finite_optical_power_is_refused():
    good = ls.encode_tick(ls.Tick(1, 2, 3, 4, (), optical_power=(ls.OpticalPower(5, -40.0),)))[4:]
    for bad in (math.nan, math.inf, -math.inf):
        payload = good.replace(struct.pack("<d", -40.0), struct.pack("<d", bad))
        with pytest.raises(ls.ProtocolError, match="optical power"):
            ls.decode(payload)


def test_optical_belief_fields_out_of_range_are_refused_when_encoding():
    for bad in (ls.Belief(optical_partner=256), ls.Belief(align_state=-1), ls.Belief(resumes=2 ** 32)):
        with pytest.raises(ValueError, match="optical"):
            ls.encode_done(ls.Done(1, 1, bad))


def test_an_older_peer_is_refused_at_hello():
    hello = bytearray(ls.encode_hello(ls.Hello(5, 1234, 50_000))[4:])
    hello[1] = ls.PROTOCOL_VERSION - 1
    with pytest.raises(ls.ProtocolError, match="version"):
        ls.decode(bytes(hello))


def test_hello_and_bye():
    h = ls.Hello(5, 1234, 50_000)
    assert roundtrip(ls.encode_hello(h)) == h
    assert roundtrip(ls.encode_bye()) is None


@pytest.mark.parametrize("payload", [b"", b"\x09", ls.encode_tick(ls.Tick(1, 2, 3, 4, ()))[4:-1],
                                     ls.encode_done(ls.Done(1, 1, ls.Belief()))[4:] + b"x"])
def test_malformed_frames_raise_protocol_error(payload):
    with pytest.raises(ls.ProtocolError):
        ls.decode(payload)


def test_framed_socket_reassembles_split_frames():
    a, b = socket.socketpair()
    fb = ls.FramedSocket(b)
    frame = ls.encode_tick(ls.Tick(1, 2, 3, 4, (ls.PositionSample(2, north_m=3.0, east_m=4.0),)))
    a.sendall(frame[:5])
    a.sendall(frame[5:] + ls.encode_bye())
    assert isinstance(fb.recv(), ls.Tick)
    assert fb.recv() is None
    a.close()
    with pytest.raises(ls.PeerClosed):
        fb.recv()


def test_done_carries_the_coordination_refusals_by_reason():
    counts = tuple(range(1, len(COORD_REJECT_REASONS) + 1))
    d = roundtrip(ls.encode_done(ls.Done(7, 1, ls.Belief(coord_rejected=counts))))
    assert counts_by_reason(d.belief.coord_rejected)["replayed"] == 1 + COORD_REJECT_REASONS.index("replayed")
    assert ls.Belief().coord_rejected == (0,) * len(COORD_REJECT_REASONS)
    for bad in ((1, 2), (-1,) * len(COORD_REJECT_REASONS)):
        with pytest.raises(ValueError, match="coord_rejected"):
            ls.encode_done(ls.Done(1, 1, ls.Belief(coord_rejected=bad)))
