"""Vehicle side of MAVLink FTP (https://mavlink.io/en/services/ftp.html), message 110.

A protocol state machine in the shape of mission_server.py: :meth:`FtpServer.handle` takes
one received message and the simulated time and returns the replies; :meth:`FtpServer.poll`
returns the next packets of running burst reads and closes sessions left idle.  No sockets
and no clock; the only IO is on the files under the FTP root.

Reads:  FILE_TRANSFER_PROTOCOL addressed to our system id (component ours or 0); every other
        message is ignored.  The files under ``root`` (ftp_files.py decides which).
Writes: FILE_TRANSFER_PROTOCOL replies (returned, not sent), addressed to the requester's
        system and component; files inside the upload areas.
Rate:   ``handle`` per received request; ``poll`` at the caller's rate (the vehicle's
        scheduler), each call sending at most ``burst_packets_per_poll`` packets per burst.
Parameters: MAX_SESSIONS, SESSION_RECLAIM_S, SESSION_TIMEOUT_S, BURST_PACKETS_PER_POLL,
        BURST_MAX_PACKETS, MAX_UPLOAD_FILE_BYTES (constructor arguments override them); the
        root, the upload areas and the server's MAVLink ids.

Opcodes: None, TerminateSession, ResetSessions, ListDirectory, OpenFileRO, ReadFile,
BurstReadFile, CreateFile, OpenFileWO, WriteFile, TruncateFile, RemoveFile,
CreateDirectory, RemoveDirectory, Rename, CalcFileCRC32: what pymavlink's mavftp, MAVProxy's
ftp module, MAVSDK's Ftp plugin and QGroundControl send.  Anything else is NAK
UnknownCommand; a received ACK or NAK is ignored (as ArduPilot does).

Decisions:

* Every reply has seq = request seq + 1 (a burst continues from there, one per packet),
  echoes the request's session and opcode (req_opcode), and a NAK echoes the request's
  offset.
* Repeated requests.  The last request of each requester and the replies it got are kept.
  A request equal to it in every header field and in its data is a retransmission (the
  client lost our reply): it gets the same replies and does not run again, so a repeated
  CreateFile does not truncate what was written since and a repeated RemoveFile does not
  turn into FileNotFound.  BurstReadFile is the exception: reading has no side effect, and
  a client that repeats one has lost the stream, so the stream restarts from the requested
  offset.  pymavlink re-sends a stalled burst with the same seq and a new offset, which is a
  new request by the rule above and restarts the stream there.
* Sessions.  Session ids are the client's (as on ArduPilot): a session is the requester's
  (system, component) and the id it sent.  OpenFileRO, CreateFile and OpenFileWO open one;
  an id already open for that requester gets NAK Fail unless it has been idle for
  SESSION_RECLAIM_S (the client lost our ACK and moved on).  At most ``max_sessions`` are
  open; when all are, the one idle longest is reclaimed if idle for SESSION_RECLAIM_S, else
  NAK NoSessionsAvailable.  A session is reclaimed only once the new open has succeeded:
  an open the file system refuses leaves every session open.  ``poll`` closes sessions idle
  for SESSION_TIMEOUT_S.
  ResetSessions closes the requester's sessions only and is always ACKed;
  TerminateSession of a session that is not open is NAK InvalidSession (PX4's answer;
  pymavlink accepts either).  Read and write requests on a session that is not open get
  InvalidSession, on one opened for the other direction Fail.
* OpenFileRO's ACK carries the file length (u32), as does OpenFileWO's.  Files beyond u32
  are refused (FailErrno EFBIG).
* ReadFile and BurstReadFile read ``size`` bytes per packet (0 means the most a packet
  holds).  A burst sends at most ``burst_max_packets`` ACKs, each at its own offset; the
  last one has burst_complete set.  A short read ends it there.  When the read position
  reaches the end of the file on a full packet, the burst ends with NAK EOF whose offset is
  the position of the read that found the end: the file length, which for a burst requested
  at the end of the file is the requested offset.  pymavlink ignores an EOF NAK at an offset
  before the start of its burst, and takes one beyond its read position as a lost tail, so
  this is the only offset that ends a file whose length is an exact multiple of the chunk.
* ListDirectory: offset is the index of the first entry wanted; entries that fit in one
  packet, each NUL-terminated; NAK EOF past the last entry.  Format and order in
  ftp_files.py.
* Writes need a path strictly inside an upload area (FileProtected otherwise).  WriteFile
  and TruncateFile beyond ``max_file_bytes`` get FailErrno EFBIG.  CreateFile truncates an
  existing file (ArduPilot).  Rename refuses an existing destination (FileExists) rather
  than replacing it.
* Durability (messages.atomic_file): a write session is fsynced when it closes, and a rename
  is made durable with its directories, so an upload its client has closed survives a power
  cut.  A file is written in place while its session is open, as on ArduPilot: a crash then
  leaves what the client had written so far, which it rewrites on its next attempt.
* Bad input never raises: a size field beyond 239 bytes is InvalidDataSize, a bad path gets
  its refusal (ftp_files.py), an OS error its NAK; the server keeps serving.
"""

from __future__ import annotations

import errno as errno_codes
import math
import os
import stat
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from autopilot.mavlink.ftp_files import FtpFileSystem, FtpRefusal, decode_name, refusal_of
from autopilot.mavlink.ftp_wire import (
    ERR_EOF,
    ERR_FAIL,
    ERR_FAIL_ERRNO,
    ERR_FILE_EXISTS,
    ERR_FILE_NOT_FOUND,
    ERR_INVALID_DATA_SIZE,
    ERR_INVALID_SESSION,
    ERR_NO_SESSIONS_AVAILABLE,
    ERR_UNKNOWN_COMMAND,
    MAX_DATA_BYTES,
    MAX_OFFSET,
    OP_ACK,
    OP_BURST_READ_FILE,
    OP_CALC_FILE_CRC32,
    OP_CREATE_DIRECTORY,
    OP_CREATE_FILE,
    OP_LIST_DIRECTORY,
    OP_NAK,
    OP_NONE,
    OP_OPEN_FILE_RO,
    OP_OPEN_FILE_WO,
    OP_READ_FILE,
    OP_REMOVE_DIRECTORY,
    OP_REMOVE_FILE,
    OP_RENAME,
    OP_RESET_SESSIONS,
    OP_TERMINATE_SESSION,
    OP_TRUNCATE_FILE,
    OP_WRITE_FILE,
    FtpFrame,
    file_crc32,
    frame_of,
    ftp_message,
    nak_data,
    seq_after,
)
from messages.atomic_file import fsync_file, replace_durably
from messages.dialect import load

_mav = load()

#: Sessions open at once, over all requesters (ArduPilot has a handful; a vehicle serves
#: the ground station and one or two optical neighbours).
MAX_SESSIONS = 4
#: A session idle this long may be taken over by a new open (ArduPilot's 3 s).
SESSION_RECLAIM_S = 3.0
#: A session idle this long is closed by poll (ArduPilot's 20 s).
SESSION_TIMEOUT_S = 20.0
#: Packets per burst per poll: at the 20 Hz base loop, 4 x 239 B is about 19 kB/s per burst.
BURST_PACKETS_PER_POLL = 4
#: ACKs in one burst before burst_complete; the client asks again to go on.  Small enough
#: that a stream the client stopped wanting does not run long.
BURST_MAX_PACKETS = 200
#: ACKs in one burst on the ground link (5 polls, 0.25 s of vehicle time at 20 Hz).
#: pymavlink's mavftp sends nothing while a burst streams and gives the read up as
#: RemoteReplyTimeout once it has sent nothing for its idle_detection_time of *wall*
#: time (3.7 s by default).  A 200-packet burst lasts 2.5 s of vehicle time, so on a
#: simulation running below real time (a loaded host, or mavftp's own busy wait sharing
#: the host) a 40 kB get died mid-stream.  Short bursts make the client ask again every
#: 4.8 kB, which re-arms its idle timer, at the cost of one request per burst.
GROUND_BURST_MAX_PACKETS = 20
#: Largest file an upload may make (a path file or a plan is a few kB).
MAX_UPLOAD_FILE_BYTES = 16 * 1024 * 1024

#: The one message type the server takes.
FTP_MESSAGE_TYPE = _mav.MAVLink_file_transfer_protocol_message.msgname
#: MAV_COMP_ID_ALL: a request to every component of our system.
COMPONENT_ALL = 0
MAVLINK_ID_MAX = 255
_U32 = struct.Struct("<I")
_NUL = b"\0"

Partner = tuple[int, int]
SessionKey = tuple[Partner, int]
_Handler = Callable[[FtpFrame, Partner, float], list[FtpFrame]]


@dataclass
class _Session:
    handle: BinaryIO
    writable: bool
    last_active_s: float


@dataclass
class _Burst:
    key: SessionKey
    session_id: int
    next_offset: int
    chunk_bytes: int
    next_seq: int
    packets_left: int


@dataclass
class FtpServerStats:
    """What the server did, for telemetry and logs."""

    requests: int = 0
    repeats_answered: int = 0
    naks: dict[int, int] = field(default_factory=dict)  # NAK code -> count
    bytes_read: int = 0  # file data sent in ReadFile/BurstReadFile ACKs
    bytes_written: int = 0  # file data accepted by WriteFile


def _name(frame: FtpFrame) -> str:
    """The path a request names (see ftp_files.decode_name)."""
    return decode_name(frame.data, frame.next_byte)


def _check_int(name: str, value: Any, lowest: int, highest: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lowest \
            or (highest is not None and value > highest):
        raise ValueError(f"{name} must be an int in {lowest}..{highest or 'any'}, got {value!r}")
    return value


def _check_seconds(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite time > 0 s, got {value!r}")
    return float(value)


class FtpServer:
    """One vehicle's MAVLink FTP server over its FTP root (see module docstring)."""

    def __init__(self, system_id: int, component_id: int, root: Path,
                 upload_dirs: Sequence[str] = ("upload",), *,
                 max_sessions: int = MAX_SESSIONS,
                 session_reclaim_s: float = SESSION_RECLAIM_S,
                 session_timeout_s: float = SESSION_TIMEOUT_S,
                 burst_packets_per_poll: int = BURST_PACKETS_PER_POLL,
                 burst_max_packets: int = BURST_MAX_PACKETS,
                 max_file_bytes: int = MAX_UPLOAD_FILE_BYTES) -> None:
        self.system_id = _check_int("system_id", system_id, 1, MAVLINK_ID_MAX)
        self.component_id = _check_int("component_id", component_id, 0, MAVLINK_ID_MAX)
        self.max_sessions = _check_int("max_sessions", max_sessions, 1)
        self.session_reclaim_s = _check_seconds("session_reclaim_s", session_reclaim_s)
        self.session_timeout_s = _check_seconds("session_timeout_s", session_timeout_s)
        self.burst_packets_per_poll = _check_int("burst_packets_per_poll", burst_packets_per_poll, 1)
        self.burst_max_packets = _check_int("burst_max_packets", burst_max_packets, 1)
        self.max_file_bytes = min(_check_int("max_file_bytes", max_file_bytes, 0), MAX_OFFSET)
        self.fs = FtpFileSystem(root, upload_dirs)
        self.stats = FtpServerStats()
        self._sessions: dict[SessionKey, _Session] = {}
        self._bursts: dict[SessionKey, _Burst] = {}
        self._last: dict[Partner, tuple[tuple, list[FtpFrame]]] = {}
        self._handlers: dict[int, _Handler] = {
            OP_NONE: self._on_none,
            OP_TERMINATE_SESSION: self._on_terminate,
            OP_RESET_SESSIONS: self._on_reset,
            OP_LIST_DIRECTORY: self._on_list,
            OP_OPEN_FILE_RO: self._on_open_ro,
            OP_READ_FILE: self._on_read,
            OP_BURST_READ_FILE: self._on_burst,
            OP_CREATE_FILE: self._on_create,
            OP_OPEN_FILE_WO: self._on_open_wo,
            OP_WRITE_FILE: self._on_write,
            OP_TRUNCATE_FILE: self._on_truncate,
            OP_REMOVE_FILE: self._on_remove_file,
            OP_CREATE_DIRECTORY: self._on_mkdir,
            OP_REMOVE_DIRECTORY: self._on_rmdir,
            OP_RENAME: self._on_rename,
            OP_CALC_FILE_CRC32: self._on_crc,
        }

    # ------------------------------------------------------------------ public API
    @property
    def root(self) -> Path:
        return self.fs.root

    @property
    def open_sessions(self) -> int:
        return len(self._sessions)

    @staticmethod
    def accepts(msg_type: str) -> bool:
        """Whether messages of ``msg_type`` are the server's (the ground link's MavlinkService)."""
        return msg_type == FTP_MESSAGE_TYPE

    @property
    def bursting(self) -> bool:
        """Whether a burst still has packets to send (poll has work)."""
        return bool(self._bursts)

    def handle(self, msg: Any, now_s: float, *, frame: FtpFrame | None = None) -> list[Any]:
        """Replies to one received message (empty if it is not an FTP request for us).
        ``frame``: ``frame_of(msg)``, if the caller has decoded it already."""
        if frame is None:
            frame = frame_of(msg)
        if frame is None or frame.opcode in (OP_ACK, OP_NAK):
            return []
        if getattr(msg, "target_system", None) != self.system_id \
                or getattr(msg, "target_component", None) not in (COMPONENT_ALL, self.component_id):
            return []
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        self.stats.requests += 1
        key = (frame.seq, frame.session, frame.opcode, frame.size, frame.req_opcode,
               frame.burst_complete, frame.offset, frame.data)
        last = self._last.get(requester)
        if frame.opcode != OP_BURST_READ_FILE and last is not None and last[0] == key:
            self.stats.repeats_answered += 1
            replies = last[1]
        else:
            replies = self._run(frame, requester, now_s)
            if frame.opcode != OP_BURST_READ_FILE:
                self._last[requester] = (key, replies)
        return [ftp_message(r, *requester) for r in replies]

    def poll(self, now_s: float) -> list[Any]:
        """Next packets of the running bursts; closes sessions idle for session_timeout_s."""
        for key, session in list(self._sessions.items()):
            if now_s - session.last_active_s >= self.session_timeout_s:
                self._close(key)
        out = []
        for burst in list(self._bursts.values()):
            out += [ftp_message(f, *burst.key[0])
                    for f in self._stream(burst, now_s, self.burst_packets_per_poll)]
        return out

    def close(self) -> None:
        """Close every session's file (the server can still be used afterwards)."""
        for key in list(self._sessions):
            self._close(key)

    # ------------------------------------------------------------------ dispatch
    def _run(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        handler = self._handlers.get(frame.opcode)
        if handler is None:
            return [self._nak(frame, ERR_UNKNOWN_COMMAND)]
        if frame.size > MAX_DATA_BYTES:
            return [self._nak(frame, ERR_INVALID_DATA_SIZE)]
        try:
            return handler(frame, requester, now_s)
        except FtpRefusal as refusal:
            return [self._nak(frame, refusal.code, refusal.errno)]
        except OSError as exc:
            refusal = refusal_of(exc)
            return [self._nak(frame, refusal.code, refusal.errno)]
        except ValueError:  # e.g. a name the OS layer cannot take
            return [self._nak(frame, ERR_FAIL)]

    def _nak(self, frame: FtpFrame, code: int, errno: int | None = None) -> FtpFrame:
        data = nak_data(code, errno)
        self.stats.naks[code] = self.stats.naks.get(code, 0) + 1
        return FtpFrame(seq_after(frame.seq), frame.session, OP_NAK, len(data), frame.opcode,
                        False, frame.offset, data)

    @staticmethod
    def _ack(frame: FtpFrame, data: bytes = b"", offset: int = 0) -> FtpFrame:
        return FtpFrame(seq_after(frame.seq), frame.session, OP_ACK, len(data), frame.opcode,
                        False, offset, data)

    # ------------------------------------------------------------------ sessions
    def _session(self, frame: FtpFrame, requester: Partner, writable: bool,
                 now_s: float) -> _Session:
        session = self._sessions.get((requester, frame.session))
        if session is None:
            raise FtpRefusal(ERR_INVALID_SESSION, "session not open")
        if session.writable != writable:
            raise FtpRefusal(ERR_FAIL, "session open for the other direction")
        session.last_active_s = now_s
        return session

    def _reclaimable(self, key: SessionKey, now_s: float) -> list[SessionKey]:
        """The sessions to close to make room for a new session ``key`` (see module
        docstring), or FtpRefusal; closes nothing."""
        reclaim = []
        existing = self._sessions.get(key)
        if existing is not None:
            if not now_s - existing.last_active_s >= self.session_reclaim_s:
                raise FtpRefusal(ERR_FAIL, "session already has a file open")
            reclaim.append(key)
        if len(self._sessions) - len(reclaim) >= self.max_sessions:
            oldest = min((k for k in self._sessions if k != key), key=lambda k: self._sessions[k].last_active_s)
            if not now_s - self._sessions[oldest].last_active_s >= self.session_reclaim_s:
                raise FtpRefusal(ERR_NO_SESSIONS_AVAILABLE, "all sessions busy")
            reclaim.append(oldest)
        return reclaim

    def _open(self, key: SessionKey, path: Path, mode: str, writable: bool,
              now_s: float) -> BinaryIO:
        # Refuse before the open (which may create or truncate the file), and close the
        # reclaimed sessions only after it: a refused open leaves every session as it was.
        reclaim = self._reclaimable(key, now_s)
        handle = open(path, mode)  # noqa: SIM115 - the session owns it until closed
        for old in reclaim:
            self._close(old)
        self._sessions[key] = _Session(handle, writable, now_s)
        return handle

    def _close(self, key: SessionKey) -> None:
        self._bursts.pop(key, None)
        session = self._sessions.pop(key, None)
        if session is not None:
            try:
                try:
                    if session.writable:
                        fsync_file(session.handle)  # an upload the client closed is on disk
                finally:
                    session.handle.close()
            except OSError:
                pass  # nothing to do about it; the session is gone either way

    # ------------------------------------------------------------------ handlers
    def _on_none(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        return [self._ack(frame)]

    def _on_terminate(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        key = (requester, frame.session)
        if key not in self._sessions:
            return [self._nak(frame, ERR_INVALID_SESSION)]
        self._close(key)
        return [self._ack(frame)]

    def _on_reset(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        for key in [k for k in self._sessions if k[0] == requester]:
            self._close(key)
        return [self._ack(frame)]

    def _on_list(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        entries = self.fs.list_entries(_name(frame))
        data = b""
        for entry in entries[frame.offset:]:
            if len(data) + len(entry) + 1 > MAX_DATA_BYTES:
                break
            data += entry + _NUL
        if not data:
            return [self._nak(frame, ERR_EOF)]
        return [self._ack(frame, data, frame.offset)]

    def _on_open_ro(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        path = self.fs.readable(_name(frame))
        size = self._regular_file_size(path)
        self._open((requester, frame.session), path, "rb", False, now_s)
        return [self._ack(frame, _U32.pack(size))]

    def _on_read(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        session = self._session(frame, requester, False, now_s)
        session.handle.seek(frame.offset)
        data = session.handle.read(frame.size or MAX_DATA_BYTES)
        if not data:
            return [self._nak(frame, ERR_EOF)]
        self.stats.bytes_read += len(data)
        return [self._ack(frame, data, frame.offset)]

    def _on_burst(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        key = (requester, frame.session)
        self._session(frame, requester, False, now_s)
        burst = _Burst(key, frame.session, frame.offset, frame.size or MAX_DATA_BYTES,
                       seq_after(frame.seq), self.burst_max_packets)
        self._bursts[key] = burst  # a new burst on a session replaces the running one
        return self._stream(burst, now_s, self.burst_packets_per_poll)

    def _stream(self, burst: _Burst, now_s: float, budget: int) -> list[FtpFrame]:
        session = self._sessions.get(burst.key)
        if session is None:
            self._bursts.pop(burst.key, None)
            return []
        session.last_active_s = now_s
        out: list[FtpFrame] = []
        while len(out) < budget:
            ended, frame = self._burst_packet(burst, session.handle)
            out.append(frame)
            if ended:
                if self._bursts.get(burst.key) is burst:
                    del self._bursts[burst.key]
                break
        return out

    def _burst_packet(self, burst: _Burst, handle: BinaryIO) -> tuple[bool, FtpFrame]:
        """The next packet of ``burst`` and whether it is the last."""
        seq = burst.next_seq
        burst.next_seq = seq_after(seq)
        try:
            handle.seek(burst.next_offset)
            data = handle.read(burst.chunk_bytes)
        except OSError as exc:
            refusal = refusal_of(exc)
            return True, self._nak(self._burst_request(burst, seq), refusal.code, refusal.errno)
        if not data:
            return True, self._nak(self._burst_request(burst, seq), ERR_EOF)
        burst.packets_left -= 1
        last = len(data) < burst.chunk_bytes or burst.packets_left <= 0
        self.stats.bytes_read += len(data)
        frame = FtpFrame(seq, burst.session_id, OP_ACK, len(data), OP_BURST_READ_FILE,
                         last, burst.next_offset, data)
        burst.next_offset += len(data)
        return last, frame

    @staticmethod
    def _burst_request(burst: _Burst, seq: int) -> FtpFrame:
        """The request a NAK ending ``burst`` at packet ``seq`` answers (built only then)."""
        return FtpFrame(seq_after(seq, -1), burst.session_id, OP_BURST_READ_FILE, offset=burst.next_offset)

    def _on_create(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        path = self.fs.no_symlink(self.fs.writable(_name(frame)))
        self._open((requester, frame.session), path, "wb", True, now_s)
        return [self._ack(frame)]

    def _on_open_wo(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        path = self.fs.no_symlink(self.fs.writable(_name(frame)))
        size = self._regular_file_size(path)
        self._open((requester, frame.session), path, "r+b", True, now_s)
        return [self._ack(frame, _U32.pack(size))]

    def _on_write(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        session = self._session(frame, requester, True, now_s)
        if frame.offset + len(frame.data) > self.max_file_bytes:
            raise FtpRefusal(ERR_FAIL_ERRNO, "upload too large", errno_codes.EFBIG)
        session.handle.seek(frame.offset)
        session.handle.write(frame.data)
        session.handle.flush()
        self.stats.bytes_written += len(frame.data)
        return [self._ack(frame, offset=frame.offset)]

    def _on_truncate(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        path = self.fs.no_symlink(self.fs.writable(_name(frame)))
        if frame.offset > self.max_file_bytes:
            raise FtpRefusal(ERR_FAIL_ERRNO, "length too large", errno_codes.EFBIG)
        self._regular_file_size(path)
        os.truncate(path, frame.offset)
        return [self._ack(frame)]

    def _on_remove_file(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        os.remove(self.fs.writable(_name(frame)))
        return [self._ack(frame)]

    def _on_mkdir(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        os.mkdir(self.fs.writable(_name(frame)))
        return [self._ack(frame)]

    def _on_rmdir(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        os.rmdir(self.fs.writable(_name(frame)))
        return [self._ack(frame)]

    def _on_rename(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        old, sep, new = frame.data.partition(_NUL)
        if not sep or not old:
            raise FtpRefusal(ERR_INVALID_DATA_SIZE, "rename needs 'old\\0new'")
        source = self.fs.writable(decode_name(old))
        target = self.fs.writable(decode_name(new, frame.next_byte))
        if not os.path.lexists(source):
            raise FtpRefusal(ERR_FILE_NOT_FOUND, "nothing to rename")
        if os.path.lexists(target):
            raise FtpRefusal(ERR_FILE_EXISTS, "rename target exists")
        replace_durably(source, target)  # the target does not exist (checked): a rename, made durable
        return [self._ack(frame)]

    def _on_crc(self, frame: FtpFrame, requester: Partner, now_s: float) -> list[FtpFrame]:
        path = self.fs.readable(_name(frame))
        self._regular_file_size(path)
        return [self._ack(frame, _U32.pack(file_crc32(path)))]

    @staticmethod
    def _regular_file_size(path: Path) -> int:
        st = os.stat(path)
        if stat.S_ISDIR(st.st_mode):
            raise FtpRefusal(ERR_FAIL_ERRNO, "is a directory", errno_codes.EISDIR)
        if not stat.S_ISREG(st.st_mode):
            raise FtpRefusal(ERR_FAIL_ERRNO, "not a regular file", errno_codes.EINVAL)
        if st.st_size > MAX_OFFSET:
            raise FtpRefusal(ERR_FAIL_ERRNO, "file too large for the protocol", errno_codes.EFBIG)
        return st.st_size

