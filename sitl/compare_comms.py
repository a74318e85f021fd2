"""Run one scenario under each communication scheme and print the trade-off table.

    python -m sitl.compare_comms [--scenario FILE] [--seed K | --seeds 1-20] [--out DIR]
                                 [--modes ...] [--legs N] [--duration S]
                                 [--jobs J | --scheduler tcp://HOST:PORT] [--sensitivity]

Runs the same three-vehicle lawnmower (the demo scenario unless told otherwise) with
continuous (ideal link), periodic at 2 Hz and at 0.25 Hz, time-triggered (eq. 14) and
state-triggered (eq. 15) broadcasting over the emulated acoustic network, and prints per
scheme: broadcasts (all vehicles), mean channel airtime, frames lost to collisions, frames
refused by the modems, coordination error RMS and maximum after convergence, time to
converge, and mission time (from the cooperative start to the last vehicle's completion).

It is a sweep (sitl.sweep) with the schemes as its grid: each run a ``python -m sitl.fleet``
task on Dask (``--jobs`` local workers, or the cluster of ``--scheduler``), the sweep's files
(sweep.csv, summary.json, sweep.png, runs/) in DIR. With one seed (the default: the
scenario's) the table gives each run's figures; with ``--seeds`` each figure is the mean over
the seeds, followed by the half-width of its 95 % interval (``0.180+-0.012``).

``--sensitivity`` runs the state-triggered scheme instead over a grid of eq. 15's assumed
constants, theta_i (ETC_THETA) x eps0 (ETC_EPS0_M2), and prints broadcasts and coordination
error per point: the paper takes them from Hung et al. 2019, which we do not have.  sigma
is not varied: eq. 15 reads only the product theta_i sigma.

``--legs`` and ``--duration`` shorten every run (fewer lawnmower legs, or a simulated-time
cap). Every fleet is in lockstep, so running them side by side changes no figure.

Reads: the scenario. Writes: the sweep's files, ``comparison.json`` (or
``sensitivity.json``) and the table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import uuid
from pathlib import Path
from typing import Any

from sitl.scenario import load_scenario
from sitl.sweep import grid
from sitl.sweep.__main__ import sweep_to_files
from sitl.sweep.ports import DEFAULT_PORT_BASE
from sitl.sweep.results import summarise
from sitl.sweep.task import STATUS_OK, SweepJob

DEFAULT_MODES = ("continuous", "periodic:2", "periodic:0.25", "time", "state")
#: Fleets run at once on the local cluster; each is a world and one process per vehicle.
DEFAULT_JOBS = 2
#: Eq. 15's grid: theta_i, and eps0 in m^2 (floors of 0.25, 0.5 and 1 m of along-path error).
SENSITIVITY_THETAS = (0.25, 0.5, 0.9)
SENSITIVITY_EPS0_M2 = (0.0625, 0.25, 1.0)
SENSITIVITY_COMMS = "state"
LEGS_SETTING = "lawnmower.legs"
#: (metric, column title, format) of the trade-off table and of the sensitivity table.
TABLE_COLUMNS = (("broadcasts", "broadcasts", ".0f"), ("airtime_percent", "airtime %", ".2f"),
                 ("collisions", "collisions", ".0f"), ("refused_by_modem", "refused", ".0f"),
                 ("coordination_error_rms_m", "coord RMS m", ".3f"), ("coordination_error_max_m", "coord max m", ".3f"),
                 ("converged_s", "converged s", ".1f"), ("mission_time_s", "mission s", ".1f"))
SENSITIVITY_COLUMNS = tuple(c for c in TABLE_COLUMNS if c[0] not in ("airtime_percent", "collisions",
                                                                        "refused_by_modem"))


def plan(seeds: list[int], modes: list[str], legs: int | None, sensitivity: bool) -> list[grid.RunPoint]:
    """The runs: each scheme (or each point of eq. 15's grid on the state trigger) x seeds."""
    axes: list[tuple[str, list[Any]]] = [(LEGS_SETTING, [str(legs)])] if legs is not None else []
    if sensitivity:
        axes += [("ETC_THETA", [f"{t:g}" for t in SENSITIVITY_THETAS]),
                 ("ETC_EPS0_M2", [f"{e:g}" for e in SENSITIVITY_EPS0_M2])]
        return grid.expand(seeds, [SENSITIVITY_COMMS], axes)
    return grid.expand(seeds, modes, axes)


def comparison(rows: list[dict]) -> list[dict]:
    """One entry per configuration, in run order: its settings, n, and per metric the mean
    and the 95 % interval's half-width (None for one run)."""
    entries = []
    for key, cfg in summarise(rows).items():
        entry: dict[str, Any] = {"config": key, **cfg["config"], "n": cfg["n"], "failed": cfg["failed"]}
        for metric, _, _ in TABLE_COLUMNS:
            s = cfg["metrics"][metric]
            entry[metric] = s["mean"]
            entry[f"{metric}_ci95"] = None if s["ci95_high"] is None else s["ci95_high"] - s["mean"]
        entries.append(entry)
    return entries


def _cell(entry: dict, metric: str, fmt: str) -> str:
    if entry[metric] is None:
        return "-"
    half = entry[f"{metric}_ci95"]
    return format(entry[metric], fmt) + ("" if half is None else "+-" + format(half, fmt))


def table(entries: list[dict], lead: list[tuple[str, str]], columns=TABLE_COLUMNS) -> str:
    """Text table: the ``lead`` (key, title) columns, n, then each metric's cell."""
    cells = [[str(e[k]) for k, _ in lead] + [str(e["n"] - e["failed"])] + [_cell(e, m, f) for m, _, f in columns]
             for e in entries]
    titles = [t for _, t in lead] + ["n"] + [t for _, t, _ in columns]
    widths = [max(len(t), *(len(c[i]) for c in cells)) if cells else len(t) for i, t in enumerate(titles)]
    head = " ".join(t.rjust(w) for t, w in zip(titles, widths, strict=True))
    lines = [head, "-" * len(head)]
    lines += [" ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m sitl.compare_comms", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path)
    seeds = ap.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, help="one seed (default: the scenario's)")
    seeds.add_argument("--seeds", help="several seeds, e.g. 1-20: figures become means with 95 %% intervals")
    ap.add_argument("--out", type=Path, help="folder for the runs (default runs/compare-<date-time>)")
    ap.add_argument("--modes", nargs="+", default=list(DEFAULT_MODES))
    ap.add_argument("--sensitivity", action="store_true",
                    help="state-triggered runs over eq. 15's theta_i x eps0 grid instead of the schemes")
    ap.add_argument("--legs", type=int, help="lawnmower legs of every run (shorter missions)")
    ap.add_argument("--duration", type=float, help="simulated seconds at most per run")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, default=DEFAULT_JOBS, dest="workers",
                       help=f"runs at once on this machine (default {DEFAULT_JOBS})")
    where.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.workers < 1:
            raise ValueError(f"--jobs must be at least 1, got {args.workers}")
        if args.legs is not None and args.legs < 1:
            raise ValueError(f"--legs must be at least 1, got {args.legs}")
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be positive, got {args.duration}")
        base = load_scenario(args.scenario, seed=args.seed)
        seeds = grid.parse_seeds(args.seeds) if args.seeds else [base.seed]
        points = plan(seeds, grid.parse_comms_list(",".join(args.modes)), args.legs, args.sensitivity)
        text = args.scenario.read_text() if args.scenario is not None else None
    except (ValueError, OSError) as exc:
        print(f"compare_comms: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"compare-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    job = SweepJob(out_dir=str(out.resolve()), scenario_text=text, duration_s=args.duration,
                   port_base=DEFAULT_PORT_BASE, sweep_id=uuid.uuid4().hex)
    rows, interrupted = sweep_to_files(points, job, args)
    entries = comparison(rows)
    if args.sensitivity:
        (out / "sensitivity.json").write_text(json.dumps(entries, indent=2) + "\n")
        print(table(entries, [("ETC_THETA", "theta_i"), ("ETC_EPS0_M2", "eps0 m2")], SENSITIVITY_COLUMNS))
    else:
        (out / "comparison.json").write_text(json.dumps(entries, indent=2) + "\n")
        print(table(entries, [("comms", "comms")]))
    print(out.resolve())
    if interrupted:
        return 130
    return 0 if all(r["status"] == STATUS_OK for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
