"""``python -m sitl.demo``: the paper's mission end to end, with the twin runs its figures need.

    python -m sitl.demo [--scenario sitl/scenarios/paper.toml] [--out runs/<date-time>] [--quiet]

Runs three fleets of the same scenario and seed, side by side (each its own processes):

- the main run, as the scenario says (the paper's: state-triggered ETC, refined alignment,
  bulk transfers), into RUN;
- ``RUN/twins/rough``: the same with ``--align rough`` (Fig. 9's run without refinement);
- ``RUN/twins/periodic``: the same with ``--comms periodic:2``, acoustic broadcasts at 2 Hz
  (the baseline of Fig. 7b and of the claim that the trigger saves transmissions), without
  the optical head: nothing of the optical half acts on the motion or on the acoustic
  network, so the twin's trajectories, gammas and acoustic log are byte for byte those it
  has with the head (tests/integration/test_demo.py checks it), at a third less CPU; the
  report's table shows its optical cells empty;

then writes ``RUN/report.html`` with ``gcs_tools.report`` and prints the main run's summary
table, one line per twin, and, last, the path of RUN (as ``python -m sitl.fleet`` does).

Each fleet gets port bases of its own (PORT_BASE_STEP apart), so the three, and a demo of
another user on the same host with another ``--port-base``, never hear each other. The
main run shows its progress (a live bar on a terminal); the twins run quietly, their output
kept in ``twins/<name>.log``. Exit code: 0 when every run and the report succeeded, else 1
(the failing run named, its log kept).

Reads: the scenario. Writes: the run folders, the report. Parameters: the options.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from sitl.scenario import load_scenario

PAPER_SCENARIO = Path(__file__).with_name("scenarios") / "paper.toml"
TWINS_DIR = "twins"
#: Each fleet's CAN and MAVLink port bases are this far from the previous fleet's: room for
#: up to this many vehicles each.
PORT_BASE_STEP = 300
#: Default port bases of the first fleet: the demo's own, clear of the single-fleet defaults,
#: of the ranges the test suite's fleets take (tests/integration/fleet_helpers.py) and of
#: Linux's ephemeral ports (32768-60999).
DEFAULT_CAN_PORT_BASE = 61000
DEFAULT_MAVLINK_PORT_BASE = 62000
#: The scenario key (``--set``) that takes the optical head off the periodic twin (see above).
OPTICAL_ENABLED_KEY = "optical.enabled"
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


@dataclass(frozen=True)
class FleetRun:
    name: str            # "main", or the twin's folder name
    extra_args: tuple[str, ...]
    what: str            # one line for the summary


RUNS = (
    FleetRun("main", (), "the scenario as written"),
    FleetRun("rough", ("--align", "rough"), "rough alignment only (eqs. 16-20)"),
    FleetRun("periodic", ("--comms", "periodic:2", "--set", f"{OPTICAL_ENABLED_KEY}=false"),
             "acoustic broadcasts at 2 Hz, no optical head"),
)


def run_folder(out: Path, run: FleetRun) -> Path:
    return out if run.name == "main" else out / TWINS_DIR / run.name


def fleet_command(scenario: Path, out: Path, run: FleetRun, index: int, can_base: int, mavlink_base: int,
                  quiet: bool) -> list[str]:
    cmd = [sys.executable, "-m", "sitl.fleet", "--scenario", str(scenario), "--out", str(run_folder(out, run)),
           "--can-port-base", str(can_base + index * PORT_BASE_STEP),
           "--mavlink-port-base", str(mavlink_base + index * PORT_BASE_STEP), *run.extra_args]
    if quiet or run.name != "main":
        cmd.append("--quiet")
    return cmd


def twin_line(name: str, report: dict) -> str:
    fleet = report.get("fleet") or {}
    broadcasts = sum(v.get("broadcasts", 0) for v in report.get("vehicles", {}).values())
    parts = [f"{name:>13}: {report.get('comms')}, {broadcasts} acoustic broadcasts"]
    if fleet.get("coordination_error_rms_m") is not None:
        parts.append(f"coordination RMS {fleet['coordination_error_rms_m']:.3f} m")
    pairs = (report.get("optical") or {}).get("pairs") or {}
    for key, pair in sorted(pairs.items()):
        if pair.get("misalignment_rms_deg") is not None:
            parts.append(f"pair {key}: misalignment RMS {pair['misalignment_rms_deg']:.2f} deg, "
                         f"up {pair['uptime_percent']:.1f} %")
    parts.append(f"{report.get('real_time_factor', 0.0):.1f}x real time")
    return "; ".join(parts)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m sitl.demo", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", type=Path, default=PAPER_SCENARIO, help="scenario TOML (default: the paper's)")
    ap.add_argument("--out", type=Path, help="main run folder (default runs/<date-time>)")
    ap.add_argument("--can-port-base", type=int, default=DEFAULT_CAN_PORT_BASE,
                    help=f"CAN port base of the main run; the twins use the next bases, {PORT_BASE_STEP} apart")
    ap.add_argument("--mavlink-port-base", type=int, default=DEFAULT_MAVLINK_PORT_BASE,
                    help="MAVLink port base of the main run; the twins likewise")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        load_scenario(args.scenario)   # a bad scenario fails here, before three fleets start
    except (ValueError, OSError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = args.out or Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    (out / TWINS_DIR).mkdir(parents=True, exist_ok=True)
    procs: dict[str, tuple[subprocess.Popen, Path | None]] = {}
    try:
        for index, run in enumerate(RUNS):
            cmd = fleet_command(args.scenario, out, run, index, args.can_port_base, args.mavlink_port_base,
                                args.quiet)
            if run.name == "main":
                # Its stderr is the terminal (the progress bar); its stdout, the table, is ours.
                procs[run.name] = (subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True), None)
            else:
                log = out / TWINS_DIR / f"{run.name}.log"
                with open(log, "w") as fh:
                    procs[run.name] = (subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT), log)
        main_out, _ = procs["main"][0].communicate()
        failed = []
        for name, (proc, log) in procs.items():
            if proc.wait() != 0:
                failed.append(f"{name} (exit {proc.returncode}{', see ' + str(log) if log else ''})")
    except KeyboardInterrupt:
        for proc, _ in procs.values():
            proc.terminate()
        for proc, _ in procs.values():
            proc.wait()
        print("demo: interrupted; all fleets stopped", file=sys.stderr)
        return 130
    if failed:
        print(f"demo: run(s) failed: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAILURE
    # The main run's table (its last line is its folder, printed again at the end).
    print("\n".join(main_out.rstrip("\n").splitlines()[:-1]))
    for run in RUNS[1:]:
        report = json.loads((run_folder(out, run) / "report.json").read_text())
        print(twin_line(f"{run.name} twin", report) + f"  ({run.what})")
    from gcs_tools.report.__main__ import main as report_main

    if report_main([str(out)]) != 0:
        print("demo: the report page could not be written", file=sys.stderr)
        return EXIT_FAILURE
    print(out.resolve())
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
