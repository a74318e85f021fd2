"""Fuzzing the DroneCAN receive path (messages.dronecan: transport.Reassembler under
broadcast.TransferDecoder), as the autopilot's CAN bus and the world's thruster nodes run it:
random CAN frames (any id, flags, length, timestamp) and the frames of valid transfers, mutated,
dropped, repeated and interleaved with garbage.

Each frame is decoded into a transfer or thrown away and counted by reason; the catch-all
``internal_error`` never counts (nothing inside raised); a frame thrown away by its own
header (error, remote, FD, standard id, empty, too long, service, anonymous) leaves the
pending transfers alone; garbage from other (node, type) pairs never keeps a valid transfer
from decoding exactly once, unchanged; and no single bit error in a multi-frame transfer's
bytes is ever decoded as a different message.
"""

from __future__ import annotations

from collections import Counter

import can
from hypothesis import given
from hypothesis import strategies as st

from messages import dronecan as dc

from .fuzzing import SOME_EXAMPLES, fuzz_settings, single_bit_flip

CAN_ID_BITS = 29
CLASSIC_FRAME_BYTES = 8
FD_FRAME_BYTES = 64
#: Frame times within one transfer timeout of each other: no transfer expires in these tests.
WINDOW_S = 0.1
FRAME_REJECTS = {"error_frame", "remote_frame", "not_extended", "fd_frame", "empty_frame", "too_long", "service",
                 "anonymous"}

_DATA_TYPE_SHIFT = 8
_NODE_MASK = 0x7F
_DATA_TYPE_MASK = 0xFFFF


def _key(frame: can.Message) -> tuple[int, int]:
    return frame.arbitration_id & _NODE_MASK, (frame.arbitration_id >> _DATA_TYPE_SHIFT) & _DATA_TYPE_MASK


@st.composite
def random_frames(draw) -> can.Message:
    fd = draw(st.booleans()) and draw(st.booleans())
    return can.Message(
        timestamp=draw(st.floats(0.0, WINDOW_S)),
        arbitration_id=draw(st.integers(0, (1 << CAN_ID_BITS) - 1)),
        is_extended_id=draw(st.integers(0, 9)) > 0,  # mostly extended, as DroneCAN is
        is_remote_frame=draw(st.integers(0, 19)) == 0,
        is_error_frame=draw(st.integers(0, 19)) == 0,
        is_fd=fd,
        data=draw(st.binary(max_size=FD_FRAME_BYTES if fd else CLASSIC_FRAME_BYTES)),
        check=False,
    )


@st.composite
def payloads(draw):
    """One of the stack's messages: single-frame (RawCommand of 1..2) or multi-frame ones."""
    kind = draw(st.sampled_from(("raw_command", "esc_status", "node_status")))
    if kind == "raw_command":
        n = draw(st.integers(1, dc.RAW_COMMAND_MAX_LEN))
        return dc.raw_command(draw(st.lists(st.integers(dc.RAW_COMMAND_MIN, dc.RAW_COMMAND_MAX), min_size=n,
                                            max_size=n)))
    if kind == "esc_status":
        return dc.esc_status(draw(st.integers(0, 3)), draw(st.integers(-1000, 1000)), voltage_V=12.5, current_A=3.5,
                             temperature_K=300.0, power_rating_pct=50, error_count=draw(st.integers(0, 3)))
    return dc.node_status(draw(st.integers(0, 1 << 20)), 0, 0)


@st.composite
def transfers(draw):
    payload = draw(payloads())
    return payload, dc.encode_broadcast(payload, draw(st.integers(1, 127)), draw(st.integers(0, 31)),
                                        draw(st.integers(0, 31)), draw(st.floats(0.0, WINDOW_S)))


def _fed(decoder: dc.TransferDecoder, frame: can.Message):
    before_rejected, before_transfers, before_pending = dict(decoder.rejected), decoder.transfers, decoder.pending
    out = decoder.feed(frame)
    assert decoder.rejected["internal_error"] == 0
    grown = {r for r, n in decoder.rejected.items() if n != before_rejected.get(r, 0)}
    if out is not None:
        assert decoder.transfers == before_transfers + 1 and isinstance(out, dc.DecodedTransfer)
    else:
        assert decoder.transfers == before_transfers
    if grown & FRAME_REJECTS:
        assert out is None and decoder.pending == before_pending and grown <= FRAME_REJECTS
    return out


def _copy(frame: can.Message, **changes) -> can.Message:
    fields = dict(timestamp=frame.timestamp, arbitration_id=frame.arbitration_id, is_extended_id=frame.is_extended_id,
                  is_remote_frame=frame.is_remote_frame, is_error_frame=frame.is_error_frame, is_fd=frame.is_fd,
                  data=bytes(frame.data), check=False)
    fields.update(changes)
    return can.Message(**fields)


@st.composite
def mangled_streams(draw):
    """Frames of 1..3 valid transfers, some dropped, repeated, bit-flipped or re-stamped, in
    a shuffled order with random frames between them."""
    frames = [f for _, fs in draw(st.lists(transfers(), min_size=1, max_size=3)) for f in fs]
    out = []
    for f in frames:
        action = draw(st.sampled_from(("keep", "keep", "keep", "drop", "repeat", "flip", "retime")))
        if action == "keep":
            out.append(f)
        elif action == "repeat":
            out += [f, f]
        elif action == "flip":
            out.append(_copy(f, data=single_bit_flip(draw, bytes(f.data))))
        elif action == "retime":
            out.append(_copy(f, timestamp=draw(st.floats(0.0, 10.0))))
    out += draw(st.lists(random_frames(), max_size=8))
    return draw(st.permutations(out)) if draw(st.booleans()) else out


@fuzz_settings(SOME_EXAMPLES)
@given(st.lists(random_frames(), min_size=1, max_size=16))
def test_any_random_frame_is_decoded_or_counted_and_nothing_inside_raises(frames):
    decoder = dc.TransferDecoder()
    for frame in frames:
        _fed(decoder, frame)


@fuzz_settings(SOME_EXAMPLES)
@given(mangled_streams())
def test_mangled_transfers_are_decoded_or_counted_and_nothing_inside_raises(frames):
    decoder = dc.TransferDecoder()
    for frame in frames:
        _fed(decoder, frame)


@fuzz_settings(SOME_EXAMPLES)
@given(transfers(), st.lists(random_frames(), max_size=12), st.data())
def test_garbage_from_other_senders_never_spoils_a_valid_transfer(transfer, garbage, data):
    payload, frames = transfer
    garbage = [g for g in garbage if _key(g) != _key(frames[0])]
    stream = list(frames)
    for g in garbage:
        stream.insert(data.draw(st.integers(0, len(stream)), label="where"), g)
    decoder = dc.TransferDecoder()
    decoded = [d for d in (_fed(decoder, f) for f in stream) if d is not None]
    ours = [d for d in decoded if (d.source_node_id, d.data_type_id) == _key(frames[0])]
    assert len(ours) == 1 and ours[0].payload == payload


@st.composite
def flipped_multi_frame_transfers(draw):
    payload, frames = draw(transfers().filter(lambda t: len(t[1]) > 1))
    k = draw(st.integers(0, len(frames) - 1))
    body_end = len(frames[k].data) - 1  # the tail byte's flips are the transport's framing checks
    frames[k] = _copy(frames[k], data=single_bit_flip(draw, bytes(frames[k].data), 0, body_end))
    return payload, frames


@fuzz_settings(SOME_EXAMPLES)
@given(flipped_multi_frame_transfers())
def test_a_single_bit_error_in_a_multi_frame_transfer_is_never_decoded(transfer):
    payload, frames = transfer
    decoder = dc.TransferDecoder()
    assert [_fed(decoder, f) for f in frames] == [None] * len(frames)
    assert +decoder.rejected == Counter(bad_crc=1)
