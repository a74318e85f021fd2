"""One sweep run, as a Dask task: ``python -m sitl.fleet`` on the worker, its metrics row back.

Each run is the command a user would type (written to the run folder's ``command.txt``),
with the port block of a free slot of the worker's host (sitl.sweep.ports), so that a run
of a sweep gives exactly what the same command gives by hand. The fleet is its own process
tree under an orphan guard: a killed worker takes its fleet with it, and Dask runs the task
again elsewhere, into a clean run folder.

A run that fails for its own reasons (a bad value, a fleet that exits 1) is a row with
``status`` "failed" and its ``error``, never an exception, so the sweep goes on. While the
fleet runs, the task checks the sweep's stop event (a ``distributed.Event``) every
STOP_POLL_S of wall time, so an interrupted sweep stops its fleets on every worker.

Reads: the base scenario's text (sent with the task, so workers need no shared files).
Writes: ``OUT/runs/<run>/`` (the fleet's run folder, plus command.txt, fleet.log and the
base scenario as sweep_scenario.toml).
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl.fleet_report import REPORT_FILE
from sitl.scenario import load_scenario
from sitl.scenario_settings import parse_value
from sitl.sweep.grid import RunPoint
from sitl.sweep.metrics import METRIC_COLUMNS, report_metrics
from sitl.sweep.ports import DEFAULT_PORT_BASE, PortSlot

RUNS_DIR = "runs"
SCENARIO_FILE = "sweep_scenario.toml"
COMMAND_FILE = "command.txt"
LOG_FILE = "fleet.log"
#: Wall-clock seconds between two looks at the sweep's stop event while a fleet runs.
STOP_POLL_S = 1.0
#: Wall-clock seconds a stopped fleet gets to shut down after SIGTERM before SIGKILL.
STOP_GRACE_S = 10.0
#: Lines of a failed run's log kept in its row's error.
ERROR_TAIL_LINES = 3
STATUS_OK = "ok"
STATUS_FAILED = "failed"
STATUS_STOPPED = "stopped"


@dataclass(frozen=True)
class SweepJob:
    """What every run of one sweep shares."""
    out_dir: str
    scenario_text: str | None = None    # the base scenario file's text; None: the default
    duration_s: float | None = None
    port_base: int = DEFAULT_PORT_BASE
    sweep_id: str | None = None         # names the sweep's stop event and event topic; None: no Dask

    @property
    def stop_event(self) -> str | None:
        """Name of the sweep's ``distributed.Event``: set, every run stops."""
        return None if self.sweep_id is None else f"medusa-sweep-stop-{self.sweep_id}"

    @property
    def topic(self) -> str | None:
        """The Dask event topic on which each run says it started (run, worker and fleet pids)."""
        return None if self.sweep_id is None else f"medusa-sweep-{self.sweep_id}"


def run_dir(job: SweepJob, point: RunPoint) -> Path:
    return Path(job.out_dir) / RUNS_DIR / point.run_name()


def fleet_command(point: RunPoint, job: SweepJob, folder: Path, block) -> list[str]:
    """``python -m sitl.fleet ...`` for this point in this folder with these ports."""
    cmd = [sys.executable, "-m", "sitl.fleet"]
    if job.scenario_text is not None:
        cmd += ["--scenario", str(folder / SCENARIO_FILE)]
    cmd += ["--seed", str(point.seed), "--comms", point.comms, "--speedup", "max", "--quiet",
            "--out", str(folder), "--can-port-base", str(block.can_port_base),
            "--mavlink-port-base", str(block.mavlink_port_base), "--set", f"gcs_port={block.gcs_port}"]
    if job.duration_s is not None:
        cmd += ["--duration", f"{job.duration_s:g}"]
    for name, value in point.settings:
        cmd += ["--set", f"{name}={value}"]
    return cmd


def base_row(point: RunPoint) -> dict[str, Any]:
    return {"run": point.run_name(), "seed": point.seed, **point.config(), "status": STATUS_FAILED,
            "error": "", "worker_host": socket.gethostname(), **dict.fromkeys(METRIC_COLUMNS)}


def run_point(point: RunPoint, job: SweepJob) -> dict[str, Any]:
    """Run one point to the end on this host; its sweep.csv row."""
    row = base_row(point)
    folder = run_dir(job, point)
    shutil.rmtree(folder, ignore_errors=True)  # a rerun after a lost worker starts clean
    folder.mkdir(parents=True)
    if job.scenario_text is not None:
        (folder / SCENARIO_FILE).write_text(job.scenario_text)
    try:
        scenario = load_scenario(folder / SCENARIO_FILE if job.scenario_text is not None else None,
                                 {k: parse_value(v) for k, v in point.settings}, seed=point.seed,
                                 comms=point.comms)
        with PortSlot(scenario.vehicles, job.port_base) as block:
            cmd = fleet_command(point, job, folder, block)
            (folder / COMMAND_FILE).write_text(shlex.join(cmd) + "\n")
            code = _run_guarded(cmd, folder / LOG_FILE, job, point.run_name())
    except (ValueError, OSError, RuntimeError) as exc:
        row["error"] = str(exc)
        return row
    if code is None:
        row.update(status=STATUS_STOPPED, error="the sweep was stopped")
        return row
    report_path = folder / REPORT_FILE
    if code != 0 or not report_path.exists():
        row["error"] = f"fleet exited {code}: " + _log_tail(folder / LOG_FILE)
        return row
    row.update(report_metrics(json.loads(report_path.read_text())), status=STATUS_OK)
    return row


def _run_guarded(cmd: list[str], log_path: Path, job: SweepJob, run: str) -> int | None:
    """Run the fleet under the orphan guard; its exit code, or None when the sweep stopped it."""
    guarded = [sys.executable, "-m", "sitl.sweep.orphan_guard", str(os.getpid()), "--", *cmd]
    event = _event(job.stop_event)
    if event is not None and event.is_set():
        return None  # queued behind the runs that were going when the sweep was stopped
    with open(log_path, "w") as log:
        proc = subprocess.Popen(guarded, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        _announce(job.topic, {"run": run, "worker_pid": os.getpid(), "fleet_pid": proc.pid})
        try:
            while True:
                try:
                    return proc.wait(timeout=STOP_POLL_S if event is not None else None)
                except subprocess.TimeoutExpired:
                    if event is not None and event.is_set():
                        _stop(proc)
                        return None
        except BaseException:
            _stop(proc)
            raise


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()  # the fleet stops its autopilots on SIGTERM
    try:
        proc.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _event(name: str | None):
    if name is None:
        return None
    from distributed import Event

    return Event(name)


def _announce(topic: str | None, message: dict[str, Any]) -> None:
    """Tell the sweep's client (and Dask's dashboard) that a run started."""
    if topic is None:
        return
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:
        return  # called outside a Dask worker
    worker.log_event(topic, message)


def _log_tail(path: Path) -> str:
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    return " | ".join(lines[-ERROR_TAIL_LINES:]) or "(empty log)"
