"""``python -m sitl.sweep``: many fleet runs, each a Dask task, and their statistics.

    python -m sitl.sweep [--scenario FILE] [--seeds 1-20] [--comms state,periodic:2]
                         [--set NAME=v1,v2 ...] [--duration S] [--out DIR]
                         [--scheduler tcp://HOST:PORT | --workers N] [--port-base P] [--quiet]

Every point of seeds x schemes x each ``--set`` grid is one full ``python -m sitl.fleet`` run
(the same command a user types, in ``DIR/runs/<run>/command.txt``), executed as a task of
dask.distributed: on a LocalCluster of worker processes on this machine by default, or on
the cluster whose scheduler ``--scheduler`` names (started with Dask's own ``dask scheduler``
and ``dask worker ADDRESS --nworkers N --nthreads 1``; one thread per worker process, since
each run is a whole process tree). Results: ``DIR/sweep.csv``, ``DIR/summary.json``,
``DIR/sweep.png`` and each run's folder under ``DIR/runs/`` (on the host that ran it: give
every host the same DIR, on a shared file system, to gather them).

A worker lost mid-run has its task run again elsewhere (the scheduler's own rescheduling of
the tasks of a dead worker, up to its ``allowed-failures``); a run that fails for its own
reasons is a row with its error. Ctrl-C or SIGTERM stops every fleet of the sweep on every
worker (the sweep's stop event) and writes the rows finished so far. Exit status: 0 when
every run succeeded, 1 when some failed or were stopped, 2 for bad options.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import signal
import sys
import uuid
from collections.abc import Callable
from pathlib import Path

from sitl.scenario import load_scenario
from sitl.sweep import grid
from sitl.sweep.plot import write_plot
from sitl.sweep.ports import DEFAULT_PORT_BASE, check_port_base
from sitl.sweep.progress import SweepProgress
from sitl.sweep.results import write_csv, write_summary
from sitl.sweep.task import STATUS_FAILED, STATUS_OK, SweepJob, base_row, run_point

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
DEFAULT_SEEDS = "1-4"
DEFAULT_COMMS = "state"
#: Cores one fleet keeps busy (its world and its autopilots in lockstep take turns): the
#: local cluster starts one worker per this many cores.
CORES_PER_FLEET = 1
#: Reruns of a task that raised (not of a run that failed: that is a row).
TASK_RETRIES = 1
#: Wall-clock seconds between two refreshes of the progress display.
PROGRESS_POLL_S = 1.0
#: Wall-clock seconds the running tasks get to stop their fleets after an interrupt.
STOP_WAIT_S = 30.0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m sitl.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, help="base scenario TOML (default: sitl.fleet's default scenario)")
    ap.add_argument("--seeds", default=DEFAULT_SEEDS, help=f"seeds: ranges and lists, e.g. 1-20 or 1,3,5 "
                                                          f"(default {DEFAULT_SEEDS})")
    ap.add_argument("--comms", default=DEFAULT_COMMS, help="schemes, comma-separated: continuous, periodic:HZ, "
                                                           f"time, state (default {DEFAULT_COMMS})")
    ap.add_argument("--set", action="append", default=[], dest="grid", metavar="NAME=v1,v2",
                    help="a grid axis: a scenario key, TABLE.KEY or autopilot parameter and its values; "
                         "repeatable (the sweep runs the product)")
    ap.add_argument("--duration", type=float, help="simulated seconds at most per run")
    ap.add_argument("--out", type=Path, help="sweep folder (default runs/sweep-<date-time>)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    where.add_argument("--workers", type=int, help="worker processes of the local cluster "
                                                   "(default: one per core)")
    ap.add_argument("--port-base", type=int, default=DEFAULT_PORT_BASE,
                    help=f"first port of the per-host port slots (default {DEFAULT_PORT_BASE})")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    return ap.parse_args(argv)


def plan(args: argparse.Namespace) -> tuple[list[grid.RunPoint], SweepJob]:
    """The runs and what they share; ValueError/OSError for bad options."""
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    check_port_base(args.port_base)
    text = args.scenario.read_text() if args.scenario is not None else None
    load_scenario(args.scenario)  # the base itself must load, before any run starts
    points = grid.expand(grid.parse_seeds(args.seeds), grid.parse_comms_list(args.comms),
                         grid.parse_grid(args.grid))
    out = args.out or Path("runs") / f"sweep-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    job = SweepJob(out_dir=str(out.resolve()), scenario_text=text, duration_s=args.duration,
                   port_base=args.port_base, sweep_id=uuid.uuid4().hex)
    return points, job


def connect(args: argparse.Namespace):
    """(client, cluster or None): the given scheduler, or a local cluster on loopback."""
    from distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), None
    workers = args.workers or max(1, len(os.sched_getaffinity(0)) // CORES_PER_FLEET)
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0")
    return Client(cluster), cluster


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run_sweep(points: list[grid.RunPoint], job: SweepJob, client, quiet: bool = False,
              on_started: Callable[[dict], None] | None = None) -> tuple[list[dict], bool]:
    """Run every point on the client's cluster; (rows in point order, interrupted).
    ``on_started`` gets each run's start message (run, worker_pid, fleet_pid)."""
    from distributed import Event, wait

    stop = Event(job.stop_event, client=client)
    futures = [client.submit(run_point, p, job, key=f"sweep-{i:05d}-{p.run_name()}", pure=False,
                             retries=TASK_RETRIES) for i, p in enumerate(points)]
    index = {f.key: i for i, f in enumerate(futures)}
    rows: list[dict | None] = [None] * len(points)
    progress = SweepProgress(len(points), client.dashboard_link, quiet=quiet)
    started: set[str] = set()   # runs whose fleet a worker started (their event), by run name

    def run_started(event: tuple[float, dict]) -> None:
        started.add(event[1]["run"])
        progress.started(event[1])
        if on_started is not None:
            on_started(event[1])

    client.subscribe_topic(job.topic, run_started)
    pending = set(futures)
    interrupted = False
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=PROGRESS_POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for future in done:
                rows[index[future.key]] = _row(future, points[index[future.key]])
                progress.finished(rows[index[future.key]])
            progress.update(sum(points[index[f.key]].run_name() in started for f in pending))
    except KeyboardInterrupt:
        interrupted = True
        # Each running task stops its fleet, each task not yet started returns at once:
        # all as "stopped" rows; what is still left after the wait is cancelled.
        stop.set()
        try:
            wait(list(pending), timeout=STOP_WAIT_S)
        except TimeoutError:
            client.cancel([f for f in pending if not f.done()])
        for future in futures:
            if future.status in ("finished", "error") and rows[index[future.key]] is None:
                rows[index[future.key]] = _row(future, points[index[future.key]])
    finally:
        progress.close()
    return [r for r in rows if r is not None], interrupted


def _row(future, point: grid.RunPoint) -> dict:
    if future.status == "finished":
        return future.result()
    row = base_row(point)  # the task itself raised, or its workers kept dying
    row.update(status=STATUS_FAILED, error=f"task {future.status}: {future.exception()!r}")
    return row


def sweep_to_files(points: list[grid.RunPoint], job: SweepJob, args: argparse.Namespace) -> tuple[list[dict], bool]:
    """Run the sweep on the cluster ``args`` names (``scheduler``, ``workers``, ``quiet``) and
    write sweep.csv, summary.json and sweep.png of the rows it got; (rows, interrupted)."""
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # Both stop the sweep: SIGTERM (a background sweep ignores SIGINT), and SIGINT even when the
    # shell that started the sweep had it ignored, so that Ctrl-C and kill -INT always work.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    signal.signal(signal.SIGINT, _raise_interrupt)
    client = cluster = None
    try:
        client, cluster = connect(args)
        rows, interrupted = run_sweep(points, job, client, quiet=args.quiet)
    except KeyboardInterrupt:
        rows, interrupted = [], True
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    if rows:
        write_csv(rows, out)
        write_summary(rows, out)
        write_plot(rows, out)
    return rows, interrupted


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        points, job = plan(args)
    except (ValueError, OSError) as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return EXIT_USAGE
    rows, interrupted = sweep_to_files(points, job, args)
    failed = sum(r["status"] != STATUS_OK for r in rows)
    print(f"sweep: {len(rows)} of {len(points)} runs, {failed} failed or stopped"
          f"{'; interrupted' if interrupted else ''}", file=sys.stderr)
    print(job.out_dir)
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_FAILED if failed else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
