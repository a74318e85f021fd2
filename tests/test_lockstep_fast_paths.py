"""The lockstep encoders that skip building frames' dataclasses give the same bytes as the
reference encoders (encode_tick of a Tick, encode_done of a Done), and fail as they do; the
autopilot's belief record is the Belief's fields in order."""

from __future__ import annotations

import struct
from dataclasses import astuple, fields
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.vehicle import belief, belief_record
from messages import lockstep as ls
from messages.coord_reject import COORD_REJECT_REASONS

from .fuzzing import MANY_EXAMPLES, fuzz_settings
from .test_fuzz_lockstep import U32, U64, beliefs, modem_frames, ticks, u32

coord_counts = st.tuples(*(st.integers(0, U32) for _ in COORD_REJECT_REASONS))


def _record(b: ls.Belief) -> tuple:
    """The Belief's fields before coord_rejected, in order."""
    return astuple(b)[:-1]


@fuzz_settings(MANY_EXAMPLES)
@given(ticks)
def test_encode_tick_values_from_lists_is_encode_tick(t):
    values = [list(v) if isinstance(v, tuple) else v for v in (getattr(t, f.name) for f in fields(ls.Tick))]
    assert ls.encode_tick_values(*values) == ls.encode_tick(t)


@fuzz_settings(MANY_EXAMPLES)
@given(u32, u32, beliefs, coord_counts, modem_frames, modem_frames)
def test_encode_done_values_is_encode_done(seq, count, b, coord_rejected, modem_tx, optical_tx):
    b = ls.Belief(*_record(b), coord_rejected=coord_rejected)
    reference = ls.encode_done(ls.Done(seq, count, b, modem_tx, optical_tx))
    assert ls.encode_done_values(seq, count, _record(b), coord_rejected, list(modem_tx), optical_tx) == reference
    assert ls.encode_done(ls.decode(reference[4:])) == reference  # by bytes: a NaN is not == itself


@pytest.mark.parametrize("change, error, match", [
    (dict(mission_state=256), struct.error, None),
    (dict(north_m="north"), struct.error, None),
    (dict(bytes_lost=U64 + 1), ValueError, "optical"),
    (dict(coord_rejected=(1,) * (len(COORD_REJECT_REASONS) + 1)), ValueError, "coord_rejected"),
    (dict(coord_rejected=(-1,) * len(COORD_REJECT_REASONS)), ValueError, "coord_rejected"),
])
def test_encode_done_values_refuses_what_encode_done_refuses(change, error, match):
    b = ls.Belief(**change)
    with pytest.raises(error, match=match):
        ls.encode_done(ls.Done(1, 2, b))
    with pytest.raises(error, match=match):
        ls.encode_done_values(1, 2, _record(b), b.coord_rejected)


def test_encode_done_values_refuses_an_oversized_modem_frame():
    big = b"x" * (ls.MAX_MODEM_FRAME_BYTES + 1)
    with pytest.raises(ValueError, match="exceeds"):
        ls.encode_done_values(1, 2, _record(ls.Belief()), ls.Belief().coord_rejected, (), (big,))


def test_a_decoded_modem_status_shared_from_the_cache_is_equal_and_fresh():
    frames = [ls.encode_tick(ls.Tick(seq, 0, 0, 0, (), modem_status=ls.ModemStatus(0, seq % 3, 0)))
              for seq in range(200)]
    for seq, frame in enumerate(frames):
        assert ls.decode(frame[4:]).modem_status == ls.ModemStatus(0, seq % 3, 0)


def _status(estimate: bool) -> SimpleNamespace:
    """A VehicleStatus-like record with a distinct value in every field belief() reads."""
    e = SimpleNamespace(north_m=1.5, east_m=-2.5, psi_rad=0.25, u_m_s=1.25) if estimate else None
    return SimpleNamespace(
        navigation=SimpleNamespace(estimate=e),
        mission=SimpleNamespace(s_m=10.5, path_length_m=400.25, state=ls.MISSION_ACTIVE),
        guidance=SimpleNamespace(cross_track_m=-0.125),
        bulk=SimpleNamespace(files_completed=3, bytes_delivered=4, bytes_corrupted=5, bytes_lost=6, resumes=7),
        optical=SimpleNamespace(partner_id=8, align_state=9),
        coordination=SimpleNamespace(rx_rejected_by_reason=tuple(range(10, 10 + len(COORD_REJECT_REASONS)))),
    )


@pytest.mark.parametrize("estimate", [True, False])
def test_the_belief_record_packs_the_belief(estimate):
    status = _status(estimate)
    b = belief(status)
    assert (b.s_m, b.path_length_m, b.cross_track_m, b.mission_state) == (10.5, 400.25, -0.125, ls.MISSION_ACTIVE)
    assert (b.optical_partner, b.align_state, b.files_completed, b.bytes_delivered, b.bytes_corrupted,
            b.bytes_lost, b.resumes) == (8, 9, 3, 4, 5, 6, 7)
    assert (b.north_m, b.east_m, b.psi_rad, b.u_m_s) == ((1.5, -2.5, 0.25, 1.25) if estimate else (0.0,) * 4)
    assert b.coord_rejected == status.coordination.rx_rejected_by_reason
    assert ls.encode_done_values(5, 6, *belief_record(status), (b"a",), ()) == ls.encode_done(
        ls.Done(5, 6, b, (b"a",)))
