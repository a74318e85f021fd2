"""Autopilot process, one per vehicle: builds everything and holds the task table.

    python -m autopilot.main --vehicle-id 1 --lockstep 127.0.0.1:41000 \
        --can-interface udp_loopback --can-channel 42001 \
        [--mission vehicle_1.waypoints] [--params vehicle_1.param] [--set NAME=VALUE ...]
        [--fs-root vehicle_1_fs] [--transfer-log vehicle_1_transfers.csv]

Every periodic task and its rate is in `task_table` below (ArduPilot's SCHED_TASK
table): one screen says what the firmware runs and how often. Rates are parameters.
Each subsystem of the vehicle (`autopilot.vehicle`) contributes its own rows; the ground
link adds one row per telemetry stream. Time comes only from the lockstep TICKs of the
SITL world.

With ``--params FILE`` the vehicle also has its storage next to FILE (autopilot.storage): the
last accepted mission and cooperative start. At boot a stored mission replaces ``--mission``,
and a stored cooperative start resumes that mission (armed, running from where navigation puts
the vehicle on its path, coordinating again with the same start time and u_L): a rebooted or
restarted autopilot carries on. An accepted MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN ends the process
after its tick with messages.lockstep.REBOOT_EXIT_STATUS, for the launcher to start it again
(the world owns the processes and their restarts, and a new process boots from scratch as a
real one does; see sitl.fleet). The CSV logs are appended to, so that a restart continues them.

With ``--fs-root DIR`` the vehicle has a file system: the ground link serves DIR over MAVLink
FTP (uploads only under ``upload/``) and the survey recorder writes its files under
``DIR/survey/``.

Reads: TICKs (time, sensor readings, optical modem frames), CAN frames from the ESCs, the
mission file and the parameter file. Writes: CAN RawCommand frames, DONE frames (with the
optical modem's frames), the parameter file; with an FTP root, files pulled from optical
partners and the transfer log.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import can

from autopilot.links.acoustic_link import AcousticLink
from autopilot.links.ground_link import GroundLink
from autopilot.links.lockstep_client import LockstepClient
from autopilot.links.optical_link import OpticalLink
from autopilot.mavlink.endpoint import GCS_ADDRESS, VEHICLE_PORT_BASE, MavlinkEndpoint
from autopilot.mavlink.ftp_server import GROUND_BURST_MAX_PACKETS, FtpServer
from autopilot.params import ParamError, ParamStore
from autopilot.scheduler import US_PER_S, Scheduler, Task
from autopilot.storage import VehicleStorage
from autopilot.subsystems.bulk_transfer import BulkTransfer
from autopilot.subsystems.can_bus import CanBusPort
from autopilot.subsystems.mission_manager import vehicle_mission
from autopilot.subsystems.survey_recorder import SurveyRecorder
from autopilot.vehicle import Vehicle, belief_record
from messages import lockstep as ls
from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin
from messages.wpl import read_wpl

log = logging.getLogger("autopilot")

# How long (wall time) the autopilot waits for the world's CAN frames of a tick
# before it gives up on the world.
CAN_SYNC_TIMEOUT_S = 10.0
LOOPBACK = "127.0.0.1"
SIGNING_KEY_BYTES = 32
# Bus options by python-can interface: the loopback and virtual buses carry simulated
# timestamps as sent; SocketCAN stamps frames in the kernel.
BUS_OPTIONS: dict[str, dict[str, bool]] = {
    "udp_loopback": {"sim_time": True, "drop_own_in_kernel": True},
    "virtual": {"preserve_timestamps": True},
}
#: The FTP root's upload area, and where the ground puts the neighbours' paths in it.
UPLOAD_DIR = "upload"
UPLOAD_PATHS_DIR = "paths"


def task_table(v: Vehicle, ground: GroundLink | None) -> list[Task]:
    """Every periodic task of the firmware, in the order they run within a tick:

        task                rate parameter      subsystem: what it does
        control             CTRL_RATE_HZ        guidance: path following, inner loops, allocation
        etc_check           ETC_CHECK_HZ        coordination: broadcast gamma when the trigger fires
        esc_command         ESC_CMD_RATE_HZ     esc: RawCommand with the last control output
        esc_monitor         ESC_MON_RATE_HZ     esc: which ESCs' status is overdue
        alignment           OPT_PAN_RATE_HZ     alignment: optical partner, rough and refined beam angle
        pan_command         OPT_PAN_RATE_HZ     pan: ArrayCommand with the head's angle (once the servo is heard)
        survey_record       SURVEY_PING_HZ      survey (with --fs-root): one side-scan record
        tlm_<message>       its stream rate     ground link: one per telemetry message

    With an FTP root (--fs-root) the bulk subsystem adds its row optical_bulk, at
    OPT_BULK_HZ, after the vehicle's own (autopilot.subsystems.bulk_transfer).

    The ground link's streams run at their default rates
    (autopilot.mavlink.telemetry.DEFAULT_STREAM_RATES_HZ); a ground station changes them
    with MAV_CMD_SET_MESSAGE_INTERVAL. A test holds this table to the rows built.
    """
    tasks = v.tasks()
    if ground is not None:
        tasks += ground.stream_tasks()
    return tasks


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m autopilot.main", description=__doc__.split("\n")[0])
    ap.add_argument("--vehicle-id", type=int, required=True, help="vehicle id = MAVLink system id (1..255)")
    ap.add_argument("--lockstep", required=True,
                    help="the SITL world's lockstep server: HOST:PORT (TCP) or unix:@NAME (abstract Unix socket)")
    ap.add_argument("--can-interface", default="udp_loopback",
                    help="python-can interface (udp_loopback, socketcan, ...)")
    ap.add_argument("--can-channel", required=True, help="python-can channel (udp_loopback: the bus port)")
    ap.add_argument("--mission", type=Path, help="QGC WPL 110 mission file to load at boot")
    ap.add_argument("--params", type=Path, help="parameter file, read at boot and written on every change")
    ap.add_argument("--origin", default=None, help="geodetic origin LAT,LON in degrees of the local frame")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="parameter override")
    ap.add_argument("--mavlink-port", type=int, default=None,
                    help=f"UDP port on 127.0.0.1 of the MAVLink endpoint (default {VEHICLE_PORT_BASE} + vehicle id)")
    ap.add_argument("--gcs", default=f"{GCS_ADDRESS[0]}:{GCS_ADDRESS[1]}",
                    help="HOST:PORT (loopback) that also gets all telemetry; 'none' for no such copy")
    ap.add_argument("--no-mavlink", action="store_true", help="run without a ground link")
    ap.add_argument("--signing-key", default=None, metavar="HEX|FILE",
                    help="MAVLink 2 signing key: 64 hex digits, or a file holding them")
    ap.add_argument("--acoustic-signing-key", default=None, metavar="HEX|FILE",
                    help="the fleet's MAVLink 2 signing key on the acoustic link (coordination frames): "
                         "64 hex digits, or a file holding them")
    ap.add_argument("--tlog", type=Path, default=None, help="record the ground link in this .tlog file")
    ap.add_argument("--coop-log", type=Path, default=None,
                    help="CSV of every coordination step (gamma, trigger value, broadcasts)")
    ap.add_argument("--fs-root", type=Path, default=None,
                    help="the vehicle's file system, served over MAVLink FTP: survey/ (its survey data), "
                         "upload/ (optical plan, partners' paths), received/ (pulled from optical partners)")
    ap.add_argument("--transfer-log", type=Path, default=None,
                    help="CSV of every optical file transfer event (start, resume, complete, verify_fail, lost)")
    return ap.parse_args(argv)


def read_signing_key(text: str | None) -> bytes | None:
    """A 32-byte key from 64 hex digits or from a file that holds them."""
    if text is None:
        return None
    candidate = text.strip()
    if not all(c in "0123456789abcdefABCDEF" for c in candidate) or len(candidate) != 2 * SIGNING_KEY_BYTES:
        candidate = Path(text).read_text().strip()
    try:
        key = bytes.fromhex(candidate)
    except ValueError:
        key = b""
    if len(key) != SIGNING_KEY_BYTES:
        raise ValueError(f"a signing key is {2 * SIGNING_KEY_BYTES} hex digits")
    return key


def _address(text: str) -> tuple[str, int] | None:
    if text == "none":
        return None
    host, _, port = text.rpartition(":")
    return host, int(port)


def build_params(args: argparse.Namespace) -> ParamStore:
    overrides: dict[str, float] = {"SYSID_THISMAV": args.vehicle_id}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParamError(f"--set expects NAME=VALUE, got {item!r}")
        overrides[name.strip()] = float(value)
    return ParamStore(args.params, overrides)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="autopilot %(levelname)s: %(message)s")
    args = parse_args(argv)
    if not 1 <= args.vehicle_id <= 255:
        print(f"autopilot: vehicle id must be 1..255, got {args.vehicle_id}", file=sys.stderr)
        return 2
    try:
        params = build_params(args)
        origin = GeodeticOrigin(*(float(x) for x in args.origin.split(","))) if args.origin else DEFAULT_ORIGIN
        storage = VehicleStorage(args.params) if args.params is not None else None
        stored = storage.load() if storage is not None else None
        mission_items = read_wpl(args.mission) if args.mission is not None else None
        if stored is not None and stored.mission is not None:
            mission_items = stored.mission  # the last accepted upload, as ArduPilot boots with its stored one
        signing_key = read_signing_key(args.signing_key)
        acoustic_signing_key = read_signing_key(args.acoustic_signing_key)
        gcs_address = _address(args.gcs)
        extra_subsystems = []
        recorder = None
        if args.fs_root is not None:
            (args.fs_root / UPLOAD_DIR / UPLOAD_PATHS_DIR).mkdir(parents=True, exist_ok=True)
            # The vehicle is built below; the recorder reads its status only once ticks run.
            recorder = SurveyRecorder(params, args.vehicle_id, args.fs_root, lambda: vehicle.mission_and_navigation())
            extra_subsystems.append(recorder)
    except (ValueError, OSError) as exc:
        print(f"autopilot {args.vehicle_id}: {exc}", file=sys.stderr)
        return 2

    bus = can.Bus(interface=args.can_interface, channel=args.can_channel, **BUS_OPTIONS.get(args.can_interface, {}))
    can_port = CanBusPort(bus, CAN_SYNC_TIMEOUT_S)
    coop_log = open(args.coop_log, "a", newline="") if args.coop_log is not None else None
    transfer_log = open(args.transfer_log, "a", newline="") if args.transfer_log is not None else None
    bulk = None
    if args.fs_root is not None and params.get_int("OPT_ENABLE"):
        try:
            bulk = BulkTransfer(params, OpticalLink(args.vehicle_id), args.fs_root,
                                partner=lambda: vehicle.alignment.partner_id, transfer_log=transfer_log)
        except (ValueError, OSError) as exc:
            print(f"autopilot {args.vehicle_id}: FTP root {args.fs_root}: {exc}", file=sys.stderr)
            bus.shutdown()
            return 2
    acoustic = AcousticLink(args.vehicle_id, acoustic_signing_key)
    vehicle = Vehicle(params, can_port, acoustic, coop_log, extra_subsystems, bulk=bulk,
                      fs_root=args.fs_root, origin=origin)
    ground = None
    try:
        if not args.no_mavlink:
            port = args.mavlink_port if args.mavlink_port is not None else VEHICLE_PORT_BASE + args.vehicle_id
            endpoint = MavlinkEndpoint(args.vehicle_id, bind_address=(LOOPBACK, port), gcs_address=gcs_address,
                                       signing_key=signing_key, tlog_path=args.tlog)
            services = [FtpServer(args.vehicle_id, endpoint.component_id, args.fs_root, (UPLOAD_DIR,),
                                  burst_max_packets=GROUND_BURST_MAX_PACKETS)] \
                if args.fs_root is not None else []
            ground = GroundLink(vehicle, params, endpoint, origin, services, storage=storage)
        if mission_items is not None:
            vehicle.load_mission(vehicle_mission(mission_items, origin, params["MIS_SPEED_M_S"]))
            if ground is not None:
                ground.serve_boot_mission(mission_items)
            if stored is not None and stored.coop is not None:
                result = vehicle.resume_cooperative(stored.coop)
                if not result.accepted:
                    log.warning("vehicle %d: stored cooperative start not resumed: %s", args.vehicle_id, result.refusal)
            elif params.get_int("MIS_AUTOSTART"):
                vehicle.arm()
                vehicle.start_mission()
    except (ValueError, OSError) as exc:
        print(f"autopilot {args.vehicle_id}: {exc}", file=sys.stderr)
        bus.shutdown()
        return 2
    scheduler = Scheduler(task_table(vehicle, ground))
    tick_period_us = round(US_PER_S / params["SCHED_LOOP_HZ"])

    try:
        client = LockstepClient(args.lockstep)
    except (ValueError, OSError) as exc:
        print(f"autopilot {args.vehicle_id}: lockstep {args.lockstep}: {exc}", file=sys.stderr)
        bus.shutdown()
        if ground is not None:
            ground.close()
        return 2
    client.hello(args.vehicle_id, can_port.sender_id, tick_period_us)
    status = 0
    try:
        while (tick := client.next_tick()) is not None:
            vehicle.on_tick(tick)
            if ground is not None:
                ground.service(tick.t_us)
            scheduler.run(tick.t_us)
            if ground is not None:
                ground.report()
            client.done_values(tick.seq, can_port.tx_count, *belief_record(vehicle.status()),
                               vehicle.coordination.take_modem_frames(),
                               bulk.take_optical_frames() if bulk is not None else ())
            if ground is not None and ground.reboot_requested:
                log.warning("vehicle %d: rebooting at t=%.2f s", args.vehicle_id, tick.t_us / US_PER_S)
                status = ls.REBOOT_EXIT_STATUS
                break
    except (ConnectionError, TimeoutError, ls.ProtocolError) as exc:
        log.warning("vehicle %d: lockstep ended: %s", args.vehicle_id, exc)
    except KeyboardInterrupt:
        pass
    finally:
        client.close()
        bus.shutdown()
        if ground is not None:
            ground.close()
        if coop_log is not None:
            coop_log.close()
        if transfer_log is not None:
            transfer_log.close()
        if recorder is not None:
            recorder.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
