"""Ground control for the MEDUSA fleet over MAVLink: ``python -m gcs_tools.mission <cmd> ...``.

Commands:
  plan --out DIR --vehicles N [--offsets -3,0,3] [--legs 4] [--leg-length 100]
       [--lane-spacing 20] [--turn-radius 10] [--speed 0.5] [--heading-deg 0]
       [--first-turn right] [--origin LAT,LON]          one vehicle_<id>.waypoints per vehicle
  upload FILE --vehicle ID [--verify|--no-verify]      mission upload, then download and compare
  download --vehicle ID [--out FILE]                   mission download (stdout without --out)
  clear --vehicle ID                                   MISSION_CLEAR_ALL
  start --vehicles 1,2,3 [--at S | --in S] [--formation-speed X]
        [--comms state|time|periodic:HZ|continuous]   MAV_CMD_MEDUSA_COOP_START, common start
  arm | disarm | mission-start | pause | resume --vehicle ID           standard commands
  param set NAME VALUE | get NAME | save FILE | load FILE  --vehicle ID
  status --vehicles 1,2,3 [--once] [--duration S] [--listen HOST:PORT] live telemetry table
  ftp-ls [PATH] | ftp-get REMOTE LOCAL | ftp-put LOCAL REMOTE  --vehicle ID
                                                       MAVLink FTP (pymavlink's mavftp)
Common options: --host 127.0.0.1 --port-base 14600 (vehicle i at port-base + i, udpout)
  --timeout S (budget of one protocol step) --signing-key HEX|FILE --source-system 255.

Reads:  QGC WPL 110 mission files, MAVProxy ``.param`` files, the vehicles' MAVLink replies,
        telemetry on --listen (default 127.0.0.1:14550), local files to upload (ftp-put).
Writes: mission files (plan, download --out), ``.param`` files (param save), files fetched
        (ftp-get), results and tables on stdout, errors on stderr.  Exit 0 on success, 1 when a vehicle does not
        answer, refuses or holds something else than was sent, 2 on bad input.
Parameters: the command-line options; defaults are the DEFAULT_* constants below and the
        stack's own (ports in messages.ports, origin in messages.geodesy).

The protocols are gcs_tools.client (mission, param, command, ftp); the status view is
gcs_tools.status and the option types gcs_tools.cli_args.  This is a ground tool:
wall-clock waits are fine.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import socket
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from gcs_tools import cli_args as arg
from gcs_tools.cli_args import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK, PROG, UsageError
from gcs_tools.client.command import coop_start_results, fleet_start_time_s, send_command
from gcs_tools.client.core import DEFAULT_SOURCE_SYSTEM, DEFAULT_TIMEOUT_S, GcsError, enum_name, vehicle_connection
from gcs_tools.client.ftp import VehicleFtp
from gcs_tools.client.mission import clear_mission, download_mission, upload_mission, verify_mission
from gcs_tools.client.param import ParamValue, fetch_params, get_param, param_equal, set_param, values_of
from gcs_tools.status import DEFAULT_LISTEN, run_status
from gcs_tools.survey import write_formation_missions
from messages import dialect
from messages.atomic_file import write_atomic
from messages.comms_modes import COMMS_SYNTAX
from messages.geodesy import DEFAULT_ORIGIN
from messages.param_file import format_param_file, read_param_file
from messages.ports import LOOPBACK_HOST, MAVLINK_PORT_BASE
from messages.wpl import MissionItem, format_wpl, read_wpl, write_wpl

mav = dialect.load()

__all__ = ["build_parser", "main"]

#: Default lead time of ``start`` on the vehicles' shared clock, s.
DEFAULT_START_IN_S = 5.0
#: Lateral spacing of the default formation offsets (centred on the reference path), m.
DEFAULT_FORMATION_SPACING_M = 3.0
DEFAULT_LEGS = 4
DEFAULT_LEG_LENGTH_M = 100.0
DEFAULT_LANE_SPACING_M = 20.0
DEFAULT_TURN_RADIUS_M = 10.0
DEFAULT_SPEED_M_S = 0.5


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--host", default=LOOPBACK_HOST, help="vehicles' address (default %(default)s)")
    common.add_argument("--port-base", type=arg.port, default=MAVLINK_PORT_BASE,
                        help="vehicle i answers on UDP port-base + i (default %(default)s)")
    common.add_argument("--timeout", type=arg.positive, default=DEFAULT_TIMEOUT_S,
                        help="budget of one protocol step, s (default %(default)s)")
    common.add_argument("--signing-key", type=arg.signing_key, metavar="HEX|FILE",
                        help="MAVLink 2 signing key: 64 hex digits, or a file of them or of the 32 raw bytes")
    common.add_argument("--source-system", type=arg.source_system, default=DEFAULT_SOURCE_SYSTEM,
                        help="our MAVLink system id (default %(default)s)")
    one = argparse.ArgumentParser(add_help=False, parents=[common])
    one.add_argument("--vehicle", type=arg.vehicle_id, required=True, help="vehicle (system) id")

    parser = argparse.ArgumentParser(prog=PROG, description="Ground control for the MEDUSA fleet over MAVLink.")
    sub = parser.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", parents=[common], help="write lawnmower missions, one per vehicle")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--vehicles", type=int, required=True, help="number of vehicles")
    p.add_argument("--offsets", type=arg.float_list,
                   help="lateral offsets, m, right of travel "
                        f"(default: {DEFAULT_FORMATION_SPACING_M:g} m apart, centred)")
    p.add_argument("--legs", type=int, default=DEFAULT_LEGS)
    p.add_argument("--leg-length", type=arg.positive, default=DEFAULT_LEG_LENGTH_M, help="m")
    p.add_argument("--lane-spacing", type=arg.positive, default=DEFAULT_LANE_SPACING_M, help="m")
    p.add_argument("--turn-radius", type=arg.positive, default=DEFAULT_TURN_RADIUS_M, help="m")
    p.add_argument("--speed", type=arg.positive, default=DEFAULT_SPEED_M_S, help="m/s")
    p.add_argument("--heading-deg", type=arg.finite, default=0.0, help="first leg's heading, deg")
    p.add_argument("--first-turn", choices=("right", "left"), default="right")
    p.add_argument("--origin", type=arg.origin, default=DEFAULT_ORIGIN, help="LAT,LON of the start, deg")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("upload", parents=[one], help="upload a QGC WPL mission file")
    p.add_argument("file")
    p.add_argument("--verify", action=argparse.BooleanOptionalAction, default=True,
                   help="download it back and compare (default on)")
    p.set_defaults(func=_cmd_upload)

    p = sub.add_parser("download", parents=[one], help="download the mission")
    p.add_argument("--out", help="QGC WPL file to write (default: stdout)")
    p.set_defaults(func=_cmd_download)

    p = sub.add_parser("clear", parents=[one], help="clear the mission")
    p.set_defaults(func=_cmd_clear)

    p = sub.add_parser("start", parents=[common], help="MAV_CMD_MEDUSA_COOP_START to the fleet")
    p.add_argument("--vehicles", type=arg.vehicle_list, required=True, help="ids, e.g. 1,2,3")
    when = p.add_mutually_exclusive_group()
    when.add_argument("--at", type=arg.non_negative, help="start time on the shared clock, s (0: now)")
    when.add_argument("--in", dest="in_s", type=arg.non_negative,
                      help=f"start this long after the latest vehicle clock, s (default {DEFAULT_START_IN_S:g})")
    p.add_argument("--formation-speed", type=arg.non_negative, default=0.0,
                   help="formation speed u_L, 1/s (0: the vehicles derive it)")
    p.add_argument("--comms", type=arg.comms, default="state",
                   help=f"{COMMS_SYNTAX} (default %(default)s)")
    p.set_defaults(func=_cmd_start)

    simple = {
        "arm": (mav.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], "arm"),
        "disarm": (mav.MAV_CMD_COMPONENT_ARM_DISARM, [0.0], "disarm"),
        "mission-start": (mav.MAV_CMD_MISSION_START, [0.0, 0.0], "start the mission"),
        "pause": (mav.MAV_CMD_DO_PAUSE_CONTINUE, [0.0], "pause the mission"),
        "resume": (mav.MAV_CMD_DO_PAUSE_CONTINUE, [1.0], "resume the mission"),
    }
    for name, (command, params, text) in simple.items():
        p = sub.add_parser(name, parents=[one], help=f"{text} ({enum_name('MAV_CMD', command)})")
        p.set_defaults(func=_cmd_simple, command=command, command_params=params)

    p = sub.add_parser("param", help="parameters: set, get, save, load")
    psub = p.add_subparsers(dest="param_cmd", required=True, metavar="ACTION")
    q = psub.add_parser("set", parents=[one], help="set NAME VALUE")
    q.add_argument("name")
    q.add_argument("value", type=arg.finite)
    q.set_defaults(func=_cmd_param_set)
    q = psub.add_parser("get", parents=[one], help="get NAME")
    q.add_argument("name")
    q.set_defaults(func=_cmd_param_get)
    q = psub.add_parser("save", parents=[one], help="save all parameters to FILE")
    q.add_argument("file")
    q.set_defaults(func=_cmd_param_save)
    q = psub.add_parser("load", parents=[one], help="set the parameters in FILE")
    q.add_argument("file")
    q.set_defaults(func=_cmd_param_load)

    p = sub.add_parser("status", parents=[common], help="live telemetry table of the fleet")
    p.add_argument("--vehicles", type=arg.vehicle_list, required=True, help="ids, e.g. 1,2,3")
    p.add_argument("--listen", default=DEFAULT_LISTEN,
                   help="where the vehicles stream telemetry, HOST:PORT (default %(default)s)")
    p.add_argument("--once", action="store_true",
                   help="print one table once every vehicle is heard (exit 1 naming the silent ones at --timeout)")
    p.add_argument("--duration", type=arg.positive, help="stop after this long, s")
    p.set_defaults(func=run_status)

    p = sub.add_parser("ftp-ls", parents=[one], help="list a directory of the vehicle's file system (MAVLink FTP)")
    p.add_argument("path", nargs="?", default="/", help="remote directory (default %(default)s, the root)")
    p.set_defaults(func=_cmd_ftp_ls)
    p = sub.add_parser("ftp-get", parents=[one], help="fetch a file from the vehicle (MAVLink FTP burst reads)")
    p.add_argument("remote")
    p.add_argument("local")
    p.set_defaults(func=_cmd_ftp_get)
    p = sub.add_parser("ftp-put", parents=[one], help="upload a file to the vehicle (only under upload/)")
    p.add_argument("local")
    p.add_argument("remote")
    p.set_defaults(func=_cmd_ftp_put)
    return parser


# --------------------------------------------------------------------------- links


@contextlib.contextmanager
def _vehicle_link(args: argparse.Namespace, system_id: int) -> Iterator[Any]:
    """udpout connection to vehicle ``system_id`` from the common options, closed after."""
    try:
        host = socket.gethostbyname(args.host)
    except OSError:
        raise UsageError(f"cannot resolve host {args.host!r}") from None
    try:
        conn = vehicle_connection(system_id, host, args.port_base, args.source_system, args.signing_key)
    except GcsError as exc:
        raise UsageError(str(exc)) from None
    try:
        yield conn
    finally:
        conn.close()


def _read_mission(path: str) -> list[MissionItem]:
    if not os.path.isfile(path):
        raise UsageError(f"{path}: no such mission file")
    try:
        return read_wpl(Path(path))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None
    except ValueError as exc:
        raise UsageError(f"{path}: not a valid QGC WPL 110 file: {exc}") from None


# --------------------------------------------------------------------------- commands


def _cmd_plan(args: argparse.Namespace) -> int:
    if args.vehicles < 1:
        raise UsageError(f"--vehicles must be >= 1, got {args.vehicles}")
    if args.offsets is None:
        centre = (args.vehicles - 1) / 2.0
        offsets = [(k - centre) * DEFAULT_FORMATION_SPACING_M for k in range(args.vehicles)]
    else:
        offsets = args.offsets
        if len(offsets) != args.vehicles:
            raise UsageError(f"--offsets gives {len(offsets)} offsets for {args.vehicles} vehicles")
    try:
        paths = write_formation_missions(
            args.out, offsets, legs=args.legs, leg_length_m=args.leg_length,
            lane_spacing_m=args.lane_spacing, turn_radius_m=args.turn_radius,
            speed_m_s=args.speed, heading_rad=math.radians(args.heading_deg),
            first_turn=args.first_turn, origin=args.origin, offsets_key="--offsets")
    except ValueError as exc:
        raise UsageError(f"cannot plan: {exc}") from None
    except OSError as exc:
        raise UsageError(f"cannot write into {args.out}: {exc}") from None
    for path in paths:
        print(path)
    return EXIT_OK


def _cmd_upload(args: argparse.Namespace) -> int:
    items = _read_mission(args.file)
    with _vehicle_link(args, args.vehicle) as conn:
        upload_mission(conn, args.vehicle, items, args.timeout)
        print(f"vehicle {args.vehicle}: accepted {len(items)} mission items from {args.file}")
        if args.verify:
            verify_mission(conn, args.vehicle, items, args.timeout)
            print(f"vehicle {args.vehicle}: download matches the upload")
    return EXIT_OK


def _cmd_download(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        items = download_mission(conn, args.vehicle, args.timeout)
    try:
        text = format_wpl(items)
    except ValueError as exc:
        raise GcsError(f"vehicle {args.vehicle} sent a mission that is not a valid WPL: {exc}") from None
    if args.out:
        try:
            write_wpl(items, args.out)
        except OSError as exc:
            raise UsageError(f"cannot write {args.out}: {exc}") from None
        print(f"vehicle {args.vehicle}: wrote {len(items)} mission items to {args.out}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _cmd_clear(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        clear_mission(conn, args.vehicle, args.timeout)
    print(f"vehicle {args.vehicle}: mission cleared")
    return EXIT_OK


def _cmd_simple(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        result = send_command(conn, args.vehicle, args.command, args.command_params, args.timeout)
    name = enum_name("MAV_CMD", args.command)
    if result != mav.MAV_RESULT_ACCEPTED:
        print(f"{PROG}: vehicle {args.vehicle} answered {name} with "
              f"{enum_name('MAV_RESULT', result)}", file=sys.stderr)
        return EXIT_FAILURE
    print(f"vehicle {args.vehicle}: {name} accepted")
    return EXIT_OK


def _cmd_start(args: argparse.Namespace) -> int:
    comms = args.comms  # argparse ran arg.comms on the default too
    mode, rate_hz = comms.mode_id, comms.rate_hz
    with contextlib.ExitStack() as stack:
        conns = {vid: stack.enter_context(_vehicle_link(args, vid)) for vid in args.vehicles}
        if args.at is not None:
            start_s = args.at
        else:
            delay_s = DEFAULT_START_IN_S if args.in_s is None else args.in_s
            start_s = fleet_start_time_s(conns, delay_s, args.timeout)
        print(f"start time {start_s:.3f} s on the shared clock, "
              f"comms {enum_name('MEDUSA_COMMS_MODE', mode)}"
              + (f" at {rate_hz:g} Hz" if mode == mav.MEDUSA_COMMS_MODE_PERIODIC else ""))
        results = coop_start_results(conns, start_s, args.formation_speed, mode, rate_hz, args.timeout)
    failed = []
    for vid, result in results.items():
        if isinstance(result, GcsError):
            failed.append(f"vehicle {vid}: {result}")
        elif result != mav.MAV_RESULT_ACCEPTED:
            failed.append(f"vehicle {vid}: MAV_CMD_MEDUSA_COOP_START {enum_name('MAV_RESULT', result)}")
        else:
            print(f"vehicle {vid}: MAV_CMD_MEDUSA_COOP_START accepted")
    for line in failed:
        print(f"{PROG}: {line}", file=sys.stderr)
    return EXIT_FAILURE if failed else EXIT_OK


def _cmd_param_set(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        value = set_param(conn, args.vehicle, args.name, args.value, args.timeout)
    print(f"vehicle {args.vehicle}: {args.name} = {value:.9g}")
    return EXIT_OK


def _cmd_param_get(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        value = get_param(conn, args.vehicle, args.name, args.timeout)
    sys.stdout.write(format_param_file([(args.name, value)]))
    return EXIT_OK


def _cmd_param_save(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        params = fetch_params(conn, args.vehicle, args.timeout)
    text = format_param_file(values_of(sorted(params.values(), key=lambda p: p.name)))
    try:
        write_atomic(args.file, text)
    except OSError as exc:
        raise UsageError(f"cannot write {args.file}: {exc}") from None
    print(f"vehicle {args.vehicle}: saved {len(params)} parameters to {args.file}")
    return EXIT_OK


def _cmd_param_load(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise UsageError(f"{args.file}: no such parameter file")
    try:
        wanted = read_param_file(path)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise UsageError(f"{args.file}: {exc}") from None
    failures: list[str] = []
    changed = unchanged = 0
    with _vehicle_link(args, args.vehicle) as conn:
        params = fetch_params(conn, args.vehicle, args.timeout)
        for name, value in wanted:
            current: ParamValue | None = params.get(name)
            if current is None:
                failures.append(f"{name}: the vehicle has no such parameter")
                continue
            if param_equal(current, value):
                unchanged += 1
                continue
            try:
                set_param(conn, args.vehicle, name, value, args.timeout, current=current)
                changed += 1
            except GcsError as exc:  # report every failure, keep loading the rest
                failures.append(str(exc))
    print(f"vehicle {args.vehicle}: {changed} set, {unchanged} unchanged, {len(failures)} failed")
    for line in failures:
        print(f"{PROG}: {line}", file=sys.stderr)
    return EXIT_FAILURE if failures else EXIT_OK



def _cmd_ftp_ls(args: argparse.Namespace) -> int:
    with _vehicle_link(args, args.vehicle) as conn:
        entries = VehicleFtp(conn, args.vehicle, args.timeout).list(args.path)
    for e in entries:
        print(f"{'<dir>' if e.is_dir else e.size_bytes:>12}  {e.name}{'/' if e.is_dir else ''}")
    return EXIT_OK


def _cmd_ftp_get(args: argparse.Namespace) -> int:
    local = Path(args.local)
    if local.is_dir():
        local = local / Path(args.remote).name
    if not local.parent.is_dir():
        raise UsageError(f"{args.local}: no such local directory {local.parent}")
    with _vehicle_link(args, args.vehicle) as conn:
        try:
            size = VehicleFtp(conn, args.vehicle, args.timeout).get(args.remote, local)
        except OSError as exc:
            raise UsageError(f"cannot write {local}: {exc}") from None
    print(f"vehicle {args.vehicle}: {args.remote} -> {local} ({size} bytes)")
    return EXIT_OK


def _cmd_ftp_put(args: argparse.Namespace) -> int:
    if not os.path.isfile(args.local):
        raise UsageError(f"{args.local}: no such file")
    with _vehicle_link(args, args.vehicle) as conn:
        size = VehicleFtp(conn, args.vehicle, args.timeout).put(Path(args.local), args.remote)
    print(f"vehicle {args.vehicle}: {args.local} -> {args.remote} ({size} bytes)")
    return EXIT_OK


# --------------------------------------------------------------------------- main


def main(argv: Sequence[str] | None = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(arg.join_negative_values(raw))
    except SystemExit as exc:  # argparse has printed the usage error (or the help)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GcsError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
