"""Ground side of the MAVLink command protocol (https://mavlink.io/en/services/command.html),
and what the fleet's cooperative start builds on it.

Reads:  COMMAND_ACKs and the messages asked for with MAV_CMD_REQUEST_MESSAGE (SYSTEM_TIME,
        AUTOPILOT_VERSION, or telemetry carrying time_boot_ms) on ``conn``.
Writes: COMMAND_LONG to the vehicle on ``conn``; nothing on disk.
Parameters: ``timeout_s``, the budget of one protocol step (see :mod:`gcs_tools.client.core`).

COMMAND_LONG is resent with confirmation + 1 until its COMMAND_ACK; after
MAV_RESULT_IN_PROGRESS the step restarts without resending.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from gcs_tools.client.core import (
    DEFAULT_TIMEOUT_S,
    FLOAT32_MAX,
    TARGET_COMPONENT,
    GcsError,
    Peer,
    enum_name,
    mav,
)
from messages.units import MS_PER_S

#: COMMAND_LONG.confirmation is a uint8: resends past 255 keep sending 255.
_CONFIRMATION_MAX = 255
#: COMMAND_LONG carries seven parameters.
_COMMAND_PARAMS = 7


def _pairs(conns: Mapping[int, Any] | Iterable[tuple[int, Any]]) -> list[tuple[int, Any]]:
    """(system id, connection) pairs from a mapping or an iterable of pairs."""
    return list(conns.items()) if isinstance(conns, Mapping) else list(conns)


def _command_params(params: Sequence[float]) -> list[float]:
    values = [float(p) for p in params]
    if len(values) > _COMMAND_PARAMS:
        raise GcsError(f"a command has at most {_COMMAND_PARAMS} parameters, got {len(values)}")
    for v in values:
        if math.isfinite(v) and abs(v) > FLOAT32_MAX:
            raise GcsError(f"command parameter {v} does not fit a float32")
    return values + [0.0] * (_COMMAND_PARAMS - len(values))


def send_command(conn: Any, system_id: int, command: int, params: Sequence[float] = (),
                 timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
    """COMMAND_LONG until its COMMAND_ACK; returns the final MAV_RESULT.  GcsError on timeout."""
    peer = Peer(conn, system_id, timeout_s)
    p = _command_params(params)
    peer.drain()

    def send(attempt: int) -> None:
        conn.mav.command_long_send(system_id, TARGET_COMPONENT, command,
                                   min(attempt, _CONFIRMATION_MAX), *p)

    def is_ack(msg: Any) -> bool:
        return msg.command == command

    what = f"{enum_name('MAV_CMD', command)} (COMMAND_LONG)"
    ack = peer.request(send, ["COMMAND_ACK"], is_ack, what)
    while ack.result == mav.MAV_RESULT_IN_PROGRESS:
        # The command arrived and runs: wait for its final ACK, no more resends.
        ack = peer.recv(["COMMAND_ACK"], peer.now_s() + peer.timeout_s, is_ack)
        if ack is None:
            raise peer.error(f"the final COMMAND_ACK of {what} after MAV_RESULT_IN_PROGRESS")
    return int(ack.result)


def request_message(peer: Peer, message_id: int, types: Sequence[str],
                     accept: Callable[[Any], bool], what: str) -> Any:
    """MAV_CMD_REQUEST_MESSAGE until a message of ``types`` arrives; stops early on a refusal."""
    conn, system_id = peer.conn, peer.system_id
    deadline = peer.now_s() + peer.timeout_s
    attempt = 0
    refusal: int | None = None

    def wanted(msg: Any) -> bool:
        if msg.get_type() == "COMMAND_ACK":
            return msg.command == mav.MAV_CMD_REQUEST_MESSAGE
        return accept(msg)

    while True:
        if refusal is None:
            conn.mav.command_long_send(system_id, TARGET_COMPONENT, mav.MAV_CMD_REQUEST_MESSAGE,
                                       min(attempt, _CONFIRMATION_MAX), message_id, 0, 0, 0, 0, 0, 0)
            attempt += 1
        msg = peer.recv(list(types) + ["COMMAND_ACK"],
                        min(deadline, peer.now_s() + peer.resend_s), wanted)
        if msg is not None and msg.get_type() != "COMMAND_ACK":
            return msg
        if msg is not None and msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
            refusal = msg.result  # keep listening: telemetry may still carry what we need
        if peer.now_s() >= deadline:
            err = peer.error(what)
            if refusal is not None:
                err = GcsError(f"{err} (MAV_CMD_REQUEST_MESSAGE: {enum_name('MAV_RESULT', refusal)})")
            raise err


def read_boot_time_ms(conn: Any, system_id: int, timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
    """The vehicle's time_boot_ms: from SYSTEM_TIME (asked with MAV_CMD_REQUEST_MESSAGE) or any
    telemetry message carrying time_boot_ms, whichever comes first."""
    peer = Peer(conn, system_id, timeout_s)
    peer.drain()
    types = ["SYSTEM_TIME", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
             "MEDUSA_COORD_STATE"]
    msg = request_message(peer, mav.MAVLINK_MSG_ID_SYSTEM_TIME, types, lambda m: True,
                           "a request for SYSTEM_TIME (time_boot_ms)")
    return int(msg.time_boot_ms)


def fleet_start_time_s(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], delay_s: float,
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> float:
    """max over the vehicles of their boot clock, plus ``delay_s``: a common start time, s.

    conns: system id -> connection (or (id, connection) pairs).  The clocks are read one
    after the other, so the max is the freshest reading."""
    pairs = _pairs(conns)
    if not pairs:
        raise GcsError("no vehicles given")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise GcsError(f"start delay must be >= 0 s, got {delay_s}")
    latest_ms = max(read_boot_time_ms(c, sid, timeout_s) for sid, c in pairs)
    return latest_ms / MS_PER_S + delay_s


def _coop_params(start_time_s: float, formation_speed: float, comms_mode: int,
                 periodic_rate_hz: float) -> list[float]:
    if not (math.isfinite(start_time_s) and start_time_s >= 0.0):
        raise GcsError(f"start time must be >= 0 s, got {start_time_s}")
    if not (math.isfinite(formation_speed) and formation_speed >= 0.0):
        raise GcsError(f"formation speed must be >= 0 1/s, got {formation_speed}")
    if comms_mode not in mav.enums["MEDUSA_COMMS_MODE"] or comms_mode == mav.MEDUSA_COMMS_MODE_ENUM_END:
        raise GcsError(f"unknown MEDUSA_COMMS_MODE {comms_mode}")
    if comms_mode == mav.MEDUSA_COMMS_MODE_PERIODIC:
        if not (math.isfinite(periodic_rate_hz) and periodic_rate_hz > 0.0):
            raise GcsError(f"periodic comms need a rate > 0 Hz, got {periodic_rate_hz}")
    else:
        periodic_rate_hz = 0.0  # ignored by the vehicles in the other modes
    return [start_time_s, formation_speed, float(comms_mode), periodic_rate_hz]


def coop_start_results(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], start_time_s: float,
                       formation_speed: float = 0.0,
                       comms_mode: int = mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
                       periodic_rate_hz: float = 0.0, timeout_s: float = DEFAULT_TIMEOUT_S,
                       ) -> dict[int, int | GcsError]:
    """MAV_CMD_MEDUSA_COOP_START to every vehicle; its MAV_RESULT, or the GcsError, per id."""
    params = _coop_params(start_time_s, formation_speed, comms_mode, periodic_rate_hz)
    results: dict[int, int | GcsError] = {}
    for system_id, conn in _pairs(conns):
        try:
            results[system_id] = send_command(conn, system_id, mav.MAV_CMD_MEDUSA_COOP_START,
                                              params, timeout_s)
        except GcsError as exc:  # the others still get the command
            results[system_id] = exc
    return results


def coop_start(conns: Mapping[int, Any] | Iterable[tuple[int, Any]], start_time_s: float, formation_speed: float = 0.0,
               comms_mode: int = mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
               periodic_rate_hz: float = 0.0, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
    """Start the cooperative mission on every vehicle (conns: system id -> connection, or
    (id, connection) pairs) at
    ``start_time_s`` on the shared clock (0 = now).  GcsError naming every vehicle that did not
    answer or accept; all vehicles are tried first."""
    results = coop_start_results(conns, start_time_s, formation_speed, comms_mode,
                                 periodic_rate_hz, timeout_s)
    failures = [f"vehicle {sid}: {r}" if isinstance(r, GcsError)
                else f"vehicle {sid}: {enum_name('MAV_RESULT', r)}"
                for sid, r in results.items()
                if isinstance(r, GcsError) or r != mav.MAV_RESULT_ACCEPTED]
    if failures:
        raise GcsError("MAV_CMD_MEDUSA_COOP_START failed: " + "; ".join(failures))
