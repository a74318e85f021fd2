"""A sweep's rows, statistics and figure (sitl.sweep.metrics, results, plot)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy import stats

from sitl.sweep.grid import RunPoint
from sitl.sweep.metrics import METRIC_COLUMNS, report_metrics
from sitl.sweep.plot import write_plot
from sitl.sweep.results import metric_stats, write_csv, write_summary
from sitl.sweep.task import STATUS_FAILED, STATUS_OK, base_row


def _report(rms: float, broadcasts: tuple[int, ...] = (3, 4, 5), optical: bool = False) -> dict:
    vehicles = {str(i + 1): {"broadcasts": b, "airtime_percent": 1.0 + i, "lost_collision": i,
                             "cross_track_rms_m": 0.1 * (i + 1), "mission_complete": i != 2}
                for i, b in enumerate(broadcasts)}
    report = {"vehicles": vehicles, "sim_time_s": 300.0, "real_time_factor": 12.0, "coop_start_s": 20.0,
              "fleet": {"coordination_error_rms_m": rms, "coordination_error_max_m": 2 * rms, "converged_s": 21.0}}
    if optical:
        pair = ("in_range_s", "misalignment_rms_deg", "uptime_percent")
        pairs = {"1-2": (100.0, 4.0, 90.0), "1-3": (0.0, None, None), "2-3": (50.0, 2.0, 80.0)}
        report["optical"] = {"pairs": {k: dict(zip(pair, v, strict=True)) for k, v in pairs.items()},
                             "bulk": {"bytes_delivered": 1000, "goodput_bit_s": 8.0}}
    return report


def test_report_metrics_sum_and_average_over_the_fleet():
    row = report_metrics(_report(0.25))
    assert set(row) == set(METRIC_COLUMNS)
    assert row["broadcasts"] == 12 and row["collisions"] == 3
    assert row["airtime_percent"] == pytest.approx(2.0)
    assert row["cross_track_rms_m"] == pytest.approx(0.2)
    assert row["mission_complete_vehicles"] == 2
    assert row["mission_time_s"] is None  # vehicle 3 did not complete
    done = _report(0.25)
    for v in done["vehicles"].values():
        v["mission_complete"] = True
    assert report_metrics(done)["mission_time_s"] == pytest.approx(280.0)
    assert row["misalignment_rms_deg"] is None


def test_optical_metrics_average_only_the_pairs_ever_in_range():
    row = report_metrics(_report(0.25, optical=True))
    assert row["misalignment_rms_deg"] == pytest.approx(3.0)
    assert row["optical_uptime_percent"] == pytest.approx(85.0)
    assert row["bulk_bytes_delivered"] == 1000


def test_interval_is_students_t_of_the_mean():
    values = [0.2, 0.25, 0.31, 0.22, 0.27]
    s = metric_stats(values)
    lo, hi = stats.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert s["n"] == 5 and s["mean"] == pytest.approx(np.mean(values))
    assert s["std"] == pytest.approx(np.std(values, ddof=1))
    assert (s["ci95_low"], s["ci95_high"]) == (pytest.approx(lo), pytest.approx(hi))
    assert metric_stats([1.0])["ci95_low"] is None and metric_stats([])["mean"] is None


def _rows() -> list[dict]:
    rows = []
    for comms, rms_values in (("state", (0.2, 0.3, 0.4)), ("periodic:2", (0.1, 0.2, None))):
        for seed, rms in enumerate(rms_values, start=1):
            row = base_row(RunPoint(seed, comms, (("ETC_THETA", "0.5"),)))
            if rms is None:
                row["error"] = "fleet exited 1: boom"
            else:
                row.update(report_metrics(_report(rms)), status=STATUS_OK)
            rows.append(row)
    return rows


def test_summary_is_keyed_by_configuration_and_leaves_failed_runs_out(tmp_path):
    write_summary(_rows(), tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert sorted(summary) == ["comms=periodic:2,ETC_THETA=0.5", "comms=state,ETC_THETA=0.5"]
    state = summary["comms=state,ETC_THETA=0.5"]
    assert state["n"] == 3 and state["failed"] == 0 and state["config"] == {"comms": "state", "ETC_THETA": "0.5"}
    assert state["metrics"]["coordination_error_rms_m"]["mean"] == pytest.approx(0.3)
    periodic = summary["comms=periodic:2,ETC_THETA=0.5"]
    assert periodic["failed"] == 1 and periodic["metrics"]["coordination_error_rms_m"]["n"] == 2


def test_csv_has_one_row_per_run_with_its_configuration_and_error(tmp_path):
    rows = _rows()
    write_csv(rows, tmp_path)
    with open(tmp_path / "sweep.csv", newline="") as fh:
        got = list(csv.DictReader(fh))
    assert len(got) == len(rows)
    assert list(got[0])[:4] == ["run", "seed", "comms", "ETC_THETA"]
    failed = [r for r in got if r["status"] == STATUS_FAILED]
    assert len(failed) == 1 and failed[0]["error"] == "fleet exited 1: boom"
    assert failed[0]["coordination_error_rms_m"] == ""
    assert math.isclose(float(got[0]["coordination_error_rms_m"]), 0.2)


def test_plot_is_a_png(tmp_path):
    path = write_plot(_rows(), tmp_path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
