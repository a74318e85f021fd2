"""The launcher's ground station, without a fleet: what it puts on each vehicle over FTP."""

from __future__ import annotations

import pytest

from gcs_tools.survey import write_formation_missions
from messages.optical_plan import PlanEntry, read_optical_plan
from messages.wpl import read_wpl
from sitl.ground_setup import REMOTE_OPTICAL_PLAN, REMOTE_PATHS_DIR, mission_legs, optical_uploads

LANES = 4


@pytest.fixture
def missions(tmp_path):
    files = write_formation_missions(tmp_path / "missions", [-3.0, 0.0, 3.0], legs=LANES, leg_length_m=100.0,
                                     lane_spacing_m=20.0, turn_radius_m=10.0, speed_m_s=0.5)
    return {k: f for k, f in enumerate(files, start=1)}


def test_a_lawnmower_has_a_leg_per_lane_and_per_crossing(missions):
    assert mission_legs(read_wpl(missions[1])) == 2 * LANES - 1


def test_each_vehicle_gets_its_plan_and_its_partners_missions(missions, tmp_path):
    uploads = optical_uploads(3, missions, tmp_path / "plans")
    assert {vid: [f.remote for f in files] for vid, files in uploads.items()} == {
        1: [f"{REMOTE_PATHS_DIR}/vehicle_2.waypoints", REMOTE_OPTICAL_PLAN],
        2: [f"{REMOTE_PATHS_DIR}/vehicle_1.waypoints", f"{REMOTE_PATHS_DIR}/vehicle_3.waypoints", REMOTE_OPTICAL_PLAN],
        3: [f"{REMOTE_PATHS_DIR}/vehicle_2.waypoints", REMOTE_OPTICAL_PLAN],
    }
    assert uploads[2][0].local == missions[1] and uploads[2][1].local == missions[3]
    # the middle vehicle serves 1 on lanes 0 and 2, and 3 on lanes 1 and 3 (the last one a lane alone)
    assert read_optical_plan(uploads[2][-1].local, 2) == [PlanEntry(1, 0, 1), PlanEntry(3, 2, 3), PlanEntry(1, 4, 5),
                                                         PlanEntry(3, 6, 6)]
    assert read_optical_plan(uploads[1][-1].local, 1) == [PlanEntry(2, 0, 1), PlanEntry(2, 4, 5)]


def test_the_scenarios_plan_replaces_the_default_rule(missions, tmp_path):
    plans = {1: [PlanEntry(2, 0, 3)], 2: [PlanEntry(1, 0, 3), PlanEntry(3, 4, 6)]}
    uploads = optical_uploads(3, missions, tmp_path / "plans", plans)
    assert read_optical_plan(uploads[2][-1].local, 2) == plans[2]
    assert read_optical_plan(uploads[1][-1].local, 1) == plans[1]
    # vehicle 3, left out: an empty plan (no partner, so no partner's path either)
    assert [f.remote for f in uploads[3]] == [REMOTE_OPTICAL_PLAN]
    assert read_optical_plan(uploads[3][-1].local, 3) == []


def test_the_paper_scenario_serves_each_pair_on_the_lane_where_it_is_abreast():
    from pathlib import Path

    from sitl.scenario import load_scenario

    paper = load_scenario(Path(__file__).resolve().parents[1] / "sitl" / "scenarios" / "paper.toml")
    # A lane and the crossing after it are two legs: the last lane is leg 2 (lanes - 1).
    last = 2 * (paper.lawnmower.legs - 1)
    assert paper.lawnmower.legs % 2 == 1   # an even number of U-turns: abreast again on the last lane
    assert paper.optical_plans() == {
        1: [PlanEntry(2, 0, 0)], 2: [PlanEntry(1, 0, 0), PlanEntry(3, last, last)], 3: [PlanEntry(2, last, last)]}


@pytest.mark.parametrize("table, error", [
    ({"4": "partner 1 legs 0-1"}, "not a vehicle id 1..3"),
    ({"x": "partner 1 legs 0-1"}, "not a vehicle id"),
    ({"1": "partner 1 legs 0-1"}, "vehicle 1"),            # itself
    ({"1": "partner 9 legs 0-1"}, "partner 9 is not in a fleet of 3"),
    ({"2": "partner 1 legs 3-1"}, "vehicle 2"),            # backwards
    ({"2": 5}, "must be a string"),
])
def test_a_bad_optical_plan_in_the_scenario_is_refused_naming_it(table, error):
    from dataclasses import replace

    from sitl.scenario import load_scenario

    with pytest.raises(ValueError, match=r"\[optical_plan\]") as info:
        replace(load_scenario(None), optical_plan=table).validate()
    assert error in str(info.value)
