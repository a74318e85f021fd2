"""Fuzzing the vehicle's MAVLink FTP server (autopilot.mavlink.ftp_server): sequences of
requests with any opcode, session, seq, size, offset and data (paths that exist, that do not,
that climb out of the root or out of the upload area, renames, random bytes), from two
requesters, some of them repeated, with simulated time moving on between them; every request
through MAVLink 2 packing and parsing.

Every request for us gets ACK or NAK replies echoing its seq (+ 1), session and opcode;
nothing is raised; nothing outside the upload area ever changes, nothing is created outside
the root; a request that is not for us, a NAK'd request and a repeated request change neither
the files nor the open sessions.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.ftp_wire import (
    MAX_DATA_BYTES,
    OP_ACK,
    OP_NAK,
    PAYLOAD_BYTES,
    SEQ_MODULO,
    FtpFrame,
    frame_of,
)
from messages.dialect import load

from .fuzzing import FEW_EXAMPLES, fuzz_settings

mav = load()

VEHICLE = (4, mav.MAV_COMP_ID_AUTOPILOT1)
REQUESTERS = ((255, 190), (1, 191))
UPLOAD = "upload"
OPCODES = tuple(v for k, v in vars(mav).items() if k.startswith("MAV_FTP_OPCODE_"))
NAMES = ("", "/", "hello.txt", "/hello.txt", "dir", "dir/sub.bin", UPLOAD, "upload/a.bin", "/upload/a.bin",
         "upload/new.bin", "upload/d", "upload/d/x", "upload/nodir/x", "../outside", "upload/../hello.txt",
         "upload/../../outside", "upload/a.bin\0upload/b.bin", "upload/new.bin\0upload/a.bin",
         "hello.txt\0upload/h.txt", "upload/d\0upload/e", "@ROMFS/x", "upload/" + "x" * 200, "dir/../dir/sub.bin")
#: Steps of simulated time between requests: none, a poll period, past the reclaim and timeout times.
TIME_STEPS_S = (0.0, 0.0, 0.05, 1.0, 3.5, 25.0)
#: The same for session sequences: at once, past the reclaim time, past the timeout.
SESSION_TIME_STEPS_S = (0.0, 3.5, 25.0)
U32_MAX = (1 << 32) - 1


def _tree(base: Path) -> dict[str, object]:
    out: dict[str, object] = {}
    for top, dirs, files in os.walk(base):
        for d in dirs:
            out[os.path.relpath(os.path.join(top, d), base)] = "dir"
        for f in files:
            path = os.path.join(top, f)
            out[os.path.relpath(path, base)] = Path(path).read_bytes()
    return out


def _protected(tree: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in tree.items() if k != f"root/{UPLOAD}" and not k.startswith(f"root/{UPLOAD}/")}


# Mostly what a client sends (so that sequences open, use and reclaim sessions), sometimes anything.
names = st.sampled_from(NAMES).map(str.encode)
data_fields = st.one_of(names, names, names, st.binary(max_size=MAX_DATA_BYTES))
frames = st.builds(
    FtpFrame,
    seq=st.integers(0, SEQ_MODULO - 1),
    session=st.one_of(st.integers(0, 1), st.integers(0, 1), st.integers(0, 255)),
    opcode=st.one_of(st.sampled_from(OPCODES), st.sampled_from(OPCODES), st.integers(0, 255)),
    size=st.one_of(st.none(), st.integers(0, 255)),  # None: the data's own length
    req_opcode=st.integers(0, 255),
    burst_complete=st.booleans(),
    offset=st.one_of(st.integers(0, 600), st.integers(0, U32_MAX)),
    data=data_fields,
)


def _sized(f: FtpFrame) -> FtpFrame:
    if f.size is not None:
        return f
    return FtpFrame(f.seq, f.session, f.opcode, len(f.data), f.req_opcode, f.burst_complete, f.offset, f.data)


requests = st.tuples(
    st.sampled_from(("frame", "frame", "frame", "frame", "raw", "repeat", "poll")),
    frames.map(_sized),
    st.binary(max_size=PAYLOAD_BYTES),
    st.sampled_from(REQUESTERS),
    st.sampled_from((VEHICLE, VEHICLE, VEHICLE, (VEHICLE[0], 0), (VEHICLE[0], 99), (5, VEHICLE[1]))),
    st.sampled_from(TIME_STEPS_S),
)
#: Requests on sessions only (open, read, write, close, reclaim), which a client's retries and
#: a lost link mix up: opens weighted up, three session ids of two requesters (more than the
#: server's four sessions), a few file names.
SESSION_OPCODES = tuple(getattr(mav, f"MAV_FTP_OPCODE_{n}") for n in (
    "OPENFILERO", "OPENFILERO", "CREATEFILE", "CREATEFILE", "OPENFILEWO", "READFILE", "WRITEFILE", "BURSTREADFILE",
    "TERMINATESESSION", "RESETSESSION"))
FILE_NAMES = ("hello.txt", "upload/a.bin", "upload/new.bin", "upload/sub", "upload/nodir/x")
session_frames = st.builds(
    FtpFrame,
    seq=st.integers(0, SEQ_MODULO - 1),
    session=st.integers(0, 2),
    opcode=st.sampled_from(SESSION_OPCODES),
    size=st.one_of(st.none(), st.none(), st.none(), st.integers(0, MAX_DATA_BYTES)),
    offset=st.integers(0, 1000),
    data=st.sampled_from(FILE_NAMES).map(str.encode),
)
session_requests = st.tuples(
    st.sampled_from(("frame", "frame", "frame", "frame", "repeat", "poll")),
    session_frames.map(_sized),
    st.just(b""),
    st.sampled_from(REQUESTERS),
    st.just(VEHICLE),
    st.sampled_from(SESSION_TIME_STEPS_S),
)


class Wire:
    def __init__(self) -> None:
        self.packers = {r: mav.MAVLink(None, *r) for r in REQUESTERS}
        self.vehicle = mav.MAVLink(None, *VEHICLE)

    def message(self, requester, target, payload: bytes):
        msg = mav.MAVLink_file_transfer_protocol_message(0, *target, payload.ljust(PAYLOAD_BYTES, b"\0"))
        (parsed,) = self.vehicle.parse_buffer(msg.pack(self.packers[requester]))
        return parsed


def _state(server: FtpServer, base: Path) -> tuple:
    return _tree(base), server.open_sessions, server.bursting


def _check_replies(replies, request: FtpFrame, requester) -> None:
    frames_out = [frame_of(r) for r in replies]
    for r in replies:
        assert (r.target_system, r.target_component) == requester
    for f in frames_out:
        assert f is not None and f.opcode in (OP_ACK, OP_NAK)
        assert f.session == request.session and f.req_opcode == request.opcode
    if frames_out:
        assert frames_out[0].seq == (request.seq + 1) % SEQ_MODULO


@fuzz_settings(FEW_EXAMPLES)
@given(st.lists(requests, min_size=1, max_size=10))
def test_any_request_sequence_is_answered_and_rejections_change_nothing(steps):
    _run(steps)


@fuzz_settings(FEW_EXAMPLES)
@given(st.lists(session_requests, min_size=2, max_size=16))
def test_session_request_sequences_are_answered_and_rejections_change_nothing(steps):
    _run(steps)


def _run(steps) -> None:
    wire = Wire()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        root = base / "root"
        (root / "dir").mkdir(parents=True)
        (root / "hello.txt").write_bytes(b"hello, vehicle\n" * 40)
        (root / "dir" / "sub.bin").write_bytes(bytes(range(256)))
        server = FtpServer(*VEHICLE, root, upload_dirs=(UPLOAD,))
        (root / UPLOAD / "a.bin").write_bytes(b"uploaded before")
        (root / UPLOAD / "sub").mkdir()
        protected = _protected(_tree(base))
        now_s = 0.0
        last: dict[tuple[int, int], tuple] = {}
        try:
            for kind, frame, raw, requester, target, step_s in steps:
                now_s += step_s
                if kind == "poll":
                    server.poll(now_s)
                    continue
                if kind == "repeat":
                    if requester not in last:
                        continue
                    payload, target = last[requester]
                else:
                    payload = frame.encode() if kind == "frame" else raw
                payload = payload.ljust(PAYLOAD_BYTES, b"\0")  # the message's payload field is fixed size
                request = FtpFrame.decode(payload)
                before = _state(server, base)
                is_repeat = last.get(requester) == (payload, target)
                replies = server.handle(wire.message(requester, target, payload), now_s)
                after = _state(server, base)
                for_us = (request.opcode not in (OP_ACK, OP_NAK)
                          and target[0] == VEHICLE[0] and target[1] in (0, VEHICLE[1]))
                if not for_us:
                    assert replies == [] and after == before
                    continue
                last[requester] = (payload, target)
                _check_replies(replies, request, requester)
                assert replies, "a request for us always gets an answer"
                if is_repeat and request.opcode != mav.MAV_FTP_OPCODE_BURSTREADFILE:
                    assert after == before, "a retransmitted request ran again"
                if len(replies) == 1 and frame_of(replies[0]).opcode == OP_NAK:
                    assert after == before, f"a refused request changed the state: {request}"
                assert _protected(after[0]) == protected
        finally:
            server.close()
