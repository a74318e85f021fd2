"""The vehicle's acoustic modem driver: the coordination frame and what it refuses."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from autopilot.links.acoustic_link import COORD_FRAME_MAX_BYTES, SIGNED_COORD_FRAME_MAX_BYTES, AcousticLink, mav
from autopilot.links.acoustic_signing import signing_ticks
from autopilot.mavlink.endpoint import SIGNING_SIM_EPOCH_TICKS
from messages import lockstep as ls
from messages.coord_reject import COORD_REJECT_REASONS, counts_by_reason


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


# ------------------------------------------------------------------ signing
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def signed_frame(sender: int, gamma: float, t_us: int, key: bytes = KEY) -> bytes:
    return AcousticLink(sender, key).send_coord_state(gamma, t_us)


def test_a_signed_frame_is_33_bytes_on_the_senders_link_with_its_clock():
    f = signed_frame(3, 0.5, 12_345_670)
    assert len(f) == 33 and len(f) <= SIGNED_COORD_FRAME_MAX_BYTES
    assert f[2] & mav.MAVLINK_IFLAG_SIGNED and f[-13] == 3                    # link id = system id
    stamp = int.from_bytes(f[-12:-6], "little")
    assert stamp == signing_ticks(12_345_670) == SIGNING_SIM_EPOCH_TICKS + 1_234_567


def test_signed_timestamps_move_forward_even_for_the_same_instant():
    link = AcousticLink(1, KEY)
    stamps = [int.from_bytes(link.send_coord_state(0.1, t)[-12:-6], "little") for t in (0, 0, 5, 1_000_000)]
    assert stamps == sorted(set(stamps)) and stamps[-1] == signing_ticks(1_000_000)


def test_a_validly_signed_frame_is_accepted_and_a_replay_of_it_is_not():
    link = AcousticLink(2, KEY)
    f = signed_frame(3, 0.5, 1_000_000)
    assert link.receive(ls.ModemRx(1_500_000, f)).gamma == 0.5
    assert link.receive(ls.ModemRx(2_000_000, f)) is None
    older = signed_frame(3, 0.4, 900_000)       # signed right, but older than the one accepted
    assert link.receive(ls.ModemRx(2_100_000, older)) is None
    assert link.rx_rejected == {"replayed": 2} and link.rx_frames == 1
    assert link.receive(ls.ModemRx(3_000_000, signed_frame(3, 0.75, 2_000_000))).gamma == 0.75


@pytest.mark.parametrize("data, reason", [
    (GOOD, "unsigned"),
    (signed_frame(3, 0.5, 1_000_000, OTHER_KEY), "bad_signature"),
    (signed_frame(3, 0.5, 1_000_000)[:-1] + b"\x00", "bad_signature"),
])
def test_with_a_key_unsigned_and_wrongly_signed_frames_are_refused(data, reason):
    link = AcousticLink(2, KEY)
    assert link.receive(ls.ModemRx(2_000_000, data)) is None
    assert link.rx_rejected == {reason: 1} and link.rx_frames == 0


def test_a_forged_timestamp_far_ahead_does_not_lock_the_real_sender_out():
    link = AcousticLink(2, KEY)
    forged = bytearray(signed_frame(3, 0.9, 500_000_000, OTHER_KEY))
    assert link.receive(ls.ModemRx(1_000_000, bytes(forged))) is None
    assert link.receive(ls.ModemRx(1_500_000, signed_frame(3, 0.5, 1_000_000))) is not None


def test_a_first_frame_more_than_a_minute_old_is_a_replay():
    link = AcousticLink(2, KEY)
    old = signed_frame(3, 0.5, 1_000_000)
    assert link.receive(ls.ModemRx(62_000_000, old)) is None and link.rx_rejected == {"replayed": 1}


def test_rejected_counts_follow_the_declared_reasons():
    link = AcousticLink(2, KEY)
    link.receive(ls.ModemRx(2_000_000, GOOD))
    link.receive(ls.ModemRx(2_000_000, _bad_crc(GOOD)))
    counts = dict(zip(COORD_REJECT_REASONS, link.rejected_counts(), strict=True))
    assert counts["unsigned"] == 1 and counts["bad_crc"] == 1 and sum(counts.values()) == 2


def test_a_vehicle_without_a_key_still_reads_signed_frames():
    assert AcousticLink(2).receive(ls.ModemRx(2_000_000, signed_frame(3, 0.5, 1_000_000))).gamma == 0.5


def test_the_counts_by_reason_follow_each_new_refusal():
    link = AcousticLink(2)
    before = link.rejected_counts()
    link.receive(ls.ModemRx(2_000_000, HEARTBEAT))
    link.receive(ls.ModemRx(2_100_000, b""))
    link.receive(ls.ModemRx(2_200_000, b""))
    counts = counts_by_reason(link.rejected_counts())
    assert sum(before) == 0
    assert counts["other_message"] == 1 and counts["not_mavlink2"] == 2
    assert link.rejected_total() == 3
