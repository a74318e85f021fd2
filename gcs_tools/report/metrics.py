"""The metrics table: the main run beside its baseline twins, one row per quantity.

Reads:   report.json of each run (and the vehicle logs, for the mission time).
Writes:  nothing; ``metrics_table`` returns rows of numbers (None where a run has none).
Params:  none.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs_tools.report.run_folder import RunFolder
from gcs_tools.report.tables_motion import mission_span_s

PERCENT = 100.0
BYTES_PER_MB = 1e6
BIT_S_PER_KBIT_S = 1e3
#: The columns of the table, in order: the main run, then each twin.
RUN_COLUMNS = ("this run", "rough twin", "periodic twin")


@dataclass(frozen=True)
class MetricRow:
    label: str
    unit: str
    values: tuple[float | None, ...]     # one per RUN_COLUMNS entry
    digits: int = 2


def _fleet(run: RunFolder, key: str) -> float | None:
    value = run.report.get("fleet", {}).get(key)
    return None if value is None else float(value)


def _vehicles(run: RunFolder) -> list[dict]:
    return list(run.report.get("vehicles", {}).values())


def total_broadcasts(run: RunFolder) -> int:
    return sum(int(v.get("broadcasts", 0)) for v in _vehicles(run))


def mean_airtime_percent(run: RunFolder) -> float | None:
    vs = _vehicles(run)
    return sum(float(v.get("airtime_percent") or 0.0) for v in vs) / len(vs) if vs else None


def _sum(run: RunFolder, key: str) -> int:
    return sum(int(v.get(key) or 0) for v in _vehicles(run))


def _max(run: RunFolder, key: str) -> float | None:
    values = [float(v[key]) for v in _vehicles(run) if v.get(key) is not None]
    return max(values) if values else None


def pairs(run: RunFolder) -> dict[str, dict]:
    return run.report.get("optical", {}).get("pairs", {}) or {}


def bulk(run: RunFolder) -> dict:
    return run.report.get("optical", {}).get("bulk", {}) or {}


def mission_time_s(run: RunFolder) -> float | None:
    """From the first mission start to the last completion, if every vehicle completed."""
    if not all(v.get("mission_complete") for v in _vehicles(run)) or not _vehicles(run):
        return None
    span = mission_span_s(run)
    return None if span is None else span[1] - span[0]


def _pair_value(run: RunFolder, pair: str, key: str) -> float | None:
    value = pairs(run).get(pair, {}).get(key)
    return None if value is None else float(value)


def _scaled(value, scale: float) -> float | None:
    return None if value is None else float(value) / scale


def metrics_table(runs: tuple[RunFolder | None, ...]) -> list[MetricRow]:
    """Rows for the runs in RUN_COLUMNS order (None: that twin is absent)."""
    def row(label: str, unit: str, fn, digits: int = 2) -> MetricRow:
        return MetricRow(label, unit, tuple(None if r is None else fn(r) for r in runs), digits)

    main = runs[0]
    rows = [
        row("coordination error RMS (steady)", "m", lambda r: _fleet(r, "coordination_error_rms_m"), 3),
        row("coordination error max (steady)", "m", lambda r: _fleet(r, "coordination_error_max_m"), 3),
        row("convergence time", "s", lambda r: _fleet(r, "converged_s"), 1),
        row("acoustic broadcasts (all vehicles)", "frames", total_broadcasts, 0),
        row("acoustic airtime (mean per vehicle)", "%", mean_airtime_percent, 3),
        row("acoustic frames lost to collisions", "frames", lambda r: _sum(r, "lost_collision"), 0),
    ]
    for pair, p in sorted(pairs(main).items()):
        if not p.get("in_range_s"):
            continue
        rows += [
            row(f"misalignment RMS, pair {pair}", "deg", lambda r, k=pair: _pair_value(r, k, "misalignment_rms_deg")),
            row(f"link up-time in range, pair {pair}", "%", lambda r, k=pair: _pair_value(r, k, "uptime_percent"), 1),
            row(f"locks, pair {pair}", "count", lambda r, k=pair: _pair_value(r, k, "locks"), 0),
        ]
    rows += [
        row("bulk bytes delivered", "MB", lambda r: _scaled(bulk(r).get("bytes_delivered"), BYTES_PER_MB), 2),
        row("bulk files completed", "files", lambda r: bulk(r).get("files_completed"), 0),
        row("bulk resumes", "count", lambda r: bulk(r).get("resumes"), 0),
        row("bulk goodput while up", "kbit/s", lambda r: _scaled(bulk(r).get("goodput_bit_s"), BIT_S_PER_KBIT_S), 1),
        row("cross-track RMS (worst vehicle)", "m", lambda r: _max(r, "cross_track_rms_m"), 3),
        row("mission time (first start to last completion)", "s", mission_time_s, 1),
        row("simulated time", "s", lambda r: r.report.get("sim_time_s"), 1),
        row("real-time factor", "x", lambda r: r.report.get("real_time_factor"), 1),
    ]
    return rows
