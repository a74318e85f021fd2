"""MAVLink FTP from the ground: list, get and put a vehicle's files with pymavlink's mavftp.

The client is pymavlink's own (``pymavlink.mavftp.MAVFTP``), the one MAVProxy's users and
ArduPilot's tools rely on, unchanged; this module only sets its timers from the ground
tool's ``timeout_s``, bounds each transfer, and turns its results into GcsError.

Reads:  FILE_TRANSFER_PROTOCOL replies on ``conn`` (a connection from
        ``gcs_tools.client.core.vehicle_connection``; MAVFTP consumes every FTP reply on it,
        so one transfer at a time per connection); local files to put.
Writes: FTP requests to the vehicle; local files got.
Parameters: ``timeout_s``, the budget of one protocol step: mavftp resends a request every
        timeout_s / (1 + RESEND_RETRIES) and gives up on a link silent for timeout_s
        (capped below the wait of MAVFTP's own first ResetSessions); a whole transfer may
        take timeout_s plus its size at MIN_TRANSFER_RATE_B_S.

Paths on the vehicle are root-relative ("/" is the root).  This is a ground tool: mavftp
waits on the wall clock, except in a thread that installed a clock of its own with
gcs_tools.client.core.thread_clock: mavftp reads ``time.time()`` for every retry and idle
decision, so its module's ``time`` is replaced by :class:`_ThreadClockTime`, which answers
that thread's clock and is the time module itself everywhere else.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from pymavlink import mavftp

from gcs_tools.client.core import RESEND_RETRIES, TARGET_COMPONENT, GcsError, thread_clock_s


class _ThreadClockTime:
    """The ``time`` module as mavftp sees it: ``time()`` is the calling thread's own clock
    when it installed one (core.thread_clock), the wall clock otherwise; the rest is time's."""

    @staticmethod
    def time() -> float:
        clock = thread_clock_s()
        return clock() if clock is not None else time.time()

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)


mavftp.time = _ThreadClockTime()

#: MAVFTP's constructor waits this long (its default) for the ResetSessions answer, and
#: insists that the idle detection be shorter.
MAVFTP_DEFAULT_REPLY_WAIT_S = 5.0
#: Longest link silence after which an operation ends, s (below the wait above).
MAX_IDLE_S = 4.5
#: pymavlink polls the link every 0.1 s and needs its retry time above that, s.
MIN_RETRY_S = 0.2
#: A transfer is given its size at this rate on top of timeout_s, B/s.
MIN_TRANSFER_RATE_B_S = 1000.0
#: The most data one FTP packet carries: mavftp's burst reads and writes use all of it.
PACKET_DATA_BYTES = mavftp.MAX_Payload
#: WriteFile requests in flight at once (mavftp's default).
WRITE_QUEUE = 5
#: Uploads tried at most this often when a write overtook the file's creation.
PUT_ATTEMPTS = 3
#: Gaps a read repairs at once (mavftp's default).
MAX_BACKLOG = 5


class FtpRemoteError(GcsError):
    """The vehicle refused an FTP request, or a transfer stalled; ``code`` is mavftp's FtpError."""

    def __init__(self, text: str, code: int) -> None:
        super().__init__(text)
        self.code = code


@dataclass(frozen=True)
class RemoteEntry:
    name: str
    is_dir: bool
    size_bytes: int


def ftp_settings(timeout_s: float) -> Any:
    """mavftp's settings for a protocol step of ``timeout_s``."""
    retry_s = max(MIN_RETRY_S, timeout_s / (1 + RESEND_RETRIES))
    read_retry_s = 2.0 * retry_s
    idle_s = min(MAX_IDLE_S, max(timeout_s, 2.0 * read_retry_s))
    return mavftp.MAVFTPSettings([
        ("debug", int, 0), ("pkt_loss_tx", int, 0), ("pkt_loss_rx", int, 0),
        ("max_backlog", int, MAX_BACKLOG), ("burst_read_size", int, PACKET_DATA_BYTES),
        ("write_size", int, PACKET_DATA_BYTES), ("write_qsize", int, WRITE_QUEUE),
        ("idle_detection_time", float, idle_s), ("read_retry_time", float, read_retry_s),
        ("retry_time", float, retry_s)])


def _error_name(code: int) -> str:
    try:
        return mavftp.FtpError(code).name
    except ValueError:
        return f"FTP error {code}"


class _CreateFirstMAVFTP(mavftp.MAVFTP):
    """pymavlink's MAVFTP, except that a put writes only after its CreateFile is answered.

    MAVFTP's idle task sends the first WriteFile blocks after 0.1 s of quiet even while the
    CreateFile is still unanswered; on a vehicle that answers later than that, those writes
    find no session (InvalidSession) and a refused CreateFile is reported as InvalidSession
    instead of its own NAK. The overrides use MAVFTP's name-mangled hooks, the only way in.
    """

    def cmd_put(self, args: list[str], fh: Any = None, callback: Any = None,
                progress_callback: Any = None) -> Any:
        self._create_answered = False
        return super().cmd_put(args, fh=fh, callback=callback, progress_callback=progress_callback)

    def _MAVFTP__handle_create_file_reply(self, op: Any, m: Any) -> Any:
        self._create_answered = True
        return super()._MAVFTP__handle_create_file_reply(op, m)

    def _MAVFTP__send_more_writes(self, completed_reply: Any = None) -> None:
        if not getattr(self, "_create_answered", True):
            return  # the idle task's early writes: wait for CreateFile's answer
        super()._MAVFTP__send_more_writes(completed_reply)


class VehicleFtp:
    """pymavlink's MAVFTP on one vehicle's connection (see module docstring)."""

    def __init__(self, conn: Any, system_id: int, timeout_s: float,
                 target_component: int = TARGET_COMPONENT) -> None:
        self.system_id = system_id
        self.timeout_s = float(timeout_s)
        self._settings = ftp_settings(self.timeout_s)
        # MAVFTP resets the vehicle's sessions for us before anything else.
        self.ftp = _CreateFirstMAVFTP(conn, system_id, target_component, settings=self._settings)

    def _budget_s(self, size_bytes: int) -> float:
        return max(self.timeout_s, self._settings.idle_detection_time) + 1.0 + size_bytes / MIN_TRANSFER_RATE_B_S

    def _check(self, ret: Any, what: str) -> None:
        if ret.error_code != mavftp.FtpError.Success:
            detail = f" (errno {ret.system_error})" if ret.error_code == mavftp.FtpError.FailErrno else ""
            raise FtpRemoteError(f"vehicle {self.system_id}: ftp {what}: {_error_name(ret.error_code)}{detail}",
                                 ret.error_code)

    def list(self, path: str = "/") -> list[RemoteEntry]:
        """The entries of a remote directory, in the vehicle's order."""
        ret = self.ftp.cmd_list([path])
        self._check(ret, f"list {path}")
        return [RemoteEntry(e.name, e.is_dir, e.size_b) for e in ret.directory_listing or []]

    def size_of(self, remote: str) -> int:
        """A remote file's size, from its directory's listing (GcsError if it has none)."""
        p = PurePosixPath("/" + remote.lstrip("/"))
        for e in self.list(str(p.parent)):
            if e.name == p.name and not e.is_dir:
                return e.size_bytes
        raise FtpRemoteError(f"vehicle {self.system_id}: ftp: no file {remote}", mavftp.FtpError.FileNotFound)

    def get(self, remote: str, local: Path) -> int:
        """Fetch ``remote`` into ``local`` with burst reads; returns the bytes written."""
        try:
            size = self.size_of(remote)
        except FtpRemoteError as exc:  # say what was asked, not the listing it took
            raise FtpRemoteError(f"vehicle {self.system_id}: ftp get {remote}: {_error_name(exc.code)}",
                                 exc.code) from None
        self._check(self.ftp.cmd_get([remote, str(local)]), f"get {remote}")
        self._check(self.ftp.process_ftp_reply("get", timeout=self._budget_s(size)), f"get {remote}")
        return os.path.getsize(local)

    def put(self, local: Path, remote: str) -> int:
        """Upload ``local`` as ``remote``, creating its directory if the vehicle lacks it;
        returns the bytes sent."""
        size = os.path.getsize(local)
        parent = str(PurePosixPath("/" + remote.lstrip("/")).parent)
        if parent != "/":
            try:
                self.list(parent)
            except FtpRemoteError as exc:
                if exc.code != mavftp.FtpError.FileNotFound:
                    raise
                self.make_dirs(parent)
        attempt = 1
        while True:
            try:
                self._put_once(local, remote, size)
                return size
            except FtpRemoteError as exc:
                # mavftp starts writing when the link has been quiet for 0.1 s, even before
                # CreateFile is answered; a write that arrives first finds no session.
                if exc.code != mavftp.FtpError.InvalidSession or attempt >= PUT_ATTEMPTS:
                    raise
                attempt += 1

    def _put_once(self, local: Path, remote: str, size: int) -> None:
        self._check(self.ftp.cmd_put([str(local), remote]), f"put {remote}")
        self._check(self.ftp.process_ftp_reply("put", timeout=self._budget_s(size)), f"put {remote}")

    def make_dirs(self, remote_dir: str) -> None:
        """Create ``remote_dir`` and those of its parents that are missing (an existing
        directory is fine; existing parents are not touched, upload areas being unwritable)."""
        path = PurePosixPath("/" + remote_dir.lstrip("/"))
        ret = self.ftp.cmd_mkdir([str(path)])
        if ret.error_code == mavftp.FtpError.FileNotFound and path.parent != path:
            self.make_dirs(str(path.parent))
            ret = self.ftp.cmd_mkdir([str(path)])
        if ret.error_code != mavftp.FtpError.FileExists:
            self._check(ret, f"mkdir {path}")
