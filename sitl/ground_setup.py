"""The launcher's ground station: puts each vehicle's mission on board over MAVLink and starts the fleet.

It does what an operator does with `python -m gcs_tools.mission` (and uses the same client
code): for every vehicle, upload its QGC WPL mission and verify it by downloading it back,
arm it; then put each vehicle's files on board over MAVLink FTP (with the optical link on:
its optical plan and its optical partners' missions, see :func:`optical_uploads`); then send
MAV_CMD_MEDUSA_COOP_START with the scenario's common start time to all.
It runs in a thread of the launcher while the world steps at `setup_speedup`; the vehicles
answer during their lockstep ticks, so the world must keep running meanwhile.

The start time is a fixed simulated time from the scenario (`coop_start_s`), not "now + a
margin": the vehicles sit still until then whatever the setup's wall-clock timing was, so
a run stays the same run for the same seed. If the setup is not done by then, the fleet
stops with an error saying so.

Optical uploads (the scenario's ``[optical_plan]``, else the rule of messages.optical_plan's
default_plan): vehicle i gets
``upload/optical_plan.txt``, its schedule for the legs of its own mission, and
``upload/paths/vehicle_<j>.waypoints``, the mission file of every partner j in it. The plans
are also written into the run folder (``plans_dir``), so the run shows what was put on board.

Reads: the mission files, the vehicles' MAVLink answers. Writes: MAVLink to the vehicles, the
plan files. Parameters: the scenario's mavlink_port_base, coop_start_s, setup_timeout_s,
signing_key_hex, vehicles.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

from gcs_tools.client.command import coop_start, send_command
from gcs_tools.client.core import GcsError, enum_name, vehicle_connection
from gcs_tools.client.ftp import VehicleFtp
from gcs_tools.client.mission import upload_mission, verify_mission
from messages.comms_modes import parse_comms
from messages.dialect import load
from messages.optical_plan import PlanEntry, default_plan, write_optical_plan
from messages.ports import LOOPBACK_HOST
from messages.signing_key import signing_key_from_hex
from messages.wpl import MissionItem, read_wpl
from sitl.scenario import Scenario

mav = load()
#: param1 of MAV_CMD_COMPONENT_ARM_DISARM: 1 arms.
ARM = 1.0
#: Where on the vehicle the ground puts the optical schedule and the partners' paths.
REMOTE_OPTICAL_PLAN = "/upload/optical_plan.txt"
REMOTE_PATHS_DIR = "/upload/paths"
#: The first mission item is home, not a point of the path.
HOME_ITEMS = 1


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


class GroundSetup:
    def __init__(self, scenario: Scenario, mission_files: dict[int, Path], formation_speed_per_s: float,
                 file_uploads: Mapping[int, Sequence[FileUpload]] | None = None) -> None:
        self.scenario = scenario
        self.formation_speed_per_s = formation_speed_per_s
        self.mission_files = mission_files
        self.file_uploads = dict(file_uploads or {})
        self.error: str | None = None
        self.done = threading.Event()
        self.log: list[str] = []
        self._thread = threading.Thread(target=self._run, name="ground-setup", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def join(self) -> None:
        self._thread.join()

    def _run(self) -> None:
        sc = self.scenario
        timeout_s = sc.setup_timeout_s
        conns = {}
        try:
            key = signing_key_from_hex(sc.signing_key_hex) if sc.signing_key_hex else None
            for vid, path in sorted(self.mission_files.items()):
                conn = vehicle_connection(vid, LOOPBACK_HOST, sc.mavlink_port_base, signing_key=key)
                conns[vid] = conn
                items = read_wpl(path)
                upload_mission(conn, vid, items, timeout_s)
                verify_mission(conn, vid, items, timeout_s)
                result = send_command(conn, vid, mav.MAV_CMD_COMPONENT_ARM_DISARM, [ARM], timeout_s)
                if result != mav.MAV_RESULT_ACCEPTED:
                    raise GcsError(f"vehicle {vid} refused to arm: {enum_name('MAV_RESULT', result)}")
                self.log.append(f"vehicle {vid}: mission of {len(items)} items uploaded and verified, armed")
            for vid, files in sorted(self.file_uploads.items()):
                ftp = VehicleFtp(conns[vid], vid, timeout_s)
                for f in files:
                    size = ftp.put(f.local, f.remote)
                    self.log.append(f"vehicle {vid}: {f.local.name} put as {f.remote} ({size} bytes) over MAVLink FTP")
            comms = parse_comms(sc.comms)
            coop_start(conns, sc.coop_start_s, formation_speed=self.formation_speed_per_s,
                       comms_mode=comms.mode_id, periodic_rate_hz=comms.rate_hz, timeout_s=timeout_s)
            self.log.append(f"cooperative start at t={sc.coop_start_s:g} s, u_L={self.formation_speed_per_s:.6f} 1/s, "
                            f"comms {sc.comms}: accepted by vehicles {sorted(conns)}")
        except (GcsError, OSError, ValueError) as exc:
            self.error = str(exc)
        finally:
            for conn in conns.values():
                conn.close()
            self.done.set()
