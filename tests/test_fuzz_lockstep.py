"""Fuzzing the lockstep link (messages.lockstep decode and FramedSocket, and the autopilot's
LockstepClient over real loopback TCP): random payloads, and valid HELLO, TICK, DONE and BYE
frames mutated.

``decode`` returns a frame or raises ProtocolError, nothing else; what it accepts is exactly
what the encoder writes (the frame encodes back to the same bytes, so no malformed frame
passes as a valid one); the framed socket yields the frames sent, in order, up to the first
bad one, then ProtocolError or PeerClosed; the client answers a TICK, None for BYE or a
closed link, and ProtocolError for anything else.
"""

from __future__ import annotations

import socket
import threading

from hypothesis import given
from hypothesis import strategies as st

from autopilot.links.lockstep_client import LockstepClient
from messages import lockstep as ls
from messages.ports import LOOPBACK_HOST

from .fuzzing import FEW_EXAMPLES, MANY_EXAMPLES, SOME_EXAMPLES, fuzz_settings, mutated

U8, U16, U32, U64 = (1 << 8) - 1, (1 << 16) - 1, (1 << 32) - 1, (1 << 64) - 1
_LEN_BYTES = 4
#: How long the test's side of a socket waits for the other (on loopback it never waits long).
SOCKET_TIMEOUT_S = 5.0
SOCKET_BUFFER_BYTES = 65_536

u8, u16, u32, u64 = (st.integers(0, m) for m in (U8, U16, U32, U64))
doubles = st.floats(allow_nan=True, allow_infinity=True)
finite = st.floats(allow_nan=False, allow_infinity=False)
modem_frames = st.lists(st.binary(max_size=40), max_size=3).map(tuple)
modem_rx = st.lists(st.builds(ls.ModemRx, u64, st.binary(max_size=40)), max_size=3).map(tuple)
statuses = st.builds(ls.ModemStatus, u16, u32, u32)
readings = st.one_of(
    st.builds(ls.PositionSample, u64, doubles, doubles),
    st.builds(ls.HeadingSample, u64, doubles),
    st.builds(ls.SurgeSpeedSample, u64, doubles),
    st.builds(ls.YawRateSample, u64, doubles),
)
ticks = st.builds(ls.Tick, u32, u64, u32, u32, st.lists(readings, max_size=4).map(tuple), modem_rx, statuses,
                  modem_rx, st.lists(st.builds(ls.OpticalPower, u64, finite), max_size=3).map(tuple), statuses)
beliefs = st.builds(ls.Belief, doubles, doubles, doubles, doubles, doubles, doubles, doubles, u8, u8, u8, u32, u64,
                    u64, u64, u32)
dones = st.builds(ls.Done, u32, u32, beliefs, modem_frames, modem_frames)
hellos = st.builds(ls.Hello, u8, u32, u64)


def _encoded(frame) -> bytes:
    if isinstance(frame, ls.Tick):
        return ls.encode_tick(frame)
    if isinstance(frame, ls.Done):
        return ls.encode_done(frame)
    if isinstance(frame, ls.Hello):
        return ls.encode_hello(frame)
    return ls.encode_bye()


valid_frames = st.one_of(ticks, dones, hellos, st.just(None)).map(_encoded)
payloads = st.one_of(st.binary(max_size=200), mutated(valid_frames.map(lambda f: f[_LEN_BYTES:])))


@fuzz_settings(MANY_EXAMPLES)
@given(payloads)
def test_decode_accepts_exactly_what_the_encoder_writes(payload):
    try:
        frame = ls.decode(payload)
    except ls.ProtocolError:
        return
    assert _encoded(frame)[_LEN_BYTES:] == payload


@fuzz_settings(SOME_EXAMPLES)
@given(st.one_of(ticks, dones, hellos, st.just(None)))
def test_every_valid_frame_decodes_to_itself(frame):
    decoded = ls.decode(_encoded(frame)[_LEN_BYTES:])
    assert _encoded(decoded) == _encoded(frame)  # by bytes: a NaN reading is not == itself


def _stream_pair() -> tuple[socket.socket, socket.socket]:
    ours, theirs = socket.socketpair()
    ours.settimeout(SOCKET_TIMEOUT_S)
    theirs.settimeout(SOCKET_TIMEOUT_S)
    return ours, theirs


chunks = st.lists(st.one_of(valid_frames.map(lambda f: ("frame", f)), st.binary(min_size=1, max_size=64).map(
    lambda b: ("garbage", b))), min_size=1, max_size=5)


@fuzz_settings(SOME_EXAMPLES)
@given(chunks, st.integers(1, 64))
def test_framed_socket_yields_the_frames_sent_then_a_protocol_error_or_the_close(parts, split_bytes):
    ours, theirs = _stream_pair()
    link = ls.FramedSocket(ours)
    stream = b"".join(data for _, data in parts)

    def send() -> None:
        for start in range(0, len(stream), split_bytes):  # any split: a stream keeps no frame boundaries
            theirs.sendall(stream[start:start + split_bytes])
        theirs.shutdown(socket.SHUT_WR)

    # From a thread: many small sends fill the socket's buffer before the reader drains it.
    sender = threading.Thread(target=send)
    sender.start()
    try:
        got = []
        try:
            while True:
                got.append(_encoded(link.recv()))
        except (ls.ProtocolError, ls.PeerClosed):
            pass
        sent_before_garbage = []
        for kind, data in parts:
            if kind == "garbage":
                break
            sent_before_garbage.append(data)
        assert got[:len(sent_before_garbage)] == sent_before_garbage
        if len(sent_before_garbage) == len(parts):
            assert got == sent_before_garbage
    finally:
        while ours.recv(SOCKET_BUFFER_BYTES):
            pass  # drain what the reader left, so that the sender never blocks
        sender.join()
        link.close()
        theirs.close()


@fuzz_settings(FEW_EXAMPLES)
@given(st.one_of(valid_frames, mutated(valid_frames), st.binary(max_size=64)))
def test_the_client_takes_a_tick_or_ends_cleanly_on_anything_else(stream):
    world = socket.create_server((LOOPBACK_HOST, 0))
    world.settimeout(SOCKET_TIMEOUT_S)
    try:
        client = LockstepClient(f"{LOOPBACK_HOST}:{world.getsockname()[1]}")
        peer, _ = world.accept()
        peer.settimeout(SOCKET_TIMEOUT_S)
        try:
            client.hello(3, 0x30, 10_000)
            hello = ls.FramedSocket(peer).recv()
            assert hello == ls.Hello(3, 0x30, 10_000)
            peer.sendall(stream)
            peer.shutdown(socket.SHUT_WR)
            try:
                tick = client.next_tick()
            except ls.ProtocolError:
                return
            if tick is not None:
                assert isinstance(tick, ls.Tick)
                assert stream.startswith(ls.encode_tick(tick))
        finally:
            client.close()
            peer.close()
    finally:
        world.close()
