"""Fleet launcher: one command runs a whole fleet in lockstep SITL.

    python -m sitl.fleet [--scenario FILE] [--vehicles N] [--seed K] [--duration S]
                         [--speedup X|max] [--out DIR] [--no-mission] [--align rough|refined]
                         [--set NAME=VALUE ...]

Plans each vehicle's lawnmower mission (QGC WPL files in DIR/missions), starts the
world in this process and one autopilot process per vehicle, runs until every mission
is complete or the duration is reached, then stops everything (also on Ctrl-C) and
writes the run folder DIR:

    report.json                 seed, times, real-time factor, per-vehicle metrics
                                (built by sitl.fleet_report)
    contacts.csv                hull contact events (sitl.separation); header only if none
    fleet.csv                   the coordination error at every log row
    vehicle_<i>.csv             truth and the autopilot's belief, side by side
    vehicle_<i>_can.log         the vehicle's CAN bus, candump log format
    optical.csv                 per optical pair and log instant (with the optical link on)
    vehicle_<i>_transfers.csv   files vehicle i pulled over the optical link: start, resume,
                                complete, verify_fail, lost (with the optical link on)
    vehicle_<i>_fs/             vehicle i's FTP root (survey/, upload/, received/from_<j>/)
    vehicle_<i>_autopilot.log   the autopilot process's own output (a restart appends to it)
    vehicle_<i>_fs/             the vehicle's file system (--fs-root), served over MAVLink FTP:
                                survey/ (its survey files and manifest), upload/ (what the
                                ground put there: optical_plan.txt, paths/vehicle_<j>.waypoints)
    missions/vehicle_<i>.waypoints, params/vehicle_<i>.param
    params/vehicle_<i>_mission.waypoints, params/vehicle_<i>_coop.txt
                                the vehicle's own storage: its last accepted mission and
                                cooperative start (autopilot.storage), reloaded at a restart
    missions/vehicle_<i>_optical_plan.txt   the optical plan the ground uploads (optical link on)
    missions/coord_graph.txt    the coordination graph the ground uploads (coop_neighbours = explicit)

Ports (all on 127.0.0.1): vehicle i's CAN bus is UDP `can_port_base + i` (sniff it with
`python -m gcs_tools.candump <port>`); its MAVLink is UDP `mavlink_port_base + i` (its files:
`python -m gcs_tools.mission ftp-ls / --vehicle i`); the lockstep server takes a free TCP port.

Restarts: a fault's `restart_at_s`, or an autopilot that exits to reboot
(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN), has the launcher start that autopilot again with the same
command line when the world says (sitl.world, in simulated time); the new process's HELLO is
accepted on the same lockstep server, and it carries on from its storage. A reboot ends the
process rather than re-executing it in place: the world owns the processes (it kills them for
faults, reads their exit status and records when each vehicle was down), and a new process boots
from nothing as a real board does. The summary lists when each vehicle was down.

Exit status: 0 after a run, 2 for a scenario refused before anything starts (a bad key, a
formation or start poses closer than the hull beam plus margin), 1 when the run failed or,
with stop_on_contact = true, ended at a hull contact (the run folder is written all the same).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import shutil
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path as FsPath

import can
import numpy as np

from autopilot.mission.waypoints import mission_from_items
from autopilot.optical_config import ALIGN_MODES
from autopilot.storage import VehicleStorage
from gcs_tools.survey import write_formation_missions
from messages import lockstep as ls
from messages import lockstep_address
from messages.angles import wrap_angle_rad
from messages.coord_graph import COORD_GRAPH_FILE, REMOTE_COORD_GRAPH, write_coord_graph
from messages.geodesy import GeodeticOrigin
from messages.ports import LOOPBACK_HOST, can_port, mavlink_port
from messages.wpl import read_wpl
from sitl import autopilot_process
from sitl.acoustic.network import AcousticNetwork
from sitl.dynamics import medusa
from sitl.fleet_report import ProcessMetrics, build_report, measure_processes, summary_table, write_report
from sitl.ground_setup import FileUpload, GroundSetup, optical_uploads
from sitl.pacer import Pacer, wall_clock_s
from sitl.path_geometry import ReferencePath, reference_path
from sitl.progress import PERCENT, ProgressDisplay, ProgressSample
from sitl.run_log import RunLog
from sitl.scenario import COOP_NBR_MODE, Scenario, load_scenario, parse_speedup
from sitl.scenario_settings import parse_value, split_setting
from sitl.world import AutopilotEndpoint, World

CAN_INTERFACE = "udp_loopback"
HELLO_TIMEOUT_S = 30.0
#: ... plus this much wall time per vehicle: every autopilot imports its libraries (about 1 s
#: of CPU each) at once, so 30 of them on 2 busy cores take longer than HELLO_TIMEOUT_S alone.
HELLO_TIMEOUT_PER_VEHICLE_S = 2.0
SHUTDOWN_TIMEOUT_S = 5.0


def plan_missions(scenario: Scenario, out_dir: FsPath) -> list[ReferencePath]:
    """Write each vehicle's mission file; return the planned path each file describes.

    The paths are rebuilt from the files (the waypoints and turn radii the vehicle is
    given) with the simulator's own geometry, so that the truth cross-track is measured
    against the vehicle's path without the autopilot's code doing the measuring.
    """
    lm = scenario.lawnmower
    origin = GeodeticOrigin(scenario.origin_lat_deg, scenario.origin_lon_deg)
    files = write_formation_missions(
        out_dir / "missions",
        scenario.offsets_m(),
        legs=lm.legs,
        leg_length_m=lm.leg_length_m,
        lane_spacing_m=lm.lane_spacing_m,
        turn_radius_m=lm.turn_radius_m,
        heading_rad=math.radians(lm.heading_deg),
        first_turn=lm.first_turn,
        speed_m_s=lm.speed_m_s,
        origin=origin,
        hull=scenario.hull,
        offsets_key="formation_offsets_m" if scenario.formation_offsets_m else "formation_spacing_m",
    )
    paths = []
    for f in files:
        mission = mission_from_items(read_wpl(f), origin, lm.speed_m_s)
        paths.append(reference_path(mission.waypoints_ne_m, mission.turn_radii_m))
    return paths


def initial_states(scenario: Scenario, paths: list[ReferencePath]) -> np.ndarray:
    states = np.zeros((scenario.vehicles, 6))
    for i, path in enumerate(paths):
        st = scenario.start(i)
        n0, e0, h = path.pose(0.0)
        states[i, medusa.X_M] = n0 + st.along_m * math.cos(h) - st.right_m * math.sin(h)
        states[i, medusa.Y_M] = e0 + st.along_m * math.sin(h) + st.right_m * math.cos(h)
        states[i, medusa.PSI_RAD] = wrap_angle_rad(h + math.radians(st.heading_error_deg))
    return states


def coord_graph_file(out_dir: FsPath) -> FsPath:
    """The run's coordination graph file (explicit neighbour mode), as put on every vehicle."""
    return out_dir / "missions" / COORD_GRAPH_FILE


def _key_file(path: FsPath, key_hex: str) -> FsPath:
    """A key file only its owner reads, written once per run folder."""
    if not path.exists():
        path.touch(mode=0o600)
        path.write_text(key_hex + "\n")
    return path


#: Files of an autopilot that a restart continues and a fresh run starts anew (under the run folder).
PER_BOOT_APPENDED = ("vehicle_{vid}_coord.csv", "vehicle_{vid}_transfers.csv")


def spawn_autopilot(vehicle_id: int, scenario: Scenario, lockstep: str, out_dir: FsPath,
                    mission: FsPath | None, restart: bool = False
                    ) -> autopilot_process.AutopilotProcess | subprocess.Popen:
    """Start vehicle_id's autopilot. ``restart``: the same vehicle again, with its storage and
    logs as it left them; otherwise a fresh vehicle, with nothing stored from an earlier run."""
    params_file = out_dir / "params" / f"vehicle_{vehicle_id}.param"
    if not restart:
        VehicleStorage(params_file).clear()
        for name in PER_BOOT_APPENDED:
            (out_dir / name.format(vid=vehicle_id)).unlink(missing_ok=True)
    cmd = [
        "--vehicle-id", str(vehicle_id),
        "--lockstep", lockstep,
        "--can-interface", CAN_INTERFACE,
        "--can-channel", str(can_port(vehicle_id, scenario.can_port_base)),
        "--params", str(params_file),
        "--origin", f"{scenario.origin_lat_deg},{scenario.origin_lon_deg}",
    ]
    cmd += ["--mavlink-port", str(mavlink_port(vehicle_id, scenario.mavlink_port_base)),
            "--gcs", f"{LOOPBACK_HOST}:{scenario.gcs_port}" if scenario.gcs_port else "none",
            "--tlog", str(out_dir / f"vehicle_{vehicle_id}.tlog"),
            "--coop-log", str(out_dir / f"vehicle_{vehicle_id}_coord.csv")]
    if scenario.signing_key_hex:
        cmd += ["--signing-key", str(_key_file(out_dir / "signing.key", scenario.signing_key_hex))]
    if scenario.acoustic_signing_key_hex:
        cmd += ["--acoustic-signing-key", str(_key_file(out_dir / "acoustic_signing.key",
                                                         scenario.acoustic_signing_key_hex))]
    if mission is not None:
        cmd += ["--mission", str(mission)]
    fs_root = out_dir / f"vehicle_{vehicle_id}_fs"
    fs_root.mkdir(parents=True, exist_ok=True)
    cmd += ["--fs-root", str(fs_root)]
    if scenario.optical.enabled:
        cmd += ["--transfer-log", str(out_dir / f"vehicle_{vehicle_id}_transfers.csv")]
    for name, value in scenario.autopilot_params.items():
        cmd += ["--set", f"{name}={value}"]
    cmd += ["--set", f"OPT_ALIGN_MODE={ALIGN_MODES[scenario.align]}"]
    cmd += ["--set", f"COOP_NBR_MODE={COOP_NBR_MODE[scenario.neighbour_mode()]}"]
    if scenario.neighbour_mode() == "explicit" and scenario.mission_upload == "file" and not scenario.no_mission:
        # no ground station to upload it: the graph is on board at boot, as the mission is
        (fs_root / REMOTE_COORD_GRAPH.lstrip("/")).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(coord_graph_file(out_dir), fs_root / REMOTE_COORD_GRAPH.lstrip("/"))
    # A vehicle of a scenario without the optical link has no optical head to drive.
    cmd += ["--set", f"OPT_ENABLE={int(scenario.optical.enabled)}"]
    return autopilot_process.spawn(cmd, out_dir / f"vehicle_{vehicle_id}_autopilot.log", append=restart)


class Fleet:
    """Owns every process and socket of one run; `close()` leaves nothing behind."""

    def __init__(self, scenario: Scenario, out_dir: FsPath, quiet: bool = False) -> None:
        self.scenario = scenario
        self.out_dir = FsPath(out_dir)
        self.quiet = quiet
        self.processes: dict[int, autopilot_process.AutopilotProcess | subprocess.Popen] = {}
        self.buses: list[can.BusABC] = []
        self.server: socket.socket | None = None
        self.world: World | None = None
        self.run_log: RunLog | None = None
        self.paths: list[ReferencePath] = []
        self.acoustic: AcousticNetwork | None = None
        self.uploads: dict[int, FsPath] = {}  # vehicle id -> mission file the ground station uploads
        self.wall_time_s = 0.0
        self.process_metrics = ProcessMetrics()
        self.display: ProgressDisplay | None = None
        self._run_started_s = 0.0
        self.coop_start_s: float | None = None  # the cooperative start the ground setup sent
        self._lockstep_address = ""
        self._boot_missions: dict[int, FsPath | None] = {}  # vehicle id -> its --mission, for restarts

    def say(self, text: str) -> None:
        if self.quiet:
            return
        if self.display is not None:
            self.display.write(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def start(self) -> None:
        sc = self.scenario
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.paths = plan_missions(sc, self.out_dir)
        self.buses = [can.Bus(interface=CAN_INTERFACE, channel=can_port(vid, sc.can_port_base), sim_time=True,
                              drop_own_in_kernel=True) for vid in range(1, sc.vehicles + 1)]
        self.run_log = RunLog(self.out_dir, list(range(1, sc.vehicles + 1)), list(self.paths),
                              [f"can{vid}" for vid in range(1, sc.vehicles + 1)], sc.coord_converged_m,
                              sc.coord_steady_after_s)
        self.world = World(sc, initial_states(sc, self.paths), self.buses, run_log=self.run_log,
                           acoustic_log_path=self.out_dir / "acoustic.csv",
                           optical_log_path=self.out_dir / "optical.csv")
        self.acoustic = self.world.acoustic
        if lockstep_address.unix_supported():
            self.server, lockstep = lockstep_address.listen_unix()
        else:
            self.server = socket.create_server((LOOPBACK_HOST, 0))
            lockstep = f"{LOOPBACK_HOST}:{self.server.getsockname()[1]}"
        self._lockstep_address = lockstep
        self.world.restart_autopilot = self._restart_autopilot
        self.say(f"fleet: world lockstep server on {lockstep}, physics {sc.physics_rate_hz:g} Hz, "
                 f"speed-up {'max' if sc.speedup is None else f'{sc.speedup:g}x'}")
        if sc.neighbour_mode() == "explicit":
            write_coord_graph(coord_graph_file(self.out_dir), sc.coord_graph,
                              comment=f"coordination graph of the {sc.vehicles} vehicles (coop_neighbours = explicit)")
        for vid in range(1, sc.vehicles + 1):
            planned = self.out_dir / "missions" / f"vehicle_{vid}.waypoints"
            if sc.no_mission:
                mission, how = None, "none (waiting for a ground station)"
            elif sc.mission_upload == "file":
                mission, how = planned, f"{planned} at boot"
            else:
                mission, how = None, f"{planned} over MAVLink"
                self.uploads[vid] = planned
            self._boot_missions[vid] = mission
            self.processes[vid] = spawn_autopilot(vid, sc, lockstep, self.out_dir, mission)
            self.say(f"fleet: vehicle {vid}: autopilot pid {self.processes[vid].pid}, "
                     f"MAVLink udp {LOOPBACK_HOST}:{mavlink_port(vid, sc.mavlink_port_base)}, "
                     f"CAN udp {LOOPBACK_HOST}:{can_port(vid, sc.can_port_base)}, mission {how}")
        if sc.gcs_port:
            self.say(f"fleet: telemetry of every vehicle also goes to udp {LOOPBACK_HOST}:{sc.gcs_port} "
                     f"(a ground station listening there sees them all, by system id)")
        if sc.optical.enabled and not self.uploads:
            self.say("fleet: warning: no ground setup (missions at boot or none), so no optical plan and no "
                     "partners' paths are uploaded; put them with gcs_tools.mission ftp-put")
        self._accept_autopilots()

    def _accept_autopilots(self) -> None:
        assert self.world is not None
        pending = set(self.processes)
        timeout_s = HELLO_TIMEOUT_S + HELLO_TIMEOUT_PER_VEHICLE_S * len(self.processes)
        while pending:
            endpoint = self._accept_hello(pending, timeout_s)
            pending.discard(endpoint.vehicle_id)
            self.world.attach(endpoint)

    def _accept_hello(self, pending: set[int], timeout_s: float) -> AutopilotEndpoint:
        """The endpoint of the next autopilot of ``pending`` to connect and say HELLO."""
        assert self.server is not None
        self.server.settimeout(timeout_s)
        try:
            conn, _ = self.server.accept()
        except TimeoutError:
            dead = {v: p.poll() for v, p in self.processes.items() if p.poll() is not None}
            raise RuntimeError(f"autopilots {sorted(pending)} did not connect within {timeout_s:g} s; "
                               f"exited: {dead}; see {self.out_dir}/vehicle_<i>_autopilot.log") from None
        link = ls.FramedSocket(conn)
        conn.settimeout(self.scenario.lockstep_timeout_s)
        hello = link.recv()
        if not isinstance(hello, ls.Hello) or hello.vehicle_id not in pending:
            link.close()
            raise RuntimeError(f"unexpected lockstep hello {hello!r}")
        return AutopilotEndpoint(
            vehicle_index=hello.vehicle_id - 1, vehicle_id=hello.vehicle_id, link=link,
            can_sender_id=hello.can_sender_id, tick_period_us=hello.tick_period_us,
            process=self.processes[hello.vehicle_id],
        )

    def _restart_autopilot(self, vehicle_id: int) -> AutopilotEndpoint:
        """The world's restart of vehicle_id (a fault's restart_at_s, a reboot): the same command
        line again; returns its endpoint once its HELLO is in."""
        old = self.processes[vehicle_id]
        if old.poll() is None:
            old.kill()  # it closed its lockstep socket; whatever is left of it goes
            old.wait()
        self.processes[vehicle_id] = spawn_autopilot(vehicle_id, self.scenario, self._lockstep_address, self.out_dir,
                                                     self._boot_missions[vehicle_id], restart=True)
        assert self.world is not None
        self.say(f"fleet: vehicle {vehicle_id}: autopilot restarted at t={self.world.t_s:.2f} s, "
                 f"pid {self.processes[vehicle_id].pid}")
        return self._accept_hello({vehicle_id}, HELLO_TIMEOUT_S)

    def run(self) -> None:
        assert self.world is not None
        self.world.on_progress = self._progress
        t0 = self._run_started_s = wall_clock_s()
        if not self.quiet:
            self.display = ProgressDisplay(sys.stderr, self.scenario.duration_s)
        try:
            if self.uploads:
                self._ground_setup()
            self.world.run(self.scenario.duration_s)
        finally:
            self.wall_time_s = wall_clock_s() - t0
            if self.display is not None:
                self.display.close()
                self.display = None
            self._measure_processes()

    def _ground_setup(self) -> None:
        """The ground station uploads, verifies, arms and starts every vehicle, in lockstep
        with the world (sitl.ground_setup); sets the cooperative start time."""
        assert self.world is not None
        sc = self.scenario
        world = self.world
        # One formation speed for the fleet: the cruise speed over the mean path length.
        lengths = [p.length_m for p in self.paths]
        files = (optical_uploads(sc.vehicles, self.uploads, self.out_dir / "missions", sc.optical_plans())
                 if sc.optical.enabled else {})
        if sc.neighbour_mode() == "explicit":
            for vid in self.uploads:
                files.setdefault(vid, []).append(FileUpload(coord_graph_file(self.out_dir), REMOTE_COORD_GRAPH))
        setup = GroundSetup(sc, self.uploads, sc.lawnmower.speed_m_s / (sum(lengths) / len(lengths)), files)
        world.pacer = Pacer(sc.setup_speedup)
        try:
            self.coop_start_s = setup.run(world)
        finally:
            world.pacer = Pacer(sc.speedup)
        for line in setup.log:
            self.say(f"fleet: ground station: {line}")

    def _progress(self, world: World) -> None:
        if self.display is None:
            return
        shares: list[tuple[float, int]] = []
        down: list[int] = []
        worst: tuple[int, float] | None = None
        tracks = self.run_log.tracks if self.run_log is not None else []
        for vid in range(1, world.n + 1):
            ap = world.autopilots.get(vid - 1)
            if ap is None or not ap.alive:
                down.append(vid)
                continue
            if ap.belief.path_length_m:
                shares.append((PERCENT * ap.belief.s_m / ap.belief.path_length_m, vid))
            xt_m = tracks[vid - 1].latest_cross_track_m if tracks else None
            if xt_m is not None and (worst is None or abs(xt_m) > worst[1]):
                worst = (vid, abs(xt_m))
        errors = self.run_log.coordination.errors_m if self.run_log is not None else []
        broadcasts = (sum(self.acoustic.status(i).sent for i in range(world.n))
                      if self.acoustic is not None else 0)
        optical = world.optical
        self.display.update(ProgressSample(
            t_s=world.t_s, wall_s=wall_clock_s() - self._run_started_s,
            progress_min_pct=min(shares)[0] if shares else None, progress_max_pct=max(shares)[0] if shares else None,
            vehicles_down=len(down), coordination_error_m=errors[-1] if errors else None, broadcasts=broadcasts,
            optical_up=optical.links_up(world.t_us) if optical is not None else None,
            optical_pairs=optical.pair_count if optical is not None else 0,
            contacts=len(world.separation.events),
            last_vehicle=min(shares)[1] if shares and min(shares)[0] < max(shares)[0] else None,
            down_ids=tuple(down),
            worst_cross_track=worst))

    def _measure_processes(self) -> None:
        live = [p.pid for p in self.processes.values() if p.poll() is None]
        self.process_metrics = measure_processes(os.getpid(), live, autopilot_process.server_pid())

    def report(self) -> dict:
        """The run's report (see sitl.fleet_report)."""
        assert self.world is not None and self.run_log is not None and self.acoustic is not None
        return build_report(self.scenario, self.world, self.run_log, self.paths, self.acoustic,
                            self.wall_time_s, self.process_metrics, self.coop_start_s)

    def close(self) -> None:
        if self.world is not None:
            for ap in self.world.autopilots.values():
                if ap.alive:
                    try:
                        ap.link.send(ls.encode_bye())
                    except OSError:
                        pass
                    ap.link.close()
        if self.acoustic is not None:
            self.acoustic.close()
        if self.world is not None and self.world.optical is not None:
            self.world.optical.close()
        for p in self.processes.values():
            try:
                p.wait(timeout=SHUTDOWN_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if self.processes:
            autopilot_process.stop_server()
        if self.run_log is not None:
            self.run_log.close()
        for b in self.buses:
            b.shutdown()
        if self.server is not None:
            self.server.close()


def run_fleet(scenario: Scenario, out_dir: FsPath | str, quiet: bool = False) -> dict:
    """Run one scenario to the end and write the run folder; returns the report."""
    fleet = Fleet(scenario, out_dir, quiet=quiet)
    try:
        fleet.start()
        fleet.run()
        report = fleet.report()
    finally:
        fleet.close()
    write_report(report, fleet.out_dir)
    return report


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m sitl.fleet", description="Run a MEDUSA fleet in lockstep SITL.")
    ap.add_argument("--scenario", type=FsPath, help="scenario TOML (defaults: sitl/scenarios/demo.toml)")
    ap.add_argument("--vehicles", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--duration", type=float, help="simulated seconds at most")
    ap.add_argument("--speedup", help="speed-up factor (1 = real time) or 'max'")
    ap.add_argument("--out", type=FsPath, help="run folder to write (default runs/<date-time>)")
    ap.add_argument("--no-mission", action="store_true", help="start vehicles idle, waiting for a ground station")
    ap.add_argument("--can-port-base", type=int, help="vehicle i's CAN bus is UDP port base + i")
    ap.add_argument("--mavlink-port-base", type=int,
                    help="vehicle i answers MAVLink on UDP 127.0.0.1:(base + i); two fleets on one host need "
                         "distinct bases")
    ap.add_argument("--comms", help="coordination broadcasts: continuous, periodic:HZ, time or state")
    ap.add_argument("--align", choices=sorted(ALIGN_MODES),
                    help="beam alignment law of every vehicle for the whole run (default: the scenario's, "
                         "refined unless it says otherwise)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="settings",
                    help="any scenario key (duration_s), table key (lawnmower.legs) or autopilot parameter "
                         "(ETC_THETA), as in the scenario file; repeatable")
    ap.add_argument("--quiet", action="store_true")
    return ap.parse_args(argv)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario the options describe: the file, then --set, then the other options.
    ValueError or OSError for a bad one."""
    overrides = dict(vehicles=args.vehicles, seed=args.seed, duration_s=args.duration,
                     can_port_base=args.can_port_base, mavlink_port_base=args.mavlink_port_base,
                     no_mission=True if args.no_mission else None,
                     comms=args.comms, align=args.align)
    settings = dict(split_setting(text) for text in args.settings)
    scenario = load_scenario(args.scenario, {k: parse_value(v) for k, v in settings.items()}, **overrides)
    if args.speedup is not None:
        scenario = replace(scenario, speedup=parse_speedup(args.speedup)).validate()
    return scenario


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        scenario = scenario_from_args(args)
    except (ValueError, OSError) as exc:
        print(f"fleet: {exc}", file=sys.stderr)
        return 2
    out_dir = args.out or FsPath("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        report = run_fleet(scenario, out_dir, quiet=args.quiet)
    except KeyboardInterrupt:
        print("fleet: interrupted; all processes stopped", file=sys.stderr)
        print(out_dir.resolve())
        return 130
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"fleet: {exc}", file=sys.stderr)
        return 1
    print(summary_table(report))
    print(out_dir.resolve())
    first = report["fleet"]["first_contact"]
    if scenario.stop_on_contact and first is not None:
        print(f"fleet: stopped at the first hull contact (stop_on_contact = true): vehicles "
              f"{first['pair'].replace('-', ' and ')} at t={first['t_s']:.2f} s, closing at "
              f"{first['closing_speed_m_s']:.2f} m/s; the run folder has what happened until then",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
