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
Common options: --host 127.0.0.1 --port-base 14600 (vehicle i at port-base + i, udpout)
  --timeout S (budget of one protocol step) --signing-key HEX|FILE --source-system 255.

Reads:  QGC WPL 110 mission files, MAVProxy ``.param`` files, the vehicles' MAVLink replies,
        telemetry on --listen (default 127.0.0.1:14550).
Writes: mission files (plan, download --out), ``.param`` files (param save), results and
        tables on stdout, errors on stderr.  Exit 0 on success, 1 when a vehicle does not
        answer, refuses or holds something else than was sent, 2 on bad input.
Parameters: the command-line options; defaults are the DEFAULT_* constants below.

The library functions the fleet launcher calls (upload_mission, download_mission,
send_command, coop_start, set_param, get_param, GcsError, ...) live in
gcs_tools.mavlink_client and are re-exported here.  This is a ground tool: wall-clock waits
are fine.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

from autopilot.mission.geo import DEFAULT_ORIGIN, GeodeticOrigin
from autopilot.mission.wpl import MissionItem, format_wpl, read_wpl, write_wpl
from autopilot.params import format_param_file, read_param_file
from gcs_tools.mavlink_client import (
    DEFAULT_HOST, DEFAULT_PORT_BASE, DEFAULT_SOURCE_SYSTEM, DEFAULT_TIMEOUT_S, DEG_E7_PER_DEG,
    PORT_MAX, SOURCE_COMPONENT, GcsError, ParamRejected, ParamValue, clear_mission, coop_start,
    coop_start_results, download_mission, enum_name, fetch_params, fleet_start_time_s,
    get_param, param_equal, read_param, send_command, set_param, upload_mission, values_of,
    vehicle_connection, verify_mission,
)
from gcs_tools.survey import write_formation_missions
from messages import dialect

mav = dialect.load()

__all__ = [
    "GcsError", "ParamRejected", "upload_mission", "download_mission", "verify_mission",
    "clear_mission", "send_command", "coop_start", "coop_start_results", "fleet_start_time_s",
    "set_param", "get_param", "read_param", "fetch_params", "vehicle_connection", "FleetStatus",
    "main",
]

PROG = "python -m gcs_tools.mission"
DEFAULT_LISTEN = "127.0.0.1:14550"
#: Default lead time of ``start`` on the vehicles' shared clock, s.
DEFAULT_START_IN_S = 5.0
#: Lateral spacing of the default formation offsets (centred on the reference path), m.
DEFAULT_FORMATION_SPACING_M = 3.0
DEFAULT_LEGS = 4
DEFAULT_LEG_LENGTH_M = 100.0
DEFAULT_LANE_SPACING_M = 20.0
DEFAULT_TURN_RADIUS_M = 10.0
DEFAULT_SPEED_M_S = 0.5
STATUS_REDRAW_S = 1.0
#: status --once: after every vehicle is heard, how long to wait for all of STATUS_TELEMETRY
#: from each before printing anyway (vehicles stream each kind at 1 Hz or faster), s.
STATUS_ONCE_FILL_S = 1.0
STATUS_TELEMETRY = frozenset(("HEARTBEAT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                              "MISSION_CURRENT", "SYS_STATUS"))
#: Longest single wait of the status loop, so redraws and deadlines stay on time, s.
STATUS_POLL_S = 0.1
STATUS_TEXT_MAX_CHARS = 40
SIGNING_KEY_BYTES = 32
EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130
CM_PER_M = 100.0
MS_PER_S = 1000.0
UINT16_MAX = 65535
_CLEAR_SCREEN = "\x1b[H\x1b[2J"
# Options whose value may start with '-' (a negative offset or latitude), which argparse
# would otherwise take for an option.
_NEGATIVE_VALUE_OPTIONS = ("--offsets", "--origin")

COMMS_MODES = {
    "state": mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
    "time": mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED,
    "continuous": mav.MEDUSA_COMMS_MODE_CONTINUOUS,
    "periodic": mav.MEDUSA_COMMS_MODE_PERIODIC,
}


class UsageError(Exception):
    """Bad input from the user: a missing or malformed file, a bad option value."""


# --------------------------------------------------------------------------- argument parsing


def _vehicle_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"unknown vehicle {text!r}: ids are integers 1..255") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"unknown vehicle {value}: ids are 1..255")
    return value


def _vehicle_list(text: str) -> list[int]:
    ids = [_vehicle_id(t.strip()) for t in text.split(",") if t.strip()]
    if not ids:
        raise argparse.ArgumentTypeError("expected vehicle ids like 1,2,3")
    if len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"vehicle ids repeat in {text!r}")
    return ids


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _non_negative(text: str) -> float:
    value = _finite(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _float_list(text: str) -> list[float]:
    return [_finite(t.strip()) for t in text.split(",") if t.strip()]


def _origin(text: str) -> GeodeticOrigin:
    parts = _float_list(text)
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}")
    try:
        return GeodeticOrigin(parts[0], parts[1])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _comms(text: str) -> tuple[int, float]:
    """'state' | 'time' | 'continuous' | 'periodic:HZ' -> (MEDUSA_COMMS_MODE, rate Hz)."""
    name, _, rate = text.partition(":")
    if name not in COMMS_MODES:
        raise argparse.ArgumentTypeError(f"--comms must be state, time, periodic:HZ or continuous, got {text!r}")
    if name == "periodic":
        if not rate:
            raise argparse.ArgumentTypeError("periodic comms need a rate: periodic:HZ")
        return COMMS_MODES[name], _positive(rate)
    if rate:
        raise argparse.ArgumentTypeError(f"only periodic takes a rate, got {text!r}")
    return COMMS_MODES[name], 0.0


def _source_system(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"source system must be 1..255, got {value}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= PORT_MAX:
        raise argparse.ArgumentTypeError(f"port must be 0..{PORT_MAX}, got {value}")
    return value


def signing_key(text: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from 64 hex digits, or a file holding them (or 32 raw bytes)."""
    hex_key = re.compile(r"[0-9a-fA-F]{%d}" % (2 * SIGNING_KEY_BYTES))
    if hex_key.fullmatch(text.strip()):
        return bytes.fromhex(text.strip())
    try:
        data = Path(text).read_bytes()
    except OSError as exc:
        raise UsageError(f"--signing-key {text!r} is neither {2 * SIGNING_KEY_BYTES} hex digits "
                         f"nor a readable file ({exc.strerror})") from None
    if len(data) == SIGNING_KEY_BYTES:
        return data
    stripped = data.strip()
    if hex_key.fullmatch(stripped.decode("ascii", "replace")):
        return bytes.fromhex(stripped.decode("ascii"))
    raise UsageError(f"signing key file {text!r} must hold {2 * SIGNING_KEY_BYTES} hex digits "
                     f"or {SIGNING_KEY_BYTES} raw bytes")


def _join_negative_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in _NEGATIVE_VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--host", default=DEFAULT_HOST, help="vehicles' address (default %(default)s)")
    common.add_argument("--port-base", type=_port, default=DEFAULT_PORT_BASE,
                        help="vehicle i answers on UDP port-base + i (default %(default)s)")
    common.add_argument("--timeout", type=_positive, default=DEFAULT_TIMEOUT_S,
                        help="budget of one protocol step, s (default %(default)s)")
    common.add_argument("--signing-key", help="MAVLink 2 signing key: 64 hex digits or a file")
    common.add_argument("--source-system", type=_source_system, default=DEFAULT_SOURCE_SYSTEM,
                        help="our MAVLink system id (default %(default)s)")
    one = argparse.ArgumentParser(add_help=False, parents=[common])
    one.add_argument("--vehicle", type=_vehicle_id, required=True, help="vehicle (system) id")

    parser = argparse.ArgumentParser(prog=PROG, description="Ground control for the MEDUSA fleet over MAVLink.")
    sub = parser.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", parents=[common], help="write lawnmower missions, one per vehicle")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--vehicles", type=int, required=True, help="number of vehicles")
    p.add_argument("--offsets", type=_float_list,
                   help=f"lateral offsets, m, right of travel (default: {DEFAULT_FORMATION_SPACING_M:g} m apart, centred)")
    p.add_argument("--legs", type=int, default=DEFAULT_LEGS)
    p.add_argument("--leg-length", type=_positive, default=DEFAULT_LEG_LENGTH_M, help="m")
    p.add_argument("--lane-spacing", type=_positive, default=DEFAULT_LANE_SPACING_M, help="m")
    p.add_argument("--turn-radius", type=_positive, default=DEFAULT_TURN_RADIUS_M, help="m")
    p.add_argument("--speed", type=_positive, default=DEFAULT_SPEED_M_S, help="m/s")
    p.add_argument("--heading-deg", type=_finite, default=0.0, help="first leg's heading, deg")
    p.add_argument("--first-turn", choices=("right", "left"), default="right")
    p.add_argument("--origin", type=_origin, default=DEFAULT_ORIGIN, help="LAT,LON of the start, deg")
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
    p.add_argument("--vehicles", type=_vehicle_list, required=True, help="ids, e.g. 1,2,3")
    when = p.add_mutually_exclusive_group()
    when.add_argument("--at", type=_non_negative, help="start time on the shared clock, s (0: now)")
    when.add_argument("--in", dest="in_s", type=_non_negative,
                      help=f"start this long after the latest vehicle clock, s (default {DEFAULT_START_IN_S:g})")
    p.add_argument("--formation-speed", type=_non_negative, default=0.0,
                   help="formation speed u_L, 1/s (0: the vehicles derive it)")
    p.add_argument("--comms", type=_comms, default="state",
                   help="state | time | periodic:HZ | continuous (default state)")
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
    q.add_argument("value", type=_finite)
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
    p.add_argument("--vehicles", type=_vehicle_list, required=True, help="ids, e.g. 1,2,3")
    p.add_argument("--listen", default=DEFAULT_LISTEN,
                   help="where the vehicles stream telemetry, HOST:PORT (default %(default)s)")
    p.add_argument("--once", action="store_true",
                   help="print one table once every vehicle is heard (exit 1 naming the silent ones at --timeout)")
    p.add_argument("--duration", type=_positive, help="stop after this long, s")
    p.set_defaults(func=_cmd_status)
    return parser


# --------------------------------------------------------------------------- links


@contextlib.contextmanager
def _vehicle_link(args: argparse.Namespace, vehicle_id: int) -> Iterator[Any]:
    """udpout connection to vehicle ``vehicle_id`` from the common options, closed after."""
    try:
        host = socket.gethostbyname(args.host)
    except OSError:
        raise UsageError(f"cannot resolve host {args.host!r}") from None
    key = signing_key(args.signing_key) if args.signing_key else None
    try:
        conn = vehicle_connection(vehicle_id, host, args.port_base, args.source_system, key)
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
            first_turn=args.first_turn, origin=args.origin)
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
    mode, rate_hz = args.comms  # argparse ran _comms on the default too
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
        Path(args.file).write_text(text)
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
            current: Optional[ParamValue] = params.get(name)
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


# --------------------------------------------------------------------------- status


@dataclass
class _Telemetry:
    heard_s: Optional[float] = None
    lat_deg: Optional[float] = None
    lon_deg: Optional[float] = None
    north_m: Optional[float] = None
    east_m: Optional[float] = None
    speed_m_s: Optional[float] = None
    mission_seq: Optional[int] = None
    mission_total: Optional[int] = None
    armed: Optional[bool] = None
    state: Optional[str] = None
    health: Optional[str] = None
    text: Optional[str] = None
    gamma: Optional[float] = None   # cooperative path progress (MEDUSA_COORD_STATE)
    modem_queue: Optional[int] = None  # acoustic modem transmit queue (MEDUSA_MODEM_STATUS)
    modem_dropped: Optional[int] = None
    kinds: set[str] = field(default_factory=set)


def _cell(value: Any, spec: str, width: int) -> str:
    return format("-" if value is None else format(value, spec), f">{width}")


class FleetStatus:
    """Latest telemetry of each watched vehicle, and its table.  Times are the caller's, s."""

    def __init__(self, system_ids: Sequence[int]) -> None:
        self.vehicles = {sid: _Telemetry() for sid in system_ids}

    def update(self, msg: Any, now_s: float) -> bool:
        """Take in one message; True if it came from a watched vehicle."""
        t = self.vehicles.get(msg.get_srcSystem()) if hasattr(msg, "get_srcSystem") else None
        if t is None:
            return False
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == mav.MAV_TYPE_GCS:
                return False  # another ground station using the vehicle's id is not it
            t.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            t.state = enum_name("MAV_STATE", msg.system_status).removeprefix("MAV_STATE_")
        elif kind == "GLOBAL_POSITION_INT":
            t.lat_deg, t.lon_deg = msg.lat / DEG_E7_PER_DEG, msg.lon / DEG_E7_PER_DEG
            t.speed_m_s = math.hypot(msg.vx, msg.vy) / CM_PER_M
        elif kind == "LOCAL_POSITION_NED":
            t.north_m, t.east_m = msg.x, msg.y
            t.speed_m_s = math.hypot(msg.vx, msg.vy)
        elif kind == "MISSION_CURRENT":
            t.mission_seq, t.mission_total = msg.seq, msg.total
        elif kind == "SYS_STATUS":
            faulty = msg.onboard_control_sensors_enabled & ~msg.onboard_control_sensors_health
            t.health = "FAULT" if faulty else "ok"
        elif kind == "STATUSTEXT":
            t.text = msg.text
        elif kind == "MEDUSA_COORD_STATE":
            t.gamma = msg.gamma
        elif kind == "MEDUSA_MODEM_STATUS":
            t.modem_queue, t.modem_dropped = msg.tx_queue_len, msg.tx_dropped
        elif kind == "BAD_DATA":
            return False
        t.kinds.add(kind)
        t.heard_s = now_s
        return True

    def silent(self) -> list[int]:
        return [sid for sid, t in self.vehicles.items() if t.heard_s is None]

    def complete(self) -> bool:
        """Every vehicle has sent every kind of telemetry the table shows."""
        return all(STATUS_TELEMETRY <= t.kinds for t in self.vehicles.values())

    def table(self, now_s: float) -> str:
        head = (f"{'id':>3} {'lat_deg':>11} {'lon_deg':>11} {'north_m':>8} {'east_m':>8} "
                f"{'speed_m_s':>9} {'item':>9} {'gamma':>7} {'modem_q':>7} {'armed':>7} {'state':>11} "
                f"{'health':>6} {'age_s':>7}  text")
        rows = [head]
        for sid, t in self.vehicles.items():
            if t.mission_seq is None:
                item = None
            elif t.mission_total == UINT16_MAX:
                item = f"{t.mission_seq}/none"  # MISSION_CURRENT: no mission on the vehicle
            elif not t.mission_total:
                item = f"{t.mission_seq}/?"  # total 0: not supported by the vehicle
            else:
                item = f"{t.mission_seq}/{t.mission_total}"
            armed = None if t.armed is None else ("ARMED" if t.armed else "disarmed")
            age = "no link" if t.heard_s is None else f"{now_s - t.heard_s:.1f}"
            text = (t.text or "")[:STATUS_TEXT_MAX_CHARS]
            rows.append(" ".join([
                f"{sid:>3}", _cell(t.lat_deg, ".7f", 11), _cell(t.lon_deg, ".7f", 11),
                _cell(t.north_m, ".2f", 8), _cell(t.east_m, ".2f", 8),
                _cell(t.speed_m_s, ".2f", 9), _cell(item, "", 9), _cell(t.gamma, ".4f", 7),
                _cell(None if t.modem_queue is None else f"{t.modem_queue}/{t.modem_dropped}", "", 7),
                _cell(armed, "", 7),
                _cell(t.state, "", 11), _cell(t.health, "", 6), f"{age:>7}"]) + f"  {text}")
        return "\n".join(rows) + "\n"


def _draw(status: FleetStatus, now_s: float, clear: bool) -> None:
    sys.stdout.write((_CLEAR_SCREEN if clear else "") + status.table(now_s))
    sys.stdout.flush()


def _cmd_status(args: argparse.Namespace) -> int:
    listen = args.listen.removeprefix("udpin:")
    host, _, port = listen.rpartition(":")
    if not host or not port.isdigit() or int(port) > PORT_MAX:
        raise UsageError(f"--listen must be HOST:PORT, got {args.listen!r}")
    key = signing_key(args.signing_key) if args.signing_key else None
    try:
        conn = dialect.connection(f"udpin:{listen}", source_system=args.source_system,
                                  source_component=SOURCE_COMPONENT)
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot listen on {listen}: {exc}") from None
    if key is not None:
        # A listener never sends, so its own signing clock only sets the window in which a new
        # stream's first timestamp is accepted (one minute behind ours).  The vehicles' clocks
        # are simulated and may lag the wall clock until a GCS talks to them: start ours at 0
        # so their signed telemetry is accepted; each stream must still move forward.
        conn.setup_signing(key, sign_outgoing=False, initial_timestamp=0)
    status = FleetStatus(args.vehicles)
    clear = sys.stdout.isatty() and not args.once
    start = time.monotonic()
    all_heard_at: Optional[float] = None
    next_draw = start + STATUS_REDRAW_S
    try:
        while True:
            now = time.monotonic()
            if args.once:
                if all_heard_at is None and not status.silent():
                    all_heard_at = now
                if all_heard_at is not None and (
                        status.complete() or now >= all_heard_at + STATUS_ONCE_FILL_S
                        or now >= start + args.timeout):
                    _draw(status, now, clear=False)
                    return EXIT_OK
                if now >= start + args.timeout:
                    _draw(status, now, clear=False)
                    silent = ", ".join(str(s) for s in status.silent())
                    print(f"{PROG}: no telemetry on {listen} within {args.timeout:g} s from "
                          f"vehicle(s) {silent}", file=sys.stderr)
                    return EXIT_FAILURE
            else:
                if args.duration is not None and now >= start + args.duration:
                    _draw(status, now, clear)
                    return EXIT_OK
                if now >= next_draw:
                    _draw(status, now, clear)
                    next_draw += STATUS_REDRAW_S
            msg = conn.recv_match(blocking=True, timeout=STATUS_POLL_S)
            if msg is not None:
                status.update(msg, time.monotonic())
    finally:
        conn.close()


# --------------------------------------------------------------------------- main


def main(argv: Optional[Sequence[str]] = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(_join_negative_values(raw))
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
