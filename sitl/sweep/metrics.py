"""One row of sweep.csv from one run's report.json: the metrics a sweep compares.

Reads: a report dict (sitl.fleet_report's report.json). Writes nothing.

Fleet sums and means over vehicles, as the launcher's summary gives them; optical metrics
only when the run had the optical link (else the columns stay empty). A metric the run
could not measure (never converged, say) is None, which sweep.csv writes as an empty cell
and the statistics leave out.
"""

from __future__ import annotations

from typing import Any

#: sweep.csv's metric columns, in order; summary.json gives statistics of each.
METRIC_COLUMNS = (
    "coordination_error_rms_m",
    "coordination_error_max_m",
    "converged_s",
    "broadcasts",
    "airtime_percent",
    "collisions",
    "refused_by_modem",
    "cross_track_rms_m",
    "mission_complete_vehicles",
    "mission_time_s",
    "sim_time_s",
    "misalignment_rms_deg",
    "optical_uptime_percent",
    "bulk_bytes_delivered",
    "bulk_goodput_bit_s",
    "real_time_factor",
)


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def report_metrics(report: dict[str, Any]) -> dict[str, Any]:
    vehicles = list(report["vehicles"].values())
    fleet = report["fleet"]
    row: dict[str, Any] = {
        "coordination_error_rms_m": fleet["coordination_error_rms_m"],
        "coordination_error_max_m": fleet["coordination_error_max_m"],
        "converged_s": fleet["converged_s"],
        "broadcasts": sum(v.get("broadcasts", 0) for v in vehicles),
        "airtime_percent": _mean([v.get("airtime_percent") for v in vehicles]),
        "collisions": sum(v.get("lost_collision", 0) for v in vehicles),
        "refused_by_modem": sum(v.get("refused_by_modem", 0) for v in vehicles),
        "cross_track_rms_m": _mean([v["cross_track_rms_m"] for v in vehicles]),
        "mission_complete_vehicles": sum(bool(v["mission_complete"]) for v in vehicles),
        # from the cooperative start to the last vehicle's completion, when all completed
        "mission_time_s": (report["sim_time_s"] - report["coop_start_s"]
                           if all(v["mission_complete"] for v in vehicles) and report.get("coop_start_s") is not None
                           else None),
        "sim_time_s": report["sim_time_s"],
        "misalignment_rms_deg": None,
        "optical_uptime_percent": None,
        "bulk_bytes_delivered": None,
        "bulk_goodput_bit_s": None,
        "real_time_factor": report.get("real_time_factor"),
    }
    optical = report.get("optical")
    if optical:
        # the pairs that were ever in range: the others have no misalignment to speak of
        pairs = [p for p in optical["pairs"].values() if p.get("in_range_s")]
        row["misalignment_rms_deg"] = _mean([p.get("misalignment_rms_deg") for p in pairs])
        row["optical_uptime_percent"] = _mean([p.get("uptime_percent") for p in pairs])
        bulk = optical.get("bulk") or {}
        row["bulk_bytes_delivered"] = bulk.get("bytes_delivered")
        row["bulk_goodput_bit_s"] = bulk.get("goodput_bit_s")
    return row
