"""A 12-vehicle fleet from the defaults alone: the launcher fits the formation, sets every
vehicle up at once, starts them when the setup is done, and every autopilot runs to the end."""

from __future__ import annotations

import pytest

from sitl.fleet import run_fleet
from sitl.fleet_report import summary_table
from sitl.ground_setup import COOP_START_GRID_S, COOP_START_LEAD_S

from .fleet_helpers import read_csv, scenario

VEHICLES = 12
#: long enough for every vehicle to be under way after the start
DURATION_S = 16.0


def test_twelve_vehicles_start_when_the_setup_is_done_and_all_run_to_the_end(tmp_path):
    # coop_start_s 0 (not a fixed time): the start is the setup's own, the first 5 s mark 2 s
    # after every vehicle is ready, all of them set up at once in about a second of simulated time
    sc = scenario(vehicles=VEHICLES, duration_s=DURATION_S, coop_start_s=0.0)
    assert not sc.coop_start_fixed
    assert sc.lawnmower.turn_radius_m > 10.0 and sc.formation_spacing_m < 3.0  # fitted to 12 abreast
    report = run_fleet(sc, tmp_path, quiet=True)
    assert report["coop_start_s"] == COOP_START_GRID_S          # ready before 5 s - COOP_START_LEAD_S
    assert COOP_START_GRID_S > COOP_START_LEAD_S
    assert report["sim_time_s"] == DURATION_S
    for vid, v in report["vehicles"].items():
        assert v["autopilot_alive"], vid
        assert v["progress_m"] > 0.0, vid
        rows = read_csv(tmp_path / f"vehicle_{vid}.csv")
        started = next(float(r["t_s"]) for r in rows if r["mission_state"] == "1")
        assert COOP_START_GRID_S <= started <= COOP_START_GRID_S + 0.2, vid
    assert report["fleet"]["contacts"] == 0
    text = summary_table(report)
    assert text.startswith(f"{VEHICLES} vehicles: {VEHICLES} alive") and len(text.splitlines()) < VEHICLES


def test_a_fixed_start_the_setup_cannot_meet_stops_the_fleet_saying_so(tmp_path):
    # the setup needs about a simulated second; a hard start at 0.5 s comes first
    sc = scenario(vehicles=2, duration_s=DURATION_S, coop_start_s=0.5, coop_start_fixed=True)
    with pytest.raises(RuntimeError, match=r"ground setup was not finished at the cooperative start \(t=0.5 s"):
        run_fleet(sc, tmp_path, quiet=True)
