"""Sweeps on Dask: a lost worker's run done again elsewhere, a run equal to the same run by
hand, a cluster started with Dask's own commands, and an interrupt that leaves no fleet."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from sitl.fleet_report import REPORT_FILE
from sitl.sweep import grid
from sitl.sweep.__main__ import run_sweep
from sitl.sweep.task import STATUS_OK, STATUS_STOPPED, SweepJob, run_dir
from tests.integration.fleet_helpers import MAVLINK_BELOW_CAN_PORTS, read_csv, scenario

#: Simulated seconds of each run: past the cooperative start and the first broadcasts.
RUN_DURATION_S = 40.0
#: First port of these tests' port slots (each running fleet takes a free slot from here).
SWEEP_PORT_BASE = 2000
#: Wall-clock seconds a process gets to start, end or answer.
PROCESS_TIMEOUT_S = 240


def _gone_within(pidfd: int, timeout_s: float) -> bool:
    poller = select.poll()
    poller.register(pidfd, select.POLLIN)
    return bool(poller.poll(timeout_s * 1000))


def _pidfd(pid: int) -> int | None:
    try:
        return os.pidfd_open(pid)
    except ProcessLookupError:
        return None  # already ended


@pytest.fixture(scope="module")
def killed_worker_sweep(tmp_path_factory):
    """Two seeds on a local cluster of two workers; the worker of the first run to start is
    SIGKILLed as soon as its fleet starts."""
    from distributed import Client, LocalCluster

    out = tmp_path_factory.mktemp("sweep-kill")
    job = SweepJob(out_dir=str(out), duration_s=RUN_DURATION_S, port_base=SWEEP_PORT_BASE,
                   sweep_id=uuid.uuid4().hex)
    points = grid.expand([1, 2], ["state"], [])
    killed: dict = {}

    def kill_first_worker(message: dict) -> None:
        if killed:
            return
        killed.update(message, fleet_fd=_pidfd(message["fleet_pid"]))
        os.kill(message["worker_pid"], signal.SIGKILL)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        rows, interrupted = run_sweep(points, job, client, quiet=True, on_started=kill_first_worker)
    return job, points, rows, interrupted, killed


def test_a_killed_worker_has_its_run_done_again_and_the_sweep_completes(killed_worker_sweep):
    job, points, rows, interrupted, killed = killed_worker_sweep
    assert killed, "no run started"
    assert not interrupted
    assert [r["run"] for r in rows] == [p.run_name() for p in points]
    assert all(r["status"] == STATUS_OK for r in rows), [r["error"] for r in rows]
    # the killed worker's fleet did not run on, orphaned
    assert killed["fleet_fd"] is None or _gone_within(killed["fleet_fd"], PROCESS_TIMEOUT_S)
    rerun = next(p for p in points if p.run_name() == killed["run"])
    report = json.loads((run_dir(job, rerun) / REPORT_FILE).read_text())
    assert report["sim_time_s"] == pytest.approx(RUN_DURATION_S)


def test_a_run_of_a_sweep_equals_the_same_run_by_hand(killed_worker_sweep, tmp_path):
    _, _, rows, _, _ = killed_worker_sweep
    ports = scenario()  # ports of this test's own
    out = tmp_path / "by-hand"
    done = subprocess.run([sys.executable, "-m", "sitl.fleet", "--seed", "1", "--comms", "state", "--duration",
                           f"{RUN_DURATION_S:g}", "--speedup", "max", "--out", str(out), "--quiet",
                           "--can-port-base", str(ports.can_port_base),
                           "--mavlink-port-base", str(ports.can_port_base - MAVLINK_BELOW_CAN_PORTS)],
                          capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    by_hand = json.loads((out / REPORT_FILE).read_text())
    row = next(r for r in rows if r["seed"] == 1)
    assert row["coordination_error_rms_m"] == by_hand["fleet"]["coordination_error_rms_m"]
    assert row["broadcasts"] == sum(v["broadcasts"] for v in by_hand["vehicles"].values())


def _start(cmd: list[str]) -> subprocess.Popen:
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=PROCESS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _scheduler_address(scheduler: subprocess.Popen) -> str:
    for line in scheduler.stdout:
        if "Scheduler at:" in line:
            return line.split("Scheduler at:")[1].strip()
    raise AssertionError("dask scheduler printed no address")


def test_sweep_on_a_cluster_started_with_dasks_own_commands(tmp_path):
    dask = str(Path(sys.executable).with_name("dask"))
    scheduler = _start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"])
    worker = None
    try:
        address = _scheduler_address(scheduler)
        worker = _start([dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
                         "--no-dashboard"])
        out = tmp_path / "sweep"
        done = subprocess.run([sys.executable, "-m", "sitl.sweep", "--seeds", "1-2", "--comms", "state,periodic:0.25",
                               "--duration", f"{RUN_DURATION_S:g}", "--scheduler", address, "--out", str(out),
                               "--port-base", str(SWEEP_PORT_BASE), "--quiet"],
                              capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip().splitlines()[-1] == str(out.resolve())
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                _stop(proc)
    rows = read_csv(out / "sweep.csv")
    assert len(rows) == 4 and {r["status"] for r in rows} == {STATUS_OK}
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary) == ["comms=periodic:0.25", "comms=state"]
    assert all(cfg["n"] == 2 for cfg in summary.values())
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list((out / "runs").iterdir())) == 4


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_sweep_leaves_no_fleet_behind(tmp_path, signum):
    out = tmp_path / "sweep"
    # long runs, so that the interrupt comes while they run
    sweep = subprocess.Popen([sys.executable, "-m", "sitl.sweep", "--seeds", "1-3", "--duration", "3000",
                              "--workers", "1", "--out", str(out), "--port-base", str(SWEEP_PORT_BASE)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in sweep.stderr:
            if " started (fleet pid " in line:
                fleet_fd = _pidfd(int(line.split("fleet pid ")[1].split(",")[0]))
                break
        else:
            raise AssertionError("no run started")
        sweep.send_signal(signum)
        _, stderr = sweep.communicate(timeout=PROCESS_TIMEOUT_S)
    finally:
        sweep.kill()
    assert sweep.returncode == 130, stderr
    assert fleet_fd is None or _gone_within(fleet_fd, PROCESS_TIMEOUT_S)
    rows = read_csv(out / "sweep.csv")
    assert rows and {r["status"] for r in rows} == {STATUS_STOPPED}
