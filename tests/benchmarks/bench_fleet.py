"""Benchmark: real-time factor and peak memory of the full multi-process SITL stack.

Run with ``make bench`` (not part of the test suite). For each fleet size it launches
``python -m sitl.fleet`` exactly as a user would (world process + one autopilot process
per vehicle, lockstep, speed-up "max"), then prints the real-time factor from the run's
report.json and the peak resident memory (VmHWM) of the world and of the largest
autopilot process.

Usage: python -m tests.benchmarks.bench_fleet [--vehicles 1 3 10] [--duration-s 600]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

DEFAULT_FLEET_SIZES = (1, 3, 10)
DEFAULT_DURATION_S = 600.0
# Distinct from the demo's CAN ports so a benchmark can run beside a demo.
BENCH_CAN_PORT_BASE = 46000
# The demo's 3 m lateral spacing puts a 10-vehicle formation's outer vehicles beyond the
# 10 m turn radius (the launcher refuses that); large fleets sail closer together.
DEMO_SPACING_M = 3.0
DEMO_TURN_RADIUS_M = 10.0
TURN_RADIUS_MARGIN = 0.9


def formation_spacing_m(vehicles: int) -> float:
    half_width_m = (vehicles - 1) / 2
    if half_width_m == 0:
        return DEMO_SPACING_M
    return min(DEMO_SPACING_M, TURN_RADIUS_MARGIN * DEMO_TURN_RADIUS_M / half_width_m)


def run_once(vehicles: int, duration_s: float, out_dir: Path) -> dict:
    out_dir.mkdir(parents=True)
    scenario = out_dir / "scenario.toml"
    scenario.write_text(f"formation_spacing_m = {formation_spacing_m(vehicles)!r}\n")
    cmd = [sys.executable, "-m", "sitl.fleet", "--scenario", str(scenario),
           "--vehicles", str(vehicles), "--seed", "1",
           "--duration", str(duration_s), "--speedup", "max", "--out", str(out_dir),
           "--can-port-base", str(BENCH_CAN_PORT_BASE), "--quiet"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out_dir / "report.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=list(DEFAULT_FLEET_SIZES))
    parser.add_argument("--duration-s", type=float, default=DEFAULT_DURATION_S,
                        help="simulated seconds per run (default %(default)s)")
    args = parser.parse_args(argv)
    print(f"{'vehicles':>8} {'sim s':>7} {'wall s':>7} {'x real time':>12} {'world MB':>9} {'autopilot MB':>13} "
          f"{'world CPU s':>12} {'autopilots CPU s':>17}")
    with tempfile.TemporaryDirectory(prefix="medusa-bench-") as tmp:
        for n in args.vehicles:
            report = run_once(n, args.duration_s, Path(tmp) / f"n{n}")
            rss = report["peak_rss_mb"]
            cpu = report["cpu_time_s"]
            print(f"{n:>8} {report['sim_time_s']:>7.1f} {report['wall_time_s']:>7.2f} "
                  f"{report['real_time_factor']:>12.1f} {rss['world'] or 0:>9.1f} {rss['autopilot_max'] or 0:>13.1f} "
                  f"{cpu['world'] or 0:>12.2f} {cpu['autopilots_total'] or 0:>17.2f}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
