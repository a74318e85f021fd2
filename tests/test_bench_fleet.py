"""make bench's numbers (tests/benchmarks/bench_fleet.py) from a run's report.json, printed and as JSON."""

from __future__ import annotations

import json

import pytest

from tests.benchmarks import bench_fleet


def _report(n: int, sim_s: float = 100.0) -> dict:
    return {"sim_time_s": sim_s, "wall_time_s": 20.0, "real_time_factor": sim_s / 20.0,
            "cpu_time_s": {"world": 3.0 * n, "autopilots_total": 0.5 * n},
            "peak_rss_mb": {"world": 70.0, "autopilot_max": 81.0},
            "vehicles": {str(v): {"autopilot_alive": True} for v in range(1, n + 1)}}


def test_cpu_is_given_per_vehicle_second_of_each_process_kind():
    row = bench_fleet.bench_row(30, _report(30))
    assert row["world_cpu_ms_per_vehicle_s"] == pytest.approx(30.0)      # 90 s / (30 x 100 s)
    assert row["autopilot_cpu_ms_per_vehicle_s"] == pytest.approx(5.0)
    assert (row["world_peak_rss_mb"], row["autopilot_peak_rss_mb"], row["real_time_factor"]) == (70.0, 81.0, 5.0)
    assert row["autopilots_alive"] == 30
    assert len(bench_fleet.format_row(row).split()) == len(bench_fleet.COLUMNS)


def test_missing_measurements_print_as_dashes():
    report = _report(3)
    report["cpu_time_s"]["autopilots_total"] = None
    row = bench_fleet.bench_row(3, report)
    assert row["autopilot_cpu_ms_per_vehicle_s"] is None and " - " in bench_fleet.format_row(row) + " "


def test_the_default_sizes_include_30_and_json_holds_what_is_printed(tmp_path, monkeypatch, capsys):
    assert 30 in bench_fleet.DEFAULT_FLEET_SIZES
    monkeypatch.setattr(bench_fleet, "run_once", lambda n, *args: _report(n))
    out = tmp_path / "bench.json"
    assert bench_fleet.main(["--vehicles", "1", "30", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r["vehicles"] for r in rows] == [1, 30]
    printed = capsys.readouterr().out.splitlines()
    assert printed[1:] == [bench_fleet.format_row(r) for r in rows]
