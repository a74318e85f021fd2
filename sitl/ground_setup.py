"""The launcher's ground station: puts each vehicle's mission on board over MAVLink and starts the fleet.

It does what an operator does with `python -m gcs_tools.mission` (and uses the same client
code), for every vehicle at once, one ground-station job per vehicle: upload its QGC WPL
mission and verify it by downloading it back, arm it, put its files on board over MAVLink
FTP (with the optical link on: its optical plan and its optical partners' missions, see
:func:`optical_uploads`). When every vehicle is ready, MAV_CMD_MEDUSA_COOP_START with the
common start time goes to all, again at once.

The jobs run in lockstep with the world (sitl.ground_lockstep): simulated time passes only
while they wait for the vehicles, and their timeouts are simulated seconds, so the setup ends
at the same simulated time in every run of a scenario, however fast the machine is.

The start time (:func:`cooperative_start_s`):
- the scenario's `coop_start_s`, when the user set it (a scenario file, or `coop_start_fixed
  = true`): a hard time; the fleet stops with an error if the setup is not done by then;
- otherwise the setup sets it: the first multiple of COOP_START_GRID_S at least
  COOP_START_LEAD_S after every vehicle was ready, and never before `coop_start_s` (20 s by
  default, so a small fleet starts when it always did). Everything it depends on is
  simulated time, so the same seed gives the same start and the same run.

Optical uploads (the scenario's ``[optical_plan]``, else the rule of messages.optical_plan's
default_plan): vehicle i gets
``upload/optical_plan.txt``, its schedule for the legs of its own mission, and
``upload/paths/vehicle_<j>.waypoints``, the mission file of every partner j in it. The plans
are also written into the run folder (``plans_dir``), so the run shows what was put on board.

Reads: the mission files, the vehicles' MAVLink answers. Writes: MAVLink to the vehicles, the
plan files. Parameters: the scenario's mavlink_port_base, coop_start_s, coop_start_fixed, setup_timeout_s
(simulated seconds per protocol step), lockstep_timeout_s (wall seconds a job may work without
waiting), signing_key_hex, vehicles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

from gcs_tools.client.command import coop_start_results, send_command
from gcs_tools.client.core import GcsError, enum_name, vehicle_connection
from gcs_tools.client.ftp import VehicleFtp
from gcs_tools.client.mission import upload_mission, verify_mission
from messages.comms_modes import parse_comms
from messages.dialect import load
from messages.optical_plan import PlanEntry, default_plan, write_optical_plan
from messages.ports import LOOPBACK_HOST
from messages.signing_key import signing_key_from_hex
from messages.units import US_PER_S
from messages.wpl import MissionItem, read_wpl
from sitl.ground_lockstep import GroundLockstep, JobResult
from sitl.scenario import Scenario
from sitl.world import World

mav = load()
#: param1 of MAV_CMD_COMPONENT_ARM_DISARM: 1 arms.
ARM = 1.0
#: Where on the vehicle the ground puts the optical schedule and the partners' paths.
REMOTE_OPTICAL_PLAN = "/upload/optical_plan.txt"
REMOTE_PATHS_DIR = "/upload/paths"
#: The first mission item is home, not a point of the path.
HOME_ITEMS = 1
#: A start the setup chooses falls on this grid of simulated time, s (round numbers in logs).
COOP_START_GRID_S = 5.0
#: ... and at least this long after every vehicle was ready, s: the start command's round trip
#: (a tick or two per vehicle, all at once) with room for a resend (setup_timeout_s / 6).
COOP_START_LEAD_S = 2.0


class FileUpload(NamedTuple):
    local: Path
    remote: str  # path on the vehicle's FTP root


def mission_legs(items: Sequence[MissionItem]) -> int:
    """Legs of a mission: between consecutive waypoints after home (0-based leg k runs from
    waypoint k to k + 1, as the vehicle's mission manager counts them)."""
    waypoints = [i for i in items[HOME_ITEMS:] if i.command == mav.MAV_CMD_NAV_WAYPOINT]
    return max(0, len(waypoints) - 1)


def optical_uploads(n_vehicles: int, mission_files: Mapping[int, Path], plans_dir: Path,
                    plans: Mapping[int, Sequence[PlanEntry]] | None = None) -> dict[int, list[FileUpload]]:
    """Each vehicle's optical plan (written into ``plans_dir``) and its partners' missions.

    ``plans`` (the scenario's ``[optical_plan]``) replaces the default lane rule: a vehicle it
    leaves out gets an empty plan (no partner)."""
    plans_dir.mkdir(parents=True, exist_ok=True)
    uploads: dict[int, list[FileUpload]] = {}
    for vid, mission in sorted(mission_files.items()):
        if plans is None:
            plan = default_plan(vid, n_vehicles, mission_legs(read_wpl(mission)))
            why = "the default lane rule"
        else:
            plan = list(plans.get(vid, []))
            why = "the scenario's [optical_plan]"
        local_plan = plans_dir / f"vehicle_{vid}_optical_plan.txt"
        write_optical_plan(local_plan, plan, comment=f"vehicle {vid} of {n_vehicles}: {why}")
        files = [FileUpload(mission_files[j], f"{REMOTE_PATHS_DIR}/vehicle_{j}.waypoints")
                 for j in sorted({entry.partner for entry in plan})]
        uploads[vid] = [*files, FileUpload(local_plan, REMOTE_OPTICAL_PLAN)]
    return uploads


def cooperative_start_s(ready_s: float, earliest_s: float) -> float:
    """The start the setup chooses: the first COOP_START_GRID_S multiple at least
    COOP_START_LEAD_S after ``ready_s`` (every vehicle ready), not before ``earliest_s``; s."""
    grid_s = math.ceil((ready_s + COOP_START_LEAD_S) / COOP_START_GRID_S) * COOP_START_GRID_S
    return max(float(earliest_s), grid_s)


class GroundSetup:
    """The launcher's ground station (module docstring); :meth:`run` steps the world."""

    def __init__(self, scenario: Scenario, mission_files: dict[int, Path], formation_speed_per_s: float,
                 file_uploads: Mapping[int, Sequence[FileUpload]] | None = None) -> None:
        self.scenario = scenario
        self.formation_speed_per_s = formation_speed_per_s
        self.mission_files = mission_files
        self.file_uploads = dict(file_uploads or {})
        self.log: list[str] = []
        self.ready_s: float | None = None      # every vehicle uploaded, verified, armed, files on board
        self.start_s: float | None = None
        self._conns: dict[int, Any] = {}

    def run(self, world: World) -> float:
        """Set up every vehicle, then start them all; the start time (s). RuntimeError if a
        vehicle fails or the hard start time comes first."""
        sc = self.scenario
        lockstep = GroundLockstep(world, sc.lockstep_timeout_s)
        fixed_us = round(sc.coop_start_s * US_PER_S) if sc.coop_start_fixed else None
        late = (f"ground setup was not finished at the cooperative start (t={sc.coop_start_s:g} s, "
                f"coop_start_s); raise it, or leave it out and the start follows the setup")
        try:
            key = signing_key_from_hex(sc.signing_key_hex) if sc.signing_key_hex else None
            jobs = {vid: partial(self._prepare, vid, lockstep, key) for vid in sorted(self.mission_files)}
            self._check(lockstep.run(jobs, fixed_us, late))
            self.ready_s = world.t_s
            self.start_s = (sc.coop_start_s if sc.coop_start_fixed
                            else cooperative_start_s(self.ready_s, sc.coop_start_s))
            start_us = round(self.start_s * US_PER_S)
            late_start = (f"the cooperative start command was not through at t={self.start_s:g} s" if fixed_us is None
                          else late)
            self._check(lockstep.run({vid: partial(self._start, vid) for vid in sorted(self._conns)},
                                     start_us, late_start))
        finally:
            for conn in self._conns.values():
                conn.close()
        self.log.append(f"every vehicle ready at t={self.ready_s:.2f} s; cooperative start at t={self.start_s:g} s "
                        f"({'coop_start_s, fixed' if sc.coop_start_fixed else 'following the setup'}), "
                        f"u_L={self.formation_speed_per_s:.6f} 1/s, comms {sc.comms}: accepted by vehicles "
                        f"{sorted(self._conns)}")
        return self.start_s

    def _check(self, results: Mapping[int, JobResult[list[str]]]) -> None:
        failures = []
        for vid, r in sorted(results.items()):
            if r.error is not None:
                failures.append(str(r.error) if str(r.error).startswith("vehicle ") else f"vehicle {vid}: {r.error}")
            else:
                self.log += r.value or []
        if failures:
            raise RuntimeError("ground setup failed: " + "; ".join(failures))

    def _prepare(self, vid: int, lockstep: GroundLockstep, key: bytes | None) -> list[str]:
        """Vehicle vid's mission up, verified and armed, its files on board: the log lines."""
        sc = self.scenario
        timeout_s = sc.setup_timeout_s
        conn = lockstep.connection(vehicle_connection(vid, LOOPBACK_HOST, sc.mavlink_port_base, signing_key=key))
        self._conns[vid] = conn
        items = read_wpl(self.mission_files[vid])
        upload_mission(conn, vid, items, timeout_s)
        verify_mission(conn, vid, items, timeout_s)
        result = send_command(conn, vid, mav.MAV_CMD_COMPONENT_ARM_DISARM, [ARM], timeout_s)
        if result != mav.MAV_RESULT_ACCEPTED:
            raise GcsError(f"vehicle {vid} refused to arm: {enum_name('MAV_RESULT', result)}")
        log = [f"vehicle {vid}: mission of {len(items)} items uploaded and verified, armed"]
        files = self.file_uploads.get(vid, [])
        if files:
            ftp = VehicleFtp(conn, vid, timeout_s)
            for f in files:
                size = ftp.put(f.local, f.remote)
                log.append(f"vehicle {vid}: {f.local.name} put as {f.remote} ({size} bytes) over MAVLink FTP")
        return log

    def _start(self, vid: int) -> list[str]:
        sc = self.scenario
        comms = parse_comms(sc.comms)
        result = coop_start_results({vid: self._conns[vid]}, self.start_s, formation_speed=self.formation_speed_per_s,
                                    comms_mode=comms.mode_id, periodic_rate_hz=comms.rate_hz,
                                    timeout_s=sc.setup_timeout_s)[vid]
        if isinstance(result, GcsError):
            raise result
        if result != mav.MAV_RESULT_ACCEPTED:
            raise GcsError(f"vehicle {vid}: MAV_CMD_MEDUSA_COOP_START: {enum_name('MAV_RESULT', result)}")
        return []
