"""The vehicle's optical modem driver: what it takes, what it refuses (counted), and that no
input from the water makes it raise."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from autopilot.links.optical_link import OpticalLink, mav
from autopilot.mavlink.ftp_wire import OP_OPEN_FILE_RO, FtpFrame, ftp_message
from messages import lockstep as ls

ME = 2
PARTNER = 3
FUZZ_SEED = 11
FUZZ_FRAMES = 2000
#: Longest fuzzed frame: the optical link's largest frame.
FUZZ_MAX_BYTES = 280


def frame(msg, sender: int = PARTNER) -> bytes:
    return bytes(msg.pack(mav.MAVLink(None, srcSystem=sender, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)))


def ftp_request(target: int = ME, sender: int = PARTNER) -> bytes:
    return frame(ftp_message(FtpFrame(7, 1, OP_OPEN_FILE_RO, 9, data=b"/survey/x"), target,
                             mav.MAV_COMP_ID_AUTOPILOT1), sender)


HEARTBEAT = frame(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                mav.MAV_STATE_ACTIVE, 3))
FOREIGN = bytes(apm.MAVLink_rangefinder_message(1.0, 2.0).pack(apm.MAVLink(None, srcSystem=PARTNER)))
COORD = frame(mav.MAVLink_medusa_coord_state_message(1000, 0.5))


def test_an_ftp_request_for_us_is_taken_with_its_sender_and_reception_time():
    link = OpticalLink(ME)
    data = ftp_request()
    rx = link.receive(ls.ModemRx(2_500_000, data))
    assert (rx.sender_id, rx.received_s, rx.frame_bytes) == (PARTNER, 2.5, len(data))
    assert rx.msg.get_type() == "FILE_TRANSFER_PROTOCOL" and rx.msg.target_system == ME
    assert (link.rx_frames, link.rx_bytes, sum(link.rx_rejected.values())) == (1, len(data), 0)


def test_a_heartbeat_is_taken_from_anyone_as_the_keep_alive():
    rx = OpticalLink(ME).receive(ls.ModemRx(1_000_000, HEARTBEAT))
    assert rx.sender_id == PARTNER and rx.msg.get_type() == "HEARTBEAT"


def _bad_crc(f: bytes) -> bytes:
    return f[:-1] + bytes([f[-1] ^ 0x01])


@pytest.mark.parametrize("data, reason", [
    (_bad_crc(ftp_request()), "bad_crc"),
    (ftp_request()[:-3], "wrong_length"),
    (ftp_request() + b"\x00\x01", "wrong_length"),
    (HEARTBEAT + HEARTBEAT, "wrong_length"),
    (FOREIGN, "foreign_dialect"),
    (COORD, "other_message"),
    (b"", "not_mavlink2"),
    (b"\x01\x02\x03garbage", "not_mavlink2"),
    (ftp_request(sender=ME, target=PARTNER), "own_frame"),
    (frame(mav.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3), sender=ME), "own_frame"),
    (ftp_request(target=PARTNER + 1), "not_for_us"),
])
def test_bad_frames_are_dropped_and_counted_by_reason(data, reason):
    link = OpticalLink(ME)
    assert link.receive(ls.ModemRx(2_000_000, data)) is None
    assert link.rx_rejected == {reason: 1}
    assert link.rx_frames == 0


def test_random_bytes_and_damaged_frames_never_raise_and_are_all_counted():
    rng = np.random.default_rng(FUZZ_SEED)
    link = OpticalLink(ME)
    good = ftp_request()
    for k in range(FUZZ_FRAMES):
        if k % 2:
            data = rng.bytes(int(rng.integers(0, FUZZ_MAX_BYTES + 1)))
        else:  # a real frame with a few bytes flipped: gets past the marker check
            damaged = bytearray(good)
            for pos in rng.integers(1, len(good), size=int(rng.integers(1, 4))):
                damaged[pos] ^= int(rng.integers(1, 256))
            data = bytes(damaged)
        link.receive(ls.ModemRx(k, data))
    assert link.rx_frames + sum(link.rx_rejected.values()) == FUZZ_FRAMES
    assert link.rx_rejected["bad_crc"] > 0 and link.rx_rejected["not_mavlink2"] > 0


def test_sent_messages_are_mavlink2_frames_from_us_and_the_outbox_is_taken_once():
    link = OpticalLink(ME)
    n = link.send(mav.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3))
    link.send(ftp_message(FtpFrame(1, 0, OP_OPEN_FILE_RO, 0), PARTNER, mav.MAV_COMP_ID_AUTOPILOT1))
    out = link.take_outbox()
    assert len(out) == 2 and len(out[0]) == n and link.take_outbox() == ()
    assert (link.tx_frames, link.tx_bytes) == (2, sum(map(len, out)))
    parsed = [mav.MAVLink(None).parse_buffer(f)[0] for f in out]
    assert [m.get_srcSystem() for m in parsed] == [ME, ME]
    assert all(f[0] == mav.PROTOCOL_MARKER_V2 for f in out)
    # the partner takes what we send
    assert OpticalLink(PARTNER).receive(ls.ModemRx(0, out[1])) is not None
