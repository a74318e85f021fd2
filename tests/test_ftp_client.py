"""Tests of autopilot.mavlink.ftp_client (the resumable vehicle-to-vehicle puller) and
autopilot.mavlink.ftp_manifest (the sender's manifest), against the real FtpServer over
the in-process link of tests/ftp_link.py, in simulated time."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.mavlink.ftp_client import RETRY_TIMEOUT_S, STALL_RETRIES, FtpClient
from autopilot.mavlink.ftp_manifest import (
    MANIFEST_HEADER,
    MANIFEST_NAME,
    ManifestEntry,
    add_to_manifest,
    file_sha256,
    format_manifest,
    is_plain_name,
    parse_manifest,
    read_manifest,
    write_manifest,
)
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.ftp_wire import MAX_DATA_BYTES, FtpFrame, frame_of, ftp_message
from messages.dialect import load
from tests.ftp_link import Drop, LossyLink

mav = load()
SENDER = (2, mav.MAV_COMP_ID_AUTOPILOT1)
RECEIVER = (1, mav.MAV_COMP_ID_AUTOPILOT1)
SEED = 5
LIMIT_S = 120.0
OP_OPEN = mav.MAV_FTP_OPCODE_OPENFILERO
OP_BURST = mav.MAV_FTP_OPCODE_BURSTREADFILE
OP_RESET = mav.MAV_FTP_OPCODE_RESETSESSION


@pytest.fixture
def sender(tmp_path):
    root = tmp_path / "vehicle_2_fs"
    (root / "survey").mkdir(parents=True)
    return root


def add_files(root, rng, sizes, prefix="sss"):
    names = []
    for size in sizes:
        name = f"{prefix}_{len(list((root / 'survey').iterdir())):04d}.bin"
        (root / "survey" / name).write_bytes(rng.bytes(int(size)))
        add_to_manifest(root / "survey", name)
        names.append(name)
    return names


def make(tmp_path, sender, **client_kw):
    server = FtpServer(*SENDER, sender, burst_packets_per_poll=1)
    dest = tmp_path / "vehicle_1_fs" / "received" / "from_2"
    client = FtpClient(*RECEIVER, *SENDER, dest, **client_kw)
    return server, client, dest


class Tap(LossyLink):
    """The link, also keeping every request the client sent (as FTP frames)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.requests = []

    def _send(self, msgs, packer, queue):
        if packer is self._client_out:
            self.requests += [(self.now_s, frame_of(m)) for m in msgs]
        super()._send(msgs, packer, queue)


# ------------------------------------------------------------------ manifest

def test_manifest_round_trip_and_format(tmp_path):
    rng = np.random.default_rng(SEED)
    (tmp_path / "b.bin").write_bytes(rng.bytes(10))
    (tmp_path / "a.bin").write_bytes(b"")
    (tmp_path / "c.bin.part").write_bytes(b"partial")
    (tmp_path / ".hidden").write_bytes(b"h")
    entries = write_manifest(tmp_path)
    assert [e.name for e in entries] == ["a.bin", "b.bin"]
    text = (tmp_path / MANIFEST_NAME).read_text()
    assert text.splitlines()[0] == MANIFEST_HEADER
    assert text.splitlines()[1] == "a.bin\t0\t" + file_sha256(tmp_path / "a.bin")
    assert read_manifest(tmp_path) == entries
    (tmp_path / "c.bin.part").rename(tmp_path / "c.bin")
    entry = add_to_manifest(tmp_path, "c.bin")
    assert entry == ManifestEntry("c.bin", 7, file_sha256(tmp_path / "c.bin"))
    assert [e.name for e in read_manifest(tmp_path)] == ["a.bin", "b.bin", "c.bin"]
    assert not list(tmp_path.glob(f".{MANIFEST_NAME}*"))  # the temporary file is gone


@pytest.mark.parametrize("name", ["", ".", "..", ".hidden", "a/b", "a\\b", "a\tb", "a\nb", "a\0b"])
def test_manifest_refuses_names_that_are_not_plain(name):
    assert not is_plain_name(name)
    with pytest.raises(ValueError):
        format_manifest([ManifestEntry(name, 1, "0" * 64)])


@pytest.mark.parametrize("text", [
    b"", b"no header\n", MANIFEST_HEADER.encode() + b"\na.bin\t1\n",
    MANIFEST_HEADER.encode() + b"\na.bin\tx\t" + b"0" * 64 + b"\n",
    MANIFEST_HEADER.encode() + b"\na.bin\t1\t" + b"g" * 64 + b"\n",
    MANIFEST_HEADER.encode() + b"\n../a\t1\t" + b"0" * 64 + b"\n",
    MANIFEST_HEADER.encode() + b"\na\t1\t" + b"0" * 64 + b"\na\t1\t" + b"0" * 64 + b"\n",
    b"\xff\xfe",
])
def test_manifest_parser_refuses_malformed_input(text):
    with pytest.raises(ValueError):
        parse_manifest(text)


# ------------------------------------------------------------------ pulls

def test_pull_over_a_clean_link(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    names = add_files(sender, rng, [5_000, 3 * MAX_DATA_BYTES, 0, 70_001])
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER)
    assert link.run_until_idle(LIMIT_S)
    for name in names:
        assert file_sha256(dest / name) == file_sha256(sender / "survey" / name)
    assert sorted(p.name for p in dest.iterdir()) == sorted(names)  # no .part left
    c = client.counters
    assert (c.files_completed, c.bytes_corrupted, c.bytes_lost, c.resumes) == (4, 0, 0, 0)
    assert c.bytes_delivered == 5_000 + 3 * MAX_DATA_BYTES + 70_001
    assert all(r.state == "done" and r.resumes == 0 for r in client.records.values())
    assert link.requests[0][1].opcode == OP_RESET
    assert server.open_sessions == 0  # every session terminated


def test_only_new_files_are_pulled(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    add_files(sender, rng, [4_000, 4_000])
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER)
    assert link.run_until_idle(LIMIT_S)
    new = add_files(sender, rng, [2_000])
    served_before = server.stats.bytes_read
    client.sync("/survey/")
    assert link.run_until_idle(LIMIT_S)
    manifest_bytes = (sender / "survey" / MANIFEST_NAME).stat().st_size
    assert server.stats.bytes_read - served_before == manifest_bytes + 2_000
    assert client.counters.files_completed == 3 and (dest / new[0]).exists()
    # a fresh client finds the files already here and pulls nothing but the manifest
    fresh = FtpClient(*RECEIVER, *SENDER, dest)
    fresh.sync("/survey")
    link2 = Tap(fresh, server, RECEIVER, SENDER)
    assert link2.run_until_idle(LIMIT_S)
    assert fresh.counters.files_completed == 0
    assert not [f for _, f in link2.requests
                if f.opcode == OP_OPEN and not f.data.endswith(MANIFEST_NAME.encode())]


def test_resume_after_a_drop_uses_a_new_session_from_the_last_good_offset(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [60_000])
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER, drops=[Drop(0.1, 0.6)])
    assert link.run_until_idle(LIMIT_S)
    assert file_sha256(dest / name) == file_sha256(sender / "survey" / name)
    assert client.counters.resumes == 1 and client.records[name].resumes == 1
    opens = [(t, f) for t, f in link.requests
             if f.opcode == OP_OPEN and f.data == f"/survey/{name}".encode()]
    assert len(opens) == 2
    (t_resume, reopen) = opens[1]
    assert t_resume >= 0.6 and reopen.session != opens[0][1].session
    resets = [t for t, f in link.requests if f.opcode == OP_RESET]
    assert any(0.6 <= t < t_resume for t in resets)  # the old session is cleared first
    # the last good offset, from what reached the client before the drop
    good = 0
    for t, msg in link.to_client:
        f = frame_of(msg)
        if t < 0.1 and f.req_opcode == OP_BURST and f.session == opens[0][1].session \
                and f.offset == good:
            good += len(f.data)
    assert 0 < good < 60_000
    bursts_after = [f for t, f in link.requests if f.opcode == OP_BURST and t > t_resume]
    assert (bursts_after[0].session, bursts_after[0].offset) == (reopen.session, good)
    assert bytes_burst_after(link, t_resume) == 60_000 - good  # nothing read twice


def bytes_burst_after(link, t0):
    return sum(len(frame_of(m).data) for t, m in link.to_client
               if t > t0 and frame_of(m).req_opcode == OP_BURST)


def test_drop_found_by_timeouts_without_the_link_manager(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [50_000])
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    outage_s = (STALL_RETRIES + 2) * RETRY_TIMEOUT_S
    link = Tap(client, server, RECEIVER, SENDER, drops=[Drop(0.1, 0.1 + outage_s)], notify=False)
    assert link.run_until_idle(LIMIT_S)
    assert file_sha256(dest / name) == file_sha256(sender / "survey" / name)
    assert client.counters.resumes >= 1 and client.counters.retransmissions >= 1


def test_short_loss_is_a_retransmission_not_a_resume(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [50_000])
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    outage_s = RETRY_TIMEOUT_S / 2
    link = Tap(client, server, RECEIVER, SENDER, drops=[Drop(0.1, 0.1 + outage_s)], notify=False)
    assert link.run_until_idle(LIMIT_S)
    assert file_sha256(dest / name) == file_sha256(sender / "survey" / name)
    assert client.counters.resumes == 0 and client.counters.retransmissions >= 1


def test_random_frame_loss(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    names = add_files(sender, rng, rng.integers(1_000, 40_000, size=6))
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER, rng=np.random.default_rng(SEED + 1),
               loss_probability=0.05)
    assert link.run_until_idle(LIMIT_S)
    assert link.frames_lost > 0
    for name in names:
        assert file_sha256(dest / name) == file_sha256(sender / "survey" / name)
    assert client.counters.files_completed == 6 and client.counters.bytes_lost == 0


def test_verification_failure_is_counted_and_the_file_given_up(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [3_000])
    path = sender / "survey" / name
    path.write_bytes(rng.bytes(3_000))  # same length, not what the manifest says
    server, client, dest = make(tmp_path, sender, max_file_attempts=2)
    client.sync("/survey")
    assert Tap(client, server, RECEIVER, SENDER).run_until_idle(LIMIT_S)
    c = client.counters
    assert (c.files_completed, c.bytes_corrupted, c.bytes_lost) == (0, 2 * 3_000, 3_000)
    assert client.records[name].state == "failed" and client.records[name].attempts == 2
    assert list(dest.iterdir()) == []  # neither the bad file nor its partial


def test_missing_or_changed_files_are_lost_not_pulled(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    gone, grown, good = add_files(sender, rng, [1_000, 1_000, 1_000])
    (sender / "survey" / gone).unlink()
    (sender / "survey" / grown).write_bytes(rng.bytes(1_500))
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    assert Tap(client, server, RECEIVER, SENDER).run_until_idle(LIMIT_S)
    c = client.counters
    assert (c.files_completed, c.bytes_lost, c.bytes_corrupted) == (1, 2_000, 0)
    assert sorted(p.name for p in dest.iterdir()) == [good]


def test_manifest_names_that_could_escape_are_refused(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [500])
    manifest = sender / "survey" / MANIFEST_NAME
    sha = file_sha256(sender / "survey" / name)
    manifest.write_bytes(manifest.read_bytes() + f"../../evil\t500\t{sha}\n".encode())
    server, client, _ = make(tmp_path, sender)
    client.sync("/survey")
    assert Tap(client, server, RECEIVER, SENDER).run_until_idle(LIMIT_S)
    assert client.counters.entries_refused == 1 and client.counters.files_completed == 1
    assert not (tmp_path / "vehicle_1_fs" / "evil").exists() and not (tmp_path / "evil").exists()


def test_replies_from_others_are_ignored(tmp_path, sender):
    server, client, _ = make(tmp_path, sender)
    client.sync("/survey")
    (request,) = client.poll(0.0)
    impostor = mav.MAVLink(None, 3, 1)
    inbox = mav.MAVLink(None, *RECEIVER)
    real = mav.MAVLink(None, *SENDER)
    server_in = mav.MAVLink(None, *SENDER)
    (parsed,) = server_in.parse_buffer(request.pack(mav.MAVLink(None, *RECEIVER)))
    (reply,) = server.handle(parsed, 0.0)
    (fake,) = inbox.parse_buffer(reply.pack(impostor))
    assert client.handle(fake, 0.0) == []  # from system 3, not the neighbour
    (genuine,) = inbox.parse_buffer(reply.pack(real))
    assert len(client.handle(genuine, 0.0)) == 1  # the reset answered: the next request


def test_an_open_refused_for_good_gives_the_file_up_at_once(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [800])
    manifest = sender / "survey" / MANIFEST_NAME
    (sender / "survey" / "dir.bin").mkdir()  # listed, but a directory on the server
    manifest.write_bytes(manifest.read_bytes() + f"dir.bin\t800\t{'0' * 64}\n".encode())
    server, client, dest = make(tmp_path, sender)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER)
    assert link.run_until_idle(LIMIT_S)
    opens = [f for _, f in link.requests if f.opcode == OP_OPEN and f.data == b"/survey/dir.bin"]
    assert len(opens) == 1
    assert (client.counters.bytes_lost, client.counters.files_completed) == (800, 1)
    assert sorted(p.name for p in dest.iterdir()) == [name]


def test_busy_server_sessions_are_waited_for(tmp_path, sender):
    rng = np.random.default_rng(SEED)
    (name,) = add_files(sender, rng, [800])
    server = FtpServer(*SENDER, sender, max_sessions=1)
    ground = mav.MAVLink(None, 255, 190)
    server_in = mav.MAVLink(None, *SENDER)
    path = f"/survey/{name}".encode()
    hold = ftp_message(FtpFrame(0, 9, OP_OPEN, len(path), data=path), *SENDER)
    (parsed,) = server_in.parse_buffer(hold.pack(ground))
    (ack,) = server.handle(parsed, 0.0)  # the ground station holds the only session
    assert frame_of(ack).opcode == mav.MAV_FTP_OPCODE_ACK
    dest = tmp_path / "vehicle_1_fs" / "received" / "from_2"
    client = FtpClient(*RECEIVER, *SENDER, dest)
    client.sync("/survey")
    link = Tap(client, server, RECEIVER, SENDER)
    assert link.run_until_idle(LIMIT_S)
    assert client.counters.files_completed == 1 and client.counters.bytes_lost == 0
    busy = [m for _, m in link.to_client
            if frame_of(m).nak_code == mav.MAV_FTP_ERR_NOSESSIONSAVAILABLE]
    assert busy  # it was refused first, then got the session the ground station left idle
    assert server.stats.naks[mav.MAV_FTP_ERR_NOSESSIONSAVAILABLE] == len(busy)

