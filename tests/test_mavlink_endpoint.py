"""Tests of autopilot.mavlink.endpoint: UDP transport on loopback, robust parsing, signing both
ways against a pymavlink GCS-side MAVLink object, and the .tlog (read back by pymavlink and by
python -m messages.mavlogdump).

The GCS side uses the real clock for its signing timestamp, as mavutil.setup_signing does;
the vehicle side only ever sees the simulated time passed in.
"""

import random
import select
import socket
import time

import pytest

from autopilot.mavlink import endpoint as ep_mod
from autopilot.mavlink.endpoint import MavlinkEndpoint, allow_heartbeat_and_radio_status
from messages import ports
from messages.dialect import load

mav = load()

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
GCS_SYS, GCS_COMP = 255, 190
WAIT_S = 2.0


# ----------------------------------------------------------------- helpers
class Gcs:
    """A ground station: a UDP socket on loopback and a pymavlink MAVLink object."""

    def __init__(self, key=None, link_id=1, allow_unsigned=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(WAIT_S)
        self.mav = mav.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.mav.robust_parsing = True
        if key is not None:
            # What mavutil.setup_signing does: real-clock timestamp in 10 us since 2015.
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.allow_unsigned_callback = allow_unsigned
            self.mav.signing.timestamp = int((time.time() - ep_mod.SIGNING_EPOCH_UNIX_S) * 100_000)

    @property
    def address(self):
        return self.sock.getsockname()

    def frame(self, msg, **kw):
        data = msg.pack(self.mav, **kw)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def send(self, ep, msg, **kw):
        data = self.frame(msg, **kw)
        self.sock.sendto(data, ep.local_address)
        return data

    def send_raw(self, ep, data):
        self.sock.sendto(data, ep.local_address)

    def recv_raw(self):
        data, _ = self.sock.recvfrom(65535)
        return data

    def recv(self):
        """Parse one datagram; return (valid messages, bad-data objects)."""
        out = self.mav.parse_buffer(self.recv_raw()) or []
        good = [m for m in out if m.get_type() != "BAD_DATA"]
        return good, [m for m in out if m.get_type() == "BAD_DATA"]

    def close(self):
        self.sock.close()


def heartbeat():
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, 3)


def command_long():
    return mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def pump(ep, now_us, expect=1):
    """Receive until ``expect`` messages arrived or the socket stays quiet for WAIT_S."""
    msgs = []
    while True:
        readable, _, _ = select.select([ep.fileno()], [], [], WAIT_S if len(msgs) < expect else 0)
        if not readable:
            return msgs
        msgs += ep.receive(now_us)


@pytest.fixture
def gcs():
    g = Gcs()
    yield g
    g.close()


@pytest.fixture
def listener():
    """A GCS listening where the vehicle streams telemetry (stands in for 127.0.0.1:14550)."""
    g = Gcs()
    yield g
    g.close()


@pytest.fixture
def make_ep(listener):
    made = []

    def make(system_id=1, **kw):
        kw.setdefault("bind_address", ("127.0.0.1", 0))
        kw.setdefault("gcs_address", listener.address)
        e = MavlinkEndpoint(system_id, **kw)
        made.append(e)
        return e

    yield make
    for e in made:
        e.close()


# -------------------------------------------------------------- transport
def test_default_bind_is_loopback_port_base_plus_system_id():
    e = MavlinkEndpoint(201, gcs_address=None)
    try:
        assert e.local_address == ("127.0.0.1", ports.MAVLINK_PORT_BASE + 201)
    finally:
        e.close()
    assert ep_mod.GCS_ADDRESS == ("127.0.0.1", ports.GCS_PORT)


@pytest.mark.parametrize("address", [("0.0.0.0", 0), ("8.8.8.8", 0), ("localhost", 0), "nope"])
def test_refuses_to_bind_anything_but_loopback(address):
    with pytest.raises(ValueError):
        MavlinkEndpoint(1, bind_address=address)


def test_rejects_bad_ids_and_keys():
    for kw in ({"system_id": 0}, {"system_id": 256}, {"system_id": 1, "link_id": 256},
               {"system_id": 1, "signing_key": b"short"}):
        with pytest.raises(ValueError):
            MavlinkEndpoint(bind_address=("127.0.0.1", 0), **kw)


def test_reply_goes_to_the_sender_and_to_the_gcs_address(make_ep, gcs, listener):
    e = make_ep(system_id=3)
    gcs.send(e, heartbeat())
    [m] = pump(e, 1_000_000)
    assert m.get_type() == "HEARTBEAT" and m.get_srcSystem() == GCS_SYS
    assert e.peers == {gcs.address: 1_000_000}
    e.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, 0, 0, 3, 3), 1_100_000)
    for station in (gcs, listener):
        [got], bad = station.recv()
        assert not bad
        assert got.get_type() == "HEARTBEAT" and got.get_srcSystem() == 3
        assert got.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1
        assert got.get_msgbuf()[0] == mav.PROTOCOL_MARKER_V2
    assert (e.counters.rx_frames, e.counters.tx_frames, e.counters.tx_datagrams) == (1, 1, 2)
    assert e.link_age_us(1_500_000) == 500_000


def test_gcs_that_is_also_a_peer_gets_each_frame_once(make_ep, listener):
    e = make_ep()
    listener.send(e, heartbeat())
    pump(e, 0)
    e.send(heartbeat(), 0)
    assert e.counters.tx_datagrams == 1


def test_sequence_numbers_advance_per_frame(make_ep, listener):
    e = make_ep()
    for i in range(3):
        e.send(heartbeat(), i)
    seqs = [listener.recv()[0][0].get_seq() for _ in range(3)]
    assert seqs == [0, 1, 2]


def test_several_frames_in_one_datagram_are_all_returned(make_ep, gcs):
    e = make_ep()
    data = b"".join(gcs.frame(heartbeat()) for _ in range(3)) + gcs.frame(command_long())
    gcs.send_raw(e, data)
    msgs = pump(e, 0, expect=4)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] * 3 + ["COMMAND_LONG"]
    assert e.counters.rx_datagrams == 1 and e.counters.rx_frames == 4


def test_no_peer_means_only_the_gcs_address_and_link_age_unknown(make_ep, listener):
    e = make_ep()
    assert e.link_age_us(0) is None
    e.send(heartbeat(), 0)
    assert listener.recv()[0][0].get_type() == "HEARTBEAT"


# ------------------------------------------------------------- malformed
def malformed_cases(gcs):
    good = gcs.frame(heartbeat())
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(gcs.frame(heartbeat()))
    unknown_id = 0xFFFFF0
    assert unknown_id not in mav.mavlink_map
    unknown[7:10] = unknown_id.to_bytes(3, "little")
    rng = random.Random(3)
    garbage = bytes(rng.randrange(256) for _ in range(200))
    bad_flags = bytearray(gcs.frame(heartbeat()))
    bad_flags[2] = 0x80  # an incompat flag nobody defined
    return {"truncated": good[:-3], "bad_crc": bytes(bad_crc), "unknown_id": bytes(unknown),
            "random": garbage, "bad_incompat_flags": bytes(bad_flags)}


@pytest.mark.parametrize("case", ["truncated", "bad_crc", "unknown_id", "random", "bad_incompat_flags"])
def test_malformed_datagram_is_counted_never_raises_and_stream_recovers(make_ep, gcs, case):
    e = make_ep()
    gcs.send_raw(e, malformed_cases(gcs)[case])
    assert pump(e, 0, expect=0) == []
    assert e.counters.rx_malformed >= 1
    assert e.counters.rx_frames == 0
    assert e.peers == {}  # a sender of garbage is not someone we reply to
    # The next good datagram from the same peer parses normally.
    gcs.send(e, heartbeat())
    assert [m.get_type() for m in pump(e, 0)] == ["HEARTBEAT"]


def test_garbage_before_a_frame_in_one_datagram_costs_only_the_garbage(make_ep, gcs):
    e = make_ep()
    garbage = bytes(b for b in range(256) if b not in (mav.PROTOCOL_MARKER_V1, mav.PROTOCOL_MARKER_V2))[:40]
    gcs.send_raw(e, garbage + gcs.frame(command_long()))
    assert [m.get_type() for m in pump(e, 0)] == ["COMMAND_LONG"]
    assert e.counters.rx_malformed == 1


def test_bad_datagram_from_one_peer_does_not_corrupt_another(make_ep, gcs):
    e = make_ep()
    other = Gcs()
    try:
        half = gcs.frame(command_long())
        gcs.send_raw(e, half[:8])           # a frame start from peer A ...
        other.send(e, heartbeat())         # ... must not swallow peer B's frame
        gcs.send_raw(e, half[8:])           # nor does A's tail complete anything
        msgs = pump(e, 0)
        assert [(m.get_type(), m.get_srcSystem()) for m in msgs] == [("HEARTBEAT", GCS_SYS)]
        assert list(e.peers) == [other.address]
        assert e.counters.rx_malformed == 2
    finally:
        other.close()


def test_mavlink1_frame_is_accepted_when_unsigned_and_counted(make_ep, gcs, listener):
    e = make_ep()
    data = gcs.send(e, heartbeat(), force_mavlink1=True)
    assert data[0] == mav.PROTOCOL_MARKER_V1
    [m] = pump(e, 0)
    assert m.get_type() == "HEARTBEAT"
    assert e.counters.rx_mavlink1 == 1 and e.counters.rx_frames == 1
    # We still answer in MAVLink 2.
    e.send(heartbeat(), 0)
    assert listener.recv_raw()[0] == mav.PROTOCOL_MARKER_V2


def test_unencodable_message_is_counted_not_raised(make_ep, listener):
    e = make_ep()
    bad = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, 0, 0, -1, 0, 3)  # custom_mode is uint32
    e.send(bad, 0)
    assert e.counters.tx_encode_errors == 1 and e.counters.tx_frames == 0
    e.send(heartbeat(), 0)
    [m], _ = listener.recv()
    assert m.get_seq() == 0  # the failed message did not use a sequence number


# ------------------------------------------------------------- socket errors
def test_sending_when_nobody_listens_does_not_raise(make_ep):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    dead = s.getsockname()
    s.close()
    e = make_ep(gcs_address=dead)
    for t_us in range(0, 50_000, 10_000):
        e.send(heartbeat(), t_us)
        assert e.receive(t_us) == []
    assert e.counters.tx_frames == 5
    assert e.counters.tx_datagrams + e.counters.tx_errors == 5


class RefusingSocket:
    """Stands in for a socket that reports ICMP port-unreachable on every call."""

    def __init__(self):
        self.recv_calls = 0

    def sendto(self, data, address):
        raise ConnectionRefusedError(111, "Connection refused")

    def recvfrom(self, n):
        self.recv_calls += 1
        if self.recv_calls == 1:
            raise ConnectionRefusedError(111, "Connection refused")
        raise BlockingIOError

    def close(self):
        pass


def test_econnrefused_is_swallowed_and_counted_on_send_and_receive(make_ep):
    e = make_ep()
    e._sock.close()
    e._sock = RefusingSocket()
    e.send(heartbeat(), 0)
    assert e.receive(0) == []
    assert e.counters.tx_errors == 1 and e.counters.tx_frames == 1
    assert e.counters.rx_socket_errors == 1


def test_two_vehicles_in_one_process_keep_separate_state(make_ep, gcs, listener):
    e1, e2 = make_ep(system_id=1), make_ep(system_id=2)
    half = gcs.frame(heartbeat())
    gcs.send_raw(e1, half[:5])
    gcs.send(e2, heartbeat())
    assert pump(e1, 0, expect=0) == []
    assert [m.get_type() for m in pump(e2, 0)] == ["HEARTBEAT"]
    for _ in range(2):
        e1.send(heartbeat(), 0)
    e2.send(heartbeat(), 0)
    got = [listener.recv()[0][0] for _ in range(3)]
    assert [(m.get_srcSystem(), m.get_seq()) for m in got] == [(1, 0), (1, 1), (2, 0)]


def test_closed_endpoint_neither_sends_nor_receives(make_ep):
    e = make_ep()
    e.close()
    e.close()
    assert e.receive(0) == []
    e.send(heartbeat(), 0)
    assert e.counters.tx_frames == 0


# ----------------------------------------------------------------- signing
def test_signed_vehicle_and_gcs_with_the_same_key_talk_both_ways(make_ep):
    g = Gcs(key=KEY)
    try:
        e = make_ep(signing_key=KEY, gcs_address=None)
        sent = g.send(e, command_long())
        assert sent[2] & mav.MAVLINK_IFLAG_SIGNED
        [m] = pump(e, 5_000_000)
        assert m.get_type() == "COMMAND_LONG" and m.get_signed() and m.get_link_id() == 1
        e.send(heartbeat(), 5_000_000)
        [reply], bad = g.recv()
        assert not bad and reply.get_type() == "HEARTBEAT"
        assert reply.get_signed()
        assert g.mav.signing.goodsig_count == 1
        assert e.counters.rx_rejected_unsigned == e.counters.rx_rejected_bad_signature == 0
    finally:
        g.close()


def test_signed_vehicle_signs_everything_it_sends(make_ep, listener):
    e = make_ep(signing_key=KEY, link_id=7)
    for i in range(3):
        e.send(heartbeat(), i * 1000)
        raw = listener.recv_raw()
        assert raw[2] & mav.MAVLINK_IFLAG_SIGNED
        assert raw[-13] == 7  # link id in the signature block


def test_signed_vehicle_drops_unsigned_frames(make_ep, gcs):
    e = make_ep(signing_key=KEY)
    gcs.send(e, command_long())
    gcs.send(e, heartbeat())
    gcs.send(e, heartbeat(), force_mavlink1=True)
    assert pump(e, 0, expect=0) == []
    assert e.counters.rx_rejected_unsigned == 3
    assert e.peers == {}


def test_allow_list_lets_unsigned_heartbeat_through_but_never_commands(make_ep, gcs):
    e = make_ep(signing_key=KEY, allow_unsigned=allow_heartbeat_and_radio_status)
    gcs.send(e, heartbeat())
    gcs.send(e, command_long())
    assert [m.get_type() for m in pump(e, 0)] == ["HEARTBEAT"]
    assert e.counters.rx_unsigned_allowed == 1 and e.counters.rx_rejected_unsigned == 1


def test_even_an_allow_everything_callback_cannot_pass_commands_mission_or_param_set(make_ep, gcs):
    e = make_ep(signing_key=KEY, allow_unsigned=lambda msg_id: True)
    for msg in (command_long(),
                mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                mav.MAVLink_mission_count_message(1, 1, 3),
                mav.MAVLink_param_set_message(1, 1, b"MIS_SPEED_M_S", 1.0, mav.MAV_PARAM_TYPE_REAL32)):
        gcs.send(e, msg)
    assert pump(e, 0, expect=0) == []
    assert e.counters.rx_rejected_unsigned == 4


def test_signed_vehicle_drops_frames_signed_with_the_wrong_key(make_ep):
    g = Gcs(key=OTHER_KEY)
    try:
        e = make_ep(signing_key=KEY)
        g.send(e, command_long())
        assert pump(e, 0, expect=0) == []
        assert e.counters.rx_rejected_bad_signature == 1 and e.peers == {}
    finally:
        g.close()


def test_forged_frame_with_a_future_timestamp_does_not_lock_out_the_real_gcs(make_ep):
    real, forger = Gcs(key=KEY, link_id=1), Gcs(key=OTHER_KEY, link_id=1)
    try:
        e = make_ep(signing_key=KEY)
        forger.mav.signing.timestamp = real.mav.signing.timestamp + 10**9
        forger.send(e, command_long())  # same stream (link 1, 255, 190), far-future timestamp
        real.send(e, command_long())
        msgs = pump(e, 0)
        assert [m.get_type() for m in msgs] == ["COMMAND_LONG"] and msgs[0].get_signed()
        assert e.counters.rx_rejected_bad_signature == 1
    finally:
        real.close()
        forger.close()


def test_replayed_signed_frame_is_dropped(make_ep):
    g = Gcs(key=KEY)
    try:
        e = make_ep(signing_key=KEY)
        data = g.send(e, command_long())
        assert len(pump(e, 0)) == 1
        g.send_raw(e, data)
        assert pump(e, 0, expect=0) == []
        assert e.counters.rx_rejected_bad_signature == 1
    finally:
        g.close()


def test_gcs_with_the_wrong_key_drops_the_vehicles_frames(make_ep):
    g = Gcs(key=OTHER_KEY)
    try:
        e = make_ep(signing_key=KEY, gcs_address=g.address)
        e.send(heartbeat(), 0)
        good, bad = g.recv()
        assert good == [] and len(bad) == 1
    finally:
        g.close()


def test_unsigned_vehicle_accepts_signed_frames_as_plain_mavlink2(make_ep):
    g = Gcs(key=KEY)
    try:
        e = make_ep()
        g.send(e, command_long())
        [m] = pump(e, 0)
        assert m.get_type() == "COMMAND_LONG"
        assert e.counters.rx_frames == 1
    finally:
        g.close()


def test_signing_gcs_drops_an_unsigned_vehicle_unless_it_allows_unsigned(make_ep):
    strict = Gcs(key=KEY)
    lenient = Gcs(key=KEY, allow_unsigned=lambda mav_obj, msg_id: msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT)
    try:
        for station, accepted in ((strict, False), (lenient, True)):
            e = make_ep(gcs_address=station.address)
            e.send(heartbeat(), 0)
            good, _ = station.recv()
            assert bool(good) is accepted
    finally:
        strict.close()
        lenient.close()


def signing_timestamp_of(raw):
    return int.from_bytes(raw[-12:-6], "little")


def test_signing_timestamp_is_epoch_plus_sim_time_and_monotonic(make_ep, listener):
    e = make_ep(signing_key=KEY)
    t_us = 3_000_000
    e.send(heartbeat(), t_us)
    first = signing_timestamp_of(listener.recv_raw())
    assert first == ep_mod.SIGNING_SIM_EPOCH_TICKS + t_us // ep_mod.SIGNING_TICK_US
    e.send(heartbeat(), t_us)  # same sim time: still strictly increasing
    e.send(heartbeat(), 0)     # a clock going backwards cannot make it decrease
    stamps = [first] + [signing_timestamp_of(listener.recv_raw()) for _ in range(2)]
    assert stamps[0] < stamps[1] < stamps[2]
    # The date it stands for is 2025-01-01 + sim time.
    unix_s = ep_mod.SIGNING_EPOCH_UNIX_S + first * ep_mod.SIGNING_TICK_US * 1e-6
    assert unix_s == pytest.approx(ep_mod.SIM_EPOCH_UNIX_S + t_us * 1e-6)


def test_signing_timestamp_jumps_past_the_last_valid_peer_timestamp(make_ep):
    g = Gcs(key=KEY)
    try:
        e = make_ep(signing_key=KEY, gcs_address=None)
        sent = g.send(e, heartbeat())
        pump(e, 0)
        e.send(heartbeat(), 0)
        reply = g.recv_raw()
        assert signing_timestamp_of(reply) >= signing_timestamp_of(sent) + 1
    finally:
        g.close()


def test_a_wrongly_signed_frame_does_not_move_the_signing_timestamp(make_ep, listener):
    forger = Gcs(key=OTHER_KEY)
    try:
        e = make_ep(signing_key=KEY)
        forger.send(e, heartbeat())
        pump(e, 0, expect=0)
        e.send(heartbeat(), 0)
        assert signing_timestamp_of(listener.recv_raw()) == ep_mod.SIGNING_SIM_EPOCH_TICKS
    finally:
        forger.close()


def test_real_clock_gcs_drops_vehicle_frames_until_it_has_spoken_first(make_ep):
    """The documented cost of having no clock: before the GCS's first frame the vehicle's
    timestamp is the sim epoch (2025), over a minute behind the GCS's, a "bad new stream"."""
    g = Gcs(key=KEY)
    try:
        e = make_ep(signing_key=KEY, gcs_address=g.address)
        e.send(heartbeat(), 0)
        good, bad = g.recv()
        assert good == [] and len(bad) == 1
        g.send(e, heartbeat())
        pump(e, 0)
        e.send(heartbeat(), 0)
        good, bad = g.recv()
        assert [m.get_type() for m in good] == ["HEARTBEAT"] and not bad
    finally:
        g.close()
