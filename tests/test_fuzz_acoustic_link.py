"""Fuzzing the acoustic modem driver (autopilot.links.acoustic_link): random bytes and mutated
coordination frames, as an attacker's or a noisy modem's receptions.

Each reception is either one coordination sample (counted in rx_frames) or a drop counted
under exactly one documented reason (messages.coord_reject); nothing is raised; with the fleet
key only validly signed frames are acted on; and a dropped reception changes nothing else of
the driver: a good frame after it is taken as by a driver that saw nothing before.
"""

from __future__ import annotations

import math
import struct

from hypothesis import given
from hypothesis import strategies as st

from autopilot.links.acoustic_link import US_PER_S, AcousticLink
from autopilot.links.acoustic_signing import is_signed
from messages import lockstep as ls
from messages.coord_reject import COORD_REJECT_REASONS
from messages.dialect import load

from .fuzzing import MANY_EXAMPLES, SOME_EXAMPLES, fuzz_settings, mutated, single_bit_flip

mav = load()

OWN_ID = 2
REASONS = set(COORD_REJECT_REASONS)
FLEET_KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
UINT32_MAX = (1 << 32) - 1
MS_PER_S = 1000.0
#: Timestamps the senders use, in us (beyond the u32 ms wheel, so that it wraps).
T_US_MAX = 1 << 45
_FLOAT32 = struct.Struct("<f")


def _coord_frame(sender: int, gamma: float, t_us: int, key: bytes | None = None) -> bytes:
    return AcousticLink(sender, key).send_coord_state(gamma, t_us)


def _heartbeat_frame(sender: int, mavlink1: bool) -> bytes:
    packer = mav.MAVLink(None, srcSystem=sender, srcComponent=1)
    return bytes(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)
                 .pack(packer, force_mavlink1=mavlink1))


senders = st.integers(0, 255)
gammas = st.floats(width=32)  # including inf and nan, which a sender's bug could put on the air
keys = st.sampled_from((None, FLEET_KEY, WRONG_KEY))
coord_frames = st.builds(_coord_frame, senders, gammas, st.integers(0, T_US_MAX), keys)
receiver_keys = st.sampled_from((None, FLEET_KEY))
valid_frames = st.one_of(coord_frames, st.builds(_heartbeat_frame, senders, st.booleans()))
receptions = st.one_of(st.binary(max_size=64), mutated(valid_frames))


def _state(link: AcousticLink) -> tuple:
    return link.rx_frames, dict(link.rx_rejected), link.tx_frames, link.modem_status, link.take_outbox()


def _receive_checked(link: AcousticLink, data: bytes, rx_t_us: int, key: bytes | None):
    rx_before, rejected_before = link.rx_frames, dict(link.rx_rejected)
    sample = link.receive(ls.ModemRx(rx_t_us, data))
    rejected_now = dict(link.rx_rejected)
    if sample is None:
        assert link.rx_frames == rx_before
        grown = {r: n - rejected_before.get(r, 0) for r, n in rejected_now.items() if n != rejected_before.get(r, 0)}
        assert len(grown) == 1 and set(grown.values()) == {1}, grown  # one drop, under one reason
        assert set(grown) <= REASONS
    else:
        assert link.rx_frames == rx_before + 1 and rejected_now == rejected_before
        assert key is None or is_signed(data)
        assert sample.sender_id != OWN_ID and math.isfinite(sample.gamma)
        assert 0.0 <= sample.sampled_s <= UINT32_MAX / MS_PER_S
        assert sample.received_s == rx_t_us / US_PER_S
    return sample


@fuzz_settings(MANY_EXAMPLES)
@given(st.lists(receptions, min_size=1, max_size=4), st.integers(0, T_US_MAX), receiver_keys)
def test_any_reception_is_one_sample_or_one_counted_drop(datas, rx_t_us, key):
    link = AcousticLink(OWN_ID, key)
    for data in datas:
        _receive_checked(link, data, rx_t_us, key)


@fuzz_settings(SOME_EXAMPLES)
@given(st.lists(receptions, max_size=4), st.integers(1, 255).filter(lambda s: s != OWN_ID), gammas, receiver_keys)
def test_dropped_receptions_leave_the_driver_as_it_was(datas, sender, gamma, key):
    link = AcousticLink(OWN_ID, key)
    clean = AcousticLink(OWN_ID, key)
    for data in datas:
        before = _state(link)[2:]
        if link.receive(ls.ModemRx(0, data)) is None:
            assert _state(link)[2:] == before
    # Whatever came before, a good frame (newer than any fuzzed one) decodes exactly as on a
    # driver that saw nothing else: no forged frame moved a stream's timestamp ahead.
    t_us = T_US_MAX + US_PER_S
    frame = _coord_frame(sender, gamma, t_us, key)
    got, want = link.receive(ls.ModemRx(t_us, frame)), clean.receive(ls.ModemRx(t_us, frame))
    assert (got is None) == (want is None) == (not math.isfinite(gamma))
    if want is not None:
        assert got == want
        assert want.gamma == _FLOAT32.unpack(_FLOAT32.pack(gamma))[0]
        assert want.sender_id == sender


@st.composite
def flipped_coord_frames(draw):
    sender = draw(st.integers(1, 255).filter(lambda s: s != OWN_ID))
    key = draw(receiver_keys)
    t_us = draw(st.integers(0, T_US_MAX))
    frame = _coord_frame(sender, draw(gammas.filter(math.isfinite)), t_us, key)
    return single_bit_flip(draw, frame), t_us, key


@fuzz_settings(SOME_EXAMPLES)
@given(flipped_coord_frames())
def test_no_single_bit_error_in_a_coordination_frame_is_ever_acted_on(case):
    # The checksum covers the whole frame but its magic byte, which is checked on its own; the
    # signature covers all of it.
    data, t_us, key = case
    assert _receive_checked(AcousticLink(OWN_ID, key), data, t_us, key) is None
