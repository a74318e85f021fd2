"""The ground client's link to one vehicle: what every MAVLink protocol module shares.

Reads:  replies from the vehicle on ``conn`` (a pymavlink connection from
        ``messages.dialect.connection``, udpout to the vehicle); only those whose header
        system id is the vehicle's and, where the message has one, whose target system is 0
        or ours.  STATUSTEXTs from the vehicle are kept, so that an error can quote the last.
Writes: one GCS HEARTBEAT when a connection opens (:func:`vehicle_connection`); the
        protocol modules send their requests through :class:`Peer`.
Parameters: ``timeout_s`` of every protocol call is the budget of ONE protocol step (one
        expected reply): within it the request is sent up to 1 + RESEND_RETRIES times, evenly
        spaced, as the MAVLink services ask (resend on timeout, about 5 retries).  A step
        that gets no reply raises GcsError naming the vehicle, the step and the last
        STATUSTEXT it sent.

This is a ground tool: it waits on the wall clock (time.monotonic, through
:func:`monotonic_s`, which tests may replace with a clock of their own). A thread may run
on a clock of its own instead (:func:`thread_clock`): the SITL launcher's ground station
measures its waits in simulated time that way, while other threads keep the wall clock.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from messages.dialect import MAVLINK_ID_MAX, SOURCE_SYSTEM_MIN, load
from messages.dialect import connection as mav_connection
from messages.ports import LOOPBACK_HOST, MAVLINK_PORT_BASE, mavlink_port

mav = load()

#: Ground stations' usual MAVLink system id.
DEFAULT_SOURCE_SYSTEM = 255
SOURCE_COMPONENT = mav.MAV_COMP_ID_MISSIONPLANNER
#: Default budget of one protocol step (one expected reply), s.
DEFAULT_TIMEOUT_S = 3.0
#: Resends of a request within one step (the MAVLink services recommend 5 retries).
RESEND_RETRIES = 5
#: The component we address: the vehicle's autopilot.
TARGET_COMPONENT = mav.MAV_COMP_ID_AUTOPILOT1
#: Largest finite float32, the type of every float field of the protocols used here.
FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
#: Messages drained per drain() call at most, so a fast telemetry stream cannot stall us.
_DRAIN_MAX_MESSAGES = 10_000


class GcsError(Exception):
    """A vehicle did not answer, refused something, or the request cannot be sent."""


#: The clock a thread installed with thread_clock (an attribute ``clock``), if any.
_thread_state = threading.local()


def monotonic_s() -> float:
    """The clock every wait of the client is measured on, s: this thread's own clock if it
    installed one (:func:`thread_clock`), else the wall clock."""
    clock = getattr(_thread_state, "clock", None)
    return clock() if clock is not None else time.monotonic()


def thread_clock_s() -> Callable[[], float] | None:
    """The clock this thread installed with :func:`thread_clock`, or None."""
    return getattr(_thread_state, "clock", None)


@contextmanager
def thread_clock(clock: Callable[[], float]) -> Iterator[None]:
    """Within the block, this thread's client waits (and mavftp's timers, see
    gcs_tools.client.ftp) read ``clock`` (seconds) instead of the wall clock."""
    previous = getattr(_thread_state, "clock", None)
    _thread_state.clock = clock
    try:
        yield
    finally:
        _thread_state.clock = previous


def enum_name(enum: str, value: int) -> str:
    """The dialect's name of ``value`` in ``enum`` (e.g. MAV_RESULT_DENIED), else the number."""
    entry = mav.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def f32(value: float) -> float:
    """value as the float32 the wire carries (NaN stays NaN)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def same_float(a: float, b: float) -> bool:
    """Equal, with NaN equal to NaN (a NaN parameter is 'unused' in the mission protocol)."""
    return a == b or (math.isnan(a) and math.isnan(b))


def _valid_system_id(system_id: Any) -> bool:
    return (not isinstance(system_id, bool) and isinstance(system_id, int)
            and SOURCE_SYSTEM_MIN <= system_id <= MAVLINK_ID_MAX)


class Peer:
    """One vehicle on one connection: filtered receive, STATUSTEXT capture, resend timing."""

    def __init__(self, conn: Any, system_id: int, timeout_s: float) -> None:
        if not _valid_system_id(system_id):
            raise GcsError(f"vehicle id must be an int in {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}, "
                           f"got {system_id!r}")
        if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
            raise GcsError(f"timeout must be a positive number of seconds, got {timeout_s!r}")
        self.conn = conn
        self.system_id = system_id
        self.timeout_s = float(timeout_s)
        self.resend_s = self.timeout_s / (1 + RESEND_RETRIES)
        self.last_text: str | None = None
        self.own_system = conn.mav.srcSystem

    @staticmethod
    def now_s() -> float:
        return monotonic_s()

    def drain(self) -> None:
        """Drop replies left over from earlier exchanges (resends answered twice)."""
        for _ in range(_DRAIN_MAX_MESSAGES):
            msg = self.conn.recv_msg()
            if msg is None:
                return
            self._note_text(msg)

    def _note_text(self, msg: Any) -> None:
        if msg.get_type() == "STATUSTEXT" and msg.get_srcSystem() == self.system_id:
            self.last_text = msg.text

    def _for_us(self, msg: Any) -> bool:
        if msg.get_srcSystem() != self.system_id:
            return False
        target = getattr(msg, "target_system", 0)
        return target in (0, self.own_system)

    def recv(self, types: Sequence[str], deadline_s: float,
             accept: Callable[[Any], bool] | None = None) -> Any | None:
        """Next message of ``types`` from the vehicle passing ``accept``, or None at deadline."""
        wanted = list(types) + ["STATUSTEXT"]
        while True:
            remaining = deadline_s - self.now_s()
            if remaining <= 0.0:
                return None
            msg = self.conn.recv_match(type=wanted, blocking=True, timeout=remaining)
            if msg is None:
                continue  # recv_match may return early; the loop re-checks the deadline
            self._note_text(msg)
            if msg.get_type() not in types or not self._for_us(msg):
                continue
            if accept is None or accept(msg):
                return msg

    def error(self, what: str) -> GcsError:
        text = f"vehicle {self.system_id} did not answer {what} within {self.timeout_s:g} s"
        if self.last_text:
            text += f" (its last STATUSTEXT: {self.last_text!r})"
        return GcsError(text)

    def request(self, send: Callable[[int], None], types: Sequence[str],
                accept: Callable[[Any], bool], what: str) -> Any:
        """Send (attempt 0, 1, ...) every resend_s until an accepted reply; GcsError at timeout."""
        deadline = self.now_s() + self.timeout_s
        attempt = 0
        while True:
            send(attempt)
            attempt += 1
            msg = self.recv(types, min(deadline, self.now_s() + self.resend_s), accept)
            if msg is not None:
                return msg
            if self.now_s() >= deadline:
                raise self.error(what)


def vehicle_connection(system_id: int, host: str = LOOPBACK_HOST, port_base: int = MAVLINK_PORT_BASE,
                       source_system: int = DEFAULT_SOURCE_SYSTEM,
                       signing_key: bytes | None = None) -> Any:
    """udpout connection to vehicle ``system_id`` at host:(port_base + id), signing if a
    32-byte key is given, announced with one GCS HEARTBEAT.  GcsError on a bad id or port."""
    if not _valid_system_id(system_id):
        raise GcsError(f"unknown vehicle {system_id!r}: ids are {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}")
    try:
        port = mavlink_port(system_id, port_base)
    except ValueError as exc:
        raise GcsError(f"vehicle {system_id}: {exc}") from None
    try:
        conn = mav_connection(f"udpout:{host}:{port}", source_system=source_system,
                              source_component=SOURCE_COMPONENT)
    except (OSError, ValueError) as exc:
        raise GcsError(f"cannot open a link to vehicle {system_id}: {exc}") from None
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True)
    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
    return conn
