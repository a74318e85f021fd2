"""Survey recorder: the vehicle's payload data, a simulated side-scan record stream written as
files into the FTP root while the mission runs.

Each ping is one record (messages.survey_record): the ping's simulated time, the vehicle's
believed position and heading (the navigation estimate the control task used; never truth)
and a deterministic pseudo-random payload seeded by vehicle id and time, sized so that the
stream runs at SURVEY_RATE_B_S.  Records go into ``<root>/survey/sss_<n>.bin.part``; every
SURVEY_FILE_S seconds of recording (and when the mission stops, and at shutdown) the file is
flushed to disk (fsync), closed, renamed to ``sss_<n>.bin`` and added to ``manifest.sha256`` (ftp_manifest), so a
listed file is complete and never changes: a neighbour pulling it over MAVLink FTP can verify
it against its line.  Numbering continues after the highest file already there, so an
autopilot restarted on the same root never rewrites a listed file.

Reads: the vehicle's status (mission state, navigation estimate) through ``status``.
Writes: survey files and the manifest under ``<root>/survey/``.
Rate: one record per ping, SURVEY_PING_HZ (task ``survey_record``), only while the mission is
active and not paused and the navigation estimate is valid.
Parameters: SURVEY_RATE_B_S, SURVEY_PING_HZ, SURVEY_FILE_S (read at each ping, so a change
applies from the next one; a record is never smaller than its header).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Protocol

from autopilot.mavlink.ftp_manifest import PARTIAL_SUFFIX, add_to_manifest
from autopilot.params import ParamStore
from autopilot.scheduler import US_PER_S, Task
from autopilot.subsystems.mission_manager import MissionStatus
from autopilot.subsystems.navigation import NavigationStatus
from messages import lockstep as ls
from messages.atomic_file import fsync_file, replace_durably
from messages.survey_record import RECORD_OVERHEAD_BYTES, SurveyRecord, pack_record, ping_payload

log = logging.getLogger("autopilot.survey")

SURVEY_DIR = "survey"
FILE_PREFIX = "sss_"
FILE_SUFFIX = ".bin"
#: Digits of the file number: names sort in recording order.
FILE_NUMBER_DIGITS = 4
_FILE_NAME = re.compile(rf"^{FILE_PREFIX}(\d+){re.escape(FILE_SUFFIX)}(?:{re.escape(PARTIAL_SUFFIX)})?$")


class SurveyView(Protocol):
    """What the recorder reads of the vehicle (its VehicleStatus satisfies it)."""

    @property
    def mission(self) -> MissionStatus: ...
    @property
    def navigation(self) -> NavigationStatus: ...


@dataclass(frozen=True)
class SurveyStatus:
    recording: bool          # a file is open
    files_completed: int     # files closed and listed in the manifest since boot
    pings: int               # pings recorded since boot
    bytes_written: int       # record bytes written since boot
    write_errors: int        # OS errors writing, renaming or listing (the recorder goes on)


def survey_file_name(number: int) -> str:
    return f"{FILE_PREFIX}{number:0{FILE_NUMBER_DIGITS}d}{FILE_SUFFIX}"


def record_bytes(rate_B_s: float, ping_hz: float) -> int:
    """Bytes of one ping's record for the declared stream rate (never below its header)."""
    return max(RECORD_OVERHEAD_BYTES, round(rate_B_s / ping_hz))


class SurveyRecorder:
    def __init__(self, params: ParamStore, vehicle_id: int, root: Path,
                 status: Callable[[], SurveyView]) -> None:
        self._params = params
        self._vehicle_id = vehicle_id
        self._status = status
        self.directory = Path(root) / SURVEY_DIR
        self.directory.mkdir(parents=True, exist_ok=True)
        self._next_number = 1 + max((int(m.group(1)) for m in map(_FILE_NAME.match, os.listdir(self.directory))
                                     if m is not None), default=0)
        self._task = Task("survey_record", params["SURVEY_PING_HZ"], self.record_task)
        self._handle: BinaryIO | None = None
        self._name = ""
        self._file_start_us = 0
        self._ping = 0
        self._files_completed = 0
        self._bytes_written = 0
        self._write_errors = 0

    # ------------------------------------------------------------ the task
    def record_task(self, t_s: float, dt_s: float) -> None:
        view = self._status()
        m = view.mission
        estimate = view.navigation.estimate
        if m.state != ls.MISSION_ACTIVE:
            self.close()
            return
        if m.paused or estimate is None or not estimate.valid:
            return
        t_us = round(t_s * US_PER_S)
        if self._handle is not None and t_us - self._file_start_us >= self._params["SURVEY_FILE_S"] * US_PER_S:
            self.close()
        size = record_bytes(self._params["SURVEY_RATE_B_S"], self._params["SURVEY_PING_HZ"])
        record = SurveyRecord(self._vehicle_id, self._ping, t_us, estimate.north_m, estimate.east_m,
                              estimate.psi_rad, ping_payload(self._vehicle_id, t_us, size - RECORD_OVERHEAD_BYTES))
        self._ping += 1
        try:
            if self._handle is None:
                self._open(t_us)
            assert self._handle is not None
            data = pack_record(record)
            self._handle.write(data)
            self._handle.flush()  # a reader over FTP sees the file grow ping by ping
            self._bytes_written += len(data)
        except OSError as exc:
            self._failed("write", exc)

    def _open(self, t_us: int) -> None:
        self._name = survey_file_name(self._next_number)
        self._next_number += 1
        self._handle = open(self.directory / (self._name + PARTIAL_SUFFIX), "wb")  # noqa: SIM115 - closed by close()
        self._file_start_us = t_us

    def close(self) -> None:
        """Finish the open file, if any: close, rename into place, list in the manifest."""
        handle, self._handle = self._handle, None
        if handle is None:
            return
        try:
            # Durable before listed: a file named in the manifest is whole even after a power cut.
            try:
                fsync_file(handle)
            finally:
                handle.close()
            replace_durably(self.directory / (self._name + PARTIAL_SUFFIX), self.directory / self._name)
            add_to_manifest(self.directory, self._name)
            self._files_completed += 1
        except OSError as exc:
            self._failed(f"finish {self._name}", exc)

    def _failed(self, what: str, exc: OSError) -> None:
        if not self._write_errors:
            log.warning("survey: cannot %s in %s: %s (recording goes on)", what, self.directory, exc)
        self._write_errors += 1

    def status(self) -> SurveyStatus:
        return SurveyStatus(self._handle is not None, self._files_completed, self._ping, self._bytes_written,
                            self._write_errors)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [self._task]

    def on_tick(self, tick: ls.Tick) -> None:
        pass  # the records come from the vehicle's belief, not from the tick

    def on_param_changed(self, name: str) -> None:
        if name == "SURVEY_PING_HZ":
            self._task.set_rate(self._params["SURVEY_PING_HZ"])
