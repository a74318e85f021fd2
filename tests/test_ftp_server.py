"""Tests of autopilot.mavlink.ftp_server: the vehicle's MAVLink FTP server, opcode by opcode
and refusal by refusal.  Every request is packed by a ground-station packer and parsed by
the vehicle's parser, and every reply the other way, so the wire encoding is exercised."""

from __future__ import annotations

import errno
import os
import struct

import numpy as np
import pytest

from autopilot.mavlink.ftp_server import SESSION_RECLAIM_S, SESSION_TIMEOUT_S, FtpServer
from autopilot.mavlink.ftp_wire import MAX_DATA_BYTES, PAYLOAD_BYTES, FtpFrame, frame_of, mavftp_crc32
from messages.dialect import load

mav = load()
VEHICLE = (4, mav.MAV_COMP_ID_AUTOPILOT1)
GCS = (255, 190)
OTHER = (1, 191)
SEED = 11
OP = {name: getattr(mav, f"MAV_FTP_OPCODE_{name}") for name in (
    "NONE", "TERMINATESESSION", "RESETSESSION", "LISTDIRECTORY", "OPENFILERO", "READFILE",
    "CREATEFILE", "WRITEFILE", "REMOVEFILE", "CREATEDIRECTORY", "REMOVEDIRECTORY",
    "OPENFILEWO", "TRUNCATEFILE", "RENAME", "CALCFILECRC", "BURSTREADFILE", "ACK", "NAK")}
ERR = {name: getattr(mav, f"MAV_FTP_ERR_{name}") for name in (
    "FAIL", "FAILERRNO", "INVALIDDATASIZE", "INVALIDSESSION", "NOSESSIONSAVAILABLE", "EOF",
    "UNKNOWNCOMMAND", "FILEEXISTS", "FILEPROTECTED", "FILENOTFOUND")}
U32 = struct.Struct("<I")


class Gcs:
    """One requester talking to the server through MAVLink 2 packing and parsing."""

    def __init__(self, server: FtpServer, ids=GCS) -> None:
        self.server = server
        self.ids = ids
        self.out = mav.MAVLink(None, *ids)
        self.vehicle_in = mav.MAVLink(None, *VEHICLE)
        self.vehicle_out = mav.MAVLink(None, *VEHICLE)
        self.inbox = mav.MAVLink(None, *ids)
        self.seq = 100

    def _replies(self, msgs) -> list[FtpFrame]:
        frames = []
        for m in msgs:
            (parsed,) = self.inbox.parse_buffer(m.pack(self.vehicle_out))
            assert (parsed.target_system, parsed.target_component) == self.ids
            frames.append(frame_of(parsed))
        return frames

    def raw(self, payload: bytes, now_s: float = 0.0, target=VEHICLE) -> list[FtpFrame]:
        msg = mav.MAVLink_file_transfer_protocol_message(0, *target, payload.ljust(PAYLOAD_BYTES, b"\0"))
        (parsed,) = self.vehicle_in.parse_buffer(msg.pack(self.out))
        return self._replies(self.server.handle(parsed, now_s))

    def send(self, op: str, data: bytes = b"", *, size: int | None = None, offset: int = 0,
             session: int = 0, seq: int | None = None, now_s: float = 0.0,
             target=VEHICLE) -> list[FtpFrame]:
        if seq is None:
            seq = self.seq
            self.seq += 1
        frame = FtpFrame(seq, session, OP[op], len(data) if size is None else size,
                         offset=offset, data=data)
        return self.raw(frame.encode(), now_s, target)

    def one(self, op: str, data: bytes = b"", **kw) -> FtpFrame:
        (reply,) = self.send(op, data, **kw)
        return reply

    def poll(self, now_s: float = 0.0) -> list[FtpFrame]:
        return self._replies(self.server.poll(now_s))


def nak(reply: FtpFrame) -> int | None:
    assert reply.opcode == OP["NAK"], reply
    return reply.nak_code


def acked(reply: FtpFrame) -> FtpFrame:
    assert reply.opcode == OP["ACK"], reply
    return reply


@pytest.fixture
def root(tmp_path):
    rng = np.random.default_rng(SEED)
    fs = tmp_path / "vehicle_4_fs"
    (fs / "survey").mkdir(parents=True)
    (fs / "survey" / "a.bin").write_bytes(rng.bytes(1000))
    (fs / "survey" / "exact.bin").write_bytes(rng.bytes(3 * MAX_DATA_BYTES))
    (fs / "notes.txt").write_bytes(b"hello")
    (tmp_path / "outside.txt").write_bytes(b"secret")
    return fs


@pytest.fixture
def server(root):
    s = FtpServer(*VEHICLE, root)
    yield s
    s.close()


@pytest.fixture
def gcs(server):
    return Gcs(server)


def burst_all(gcs: Gcs, first: list[FtpFrame], now_s: float = 0.0) -> list[FtpFrame]:
    frames = list(first)
    while gcs.server.bursting:
        frames += gcs.poll(now_s)
    return frames


# ------------------------------------------------------------------ framing and addressing

def test_reply_seq_session_req_opcode_and_address(server, gcs):
    reply = gcs.one("NONE", seq=41, session=9)
    assert (reply.opcode, reply.seq, reply.session, reply.req_opcode) == (OP["ACK"], 42, 9, OP["NONE"])
    other = Gcs(server, OTHER)
    assert other.one("NONE", seq=65535).seq == 0  # wraps; addressed to OTHER (checked in Gcs)


def test_only_requests_for_us_are_answered(gcs):
    assert gcs.send("NONE", target=(VEHICLE[0] + 1, VEHICLE[1])) == []
    assert gcs.send("NONE", target=(VEHICLE[0], VEHICLE[1] + 1)) == []
    assert gcs.send("NONE", target=(0, VEHICLE[1])) == []  # broadcast: several vehicles would answer
    assert acked(gcs.one("NONE", target=(VEHICLE[0], 0)))  # MAV_COMP_ID_ALL
    assert gcs.send("ACK") == [] and gcs.send("NAK") == []  # replies are not requests


def test_unknown_opcode_and_bad_size_are_naked(gcs):
    assert nak(gcs.raw(FtpFrame(1, 0, 77).encode())[0]) == ERR["UNKNOWNCOMMAND"]
    reply = gcs.one("LISTDIRECTORY", b"/", size=MAX_DATA_BYTES + 1)
    assert nak(reply) == ERR["INVALIDDATASIZE"] and reply.req_opcode == OP["LISTDIRECTORY"]
    assert nak(gcs.one("OPENFILERO", b"")) == ERR["INVALIDDATASIZE"]  # empty name
    # a size that stops inside the name: 'not' of 'notes.txt'
    assert nak(gcs.one("OPENFILERO", b"notes.txt", size=3)) == ERR["INVALIDDATASIZE"]
    garbage_after_nul = FtpFrame(1, 0, OP["OPENFILERO"], 10, data=b"notes.txt\0").encode()
    assert acked(gcs.raw(garbage_after_nul[:22] + b"junk" + garbage_after_nul[26:])[0])
    assert acked(gcs.one("LISTDIRECTORY", b"/"))  # still serving


def test_garbage_never_raises_and_the_server_keeps_working(gcs, server):
    rng = np.random.default_rng(SEED)
    for _ in range(2000):
        payload = rng.bytes(PAYLOAD_BYTES)
        if rng.random() < 0.5:  # mostly real opcodes, with random sizes, offsets and data
            payload = payload[:3] + bytes((int(rng.integers(0, 16)),)) + payload[4:]
        replies = gcs.raw(payload, now_s=float(rng.random()))
        assert isinstance(replies, list)
        while server.bursting:
            gcs.poll()
    server.close()
    reply = acked(gcs.one("OPENFILERO", b"/notes.txt", session=200, now_s=100.0))
    assert U32.unpack(reply.data) == (5,)


# ------------------------------------------------------------------ repeats and sessions

def test_repeated_request_is_answered_from_cache_without_running_again(gcs, root):
    upload = root / "upload"
    (upload / "x.txt").write_bytes(b"x")
    first = gcs.send("REMOVEFILE", b"/upload/x.txt", seq=7)
    again = gcs.send("REMOVEFILE", b"/upload/x.txt", seq=7)
    assert again == first and acked(first[0])  # not FileNotFound
    assert gcs.server.stats.repeats_answered == 1
    assert nak(gcs.one("REMOVEFILE", b"/upload/x.txt", seq=8)) == ERR["FILENOTFOUND"]


def test_repeated_create_is_not_run_again(gcs, root):
    first = gcs.send("CREATEFILE", b"upload/g.bin", seq=30, session=2)
    acked(first[0])
    (root / "upload" / "g.bin").write_bytes(b"kept")
    # run again it would be NAK Fail (the session is open) and would truncate the file
    assert gcs.send("CREATEFILE", b"upload/g.bin", seq=30, session=2) == first
    assert (root / "upload" / "g.bin").read_bytes() == b"kept"
    assert nak(gcs.one("CREATEFILE", b"upload/g.bin", seq=31, session=2)) == ERR["FAIL"]


def test_terminate_and_reset_sessions(server, gcs):
    acked(gcs.one("OPENFILERO", b"notes.txt", session=3))
    assert server.open_sessions == 1
    acked(gcs.one("TERMINATESESSION", session=3))
    assert server.open_sessions == 0
    assert nak(gcs.one("TERMINATESESSION", session=3)) == ERR["INVALIDSESSION"]
    other = Gcs(server, OTHER)
    acked(gcs.one("OPENFILERO", b"notes.txt", session=1))
    acked(other.one("OPENFILERO", b"notes.txt", session=1))  # same id, another requester
    acked(gcs.one("RESETSESSION"))
    assert server.open_sessions == 1  # only the requester's own sessions
    assert acked(other.one("READFILE", size=5, session=1)).data == b"hello"
    assert nak(gcs.one("READFILE", size=5, session=1)) == ERR["INVALIDSESSION"]
    acked(gcs.one("RESETSESSION"))  # always ACKed


def test_session_limit_reclaim_and_timeout(root):
    server = FtpServer(*VEHICLE, root, max_sessions=2)
    gcs = Gcs(server)
    acked(gcs.one("OPENFILERO", b"notes.txt", session=1, now_s=0.0))
    acked(gcs.one("OPENFILERO", b"notes.txt", session=2, now_s=1.0))
    assert nak(gcs.one("OPENFILERO", b"notes.txt", session=3, now_s=2.0)) == ERR["NOSESSIONSAVAILABLE"]
    assert nak(gcs.one("OPENFILERO", b"notes.txt", session=2, now_s=2.0)) == ERR["FAIL"]  # busy id
    # session 1 idle for the reclaim time: a new open takes its place
    acked(gcs.one("OPENFILERO", b"notes.txt", session=3, now_s=SESSION_RECLAIM_S))
    assert nak(gcs.one("READFILE", size=1, session=1, now_s=SESSION_RECLAIM_S)) == ERR["INVALIDSESSION"]
    acked(gcs.one("READFILE", size=1, session=3, now_s=SESSION_RECLAIM_S))
    server.poll(SESSION_RECLAIM_S + SESSION_TIMEOUT_S)
    assert server.open_sessions == 0  # all idle for the timeout
    server.close()


def test_an_open_that_fails_reclaims_no_session(root):
    # Found by tests/test_fuzz_ftp_server.py: the reclaimed session used to be closed before
    # the open that then failed, so a refused request cost a client its open file.
    server = FtpServer(*VEHICLE, root, max_sessions=2)
    gcs, other = Gcs(server), Gcs(server, ids=OTHER)
    (root / "upload" / "sub").mkdir()
    acked(other.one("OPENFILERO", b"notes.txt", session=1, now_s=0.0))
    acked(gcs.one("OPENFILERO", b"notes.txt", session=1, now_s=0.0))
    # gcs's own idle session, then the other requester's (all sessions in use): neither is
    # closed by an open that the file system refuses
    assert nak(gcs.one("CREATEFILE", b"upload/sub", session=1, now_s=SESSION_RECLAIM_S)) == ERR["FAILERRNO"]
    assert nak(gcs.one("CREATEFILE", b"upload/nodir/x", session=2, now_s=SESSION_RECLAIM_S)) == ERR["FILENOTFOUND"]
    assert server.open_sessions == 2
    assert acked(other.one("READFILE", size=5, session=1, now_s=SESSION_RECLAIM_S)).data == b"hello"
    assert acked(gcs.one("READFILE", size=5, session=1, now_s=SESSION_RECLAIM_S)).data == b"hello"
    server.close()


# ------------------------------------------------------------------ listing

def test_list_format_order_and_eof(gcs, root):
    reply = acked(gcs.one("LISTDIRECTORY", b"/"))
    assert reply.data == b"Fnotes.txt\t5\0Dsurvey\0Dupload\0" and reply.offset == 0
    assert acked(gcs.one("LISTDIRECTORY", b"/", offset=2)).data == b"Dupload\0"
    assert nak(gcs.one("LISTDIRECTORY", b"/", offset=3)) == ERR["EOF"]
    assert acked(gcs.one("LISTDIRECTORY", b"survey/\0")).data == (
        b"Fa.bin\t1000\0Fexact.bin\t%d\0" % (3 * MAX_DATA_BYTES))


def test_list_pages_by_entry_index(gcs, root):
    names = [f"record_{i:04d}_with_a_long_name.bin" for i in range(40)]
    for n in names:
        (root / "upload" / n).write_bytes(b"")
    got, offset, packets = [], 0, 0
    while True:
        reply = gcs.one("LISTDIRECTORY", b"/upload", offset=offset)
        if reply.opcode == OP["NAK"]:
            assert nak(reply) == ERR["EOF"]
            break
        packets += 1
        assert len(reply.data) <= MAX_DATA_BYTES and reply.data.endswith(b"\0")
        entries = reply.data[:-1].split(b"\0")
        got += entries
        offset += len(entries)
    assert packets > 1 and got == [b"F%s\t0" % n.encode() for n in names]


def test_list_skips_what_it_cannot_show(gcs, root, tmp_path):
    (root / "upload" / "out").symlink_to(tmp_path / "outside.txt")
    (root / "upload" / "in").symlink_to(root / "notes.txt")
    os.mkfifo(root / "upload" / "pipe")
    (root / "upload" / ("n" * 240)).write_bytes(b"")
    reply = acked(gcs.one("LISTDIRECTORY", b"/upload"))
    assert reply.data == b"Fin\t5\0S\0S\0S\0"  # 'n'*240 and 'out' and 'pipe' sort after 'in'


def test_list_refusals(gcs, root):
    assert nak(gcs.one("LISTDIRECTORY", b"/nothing")) == ERR["FILENOTFOUND"]
    reply = gcs.one("LISTDIRECTORY", b"/notes.txt")
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.ENOTDIR
    assert nak(gcs.one("LISTDIRECTORY", b"/..")) == ERR["FILEPROTECTED"]


# ------------------------------------------------------------------ reading

def test_open_ro_ack_carries_the_length(gcs, root):
    reply = acked(gcs.one("OPENFILERO", b"/survey/a.bin", session=5))
    assert reply.size == 4 and U32.unpack(reply.data) == (1000,) and reply.session == 5
    assert nak(gcs.one("OPENFILERO", b"/survey/none.bin", session=6)) == ERR["FILENOTFOUND"]
    reply = gcs.one("OPENFILERO", b"/survey", session=6)
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.EISDIR


def test_read_file(gcs, root):
    data = (root / "survey" / "a.bin").read_bytes()
    acked(gcs.one("OPENFILERO", b"survey/a.bin", session=1))
    reply = acked(gcs.one("READFILE", size=100, offset=900, session=1))
    assert reply.data == data[900:] and reply.offset == 900
    assert acked(gcs.one("READFILE", size=0, offset=0, session=1)).data == data[:MAX_DATA_BYTES]
    reply = gcs.one("READFILE", size=10, offset=1000, session=1)
    assert nak(reply) == ERR["EOF"] and reply.offset == 1000
    assert nak(gcs.one("READFILE", size=10, session=2)) == ERR["INVALIDSESSION"]
    assert nak(gcs.one("WRITEFILE", b"x", session=1)) == ERR["FAIL"]  # opened for reading


def test_burst_streams_offsets_and_ends_on_a_short_packet(root):
    server = FtpServer(*VEHICLE, root, burst_packets_per_poll=3)
    gcs = Gcs(server)
    data = (root / "survey" / "a.bin").read_bytes()
    acked(gcs.one("OPENFILERO", b"survey/a.bin", session=1))
    first = gcs.send("BURSTREADFILE", size=200, offset=100, session=1, seq=500)
    assert len(first) == 3  # one poll's worth straight away
    frames = burst_all(gcs, first)
    assert [f.offset for f in frames] == [100, 300, 500, 700, 900]
    assert [f.seq for f in frames] == [501, 502, 503, 504, 505]
    assert all(f.opcode == OP["ACK"] and f.req_opcode == OP["BURSTREADFILE"] for f in frames)
    assert [f.burst_complete for f in frames] == [False] * 4 + [True]
    assert b"".join(f.data for f in frames) == data[100:]
    server.close()


def test_burst_on_an_exact_multiple_ends_with_eof_at_the_length(gcs, root):
    length = 3 * MAX_DATA_BYTES
    acked(gcs.one("OPENFILERO", b"survey/exact.bin", session=1))
    frames = burst_all(gcs, gcs.send("BURSTREADFILE", size=0, session=1, seq=10))
    assert [f.opcode for f in frames] == [OP["ACK"]] * 3 + [OP["NAK"]]
    assert not any(f.burst_complete for f in frames[:3])
    eof = frames[-1]
    assert (eof.nak_code, eof.offset, eof.seq) == (ERR["EOF"], length, 14)
    # a burst asked at the end of the file: EOF echoing the requested offset
    (reply,) = gcs.send("BURSTREADFILE", size=0, offset=length, session=1)
    assert (nak(reply), reply.offset) == (ERR["EOF"], length)


def test_burst_packet_limit_and_replacement(root):
    server = FtpServer(*VEHICLE, root, burst_max_packets=2, burst_packets_per_poll=1)
    gcs = Gcs(server)
    acked(gcs.one("OPENFILERO", b"survey/exact.bin", session=1))
    frames = burst_all(gcs, gcs.send("BURSTREADFILE", size=0, session=1))
    assert [f.offset for f in frames] == [0, MAX_DATA_BYTES] and frames[-1].burst_complete
    assert frames[-1].opcode == OP["ACK"]  # a full packet ends the burst at its limit
    first = gcs.send("BURSTREADFILE", size=10, session=1)
    assert [f.offset for f in first] == [0]
    second = gcs.send("BURSTREADFILE", size=10, offset=500, session=1)  # replaces the stream
    assert [f.offset for f in burst_all(gcs, second)] == [500, 510]
    gcs.send("BURSTREADFILE", size=10, session=1)
    acked(gcs.one("TERMINATESESSION", session=1))
    assert not server.bursting and gcs.poll() == []  # terminate stops the stream
    server.close()


def test_crc32(gcs, root):
    reply = acked(gcs.one("CALCFILECRC", b"/survey/a.bin"))
    assert U32.unpack(reply.data) == (mavftp_crc32((root / "survey" / "a.bin").read_bytes()),)
    assert nak(gcs.one("CALCFILECRC", b"/survey/none")) == ERR["FILENOTFOUND"]
    reply = gcs.one("CALCFILECRC", b"/survey")
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.EISDIR


# ------------------------------------------------------------------ writing

def test_create_write_open_wo_truncate(gcs, root):
    target = root / "upload" / "plan.wpl"
    acked(gcs.one("CREATEFILE", b"/upload/plan.wpl\0", session=1))
    acked(gcs.one("WRITEFILE", b"world", offset=6, session=1))
    reply = acked(gcs.one("WRITEFILE", b"hello ", offset=0, session=1))
    assert reply.offset == 0 and reply.size == 0
    assert nak(gcs.one("READFILE", size=5, session=1)) == ERR["FAIL"]  # opened for writing
    acked(gcs.one("TERMINATESESSION", session=1))
    assert target.read_bytes() == b"hello world"
    reply = acked(gcs.one("OPENFILEWO", b"/upload/plan.wpl", session=2))
    assert U32.unpack(reply.data) == (11,)
    acked(gcs.one("WRITEFILE", b"W", offset=6, session=2))
    acked(gcs.one("TERMINATESESSION", session=2))
    assert target.read_bytes() == b"hello World"
    acked(gcs.one("TRUNCATEFILE", b"/upload/plan.wpl", offset=5))
    assert target.read_bytes() == b"hello"
    assert nak(gcs.one("OPENFILEWO", b"/upload/none", session=3)) == ERR["FILENOTFOUND"]
    assert nak(gcs.one("TRUNCATEFILE", b"/upload/none", offset=0)) == ERR["FILENOTFOUND"]
    assert nak(gcs.one("WRITEFILE", b"x", session=9)) == ERR["INVALIDSESSION"]


def test_upload_size_limit(root):
    server = FtpServer(*VEHICLE, root, max_file_bytes=100)
    gcs = Gcs(server)
    acked(gcs.one("CREATEFILE", b"upload/big", session=1))
    acked(gcs.one("WRITEFILE", b"x" * 10, offset=90, session=1))
    reply = gcs.one("WRITEFILE", b"x" * 10, offset=91, session=1)
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.EFBIG
    reply = gcs.one("TRUNCATEFILE", b"upload/big", offset=101)
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.EFBIG
    server.close()


def test_remove_mkdir_rmdir_rename(gcs, root):
    upload = root / "upload"
    acked(gcs.one("CREATEDIRECTORY", b"/upload/paths"))
    assert nak(gcs.one("CREATEDIRECTORY", b"/upload/paths")) == ERR["FILEEXISTS"]
    assert nak(gcs.one("CREATEDIRECTORY", b"/upload/a/b")) == ERR["FILENOTFOUND"]
    (upload / "paths" / "v2.wpl").write_bytes(b"path")
    reply = gcs.one("REMOVEDIRECTORY", b"/upload/paths")
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.ENOTEMPTY
    reply = gcs.one("REMOVEFILE", b"/upload/paths")
    assert nak(reply) == ERR["FAILERRNO"] and reply.data[1] == errno.EISDIR
    acked(gcs.one("RENAME", b"/upload/paths/v2.wpl\0/upload/v2.wpl"))
    assert (upload / "v2.wpl").read_bytes() == b"path"
    (upload / "v3.wpl").write_bytes(b"other")
    assert nak(gcs.one("RENAME", b"/upload/v2.wpl\0/upload/v3.wpl\0")) == ERR["FILEEXISTS"]
    assert nak(gcs.one("RENAME", b"/upload/none\0/upload/x")) == ERR["FILENOTFOUND"]
    assert nak(gcs.one("RENAME", b"/upload/v2.wpl")) == ERR["INVALIDDATASIZE"]
    assert nak(gcs.one("RENAME", b"\0/upload/x")) == ERR["INVALIDDATASIZE"]
    acked(gcs.one("REMOVEDIRECTORY", b"/upload/paths"))
    acked(gcs.one("REMOVEFILE", b"/upload/v2.wpl"))
    assert sorted(p.name for p in upload.iterdir()) == ["v3.wpl"]


@pytest.mark.parametrize("op,data", [
    ("CREATEFILE", b"/notes2.txt"), ("CREATEFILE", b"/survey/new.bin"),
    ("OPENFILEWO", b"/notes.txt"), ("TRUNCATEFILE", b"/notes.txt"),
    ("REMOVEFILE", b"/notes.txt"), ("REMOVEFILE", b"/survey/a.bin"),
    ("CREATEDIRECTORY", b"/newdir"), ("REMOVEDIRECTORY", b"/survey"),
    ("REMOVEDIRECTORY", b"/upload"), ("REMOVEDIRECTORY", b"upload/"),
    ("RENAME", b"/notes.txt\0/upload/notes.txt"), ("RENAME", b"/upload/x\0/notes3.txt"),
    ("RENAME", b"/upload\0/upload2"), ("CREATEFILE", b"/upload/../notes.txt"),
])
def test_writes_outside_the_upload_area_are_protected(gcs, root, op, data):
    (root / "upload" / "x").write_bytes(b"x")
    before = sorted(str(p.relative_to(root)) for p in root.rglob("*"))
    assert nak(gcs.one(op, data, session=1)) == ERR["FILEPROTECTED"]
    assert sorted(str(p.relative_to(root)) for p in root.rglob("*")) == before
    assert (root / "notes.txt").read_bytes() == b"hello"


def test_writes_do_not_follow_symlinks_out(gcs, root, tmp_path):
    (root / "upload" / "link").symlink_to(tmp_path / "outside.txt")
    (root / "upload" / "dirlink").symlink_to(tmp_path)
    for op, data in (("CREATEFILE", b"upload/link"), ("OPENFILEWO", b"upload/link"),
                     ("TRUNCATEFILE", b"upload/link"), ("CREATEFILE", b"upload/dirlink/new"),
                     ("CREATEDIRECTORY", b"upload/dirlink/d")):
        assert nak(gcs.one(op, data, session=1)) == ERR["FILEPROTECTED"], op
    assert (tmp_path / "outside.txt").read_bytes() == b"secret"
    assert not (tmp_path / "new").exists() and not (tmp_path / "d").exists()
    acked(gcs.one("REMOVEFILE", b"upload/link"))  # removes the link, not its target
    assert (tmp_path / "outside.txt").exists()


# ------------------------------------------------------------------ path refusals

@pytest.mark.parametrize("name,code", [
    (b"../outside.txt", "FILEPROTECTED"),
    (b"/../outside.txt", "FILEPROTECTED"),
    (b"survey/../../outside.txt", "FILEPROTECTED"),
    (b"survey/../notes.txt", "FILEPROTECTED"),  # '..' is refused even inside the root
    (b"/..", "FILEPROTECTED"),
    (b"notes.txt\0../outside.txt", "FILEPROTECTED"),  # NUL inside the name
    (b"link_out", "FILEPROTECTED"),
    (b"dir_out/outside.txt", "FILEPROTECTED"),
    (b"abs_out", "FILEPROTECTED"),
    (b"//etc/passwd", "FILENOTFOUND"),  # root-relative: there is no /etc in the root
    (b"\xff\xfe", "FILENOTFOUND"),  # not UTF-8
    (b"~/outside.txt", "FILENOTFOUND"),  # no ~ expansion
    (b"\0", "INVALIDDATASIZE"),
])
@pytest.mark.parametrize("op", ["OPENFILERO", "CALCFILECRC", "LISTDIRECTORY"])
def test_paths_leaving_the_root_are_refused_and_serving_goes_on(gcs, root, tmp_path, name, code, op):
    (root / "link_out").symlink_to("../outside.txt")
    (root / "dir_out").symlink_to(tmp_path)
    (root / "abs_out").symlink_to(tmp_path / "outside.txt")
    reply = gcs.one(op, name, session=1)
    assert nak(reply) == ERR[code], reply
    assert b"secret" not in reply.data
    assert gcs.server.open_sessions == 0
    reply = acked(gcs.one("OPENFILERO", b"notes.txt", session=2))
    assert acked(gcs.one("READFILE", size=5, session=2)).data == b"hello"


def test_symlink_inside_the_root_is_followed(gcs, root):
    (root / "latest").symlink_to("survey/a.bin")
    reply = acked(gcs.one("OPENFILERO", b"latest", session=1))
    assert U32.unpack(reply.data) == (1000,)
    assert acked(gcs.one("LISTDIRECTORY", b"/")).data.startswith(b"Flatest\t1000\0")
