"""The vehicle's acoustic modem driver: the coordination frame and what it refuses."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from autopilot.links.acoustic_link import COORD_FRAME_MAX_BYTES, AcousticLink, mav
from messages import lockstep as ls


def frame_from(sender: int, gamma: float, t_us: int) -> bytes:
    link = AcousticLink(sender)
    return link.send_coord_state(gamma, t_us)


def test_coord_frame_fits_the_budget_and_decodes_with_pymavlink():
    f = frame_from(1, 0.4321, 12_345_000)
    assert len(f) <= COORD_FRAME_MAX_BYTES
    (msg,) = mav.MAVLink(None).parse_buffer(f)
    assert msg.get_type() == "MEDUSA_COORD_STATE" and msg.get_srcSystem() == 1
    assert msg.time_boot_ms == 12_345 and msg.gamma == pytest.approx(0.4321)


def test_a_received_frame_gives_the_sample_with_both_times():
    rx = AcousticLink(2).receive(ls.ModemRx(13_000_000, frame_from(1, 0.25, 12_345_000)))
    assert (rx.sender_id, rx.gamma, rx.sampled_s, rx.received_s) == (1, 0.25, 12.345, 13.0)


def _bad_crc(f: bytes) -> bytes:
    return f[:-1] + bytes([f[-1] ^ 0x01])


FOREIGN = bytes(apm.MAVLink_rangefinder_message(1.0, 2.0).pack(apm.MAVLink(None, srcSystem=3)))
HEARTBEAT = bytes(mav.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(mav.MAVLink(None, srcSystem=3)))
GOOD = frame_from(3, 0.5, 1_000_000)


@pytest.mark.parametrize("data, reason", [
    (_bad_crc(GOOD), "bad_crc"),
    (GOOD[:-3], "wrong_length"),
    (GOOD + b"\x00\x01", "wrong_length"),
    (FOREIGN, "foreign_dialect"),
    (HEARTBEAT, "other_message"),
    (b"", "not_mavlink2"),
    (b"\x01\x02\x03garbage", "not_mavlink2"),
    (frame_from(2, 0.5, 1_000_000), "own_frame"),
    (frame_from(3, math.nan, 1_000_000), "bad_value"),
])
def test_bad_frames_are_dropped_and_counted_by_reason(data, reason):
    link = AcousticLink(2)
    assert link.receive(ls.ModemRx(2_000_000, data)) is None
    assert link.rx_rejected == {reason: 1}
    assert link.rx_frames == 0


def test_outbox_is_taken_once():
    link = AcousticLink(1)
    link.send_coord_state(0.1, 0)
    link.send_coord_state(0.2, 100_000)
    assert len(link.take_outbox()) == 2
    assert link.take_outbox() == ()
