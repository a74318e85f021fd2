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
