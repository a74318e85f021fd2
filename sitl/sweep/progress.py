"""A sweep's progress: runs done, failed and running, on one tqdm bar or as plain lines.

Reads: what the sweep's loop tells it. Writes: to stderr (a terminal: one live bar; else a
line per started and per finished run), and once, the Dask dashboard's address when the cluster has one.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

from tqdm import tqdm

from sitl.sweep.task import STATUS_OK


class SweepProgress:
    def __init__(self, total: int, dashboard: str | None, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.running = 0
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self._bar = None
        if quiet:
            return
        if dashboard:
            print(f"sweep: Dask dashboard at {dashboard}", file=self.stream, flush=True)
        if self.stream.isatty():
            self._bar = tqdm(total=total, unit="run", file=self.stream, desc="sweep", dynamic_ncols=True)

    def _fields(self) -> str:
        return f"{self.done}/{self.total} done, {self.failed} failed, {self.running} running"

    def finished(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.running = max(0, self.running - 1)
        self.failed += row["status"] != STATUS_OK
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix_str(f"{self.failed} failed, {self.running} running")
        else:
            detail = "" if row["status"] == STATUS_OK else f": {row['error']}"
            print(f"sweep: {self._fields()}; {row['run']} {row['status']}{detail}", file=self.stream, flush=True)

    def started(self, message: dict[str, Any]) -> None:
        """A worker started a run's fleet (plain lines only: the bar counts it as running)."""
        if self.quiet or self._bar is not None:
            return
        print(f"sweep: {message['run']} started (fleet pid {message['fleet_pid']}, worker pid "
              f"{message['worker_pid']})", file=self.stream, flush=True)

    def update(self, running: int) -> None:
        self.running = running
        if self._bar is not None:
            self._bar.set_postfix_str(f"{self.failed} failed, {self.running} running")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
