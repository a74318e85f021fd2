"""Run one scenario under each communication scheme and print the trade-off table.

    python -m sitl.compare_comms [--scenario FILE] [--seed K] [--out DIR] [--modes ...]

Runs the same three-vehicle lawnmower (the demo scenario unless told otherwise) with
continuous (ideal link), periodic at 2 Hz and at 0.25 Hz, time-triggered (eq. 14) and
state-triggered (eq. 15) broadcasting over the emulated acoustic network, each a full
multi-process fleet run in its own run folder, and prints per scheme: broadcasts (all
vehicles), mean channel airtime, frames lost to collisions, coordination error RMS and
maximum after convergence, time to converge, and mission time (from the cooperative start
to the last vehicle's completion).

Reads: the scenario. Writes: one run folder per scheme under --out, `comparison.json` and the table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from dataclasses import replace
from pathlib import Path

from sitl.fleet import run_fleet
from sitl.scenario import load_scenario

DEFAULT_MODES = ("continuous", "periodic:2", "periodic:0.25", "time", "state")
# Each run gets its own ports, so a comparison can run beside a demo or another comparison.
PORT_STRIDE = 20
CAN_PORT_BASE = 43000
MAVLINK_PORT_BASE = 15000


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
        "mission_time_s": report["sim_time_s"] - coop_start_s if complete else None,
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.compare_comms", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--out", type=Path, help="folder for the runs (default runs/compare-<date-time>)")
    ap.add_argument("--modes", nargs="+", default=list(DEFAULT_MODES))
    args = ap.parse_args(argv)
    try:
        base = load_scenario(args.scenario, seed=args.seed)
        scenarios = [replace(base, comms=m, can_port_base=CAN_PORT_BASE + k * PORT_STRIDE,
                             mavlink_port_base=MAVLINK_PORT_BASE + k * PORT_STRIDE, gcs_port=0).validate()
                     for k, m in enumerate(args.modes)]
    except (ValueError, OSError) as exc:
        print(f"compare_comms: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"compare-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    rows = []
    for sc in scenarios:
        print(f"compare_comms: running comms={sc.comms} ...", file=sys.stderr, flush=True)
        try:
            report = run_fleet(sc, out / sc.comms.replace(":", "_"), quiet=True)
        except (RuntimeError, ValueError, OSError) as exc:
            print(f"compare_comms: comms={sc.comms} failed: {exc}", file=sys.stderr)
            return 1
        rows.append(summarise(sc.comms, report, sc.coop_start_s))
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table(rows))
    print(out.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
