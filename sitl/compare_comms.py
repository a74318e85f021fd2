"""Run one scenario under each communication scheme and print the trade-off table.

    python -m sitl.compare_comms [--scenario FILE] [--seed K] [--out DIR] [--modes ...]
                                 [--legs N] [--duration S] [--jobs J] [--sensitivity]

Runs the same three-vehicle lawnmower (the demo scenario unless told otherwise) with
continuous (ideal link), periodic at 2 Hz and at 0.25 Hz, time-triggered (eq. 14) and
state-triggered (eq. 15) broadcasting over the emulated acoustic network, each a full
multi-process fleet run in its own run folder, and prints per scheme: broadcasts (all
vehicles), mean channel airtime, frames lost to collisions, coordination error RMS and
maximum after convergence, time to converge, and mission time (from the cooperative start
to the last vehicle's completion).

``--sensitivity`` runs the state-triggered scheme instead over a grid of eq. 15's assumed
constants, theta_i (ETC_THETA) x eps0 (ETC_EPS0_M2), and prints broadcasts and coordination
error per point: the paper takes them from Hung et al. 2019, which we do not have.  sigma
is not varied: eq. 15 reads only the product theta_i sigma.

``--legs`` and ``--duration`` shorten every run (fewer lawnmower legs, or a simulated-time
cap).  Runs go ``--jobs`` at a time, each fleet in its own worker process; every fleet is
in lockstep, so running them side by side changes no figure.

Reads: the scenario. Writes: one run folder per run under --out, `comparison.json` (or
`sensitivity.json`) and the table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

from sitl.fleet import run_fleet
from sitl.scenario import Scenario, load_scenario

DEFAULT_MODES = ("continuous", "periodic:2", "periodic:0.25", "time", "state")
# Each run gets its own ports, so that runs can go side by side (and beside a demo).
PORT_STRIDE = 20
CAN_PORT_BASE = 43000
MAVLINK_PORT_BASE = 15000
#: Fleets run at once; each is a world and one process per vehicle, all in lockstep.
DEFAULT_JOBS = 2
#: Eq. 15's grid: theta_i, and eps0 in m^2 (floors of 0.25, 0.5 and 1 m of along-path error).
SENSITIVITY_THETAS = (0.25, 0.5, 0.9)
SENSITIVITY_EPS0_M2 = (0.0625, 0.25, 1.0)
SENSITIVITY_COMMS = "state"


def summarise(mode: str, report: dict, coop_start_s: float) -> dict:
    vehicles = report["vehicles"].values()
    fleet = report["fleet"]
    complete = all(v["mission_complete"] for v in vehicles)
    return {
        "comms": mode,
        "broadcasts": sum(v["broadcasts"] for v in vehicles),
        "airtime_percent": sum(v["airtime_percent"] for v in vehicles) / len(report["vehicles"]),
        "collisions": sum(v["lost_collision"] for v in vehicles),
        "lost_range": sum(v["lost_range"] for v in vehicles),
        "refused_by_modem": sum(v["refused_by_modem"] for v in vehicles),
        "coordination_error_rms_m": fleet["coordination_error_rms_m"],
        "coordination_error_max_m": fleet["coordination_error_max_m"],
        "converged_s": fleet["converged_s"],
        # the start the ground station sent (it follows the setup), else the scenario's
        "mission_time_s": (report["sim_time_s"] - (report.get("coop_start_s") or coop_start_s)
                           if complete else None),
        "all_complete": complete,
    }


def _num(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def table(rows: list[dict]) -> str:
    head = (f"{'comms':<14} {'broadcasts':>10} {'airtime %':>9} {'collisions':>10} {'refused':>7} "
            f"{'coord RMS m':>11} {'coord max m':>11} {'converged s':>11} {'mission s':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['comms']:<14} {r['broadcasts']:>10d} {r['airtime_percent']:>9.2f} {r['collisions']:>10d} "
                     f"{r['refused_by_modem']:>7d} {_num(r['coordination_error_rms_m'], '.3f'):>11} "
                     f"{_num(r['coordination_error_max_m'], '.3f'):>11} {_num(r['converged_s'], '.1f'):>11} "
                     f"{_num(r['mission_time_s'], '.1f'):>9}")
    return "\n".join(lines)


def sensitivity_table(rows: list[dict]) -> str:
    head = (f"{'theta_i':>7} {'eps0 m2':>7} {'floor m':>7} {'broadcasts':>10} {'coord RMS m':>11} "
            f"{'coord max m':>11} {'converged s':>11} {'mission s':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['theta_i']:>7g} {r['eps0_m2']:>7g} {r['eps0_m2'] ** 0.5:>7.2f} {r['broadcasts']:>10d} "
                     f"{_num(r['coordination_error_rms_m'], '.3f'):>11} "
                     f"{_num(r['coordination_error_max_m'], '.3f'):>11} {_num(r['converged_s'], '.1f'):>11} "
                     f"{_num(r['mission_time_s'], '.1f'):>9}")
    return "\n".join(lines)


def with_ports(sc: Scenario, k: int) -> Scenario:
    """Run k's own CAN and MAVLink ports, and no telemetry stream to a ground station."""
    return replace(sc, can_port_base=CAN_PORT_BASE + k * PORT_STRIDE,
                   mavlink_port_base=MAVLINK_PORT_BASE + k * PORT_STRIDE, gcs_port=0).validate()


def mode_runs(base: Scenario, modes: list[str]) -> list[tuple[str, Scenario]]:
    """(run folder name, scenario) per communication scheme."""
    return [(m.replace(":", "_"), with_ports(replace(base, comms=m), k)) for k, m in enumerate(modes)]


def sensitivity_runs(base: Scenario) -> list[tuple[str, Scenario]]:
    """(run folder name, scenario) per point of the theta_i x eps0 grid, state-triggered."""
    runs = []
    for theta in SENSITIVITY_THETAS:
        for eps0_m2 in SENSITIVITY_EPS0_M2:
            params = {**base.autopilot_params, "ETC_THETA": theta, "ETC_EPS0_M2": eps0_m2}
            sc = replace(base, comms=SENSITIVITY_COMMS, autopilot_params=params)
            runs.append((f"theta{theta:g}_eps0_{eps0_m2:g}m2", with_ports(sc, len(runs))))
    return runs


def shortened(base: Scenario, legs: int | None, duration_s: float | None) -> Scenario:
    if legs is not None:
        base = replace(base, lawnmower=replace(base.lawnmower, legs=legs))
    if duration_s is not None:
        base = replace(base, duration_s=duration_s)
    return base.validate()


def _run_one(job: tuple[Scenario, Path]) -> dict:
    sc, out_dir = job
    return run_fleet(sc, out_dir, quiet=True)


def run_all(runs: list[tuple[str, Scenario]], out: Path, jobs: int) -> list[dict]:
    """Run every scenario, jobs at a time, each in a worker process; reports in run order.
    RuntimeError, ValueError or OSError from a run propagates (the others are waited for)."""
    work = [(sc, out / name) for name, sc in runs]
    # spawn: a worker starts clean instead of inheriting this process's state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = []
        for (name, _), job in zip(runs, work, strict=True):
            future = pool.submit(_run_one, job)
            future.add_done_callback(lambda f, name=name: print(
                f"compare_comms: {name} {'failed' if f.exception() else 'done'}", file=sys.stderr, flush=True))
            futures.append(future)
        return [f.result() for f in futures]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.compare_comms", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--out", type=Path, help="folder for the runs (default runs/compare-<date-time>)")
    ap.add_argument("--modes", nargs="+", default=list(DEFAULT_MODES))
    ap.add_argument("--sensitivity", action="store_true",
                    help="state-triggered runs over eq. 15's theta_i x eps0 grid instead of the schemes")
    ap.add_argument("--legs", type=int, help="lawnmower legs of every run (shorter missions)")
    ap.add_argument("--duration", type=float, help="simulated seconds at most per run")
    ap.add_argument("--jobs", type=int, default=DEFAULT_JOBS, help=f"runs at once (default {DEFAULT_JOBS})")
    args = ap.parse_args(argv)
    try:
        if args.jobs < 1:
            raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
        if args.legs is not None and args.legs < 1:
            raise ValueError(f"--legs must be at least 1, got {args.legs}")
        base = shortened(load_scenario(args.scenario, seed=args.seed), args.legs, args.duration)
        runs = sensitivity_runs(base) if args.sensitivity else mode_runs(base, args.modes)
    except (ValueError, OSError) as exc:
        print(f"compare_comms: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"compare-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    try:
        reports = run_all(runs, out, args.jobs)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"compare_comms: a run failed: {exc}", file=sys.stderr)
        return 1
    rows = [summarise(sc.comms, report, sc.coop_start_s) for (_, sc), report in zip(runs, reports, strict=True)]
    out.mkdir(parents=True, exist_ok=True)
    if args.sensitivity:
        for row, (_, sc) in zip(rows, runs, strict=True):
            row.update(theta_i=sc.autopilot_params["ETC_THETA"], eps0_m2=sc.autopilot_params["ETC_EPS0_M2"])
        (out / "sensitivity.json").write_text(json.dumps(rows, indent=2) + "\n")
        print(sensitivity_table(rows))
    else:
        (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
        print(table(rows))
    print(out.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
