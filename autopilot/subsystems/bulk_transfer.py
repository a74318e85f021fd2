"""Bulk data over the optical link: a link manager, an FTP server for the partners, and an
FTP client per partner that pulls its new survey files.

The acoustic link carries the coordination state whatever happens here; this subsystem
touches only the optical modem. Its parts:

* The link manager (`LinkManager`, pure): the optical link to vehicle j is up while a frame
  from j was decoded within OPT_LINK_WIN_S. The optical channel is a broadcast one, so this
  is per sender; the link that matters is the one to the scheduled partner.
* An `FtpServer` over this vehicle's FTP root, answering any vehicle that asks over the
  optical link (its own sessions, apart from the ground link's server). Its bursts send one
  packet per poll; the task polls it as often as the byte budget of one run allows, so the
  modem is kept full but never overrun.
* Per partner j an `FtpClient` into ``<fs_root>/received/from_<j>/``. While j is the
  scheduled partner (the alignment subsystem's ``partner_id``, read through the ``partner``
  accessor) and the link to j is up, the client pulls every file of j's ``/survey``
  manifest it does not have, reading the manifest again every OPT_SYNC_S; the link
  manager's word that the link went (or the partner changed) gives the session up, and
  the client resumes from the last good offset with a new session when it is back. The
  client verifies each file with CalcFileCRC32 and the manifest's SHA-256.
* Keep-alive: the world counts a link as up only when each end decoded a frame from the
  other within its window, and the server is silent between bursts, so while a partner is
  scheduled a HEARTBEAT goes over the optical link whenever nothing else went for
  1 / OPT_KEEPALIVE_HZ.

Byte budget of one task run: OPT_LINK_BPS / 8 * OPT_LINK_FILL / OPT_BULK_HZ bytes, less the
frames sent since the last run (replies sent from ``on_tick``) and less what the modem
still holds (its reported queue, counted at the largest FTP frame). Client requests and
the keep-alive always go (they are small); burst packets stop at the budget.

Transfer log, one CSV row per event of a pull: t_s (simulated), partner, file, event,
offset (the bytes of the file held here at the event: 0 at start, the last good offset at
a resume, the length at complete and verify_fail, 0 when lost: the partial file is gone),
bytes (the file's length in the partner's manifest). Events: start, resume (a new session
after a drop), complete (verified), verify_fail (CRC-32 or SHA-256 differ; pulled again),
lost (given up).

Reads: the optical modem's receptions and status (each tick); the scheduled partner; the
files under the FTP root. Writes: frames for the optical modem (`take_optical_frames`),
files under ``received/``, the transfer log.
Rate: OPT_BULK_HZ. Parameters: OPT_BULK_HZ, OPT_LINK_BPS, OPT_LINK_FILL, OPT_LINK_WIN_S,
OPT_KEEPALIVE_HZ, OPT_SYNC_S (read at each use, so a set takes effect at once, but the
task rate, fixed at boot); the system id.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

from autopilot.links.optical_link import OpticalLink, OpticalRx
from autopilot.mavlink.ftp_client import FINAL_STATES, FtpClient, TransferRecord
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.ftp_wire import (
    MAX_DATA_BYTES,
    OP_ACK,
    OP_BURST_READ_FILE,
    OP_NAK,
    OP_READ_FILE,
    FtpFrame,
    frame_of,
    ftp_message,
)
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from messages import lockstep as ls
from messages.dialect import load

mav = load()

US_PER_S = 1_000_000
BITS_PER_BYTE = 8
#: Where a vehicle keeps its survey files, as its FTP server names it.
SURVEY_DIR = "/survey"
#: Under the FTP root: what was pulled from partner j goes to received/from_<j>/.
RECEIVED_DIR = "received"
#: One burst packet per server poll: the task polls as often as its byte budget allows.
BURST_PACKETS_PER_POLL = 1
#: The largest FTP frame on the wire (a full data packet): counts the modem's queue.
MAX_FTP_FRAME_BYTES = len(ftp_message(FtpFrame(0, 0, OP_ACK, MAX_DATA_BYTES, data=b"\xff" * MAX_DATA_BYTES),
                                      1, 1).pack(mav.MAVLink(None, 1, 1)))
#: The keep-alive HEARTBEAT's fields: what this vehicle is, nothing more.
KEEPALIVE_TYPE = mav.MAV_TYPE_SUBMARINE
KEEPALIVE_AUTOPILOT = mav.MAV_AUTOPILOT_GENERIC
KEEPALIVE_STATE = mav.MAV_STATE_ACTIVE
KEEPALIVE_BASE_MODE = 0      # no mode is claimed over the optical link
KEEPALIVE_CUSTOM_MODE = 0
#: Builds messages with the dialect's field defaults (HEARTBEAT.mavlink_version); no link state.
_ENCODER = mav.MAVLink(None)
#: The keep-alive itself: always the same fields, so one message (only packed, never changed).
KEEPALIVE = _ENCODER.heartbeat_encode(KEEPALIVE_TYPE, KEEPALIVE_AUTOPILOT, KEEPALIVE_BASE_MODE,
                                      KEEPALIVE_CUSTOM_MODE, KEEPALIVE_STATE)
NO_PARTNER = 0
TRANSFER_LOG_COLUMNS = ("t_s", "partner", "file", "event", "offset", "bytes")

#: The scheduled optical partner's system id now (NO_PARTNER for none).
PartnerSource = Callable[[], int]


class OpticalHeadView(Protocol):
    """What the rest of the vehicle reads of the optical head (the alignment subsystem's status)."""

    @property
    def partner_id(self) -> int: ...
    @property
    def pan_angle_rad(self) -> float: ...
    @property
    def rx_power_dbm(self) -> float: ...
    @property
    def align_state(self) -> int: ...


@dataclass(frozen=True)
class ParkedHead:
    """An optical head nobody aims: no partner, parked at the bow, no reading yet."""

    partner_id: int = NO_PARTNER
    pan_angle_rad: float = 0.0
    rx_power_dbm: float = math.nan
    align_state: int = mav.MEDUSA_ALIGN_STATE_IDLE


PARKED_HEAD = ParkedHead()


@dataclass(frozen=True)
class BulkStatus:
    """The bulk link at one instant; byte counts since boot."""

    partner_id: int = NO_PARTNER
    link_up: bool = False              # the link to the scheduled partner is up
    links_up: tuple[int, ...] = ()     # every vehicle heard within the window
    bytes_rx: int = 0                  # file data received from partners (before verification)
    bytes_tx: int = 0                  # file data served to partners
    files_completed: int = 0           # files pulled and verified
    bytes_delivered: int = 0           # their bytes
    bytes_corrupted: int = 0           # bytes of pulled files that failed verification
    bytes_lost: int = 0                # bytes of listed files given up
    resumes: int = 0                   # files reopened with a new session after a drop
    rx_frames: int = 0                 # optical frames taken
    rx_rejected: int = 0               # optical frames dropped (bad, foreign, echo, not for us)


class LinkManager:
    """Which optical links are up: the link to vehicle j is up while a frame from j was
    decoded less than ``window_s`` ago. Pure: times are the caller's (simulated) seconds."""

    def __init__(self) -> None:
        self._heard_s: dict[int, float] = {}
        self.receptions = 0  # calls of heard: what is up changes only with them and the time

    def heard(self, vehicle_id: int, t_s: float) -> None:
        self._heard_s[vehicle_id] = max(t_s, self._heard_s.get(vehicle_id, -math.inf))
        self.receptions += 1

    def up(self, vehicle_id: int, now_s: float, window_s: float) -> bool:
        heard_s = self._heard_s.get(vehicle_id)
        return heard_s is not None and now_s - heard_s < window_s

    def links_up(self, now_s: float, window_s: float) -> tuple[int, ...]:
        return tuple(v for v in sorted(self._heard_s) if self.up(v, now_s, window_s))


class TransferLog:
    """The transfer log: one CSV row per event of a file's pull (see the module docstring)."""

    def __init__(self, out: TextIO | None) -> None:
        self._out = csv.writer(out, lineterminator="\n") if out is not None else None
        if self._out is not None and out is not None and out.tell() == 0:
            # one header per file: after a restart the new process appends its rows
            self._out.writerow(TRANSFER_LOG_COLUMNS)
        # (partner, file) -> (started_s, resumes, attempts, state) last seen
        self._seen: dict[tuple[int, str], tuple[float, int, int, str]] = {}
        # (partner, file) -> its record once logged done or failed. Such a record never
        # changes again (a new pull of the file is a new record: TransferRecord), so it is
        # passed over while it is the client's record of the file: the log is called every
        # tick, and looking at every file ever pulled grew with the mission.
        self._final: dict[tuple[int, str], TransferRecord] = {}

    def update(self, t_s: float, partner: int, client: FtpClient) -> None:
        """Rows for whatever happened to ``client``'s files since the last call."""
        pulling = client.pulling
        for name, rec in client.records.items():
            key = (partner, name)
            if self._final.get(key) is rec:
                continue
            seen = self._seen.get(key)
            now = (rec.started_s, rec.resumes, rec.attempts, rec.state)
            if seen == now:
                continue
            held = pulling[1] if pulling is not None and pulling[0] == name else 0
            if seen is None or seen[0] != rec.started_s:
                self._row(t_s, partner, name, "start", 0, rec.size_bytes)
                seen = (rec.started_s, 0, 1, "pulling")
            if rec.resumes > seen[1]:
                self._row(t_s, partner, name, "resume", held, rec.size_bytes)
            if rec.attempts > seen[2]:
                self._row(t_s, partner, name, "verify_fail", rec.size_bytes, rec.size_bytes)
            if rec.state != seen[3] and rec.state == "done":
                self._row(t_s, partner, name, "complete", rec.size_bytes, rec.size_bytes)
            elif rec.state != seen[3] and rec.state == "failed":
                self._row(t_s, partner, name, "lost", 0, rec.size_bytes)
            self._seen[key] = now
            if rec.state in FINAL_STATES:
                self._final[key] = rec

    def _row(self, t_s: float, partner: int, name: str, event: str, offset: int, size: int) -> None:
        if self._out is not None:
            self._out.writerow((f"{t_s:.3f}", partner, name, event, offset, size))


class BulkTransfer:
    """The bulk-transfer subsystem (see the module docstring)."""

    def __init__(self, params: ParamStore, link: OpticalLink, fs_root: Path, partner: PartnerSource,
                 transfer_log: TextIO | None = None) -> None:
        self._params = params
        self._link = link
        self._root = Path(fs_root)
        self._partner = partner
        self._server = FtpServer(link.system_id, link.component_id, self._root,
                                 burst_packets_per_poll=BURST_PACKETS_PER_POLL)
        self._clients: dict[int, FtpClient] = {}
        self._next_sync_s: dict[int, float] = {}
        self.links = LinkManager()
        self._log = TransferLog(transfer_log)
        self._task = Task("optical_bulk", params["OPT_BULK_HZ"], self.bulk_task)
        self._current = NO_PARTNER  # the partner whose client was last told the link is up
        self._pulling = False
        self._last_tx_s = -math.inf
        self._sent_since_run_bytes = 0
        self._bytes_rx = 0
        self._now_s = 0.0
        # The last status, and whether a counter or the partner may have changed since it
        # was built: only bulk_task and the receptions of on_tick change those (and set the
        # flag on the way out). What else it holds, the links up, depends on the time and
        # OPT_LINK_WIN_S too, and is computed again at each call and compared. So the
        # status is built again only when something in it changed, not at every tick.
        self._status: BulkStatus | None = None
        self._status_stale = True
        self._status_at: tuple = ()  # the time, link window and receptions it was checked at
        self._handled: set[int] = set()  # partners whose client handled a reply this tick

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [self._task]

    def on_tick(self, tick: ls.Tick) -> None:
        self._now_s = tick.t_us / US_PER_S
        self._link.modem_status = tick.optical_status
        try:
            for rx in tick.optical_rx:
                taken = self._link.receive(rx)
                if taken is not None:
                    self._take(taken)
        finally:
            if tick.optical_rx:
                self._status_stale = True
        if self._handled:
            # A client's records change only in its own methods: the log needs to look only
            # at the clients that handled a reply (in the order of a whole update).
            self._update_log(self._handled)
            self._handled.clear()

    def on_param_changed(self, name: str) -> None:
        pass  # parameters are read where they are used; OPT_BULK_HZ at boot

    # ------------------------------------------------------------ outputs
    def take_optical_frames(self) -> tuple[bytes, ...]:
        """Frames for the optical modem since the last call."""
        return self._link.take_outbox()

    def status(self) -> BulkStatus:
        window_s = self._params["OPT_LINK_WIN_S"]
        at = (self._now_s, window_s, self.links.receptions)
        if not self._status_stale and at == self._status_at:
            return self._status  # nothing it holds can have changed (called many times a tick)
        self._status_at = at
        link_up = self._current != NO_PARTNER and self.links.up(self._current, self._now_s, window_s)
        links_up = self.links.links_up(self._now_s, window_s)
        last = self._status
        if self._status_stale or last is None or last.link_up != link_up or last.links_up != links_up:
            self._status = BulkStatus(*self._status_values(link_up, links_up))
            self._status_stale = False
        return self._status

    def _status_values(self, link_up: bool, links_up: tuple[int, ...]) -> tuple:
        """The fields of the status now, in BulkStatus's order."""
        counters = [c.counters for c in self._clients.values()]
        return (self._current, link_up, links_up, self._bytes_rx, self._server.stats.bytes_read,
                sum(c.files_completed for c in counters), sum(c.bytes_delivered for c in counters),
                sum(c.bytes_corrupted for c in counters), sum(c.bytes_lost for c in counters),
                sum(c.resumes for c in counters), self._link.rx_frames, sum(self._link.rx_rejected.values()))

    # ------------------------------------------------------------ the task
    def bulk_task(self, t_s: float, dt_s: float) -> None:
        """Follow the schedule and the link, run the partner's client, stream the server's
        bursts within the byte budget, and keep the link alive."""
        try:
            self._run_task(t_s)
        finally:
            self._status_stale = True

    def _run_task(self, t_s: float) -> None:
        self._now_s = t_s
        self._follow_partner(t_s)
        budget_bytes = self._budget_bytes()
        if self._pulling:
            client = self._clients[self._current]
            if client.idle and not t_s < self._next_sync_s.get(self._current, -math.inf):
                client.sync(SURVEY_DIR)
                self._next_sync_s[self._current] = t_s + self._params["OPT_SYNC_S"]
            budget_bytes -= self._send_all(client.poll(t_s), t_s)
        budget_bytes -= self._send_all(self._server.poll(t_s), t_s)
        while budget_bytes > 0 and self._server.bursting:
            budget_bytes -= self._send_all(self._server.poll(t_s), t_s)
        if self._current != NO_PARTNER and self._keepalive_due(t_s):
            self._send_all([KEEPALIVE], t_s)
        self._sent_since_run_bytes = 0
        self._update_log()

    def _follow_partner(self, t_s: float) -> None:
        """Tell the clients what the schedule and the link manager say."""
        partner = self._partner()
        if partner != self._current:
            if self._pulling:
                self._clients[self._current].link_down(t_s)
            self._current, self._pulling = partner, False
        if partner == NO_PARTNER:
            return
        up = self.links.up(partner, t_s, self._params["OPT_LINK_WIN_S"])
        if up and not self._pulling:
            self._pulling = True
            self._send_all(self._client(partner, t_s).link_up(t_s), t_s)
        elif not up and self._pulling:
            self._pulling = False
            self._clients[partner].link_down(t_s)

    def _keepalive_due(self, t_s: float) -> bool:
        # In whole microseconds, so that a period that is a multiple of the task's is kept.
        quiet_us = round((t_s - self._last_tx_s) * US_PER_S) if math.isfinite(self._last_tx_s) else math.inf
        return quiet_us >= round(US_PER_S / self._params["OPT_KEEPALIVE_HZ"])

    def _budget_bytes(self) -> float:
        per_run_bytes = (self._params["OPT_LINK_BPS"] / BITS_PER_BYTE * self._params["OPT_LINK_FILL"]
                         / self._task.rate_hz)
        held_bytes = self._link.modem_status.queue_len * MAX_FTP_FRAME_BYTES
        return per_run_bytes - held_bytes - self._sent_since_run_bytes

    def _client(self, partner: int, t_s: float) -> FtpClient:
        client = self._clients.get(partner)
        if client is None:
            client = FtpClient(self._link.system_id, self._link.component_id, partner,
                               self._link.component_id, self._root / RECEIVED_DIR / f"from_{partner}")
            client.link_down(t_s)  # until the link manager says otherwise
            self._clients[partner] = client
        return client

    # ------------------------------------------------------------ frames
    def _take(self, rx: OpticalRx) -> None:
        self.links.heard(rx.sender_id, rx.received_s)
        frame = frame_of(rx.msg)
        if frame is None:
            return  # the keep-alive: heard, nothing to answer
        if frame.opcode in (OP_ACK, OP_NAK):
            if frame.opcode == OP_ACK and frame.req_opcode in (OP_BURST_READ_FILE, OP_READ_FILE):
                self._bytes_rx += len(frame.data)
            client = self._clients.get(rx.sender_id)
            if client is not None:
                self._handled.add(rx.sender_id)
                self._send_all(client.handle(rx.msg, self._now_s, frame=frame), self._now_s)
        else:
            self._send_all(self._server.handle(rx.msg, self._now_s, frame=frame), self._now_s)

    def _send_all(self, msgs: list[Any], t_s: float) -> int:
        sent_bytes = sum(self._link.send(m) for m in msgs)
        if msgs:
            self._last_tx_s = t_s
            self._sent_since_run_bytes += sent_bytes
        return sent_bytes

    def _update_log(self, partners: set[int] | None = None) -> None:
        """Log what happened to the clients' pulls (of ``partners`` only, if given)."""
        for partner, client in self._clients.items():
            if partners is None or partner in partners:
                self._log.update(self._now_s, partner, client)
