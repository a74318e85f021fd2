"""Fuzzing the vehicle's MAVLink endpoint (autopilot.mavlink.endpoint) over real loopback UDP:
random datagrams, and valid frames (signed with the vehicle's key, with a wrong key, unsigned,
MAVLink 1, several in one datagram) mutated so that they reach the length, CRC, flags and
signature checks behind the parser's first byte.

Each datagram's frames are accepted (returned, counted in rx_frames) or dropped and counted;
every non-empty datagram is counted somewhere; nothing is raised; with signing on, only validly
signed frames and the allow-listed unsigned ones get through; and a dropped datagram changes
nothing: not the peers, not the signing clock, and the real ground station's next frame is
accepted as if nothing had come before (no lock-out, no half frame left in the parser).
"""

from __future__ import annotations

import select
import socket
import time

from hypothesis import given
from hypothesis import strategies as st

from autopilot.mavlink.endpoint import (
    SIGNING_EPOCH_UNIX_S,
    UNSIGNED_ALLOWED_IDS,
    MavlinkEndpoint,
    allow_heartbeat_and_radio_status,
)
from messages.dialect import load
from messages.ports import LOOPBACK_HOST

from .fuzzing import FEW_EXAMPLES, SOME_EXAMPLES, fuzz_settings, mutated, single_bit_flip

mav = load()

KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
GCS_IDS = (255, 190)
#: How long a datagram sent on loopback may take to be readable (it is, at once, on Linux).
ARRIVAL_TIMEOUT_S = 2.0
NOW_US = 5_000_000
SIGNING_TICKS_PER_S = 100_000
RECV_BYTES = 65_535
COUNTED = ("rx_frames", "rx_malformed", "rx_rejected_unsigned", "rx_rejected_bad_signature")


class Sender:
    """A ground station's socket and packer; signs with ``key`` (the real clock, as mavutil does)."""

    def __init__(self, key: bytes | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK_HOST, 0))
        self.packers = {k: self._packer(k) for k in (None, KEY, WRONG_KEY)}
        self.key = key

    @staticmethod
    def _packer(key: bytes | None):
        packer = mav.MAVLink(None, srcSystem=GCS_IDS[0], srcComponent=GCS_IDS[1])
        if key is not None:
            packer.signing.secret_key = key
            packer.signing.sign_outgoing = True
            packer.signing.link_id = 1
            packer.signing.timestamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * SIGNING_TICKS_PER_S)
        return packer

    def frame(self, msg, key: bytes | None, mavlink1: bool = False) -> bytes:
        packer = self.packers[key]
        data = bytes(msg.pack(packer, force_mavlink1=mavlink1))
        packer.seq = (packer.seq + 1) % 256
        return data

    def close(self) -> None:
        self.sock.close()


MESSAGES = (
    lambda f: mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
    lambda f: mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, f, 0, 0, 0, 0, 0, 0),
    lambda f: mav.MAVLink_param_set_message(1, 1, b"SURVEY_FILE_S", f, mav.MAV_PARAM_TYPE_REAL32),
    lambda f: mav.MAVLink_mission_item_int_message(1, 1, 0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                                   0, 0, 0, f, 387000000, -91000000, 0.0),
    lambda f: mav.MAVLink_radio_status_message(1, 2, 3, 4, 5, 6, 7),
    lambda f: mav.MAVLink_file_transfer_protocol_message(0, 1, 1, bytes(251)),
)
#: Which MESSAGES may be packed as MAVLink 1 (ids below 256).
V1_CAPABLE = (0, 1, 2, 4)

recipes = st.tuples(st.integers(0, len(MESSAGES) - 1), st.floats(-1e6, 1e6, width=32),
                    st.sampled_from((KEY, WRONG_KEY, None)), st.booleans())


def _build(sender: Sender, recipe) -> bytes:
    which, value, key, mavlink1 = recipe
    return sender.frame(MESSAGES[which](value), key, mavlink1 and which in V1_CAPABLE)


def _counts(e: MavlinkEndpoint) -> dict[str, int]:
    return {name: getattr(e.counters, name) for name in COUNTED}


def _deliver(sender: Sender, e: MavlinkEndpoint, datagram: bytes) -> list:
    """Send one datagram and receive until the endpoint has read it."""
    seen = e.counters.rx_datagrams
    sender.sock.sendto(datagram, e.local_address)
    out: list = []
    deadline = time.monotonic() + ARRIVAL_TIMEOUT_S
    while e.counters.rx_datagrams == seen:
        assert time.monotonic() < deadline, "the datagram never arrived"
        select.select([e.fileno()], [], [], ARRIVAL_TIMEOUT_S)
        out += e.receive(NOW_US)
    return out


def _checked(sender: Sender, e: MavlinkEndpoint, datagram: bytes) -> list:
    before, peers, clock = _counts(e), dict(e.peers), e.signing_timestamp
    msgs = _deliver(sender, e, datagram)
    after = _counts(e)
    assert after["rx_frames"] - before["rx_frames"] == len(msgs)
    if datagram:
        assert sum(after.values()) > sum(before.values()), "a datagram went uncounted"
    if e.signing_enabled:
        assert all(m.get_signed() or m.get_msgId() in UNSIGNED_ALLOWED_IDS for m in msgs)
    if not msgs:
        assert e.peers == peers and e.signing_timestamp == clock
    return msgs


def _probe_is_accepted(sender: Sender, e: MavlinkEndpoint) -> None:
    msg = MESSAGES[1](1.0)
    msgs = _deliver(sender, e, sender.frame(msg, sender.key))
    assert [(m.get_type(), m.param1) for m in msgs] == [("COMMAND_LONG", 1.0)]


def _endpoint(key: bytes | None) -> MavlinkEndpoint:
    e = MavlinkEndpoint(1, bind_address=(LOOPBACK_HOST, 0), gcs_address=None, signing_key=key,
                        allow_unsigned=allow_heartbeat_and_radio_status if key else None)
    assert e.receive(NOW_US) == []  # the signing clock moves to the simulated time before any input
    return e


def _run(key: bytes | None, data) -> None:
    sender = Sender(key)
    e = _endpoint(key)
    try:
        for _ in range(data.draw(st.integers(1, 3), label="datagrams")):
            frames = [_build(sender, r) for r in data.draw(st.lists(recipes, min_size=1, max_size=3), label="recipe")]
            datagram = data.draw(st.one_of(st.binary(max_size=300), mutated(st.just(b"".join(frames)))),
                                 label="datagram")
            _checked(sender, e, datagram)
        _probe_is_accepted(sender, e)
    finally:
        e.close()
        sender.close()


@fuzz_settings(SOME_EXAMPLES)
@given(st.data())
def test_unsigned_vehicle_takes_any_datagram(data):
    _run(None, data)


@fuzz_settings(SOME_EXAMPLES)
@given(st.data())
def test_signing_vehicle_takes_any_datagram(data):
    _run(KEY, data)


@fuzz_settings(FEW_EXAMPLES)
@given(st.data())
def test_no_single_bit_error_in_a_signed_command_is_ever_accepted(data):
    sender = Sender(KEY)
    e = _endpoint(KEY)
    try:
        which = data.draw(st.sampled_from((1, 2, 3)), label="message")  # command, parameter, mission
        frame = sender.frame(MESSAGES[which](data.draw(st.floats(-1e6, 1e6, width=32))), KEY)
        assert _checked(sender, e, data.draw(st.composite(lambda d: single_bit_flip(d, frame))())) == []
        _probe_is_accepted(sender, e)
    finally:
        e.close()
        sender.close()
