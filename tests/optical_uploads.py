"""Test-only stand-in for the ground's optical uploads: places each vehicle's optical plan and
its partners' paths in its file root before the world starts, then runs the fleet.

    python -m tests.optical_uploads [sitl.fleet arguments ...]

A ground station puts ``upload/optical_plan.txt`` (the default rule of
messages.optical_plan) and ``upload/paths/vehicle_<j>.waypoints`` (each partner's mission
file) into ``vehicle_<i>_fs/`` by MAVLink FTP during the fleet's ground setup. Until the
launcher does that, this places the same files directly, after the launcher has planned the
missions and created the roots and before the first tick, so the vehicles find them at their
cooperative start exactly as they would after an upload.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from messages.optical_plan import default_plan, partner_on_leg, write_optical_plan
from messages.wpl import read_wpl
from sitl import fleet
from sitl.scenario import Scenario

#: Items of a mission file before its first waypoint: home and the speed change.
ITEMS_BEFORE_WAYPOINTS = 2


def mission_legs(mission_file: Path) -> int:
    """Legs of a launcher-planned mission: its waypoints less one."""
    return len(read_wpl(mission_file)) - ITEMS_BEFORE_WAYPOINTS - 1


def place_optical_uploads(scenario: Scenario, out_dir: Path) -> None:
    """Each vehicle's plan and its partners' mission files, in ``vehicle_<i>_fs/upload/``."""
    n = scenario.vehicles
    for vid in range(1, n + 1):
        upload = out_dir / f"vehicle_{vid}_fs" / "upload"
        (upload / "paths").mkdir(parents=True, exist_ok=True)
        n_legs = mission_legs(out_dir / "missions" / f"vehicle_{vid}.waypoints")
        plan = default_plan(vid, n, n_legs)
        write_optical_plan(upload / "optical_plan.txt", plan, comment=f"vehicle {vid}: default rule")
        for partner in sorted({partner_on_leg(plan, leg) for leg in range(n_legs)} - {None}):
            shutil.copyfile(out_dir / "missions" / f"vehicle_{partner}.waypoints",
                            upload / "paths" / f"vehicle_{partner}.waypoints")


class UploadingFleet(fleet.Fleet):
    def start(self) -> None:
        super().start()
        if self.scenario.optical.enabled:
            place_optical_uploads(self.scenario, self.out_dir)


def run_fleet(scenario: Scenario, out_dir: Path | str, quiet: bool = False) -> dict:
    """sitl.fleet.run_fleet with the optical uploads placed."""
    original = fleet.Fleet
    fleet.Fleet = UploadingFleet
    try:
        return fleet.run_fleet(scenario, out_dir, quiet)
    finally:
        fleet.Fleet = original


if __name__ == "__main__":
    fleet.Fleet = UploadingFleet
    sys.exit(fleet.main())
