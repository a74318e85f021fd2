"""A vehicle's MAVLink FTP client for pulling a neighbour's survey files over the optical
link: resumable, verified, and pure (no sockets, no clock).

:meth:`FtpClient.handle` takes one received message and the simulated time and returns the
requests to send; :meth:`FtpClient.poll` returns the requests due at the simulated time (the
next step, or a retransmission).  :meth:`link_down` / :meth:`link_up` are the link
manager's word that the optical link went away or came back.

Reads:  FILE_TRANSFER_PROTOCOL replies from the neighbour (``target_system`` /
        ``target_component``) addressed to us; the neighbour's ``manifest.sha256``
        (ftp_manifest.py) in the directory given to :meth:`sync`.
Writes: FILE_TRANSFER_PROTOCOL requests (returned, not sent); files under ``dest_dir``
        (``received/from_<j>/`` of the vehicle's root): ``<name>.part`` while a file comes
        in, fsynced and renamed to ``<name>`` only once verified.
Rate:   ``handle`` per received reply; ``poll`` at the caller's rate.
Parameters: RETRY_TIMEOUT_S, STALL_RETRIES, MAX_FILE_ATTEMPTS and the chunk size
        (constructor arguments override them).

How a pull goes: ResetSessions (a clean slate on the server, as pymavlink does), then the
manifest is read whole (OpenFileRO, BurstReadFile, TerminateSession); each listed file that
is not already here with that SHA-256 is pulled: OpenFileRO (its length must equal the
manifest's), BurstReadFile from the first missing byte, TerminateSession, CalcFileCRC32;
the file is kept only if the server's CRC-32 equals ours and its SHA-256 equals the
manifest's.

Decisions:

* One request is outstanding at a time; a burst is the only pipelining.  Every request gets
  a new seq; the seq also moves past every burst reply seen, so a new request never shares
  a reply seq with a stream still arriving.
* Bytes are kept only in order: a burst packet at the first missing offset is written, one
  before it is a duplicate, one after it means a packet was lost, and a new burst is
  requested at once from the first missing offset (the server replaces its stream).  So the
  last good offset is always the length of the partial file.  Data packets are accepted by
  session and offset whatever their seq: in one session they can only carry that file's
  bytes at that offset.  Control decisions (a gap, burst_complete, EOF) are taken only on
  packets of the current stream: seq and offset advance together from the request.
* Timeouts (simulated time): a request unanswered for ``retry_timeout_s`` is sent again (a
  burst is asked again from the first missing byte).  ``stall_retries`` timeouts in a row
  mean the link is gone: the session is given up.  The same happens at once on
  :meth:`link_down`, and nothing is sent until :meth:`link_up`.  The pull then resumes with
  ResetSessions and a NEW session id: the file is opened again and read on from the last
  good offset (``resumes`` counts these reopenings); the manifest is read again from the
  start (it may have grown).  Requests without a session (CRC) are simply sent again.
* Verification failure counts the file's bytes in ``bytes_corrupted`` and pulls it again
  from scratch, up to ``max_file_attempts`` times.  A file that cannot be had counts its
  bytes in ``bytes_lost``: gone from the server, its length not the manifest's, its open
  refused, attempts used up, or a local write that failed.  A file given up is not pulled
  again by a later :meth:`sync` unless the manifest lists it with another SHA-256, so its
  bytes count once.  An open refused because the server's sessions are busy
  (NoSessionsAvailable, or Fail for a session id still open) is not a refusal of the file:
  the client resets its own sessions, waits ``retry_timeout_s`` and asks again, for as long
  as it takes.
* A manifest line that is malformed or names anything but a plain file name is never
  pulled (it counts in ``entries_refused``); the other lines still are.
* Replies not from the neighbour, not addressed to us, or not answering the outstanding
  request are ignored; bad input never raises.
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from autopilot.mavlink.ftp_manifest import (
    MANIFEST_NAME,
    PARTIAL_SUFFIX,
    ManifestEntry,
    file_sha256,
    parse_manifest_lines,
)
from autopilot.mavlink.ftp_wire import (
    ERR_EOF,
    ERR_FAIL,
    ERR_NO_SESSIONS_AVAILABLE,
    MAX_DATA_BYTES,
    OP_ACK,
    OP_BURST_READ_FILE,
    OP_CALC_FILE_CRC32,
    OP_NAK,
    OP_OPEN_FILE_RO,
    OP_RESET_SESSIONS,
    OP_TERMINATE_SESSION,
    SEQ_MODULO,
    SESSION_MODULO,
    FtpFrame,
    file_crc32,
    frame_of,
    ftp_message,
    seq_after,
    seq_distance,
)
from messages.atomic_file import fsync_file, replace_durably

#: Time without the expected reply after which a request is sent again.
RETRY_TIMEOUT_S = 0.5
#: Timeouts in a row after which the link counts as dropped and the session is given up.
STALL_RETRIES = 3
#: Pulls of one file that may fail verification before it is given up.
MAX_FILE_ATTEMPTS = 3

_U32 = struct.Struct("<I")
#: NAKs of an open that a reset of our old sessions may cure.
_SESSION_BUSY = (ERR_FAIL, ERR_NO_SESSIONS_AVAILABLE)
#: Half the seq wheel: a seq less than this far ahead counts as later.
_SEQ_HALF = SEQ_MODULO // 2


@dataclass
class FtpClientCounters:
    files_completed: int = 0
    bytes_delivered: int = 0  # bytes of verified files renamed into place
    bytes_corrupted: int = 0  # bytes of pulled files that failed verification
    bytes_lost: int = 0  # bytes of listed files given up
    resumes: int = 0  # files reopened with a new session after a drop
    retransmissions: int = 0
    entries_refused: int = 0  # manifest lines not pulled: a name that is not plain, or malformed


#: The states a pull ends in: a record in one of them never changes again.
FINAL_STATES = frozenset(("done", "failed"))


@dataclass
class TransferRecord:
    """One file's pull, for logs and tests (times are simulated seconds). Only the pull
    being made changes its record; once done or failed (FINAL_STATES) the record is final,
    and pulling the file again makes a new record (the transfer log relies on it)."""

    name: str
    size_bytes: int
    started_s: float
    data_done_s: float | None = None
    completed_s: float | None = None
    resumes: int = 0
    attempts: int = 1
    state: str = "pulling"  # pulling, done, failed


@dataclass
class _Read:
    """A remote file being read: into memory (manifest) or into a partial file."""

    remote_path: str
    entry: ManifestEntry | None  # None: the manifest
    part: Path | None = None
    handle: BinaryIO | None = None
    buffer: bytearray = field(default_factory=bytearray)
    received: int = 0
    size: int | None = None

    def write(self, data: bytes) -> None:
        if self.handle is None:
            self.buffer += data
        else:
            self.handle.write(data)
        self.received += len(data)


@dataclass
class _Outstanding:
    frame: FtpFrame
    sent_s: float
    timeouts: int = 0


class FtpClient:
    """Pulls one neighbour's survey files (see module docstring)."""

    def __init__(self, system_id: int, component_id: int, target_system: int,
                 target_component: int, dest_dir: Path, *, chunk_bytes: int = MAX_DATA_BYTES,
                 retry_timeout_s: float = RETRY_TIMEOUT_S, stall_retries: int = STALL_RETRIES,
                 max_file_attempts: int = MAX_FILE_ATTEMPTS) -> None:
        if not (isinstance(chunk_bytes, int) and 1 <= chunk_bytes <= MAX_DATA_BYTES):
            raise ValueError(f"chunk_bytes must be in 1..{MAX_DATA_BYTES}, got {chunk_bytes!r}")
        if not (math.isfinite(retry_timeout_s) and retry_timeout_s > 0.0):
            raise ValueError(f"retry_timeout_s must be > 0 s, got {retry_timeout_s!r}")
        for name, value in (("stall_retries", stall_retries), ("max_file_attempts", max_file_attempts)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        self.system_id = system_id
        self.component_id = component_id
        self.target = (target_system, target_component)
        self.dest_dir = Path(dest_dir)
        self.dest_dir.mkdir(parents=True, exist_ok=True)
        self.chunk_bytes = chunk_bytes
        self.retry_timeout_s = float(retry_timeout_s)
        self.stall_retries = stall_retries
        self.max_file_attempts = max_file_attempts
        self.counters = FtpClientCounters()
        self.records: dict[str, TransferRecord] = {}
        self._have: dict[str, str] = {}  # name -> sha256 of files verified here
        self._given_up: dict[str, str] = {}  # name -> sha256 of files counted as lost
        self._dirs: deque[str] = deque()  # directories whose manifest is to be read
        self._files: deque[tuple[str, ManifestEntry]] = deque()
        self._read: _Read | None = None
        self._step = "idle"  # reset, open, burst, terminate, crc, parse, idle
        self._out: _Outstanding | None = None
        self._seq = 0
        self._session = 0
        self._link_up = True
        self._need_reset = True
        self._resuming = False
        self._hold_until_s: float | None = None

    # ------------------------------------------------------------------ public API
    @property
    def idle(self) -> bool:
        """Nothing left to pull."""
        return self._step == "idle" and not self._dirs and not self._files and self._read is None

    @property
    def pulling(self) -> tuple[str, int] | None:
        """The listed file being pulled now and its bytes received so far (its last good
        offset), or None between files."""
        read = self._read
        if read is None or read.entry is None:
            return None
        return read.entry.name, read.received

    def sync(self, remote_dir: str) -> None:
        """Pull every file of the neighbour's ``remote_dir`` manifest not yet here."""
        remote_dir = remote_dir.rstrip("/") or "/"
        if remote_dir not in self._dirs:
            self._dirs.append(remote_dir)

    def link_down(self, now_s: float) -> None:
        """The link is gone: give up the session; send nothing until :meth:`link_up`."""
        self._link_up = False
        self._drop()

    def link_up(self, now_s: float) -> list[Any]:
        """The link is back: resume (returns the first request)."""
        self._link_up = True
        return self.poll(now_s)

    def handle(self, msg: Any, now_s: float, *, frame: FtpFrame | None = None) -> list[Any]:
        """Requests that follow one received message. ``frame``: ``frame_of(msg)``, if the
        caller has decoded it already."""
        if frame is None:
            frame = frame_of(msg)
        out = self._out
        if frame is None or out is None or frame.opcode not in (OP_ACK, OP_NAK):
            return []
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target \
                or getattr(msg, "target_system", None) != self.system_id \
                or getattr(msg, "target_component", None) != self.component_id:
            return []
        if frame.req_opcode == OP_BURST_READ_FILE:
            return self._send(self._on_burst_reply(frame, out, now_s), now_s)
        if frame.req_opcode != out.frame.opcode or frame.session != out.frame.session \
                or frame.seq != seq_after(out.frame.seq):
            return []
        self._out = None
        return self._send(self._on_reply(frame, now_s), now_s)

    def poll(self, now_s: float) -> list[Any]:
        if not self._link_up:
            return []
        out = self._out
        if out is None:
            if self._hold_until_s is not None and not now_s >= self._hold_until_s:
                return []
            self._hold_until_s = None
            return self._send(self._next(now_s), now_s)
        if not now_s - out.sent_s >= self.retry_timeout_s:
            return []
        out.timeouts += 1
        if out.timeouts >= self.stall_retries and out.frame.opcode != OP_CALC_FILE_CRC32:
            self._drop()
            return self._send(self._next(now_s), now_s)
        self.counters.retransmissions += 1
        if out.frame.opcode == OP_BURST_READ_FILE:
            frame = self._burst_request()  # from the first missing byte, with a new seq
        else:
            frame = out.frame
        timeouts = out.timeouts
        sent = self._send(frame, now_s)
        self._out.timeouts = timeouts
        return sent

    # ------------------------------------------------------------------ steps
    def _next(self, now_s: float) -> FtpFrame | None:
        """The request that starts the next step (None when there is nothing to do)."""
        if self._read is None and not self._dirs and not self._files:
            self._step = "idle"
            return None
        if self._need_reset:
            self._step = "reset"
            return self._request(OP_RESET_SESSIONS)
        if self._read is None:
            if self._dirs:
                remote_dir = self._dirs.popleft()
                self._read = _Read(_join(remote_dir, MANIFEST_NAME), None)
            else:
                self._read = self._next_file(now_s)
            if self._read is None:
                self._step = "idle"
                return None
        if self._step == "crc":
            return self._request(OP_CALC_FILE_CRC32, _name(self._read.remote_path))
        if self._step == "parse":
            return self._finish_manifest(self._read, now_s)
        self._step = "open"
        self._session = (self._session + 1) % SESSION_MODULO
        return self._request(OP_OPEN_FILE_RO, _name(self._read.remote_path))

    def _next_file(self, now_s: float) -> _Read | None:
        while self._files:
            remote_dir, entry = self._files.popleft()
            if self._already_here(entry) or self._given_up.get(entry.name) == entry.sha256:
                continue
            part = self.dest_dir / (entry.name + PARTIAL_SUFFIX)
            self.records[entry.name] = TransferRecord(entry.name, entry.size_bytes, now_s)
            try:
                handle = open(part, "wb")  # noqa: SIM115 - open until the data is complete
            except OSError:
                self._lose(entry)
                continue
            return _Read(_join(remote_dir, entry.name), entry, part, handle)
        return None

    def _already_here(self, entry: ManifestEntry) -> bool:
        if self._have.get(entry.name) == entry.sha256:
            return True
        path = self.dest_dir / entry.name
        try:
            here = path.is_file() and path.stat().st_size == entry.size_bytes \
                and file_sha256(path) == entry.sha256
        except OSError:
            here = False
        if here:
            self._have[entry.name] = entry.sha256
        return here

    def _on_reply(self, frame: FtpFrame, now_s: float) -> FtpFrame | None:
        if self._step == "reset":
            self._need_reset = False
            return self._next(now_s)
        read = self._read
        if read is None:
            return self._next(now_s)
        if self._step == "open":
            return self._on_open(frame, read, now_s)
        if self._step == "terminate":
            self._step = "crc" if read.entry is not None else "parse"
            return self._next(now_s)
        if self._step == "crc":
            return self._on_crc(frame, read, now_s)
        return None

    def _on_open(self, frame: FtpFrame, read: _Read, now_s: float) -> FtpFrame | None:
        if frame.opcode == OP_NAK:
            if frame.nak_code in _SESSION_BUSY:
                self._need_reset = True  # clear our old sessions, wait, and try again
                self._hold_until_s = now_s + self.retry_timeout_s
                return None
            return self._give_up(read, now_s)
        if len(frame.data) < _U32.size:
            return self._give_up(read, now_s)
        read.size = _U32.unpack_from(frame.data)[0]
        if read.entry is not None and read.size != read.entry.size_bytes:
            return self._give_up(read, now_s)  # not the file the manifest lists
        if read.entry is not None and self._resuming:
            self._resuming = False
            self.counters.resumes += 1
            self.records[read.entry.name].resumes += 1
        if read.received >= read.size:
            return self._data_done(read, now_s)
        self._step = "burst"
        return self._burst_request()

    def _burst_request(self) -> FtpFrame:
        return self._request(OP_BURST_READ_FILE, size=self.chunk_bytes, offset=self._read.received,
                             session=self._session)

    def _on_burst_reply(self, frame: FtpFrame, out: _Outstanding, now_s: float) -> FtpFrame | None:
        read = self._read
        if self._step != "burst" or read is None or frame.session != self._session:
            return None
        self._note_seq(frame.seq)
        request = out.frame
        current = self._in_stream(frame, request)
        if frame.opcode == OP_NAK:
            if not current:
                return None
            self._out = None
            if frame.nak_code != ERR_EOF:
                self._drop()  # the server lost our session: resume with a new one
                return self._next(now_s)
            if read.received < frame.offset:
                return self._burst_request()  # the tail was lost
            return self._give_up(read, now_s)  # the file ended before its length
        if frame.offset == read.received and frame.data:
            try:
                read.write(frame.data[:read.size - read.received])
            except OSError:
                return self._give_up(read, now_s)
            out.sent_s, out.timeouts = now_s, 0
            if read.received >= read.size:
                self._out = None
                return self._data_done(read, now_s)
        elif frame.offset > read.received:
            if current:
                self._out = None
                return self._burst_request()  # a packet was lost: ask from the gap
            return None
        if current and frame.burst_complete:
            self._out = None
            if len(frame.data) < request.size:
                return self._give_up(read, now_s)  # short packet before the length: EOF early
            return self._burst_request()
        return None

    def _in_stream(self, frame: FtpFrame, request: FtpFrame) -> bool:
        """Whether ``frame`` belongs to the stream answering ``request``."""
        if request.opcode != OP_BURST_READ_FILE or frame.offset < request.offset:
            return False
        packets, rest = divmod(frame.offset - request.offset, request.size)
        return rest == 0 and seq_distance(frame.seq, seq_after(request.seq)) == packets

    def _data_done(self, read: _Read, now_s: float) -> FtpFrame | None:
        if read.entry is not None:
            self.records[read.entry.name].data_done_s = now_s
            handle, read.handle = read.handle, None
            try:
                try:
                    fsync_file(handle)  # the bytes are on disk before the file is renamed into place
                finally:
                    handle.close()
            except OSError:
                return self._give_up(read, now_s)
        self._step = "terminate"
        return self._request(OP_TERMINATE_SESSION, session=self._session)

    def _finish_manifest(self, read: _Read, now_s: float) -> FtpFrame | None:
        self._read = None
        remote_dir = read.remote_path.rsplit("/", 1)[0] or "/"
        entries, errors = parse_manifest_lines(bytes(read.buffer))
        self.counters.entries_refused += len(errors)
        for entry in entries:
            if entry.name != MANIFEST_NAME and (remote_dir, entry) not in self._files:
                self._files.append((remote_dir, entry))
        self._step = "idle"
        return self._next(now_s)

    def _on_crc(self, frame: FtpFrame, read: _Read, now_s: float) -> FtpFrame | None:
        entry = read.entry
        if frame.opcode == OP_NAK or len(frame.data) < _U32.size:
            return self._give_up(read, now_s)
        remote_crc = _U32.unpack_from(frame.data)[0]
        try:
            good = remote_crc == file_crc32(read.part) and file_sha256(read.part) == entry.sha256
            if good:
                replace_durably(read.part, self.dest_dir / entry.name)
        except OSError:
            return self._give_up(read, now_s)
        if good:
            self._have[entry.name] = entry.sha256
            record = self.records[entry.name]
            record.state, record.completed_s = "done", now_s
            self.counters.files_completed += 1
            self.counters.bytes_delivered += entry.size_bytes
            self._read = None
            self._step = "idle"
            return self._next(now_s)
        self.counters.bytes_corrupted += entry.size_bytes
        record = self.records[entry.name]
        if record.attempts >= self.max_file_attempts:
            return self._give_up(read, now_s)
        record.attempts += 1
        try:
            handle = open(read.part, "wb")  # noqa: SIM115 - open until the data is complete
        except OSError:
            return self._give_up(read, now_s)
        self._read = _Read(read.remote_path, entry, read.part, handle)
        self._step = "idle"
        return self._next(now_s)

    def _give_up(self, read: _Read, now_s: float) -> FtpFrame | None:
        """Stop pulling ``read`` (its bytes are lost) and go on with the next one."""
        if self._step in ("open", "burst"):
            self._need_reset = True  # a session may be open on the server: clear it
        with contextlib.suppress(OSError):
            if read.handle is not None:
                read.handle.close()
            if read.part is not None:
                read.part.unlink(missing_ok=True)
        if read.entry is not None:
            self._lose(read.entry)
        self._read = None
        self._step = "idle"
        self._resuming = False
        return self._next(now_s)

    def _lose(self, entry: ManifestEntry) -> None:
        self.counters.bytes_lost += entry.size_bytes
        self._given_up[entry.name] = entry.sha256
        self.records[entry.name].state = "failed"

    def _drop(self) -> None:
        """The session (if any) is lost; the next step resumes with a new one."""
        self._out = None
        if self._step in ("open", "burst"):
            self._need_reset = True
            if self._read is not None:
                if self._read.entry is None:  # the manifest is read again from the start
                    self._read.buffer.clear()
                    self._read.received = 0
                else:
                    self._resuming = True
        elif self._step == "terminate" and self._read is not None:
            # the data is complete; the server reclaims the session on its own
            self._step = "crc" if self._read.entry is not None else "parse"
        elif self._step == "reset":
            self._need_reset = True

    # ------------------------------------------------------------------ wire
    def _request(self, opcode: int, data: bytes = b"", size: int | None = None,
                 offset: int = 0, session: int | None = None) -> FtpFrame:
        frame = FtpFrame(self._seq, self._session if session is None else session, opcode,
                         len(data) if size is None else size, offset=offset, data=data)
        self._seq = seq_after(self._seq)
        return frame

    def _note_seq(self, reply_seq: int) -> None:
        if seq_distance(reply_seq, self._seq) < _SEQ_HALF:
            self._seq = seq_after(reply_seq)

    def _send(self, frame: FtpFrame | None, now_s: float) -> list[Any]:
        if frame is None:
            return []
        self._out = _Outstanding(frame, now_s)
        return [ftp_message(frame, *self.target)]


def _join(remote_dir: str, name: str) -> str:
    return f"{remote_dir.rstrip('/')}/{name}"


def _name(path: str) -> bytes:
    return path.encode("utf-8")
