"""The fleet run's report: process metrics, ``report.json`` and the summary table.

Reads:  at the end of a run, the world (simulated time, autopilot endpoints, CAN buses),
        the run log (cross-track statistics, CAN frame counts, coordination metrics), the
        acoustic network's per-vehicle metrics, the planned paths, and /proc for the CPU
        time and peak memory of the world process and of the live autopilot processes.
Writes: ``report.json`` in the run folder (:func:`write_report`); :func:`summary_table`
        gives the text the launcher prints.
Parameters: none of its own; the scenario's seed, speed-up and comms are copied in.

report.json keys: seed, vehicles_count, sim_time_s, wall_time_s, real_time_factor, speedup,
peak_rss_mb {world, autopilot_max}, cpu_time_s {world, autopilots_total}, comms, coop_start_s
(the cooperative start the ground station sent; null when it sent none), fleet
(coordination summary; with scheduled acoustic outages outage_ended_s and
reconverged_after_outage_s, sitl.coordination_metrics; separation: min_separation_m with min_separation_t_s and
min_separation_pair "i-j", contacts and first_contact {t_s, pair, closing_speed_m_s}, from
sitl.separation) and vehicles (by id: cross-track RMS, max and samples, mission completion
and progress, path length, liveness, ESC timeouts, CAN counters, hull contacts, acoustic, and
coord_rejected: the coordination frames the vehicle refused, by reason of messages.coord_reject);
with the optical link on, optical (sitl.optical.network.OpticalNetwork.report: pairs, bulk);
with attackers, spoof (per [[spoof]] entry: as_vehicle, forged, transmitted).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from messages import lockstep as ls
from messages.coord_reject import counts_by_reason
from messages.units import US_PER_S
from sitl.acoustic.network import AcousticNetwork
from sitl.path_geometry import ReferencePath
from sitl.run_log import RunLog
from sitl.scenario import Scenario
from sitl.world import World

REPORT_FILE = "report.json"
S_PER_H = 3600.0
#: Up to this many vehicles the summary has a row each; a larger fleet gets aggregates.
SUMMARY_TABLE_MAX_VEHICLES = 10
#: Vehicles the aggregate summary names as the worst of each measure.
SUMMARY_WORST_VEHICLES = 3
KIB_PER_MIB = 1024.0
#: /proc/<pid>/stat fields after the command name: utime and stime are the 12th and 13th.
_UTIME_FIELD, _STIME_FIELD = 11, 12


def peak_rss_mb(pid: int) -> float | None:
    """Peak resident memory (VmHWM) of a live process, from /proc, MiB."""
    try:
        for line in FsPath(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / KIB_PER_MIB
    except OSError:
        return None
    return None


def cpu_time_s(pid: int) -> float | None:
    """User + system CPU seconds a live process has used so far, from /proc."""
    try:
        fields = FsPath(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        return (int(fields[_UTIME_FIELD]) + int(fields[_STIME_FIELD])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


@dataclass
class ProcessMetrics:
    """Where the memory and the time went: the world process and the autopilots together."""

    peak_rss_mb: dict[str, float | None] = field(default_factory=dict)
    cpu_time_s: dict[str, float | None] = field(default_factory=dict)


def measure_processes(world_pid: int, autopilot_pids: Sequence[int],
                      autopilot_server_pid: int | None = None) -> ProcessMetrics:
    """Peak memory and CPU time of the world and of the (still live) autopilot processes; the
    CPU of the fork server the autopilots come from (their one shared import) counts as theirs."""
    rss = [m for m in (peak_rss_mb(pid) for pid in autopilot_pids) if m is not None]
    server = [autopilot_server_pid] if autopilot_server_pid is not None else []
    cpus = [c for c in (cpu_time_s(pid) for pid in [*autopilot_pids, *server]) if c is not None]
    return ProcessMetrics(
        peak_rss_mb={"world": peak_rss_mb(world_pid), "autopilot_max": max(rss) if rss else None},
        cpu_time_s={"world": cpu_time_s(world_pid),
                    "autopilots_total": sum(cpus) if cpus else None},
    )


def build_report(scenario: Scenario, world: World, run_log: RunLog, paths: Sequence[ReferencePath],
                 acoustic: AcousticNetwork, wall_time_s: float, processes: ProcessMetrics,
                 coop_start_s: float | None = None) -> dict[str, Any]:
    """The report of one run, as report.json holds it."""
    w = world
    vehicles = {}
    for i in range(w.n):
        vid = i + 1
        ap = w.autopilots.get(i)
        stats = run_log.tracks[i].stats
        vehicles[str(vid)] = {
            "cross_track_rms_m": stats.rms_m,
            "cross_track_max_m": stats.max_abs_m if stats.samples else None,
            "cross_track_samples": stats.samples,
            "mission_complete": bool(ap is not None and ap.belief.mission_state == ls.MISSION_COMPLETE),
            "progress_m": ap.belief.s_m if ap else 0.0,
            "path_length_m": paths[i].length_m,
            "autopilot_alive": bool(ap is not None and ap.alive),
            "dropped_at_s": (ap.dropped_at_us / US_PER_S) if ap and ap.dropped_at_us is not None else None,
            "drop_reason": ap.drop_reason if ap else "never connected",
            # autopilot restarts (fault restart_at_s, reboots) and when it was down, simulated s
            "restarts": w.restarts[vid],
            "down": [list(window) for window in w.down_windows[vid]],
            "esc_timeouts": sum(e.timeouts for e in w.vbus[i].escs),
            "can_frames": run_log.can_frames[i],
            "can_rejected": dict(w.vbus[i].decoder.rejected),
            "contacts": w.separation.contacts_per_vehicle[i],
            # the autopilot's own count of coordination frames it refused (its last belief)
            "coord_rejected": counts_by_reason(ap.belief.coord_rejected if ap else ls.Belief().coord_rejected),
            **acoustic.vehicle_metrics(i, w.t_s),
        }
    return {
        "seed": scenario.seed,
        "vehicles_count": w.n,
        "coop_neighbours": scenario.neighbour_mode(),
        "sim_time_s": w.t_s,
        "wall_time_s": wall_time_s,
        "real_time_factor": w.t_s / wall_time_s if wall_time_s > 0 else None,
        "speedup": "max" if scenario.speedup is None else scenario.speedup,
        "peak_rss_mb": processes.peak_rss_mb,
        "cpu_time_s": processes.cpu_time_s,
        "comms": scenario.comms,
        "coop_start_s": coop_start_s,
        "fleet": {**run_log.coordination.summary(), **w.separation.summary(),
                  **channel_load(vehicles.values(), w.t_s - (coop_start_s or scenario.coop_start_s)),
                  **_outage_recovery(scenario, run_log)},
        "vehicles": vehicles,
        **({"optical": w.optical.report(w.autopilots)} if w.optical is not None else {}),
        **({"spoof": acoustic.spoof_metrics()} if acoustic.spoofers else {}),
    }


def channel_load(vehicles: Iterable[dict[str, Any]], coop_s: float) -> dict[str, Any]:
    """The acoustic channel's use by the whole fleet: broadcasts, and per vehicle-hour of the
    cooperative mission (the figure that compares fleets of any size), frames lost to collisions."""
    vehicles = list(vehicles)
    broadcasts = sum(v.get("broadcasts", 0) for v in vehicles)
    vehicle_hours = len(vehicles) * coop_s / S_PER_H
    return {"broadcasts": broadcasts,
            "broadcasts_per_vehicle_hour": broadcasts / vehicle_hours if vehicle_hours > 0 else None,
            "collisions": sum(v.get("lost_collision", 0) for v in vehicles)}


def _outage_recovery(scenario: Scenario, run_log: RunLog) -> dict[str, Any]:
    """With scheduled outages of the acoustic channel: when the last ended, and how long the
    formation then took to be back within coord_converged_m for good."""
    windows = scenario.acoustic.outage_windows_s
    if not windows:
        return {}
    end_s = max(end for _, end in windows)
    return {"outage_ended_s": end_s, "reconverged_after_outage_s": run_log.coordination.reconverged_after_s(end_s)}


def write_report(report: dict[str, Any], out_dir: FsPath) -> FsPath:
    """Write report.json (sorted keys, so that runs compare line by line); its path."""
    path = FsPath(out_dir) / REPORT_FILE
    path.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    return path


def separation_line(fleet: dict[str, Any]) -> str:
    """The summary's line on hull contacts and the closest approach."""
    contacts = fleet.get("contacts") or 0
    first = fleet.get("first_contact")
    if contacts and first is not None:
        return (f"CONTACTS: {contacts} hull contact{'s' if contacts != 1 else ''} "
                f"(first {first['pair']} at t={first['t_s']:.1f} s, closing at {first['closing_speed_m_s']:.2f} m/s)")
    if fleet.get("min_separation_m") is None:
        return "no hull contacts (a single vehicle)"
    return (f"no hull contacts, min separation {fleet['min_separation_m']:.2f} m "
            f"({fleet['min_separation_pair']} at t={fleet['min_separation_t_s']:.1f} s)")


def _vehicle_table(vehicles: dict[str, Any]) -> list[str]:
    """A row per vehicle: completion, cross-track RMS and max, progress, liveness."""
    rows = [f"{'vehicle':>7} {'complete':>8} {'cross-track RMS m':>18} {'max m':>7} {'progress m':>11} {'alive':>6}"]
    for vid, v in sorted(vehicles.items(), key=lambda kv: int(kv[0])):
        rms = "-" if v["cross_track_rms_m"] is None else f"{v['cross_track_rms_m']:.3f}"
        mx = "-" if v["cross_track_max_m"] is None else f"{v['cross_track_max_m']:.3f}"
        rows.append(f"{vid:>7} {str(v['mission_complete']):>8} {rms:>18} {mx:>7} "
                    f"{v['progress_m']:>11.1f} {str(v['autopilot_alive']):>6}")
    return rows


def _fleet_lines(vehicles: dict[str, Any]) -> list[str]:
    """The same as aggregates over the fleet, with the worst vehicles by name."""
    by_id = sorted(vehicles.items(), key=lambda kv: int(kv[0]))
    down = [f"v{vid}" + (f" at t={v['dropped_at_s']:.1f} s" if v.get("dropped_at_s") is not None else "")
            for vid, v in by_id if not v["autopilot_alive"]]
    complete = sum(1 for _, v in by_id if v["mission_complete"])
    rows = [f"{len(by_id)} vehicles: {len(by_id) - len(down)} alive, {complete} complete "
            f"(report.json has each vehicle)"]
    rms = sorted(((v["cross_track_rms_m"], int(vid)) for vid, v in by_id if v["cross_track_rms_m"] is not None),
                 key=lambda e: (-e[0], e[1]))
    if rms:
        median_m = sorted(e[0] for e in rms)[len(rms) // 2]
        worst = ", ".join(f"v{vid} {m:.3f} m" for m, vid in rms[:SUMMARY_WORST_VEHICLES])
        rows.append(f"cross-track RMS: median {median_m:.3f} m over {len(rms)} vehicles; worst: {worst}")
    else:
        rows.append("cross-track RMS: - (no settled straight-leg samples yet)")
    progress = sorted((v["progress_m"], int(vid)) for vid, v in by_id)
    least = ", ".join(f"v{vid} {m:.1f} m" for m, vid in progress[:SUMMARY_WORST_VEHICLES])
    rows.append(f"progress: {progress[0][0]:.1f}-{progress[-1][0]:.1f} m; least: {least}")
    if down:
        rows.append(f"down: {', '.join(down)}")
    return rows


def down_lines(vehicles: dict[str, Any]) -> list[str]:
    """One line per vehicle whose autopilot was ever down: each window and the restarts."""
    rows = []
    for vid, v in sorted(vehicles.items(), key=lambda kv: int(kv[0])):
        windows = v.get("down") or []
        if not windows:
            continue
        spans = ", ".join(f"t={a:.2f}-{b:.2f} s" if b is not None else f"from t={a:.2f} s to the end"
                          for a, b in windows)
        rows.append(f"vehicle {vid} down {spans}; {v.get('restarts', 0)} restart(s)")
    return rows


def summary_table(report: dict[str, Any]) -> str:
    """The per-vehicle table (the fleet's aggregates and worst vehicles beyond
    SUMMARY_TABLE_MAX_VEHICLES), the coordination result and the speed of the run, as text."""
    vehicles = report["vehicles"]
    rows = _vehicle_table(vehicles) if len(vehicles) <= SUMMARY_TABLE_MAX_VEHICLES else _fleet_lines(vehicles)
    fleet = report.get("fleet") or {}
    if fleet.get("converged_s") is not None:
        broadcasts = sum(v.get("broadcasts", 0) for v in report["vehicles"].values())
        rows.append(f"coordination ({report.get('comms')}): converged after {fleet['converged_s']:.1f} s, "
                    f"error RMS {fleet['coordination_error_rms_m']:.3f} m, "
                    f"max {fleet['coordination_error_max_m']:.3f} m; "
                    f"{broadcasts} acoustic broadcasts")
    downs = down_lines(vehicles)
    rows += downs
    rows.append(separation_line(fleet))
    rtf = report["real_time_factor"]
    rows.append(f"simulated {report['sim_time_s']:.1f} s in {report['wall_time_s']:.1f} s wall: "
                f"{rtf:.1f}x real time" if rtf else "")
    return "\n".join(rows)
