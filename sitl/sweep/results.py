"""A sweep's results: sweep.csv (one row per run) and summary.json (per configuration).

Reads: the rows of sitl.sweep.task. Writes: ``DIR/sweep.csv``, ``DIR/summary.json``.

summary.json is keyed by configuration (``comms=state,ETC_THETA=0.5``), each with its
settings, the number of runs ``n`` and of failed runs, and per metric over the runs that
measured it: n, mean, std (sample, n - 1) and the 95 % confidence interval of the mean
from Student's t (a single run has no interval: null).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from scipy import stats

from sitl.sweep.metrics import METRIC_COLUMNS
from sitl.sweep.task import STATUS_OK

CSV_FILE = "sweep.csv"
SUMMARY_FILE = "summary.json"
CONFIDENCE = 0.95
#: Columns before the configuration's: which run, on which host, how it went.
LEAD_COLUMNS = ("run", "seed")
TRAIL_COLUMNS = ("status", "error", "worker_host")


def config_columns(rows: list[dict[str, Any]]) -> list[str]:
    """The configuration columns (comms, then each --set name), in first-seen order."""
    known = set(LEAD_COLUMNS) | set(TRAIL_COLUMNS) | set(METRIC_COLUMNS)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in known and k not in columns]
    return columns


def config_key(row: dict[str, Any], columns: list[str]) -> str:
    return ",".join(f"{c}={row[c]}" for c in columns)


def write_csv(rows: list[dict[str, Any]], out_dir: Path) -> Path:
    columns = [*LEAD_COLUMNS, *config_columns(rows), *TRAIL_COLUMNS, *METRIC_COLUMNS]
    path = out_dir / CSV_FILE
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({c: ("" if row.get(c) is None else row.get(c)) for c in columns})
    return path


def metric_stats(values: list[float]) -> dict[str, Any]:
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95_low": None, "ci95_high": None}
    mean = sum(values) / n
    if n == 1:
        return {"n": 1, "mean": mean, "std": None, "ci95_low": None, "ci95_high": None}
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    columns = config_columns(rows)
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(config_key(row, columns), []).append(row)
    summary = {}
    for key, group in groups.items():
        ok = [r for r in group if r["status"] == STATUS_OK]
        summary[key] = {
            "config": {c: group[0][c] for c in columns},
            "n": len(group),
            "failed": len(group) - len(ok),
            "seeds": [r["seed"] for r in group],
            "metrics": {m: metric_stats([r[m] for r in ok if r.get(m) is not None]) for m in METRIC_COLUMNS},
        }
    return summary


def write_summary(rows: list[dict[str, Any]], out_dir: Path) -> Path:
    path = out_dir / SUMMARY_FILE
    path.write_text(json.dumps(summarise(rows), indent=2) + "\n")
    return path
