"""Benchmark: real-time factor, CPU and peak memory of the full multi-process SITL stack.

Run with ``make bench`` (not part of the test suite). For each fleet size it launches
``python -m sitl.fleet`` exactly as a user would (world process + one autopilot process
per vehicle, lockstep, speed-up "max", no scenario file: the launcher fits the formation to
the fleet), then prints from the run's report.json the real-time factor, the CPU
milliseconds per vehicle-second (simulated) of each kind of process (the world; the
autopilots, summed over them) and the peak resident memory (VmHWM) of each kind (the world;
the largest autopilot). ``--json FILE`` writes the same numbers, a list of one object per
fleet size.

Usage: python -m tests.benchmarks.bench_fleet [--vehicles 1 3 10 30] [--duration-s 600]
           [--json FILE] [--can-port-base B] [--mavlink-port-base M]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

DEFAULT_FLEET_SIZES = (1, 3, 10, 30)
DEFAULT_DURATION_S = 600.0
# Distinct from the demo's and the test suite's ports so a benchmark can run beside them.
BENCH_CAN_PORT_BASE = 46000
BENCH_MAVLINK_PORT_BASE = 26000
MS_PER_S = 1000.0
#: The printed columns: (key of bench_row, header, width, decimals).
COLUMNS = (
    ("vehicles", "vehicles", 8, 0), ("sim_time_s", "sim s", 7, 1), ("wall_time_s", "wall s", 7, 1),
    ("real_time_factor", "x real time", 11, 1),
    ("world_cpu_ms_per_vehicle_s", "world CPU ms/veh-s", 18, 2),
    ("autopilot_cpu_ms_per_vehicle_s", "autopilot CPU ms/veh-s", 22, 2),
    ("world_peak_rss_mb", "world peak MB", 13, 1), ("autopilot_peak_rss_mb", "autopilot peak MB", 17, 1),
)


def bench_row(vehicles: int, report: dict) -> dict:
    """The benchmark's numbers for one run, from its report.json (None where it has none)."""
    vehicle_s = vehicles * report["sim_time_s"]
    cpu, rss = report["cpu_time_s"], report["peak_rss_mb"]

    def per_vehicle_s(cpu_s: float | None) -> float | None:
        return MS_PER_S * cpu_s / vehicle_s if cpu_s is not None and vehicle_s > 0 else None

    return {
        "vehicles": vehicles, "sim_time_s": report["sim_time_s"], "wall_time_s": report["wall_time_s"],
        "real_time_factor": report["real_time_factor"],
        "world_cpu_ms_per_vehicle_s": per_vehicle_s(cpu["world"]),
        "autopilot_cpu_ms_per_vehicle_s": per_vehicle_s(cpu["autopilots_total"]),
        "world_peak_rss_mb": rss["world"], "autopilot_peak_rss_mb": rss["autopilot_max"],
        "autopilots_alive": sum(1 for v in report["vehicles"].values() if v["autopilot_alive"]),
    }


def header() -> str:
    return " ".join(f"{title:>{width}}" for _, title, width, _ in COLUMNS)


def format_row(row: dict) -> str:
    cells = []
    for key, _, width, decimals in COLUMNS:
        value = row[key]
        cells.append(f"{'-':>{width}}" if value is None else f"{value:>{width}.{decimals}f}")
    return " ".join(cells)


def run_once(vehicles: int, duration_s: float, out_dir: Path, can_port_base: int, mavlink_port_base: int) -> dict:
    out_dir.mkdir(parents=True)
    cmd = [sys.executable, "-m", "sitl.fleet", "--vehicles", str(vehicles), "--seed", "1",
           "--duration", str(duration_s), "--speedup", "max", "--out", str(out_dir),
           "--can-port-base", str(can_port_base), "--mavlink-port-base", str(mavlink_port_base), "--quiet"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out_dir / "report.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=list(DEFAULT_FLEET_SIZES))
    parser.add_argument("--duration-s", type=float, default=DEFAULT_DURATION_S,
                        help="simulated seconds per run (default %(default)s)")
    parser.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    parser.add_argument("--can-port-base", type=int, default=BENCH_CAN_PORT_BASE)
    parser.add_argument("--mavlink-port-base", type=int, default=BENCH_MAVLINK_PORT_BASE)
    args = parser.parse_args(argv)
    print(header(), flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="medusa-bench-") as tmp:
        for n in args.vehicles:
            report = run_once(n, args.duration_s, Path(tmp) / f"n{n}", args.can_port_base, args.mavlink_port_base)
            rows.append(bench_row(n, report))
            print(format_row(rows[-1]), flush=True)
            if args.json is not None:  # after every size, so an interrupted bench keeps what it measured
                args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
