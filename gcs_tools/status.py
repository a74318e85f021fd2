"""The ground tool's live fleet view: ``python -m gcs_tools.mission status ...``.

Reads:  the vehicles' telemetry on --listen (default 127.0.0.1:14550, where every vehicle
        streams HEARTBEAT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, MISSION_CURRENT,
        SYS_STATUS, STATUSTEXT, MEDUSA_COORD_STATE, MEDUSA_MODEM_STATUS and
        MEDUSA_OPTICAL_STATUS at 1 Hz or faster), signed or not.
Writes: a table on stdout, redrawn every STATUS_REDRAW_S (or once, with --once); it never
        sends anything.
Parameters: --vehicles, --listen, --once, --duration, --timeout, --signing-key,
        --source-system (see ``gcs_tools.mission``) and the STATUS_* constants below.

This is a ground tool: it waits on the wall clock.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from gcs_tools.cli_args import EXIT_FAILURE, EXIT_OK, PROG, UsageError
from gcs_tools.client.core import SOURCE_COMPONENT, enum_name
from messages import dialect
from messages.ports import GCS_PORT, LOOPBACK_HOST, PORT_MAX
from messages.units import DEG_E7_PER_DEG

mav = dialect.load()

DEFAULT_LISTEN = f"{LOOPBACK_HOST}:{GCS_PORT}"
STATUS_REDRAW_S = 1.0
#: status --once: after every vehicle is heard, how long to wait for all of STATUS_TELEMETRY
#: from each before printing anyway (vehicles stream each kind at 1 Hz or faster), s.
STATUS_ONCE_FILL_S = 1.0
STATUS_TELEMETRY = frozenset(("HEARTBEAT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                              "MISSION_CURRENT", "SYS_STATUS"))
#: Longest single wait of the status loop, so redraws and deadlines stay on time, s.
STATUS_POLL_S = 0.1
STATUS_TEXT_MAX_CHARS = 40
CM_PER_M = 100.0
UINT16_MAX = 65535
BYTES_PER_KB = 1000.0
_CLEAR_SCREEN = "\x1b[H\x1b[2J"


@dataclass
class _Telemetry:
    heard_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    north_m: float | None = None
    east_m: float | None = None
    speed_m_s: float | None = None
    mission_seq: int | None = None
    mission_total: int | None = None
    armed: bool | None = None
    state: str | None = None
    health: str | None = None
    text: str | None = None
    gamma: float | None = None   # cooperative path progress (MEDUSA_COORD_STATE)
    modem_queue: int | None = None  # acoustic modem transmit queue (MEDUSA_MODEM_STATUS)
    modem_dropped: int | None = None
    optical_partner: int | None = None  # optical head and bulk link (MEDUSA_OPTICAL_STATUS)
    align_state: str | None = None
    optical_link_up: bool | None = None
    optical_power_dbm: float | None = None
    bulk_rx_bytes: int | None = None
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
        elif kind == "MEDUSA_OPTICAL_STATUS":
            t.optical_partner, t.optical_link_up, t.bulk_rx_bytes = msg.partner, bool(msg.link_up), msg.bytes_rx
            state = mav.enums["MEDUSA_ALIGN_STATE"].get(msg.align_state)
            t.align_state = state.name.removeprefix("MEDUSA_ALIGN_STATE_") if state else str(msg.align_state)
            t.optical_power_dbm = msg.rx_power if math.isfinite(msg.rx_power) else None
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
                f"{'health':>6} {'optical':>11} {'link':>4} {'opt_dbm':>7} {'bulk_kB':>8} {'age_s':>7}  text")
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
            optical = None if t.optical_partner is None else (
                f"{t.optical_partner}:{t.align_state}" if t.optical_partner else "none")
            link = None if t.optical_link_up is None else ("up" if t.optical_link_up else "down")
            bulk_kb = None if t.bulk_rx_bytes is None else t.bulk_rx_bytes / BYTES_PER_KB
            rows.append(" ".join([
                f"{sid:>3}", _cell(t.lat_deg, ".7f", 11), _cell(t.lon_deg, ".7f", 11),
                _cell(t.north_m, ".2f", 8), _cell(t.east_m, ".2f", 8),
                _cell(t.speed_m_s, ".2f", 9), _cell(item, "", 9), _cell(t.gamma, ".4f", 7),
                _cell(None if t.modem_queue is None else f"{t.modem_queue}/{t.modem_dropped}", "", 7),
                _cell(armed, "", 7),
                _cell(t.state, "", 11), _cell(t.health, "", 6), _cell(optical, "", 11), _cell(link, "", 4),
                _cell(t.optical_power_dbm, ".1f", 7), _cell(bulk_kb, ".1f", 8), f"{age:>7}"]) + f"  {text}")
        return "\n".join(rows) + "\n"


def _draw(status: FleetStatus, now_s: float, clear: bool) -> None:
    sys.stdout.write((_CLEAR_SCREEN if clear else "") + status.table(now_s))
    sys.stdout.flush()


def run_status(args: argparse.Namespace) -> int:
    """The status command: listen, keep the latest of each vehicle, draw the table."""
    listen = args.listen.removeprefix("udpin:")
    host, _, port = listen.rpartition(":")
    if not host or not port.isdigit() or int(port) > PORT_MAX:
        raise UsageError(f"--listen must be HOST:PORT, got {args.listen!r}")
    key = args.signing_key  # bytes: the common options' type parsed it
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
    all_heard_at: float | None = None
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
