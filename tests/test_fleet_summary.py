"""The end-of-run summary: a row per vehicle for a small fleet, aggregates and the worst
vehicles by name for a large one."""

from __future__ import annotations

from sitl.fleet_report import SUMMARY_TABLE_MAX_VEHICLES, summary_table

SIM_S, WALL_S = 120.0, 60.0


def _report(n: int, down=(), rms=None) -> dict:
    vehicles = {}
    for vid in range(1, n + 1):
        vehicles[str(vid)] = {
            "cross_track_rms_m": (rms or {}).get(vid, 0.05 + 0.001 * vid), "cross_track_max_m": 0.2,
            "mission_complete": False, "progress_m": 40.0 + 0.1 * vid, "autopilot_alive": vid not in down,
            "dropped_at_s": 60.0 if vid in down else None}
    return {"vehicles": vehicles, "fleet": {"min_separation_m": 2.0, "min_separation_pair": "1-2",
                                            "min_separation_t_s": 3.0, "contacts": 0},
            "sim_time_s": SIM_S, "wall_time_s": WALL_S, "real_time_factor": SIM_S / WALL_S}


def test_a_small_fleet_keeps_its_row_per_vehicle():
    text = summary_table(_report(3))
    assert text.splitlines()[0].split()[:2] == ["vehicle", "complete"]
    assert len(text.splitlines()) == 1 + 3 + 2


def test_a_large_fleet_gets_aggregates_and_its_worst_vehicles_by_name():
    text = summary_table(_report(30, down=(5, 9), rms={17: 2.3, 4: 0.9}))
    lines = text.splitlines()
    assert len(lines) < SUMMARY_TABLE_MAX_VEHICLES
    assert lines[0] == "30 vehicles: 28 alive, 0 complete (report.json has each vehicle)"
    assert "worst: v17 2.300 m, v4 0.900 m, v30 0.080 m" in text
    assert "least: v1 40.1 m, v2 40.2 m, v3 40.3 m" in text
    assert "down: v5 at t=60.0 s, v9 at t=60.0 s" in text
    assert "2.0x real time" in text


def test_the_summary_says_when_each_vehicle_was_down_and_its_restarts():
    report = _report(3)
    report["vehicles"]["2"].update(restarts=1, down=[[150.0, 170.0]])
    report["vehicles"]["3"].update(restarts=0, down=[[90.5, None]])
    lines = summary_table(report).splitlines()
    assert "vehicle 2 down t=150.00-170.00 s; 1 restart(s)" in lines
    assert "vehicle 3 down from t=90.50 s to the end; 0 restart(s)" in lines
    assert not any(line.startswith("vehicle 1 down") for line in lines)
