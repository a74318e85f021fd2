"""Lockstep wire protocol between the SITL world and each autopilot process.

The world owns simulated time. Over one TCP connection per autopilot (loopback by
default) it sends TICK frames: "simulated time is now t_us, here are the sensor
readings your hardware produced since the last tick, and on your CAN bus I have sent
N frames so far". The autopilot drains its CAN bus up to that count, runs every task
that is due, and answers DONE with the number of CAN frames it has sent, so that the
world in turn drains them before it steps physics. That exchange is what makes a
multi-process run deterministic: nothing depends on scheduling or socket timing.

This is the SITL equivalent of PX4's lockstep simulator API (HIL_SENSOR in,
HIL_ACTUATOR_CONTROLS out), except that actuators go over the vehicle's CAN bus as on
the real vehicle, and only the time/sensor/sync part travels here.

Frames are length-prefixed: u32 little-endian payload length, then a payload whose
first byte is the frame type.

The DONE frame also carries a small "belief" record (the autopilot's navigation
estimate and mission progress; of the optical link its partner, its alignment state and
its bulk-transfer counters; of the acoustic link the coordination frames it refused, by
reason). It is SITL instrumentation for the run log only: a
real vehicle reports the same through MAVLink telemetry.

Modems travel like serial ports between the vehicle and its modem: TICK carries what each
modem received (frames stamped with the end of their reception) and its status, DONE the
frames the vehicle hands each modem. The acoustic modem comes first, then the optical one,
whose TICK part also carries the photodiode front end's power readings (time, dBm).
"""

from __future__ import annotations

import math
import socket
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from messages.coord_reject import COORD_REJECT_REASONS

PROTOCOL_VERSION = 4
#: The exit status of an autopilot that ends its process to reboot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN):
#: the launcher starts it again with the same command line. sysexits.h's EX_TEMPFAIL ("try again").
REBOOT_EXIT_STATUS = 75

FRAME_HELLO = 1
FRAME_TICK = 2
FRAME_DONE = 3
FRAME_BYE = 4

_LEN = struct.Struct("<I")
# HELLO (autopilot -> world): type, version, vehicle id, CAN sender id, tick period us
_HELLO = struct.Struct("<BBBIQ")
# TICK (world -> autopilot): type, seq, t_us, world CAN sender id, world CAN tx count, n readings
_TICK = struct.Struct("<BIQIIH")
# one sensor reading: kind, t_us, two values (see the *Sample classes; unused ones are 0.0)
_READING = struct.Struct("<BQdd")
# DONE (autopilot -> world): type, seq, CAN tx count, then the belief record
_DONE = struct.Struct("<BII")
# belief: north_m, east_m, psi_rad, u_m_s, s_m, path_length_m, cross_track_m, mission_state
_BELIEF = struct.Struct("<dddddddB")
# belief, optical part: partner id, alignment state, files completed, bytes delivered,
# bytes corrupted, bytes lost, resumes
_BELIEF_OPTICAL = struct.Struct("<BBIQQQI")
# belief, acoustic part: coordination receptions refused, one count per reason of
# messages.coord_reject, in its order
_BELIEF_COORD_REJECTED = struct.Struct("<" + "I" * len(COORD_REJECT_REASONS))
_BYE = struct.Struct("<B")
# Acoustic modem, carried like a serial port between the vehicle and its modem:
# TICK: count of received frames, each (reception time us, length) + bytes, then the modem status
_COUNT = struct.Struct("<H")
_MODEM_RX = struct.Struct("<QH")
# modem status: queue length (frames), frames transmitted, frames the modem refused or dropped
_MODEM_STATUS = struct.Struct("<HII")
# DONE: count of frames to transmit, each length + bytes
_MODEM_TX = struct.Struct("<H")
MAX_MODEM_FRAME_BYTES = 0xFFFF
# Optical modem, TICK: received frames and status as the acoustic modem's, between them the
# photodiode readings: count, then each (time us, power dBm)
_OPTICAL_POWER = struct.Struct("<Qd")
# no modem frames (the count alone), the usual case
_NO_FRAMES = _COUNT.pack(0)
# the end of a DONE with no frame for either modem
_NO_MODEM_TX = _NO_FRAMES + _NO_FRAMES
# The fixed head of a DONE frame in one Struct (little-endian formats have no padding, so this
# packs the same bytes as _LEN, _DONE, _BELIEF, _BELIEF_OPTICAL and _BELIEF_COORD_REJECTED in turn).
_DONE_FRAME_HEAD = struct.Struct("<" + "".join(part.format.lstrip("<") for part in (
    _LEN, _DONE, _BELIEF, _BELIEF_OPTICAL, _BELIEF_COORD_REJECTED)))
_DONE_HEAD_PAYLOAD_BYTES = _DONE_FRAME_HEAD.size - _LEN.size
# the same head without the length, as decode reads it: type, seq, CAN tx count, then the
# belief's fields in its order (coord_rejected last, from _DONE_COORD_FIRST on)
_DONE_PAYLOAD_HEAD = struct.Struct("<" + _DONE_FRAME_HEAD.format[len(_LEN.format):])
_DONE_BELIEF_FIRST = 3
_DONE_COORD_FIRST = _DONE_BELIEF_FIRST + len(_BELIEF.format) - 1 + len(_BELIEF_OPTICAL.format) - 1

MAX_FRAME_BYTES = 1 << 20
# the most one socket read takes
_RECV_BYTES = 65536


class ProtocolError(RuntimeError):
    """A peer sent something that is not a valid lockstep frame."""


class PeerClosed(ConnectionError):
    """The peer closed the connection (for an autopilot: it exited)."""


# Sensor kinds in TICK readings (the navigation hardware the vehicle has); the *Sample
# classes below say what each carries.
SENSOR_POSITION = 1
SENSOR_HEADING = 2
SENSOR_SURGE_SPEED = 3
SENSOR_YAW_RATE = 4

# Mission states reported in the belief record.
MISSION_IDLE = 0
MISSION_ACTIVE = 1
MISSION_COMPLETE = 2


@dataclass(frozen=True)
class Hello:
    vehicle_id: int
    can_sender_id: int
    tick_period_us: int


@dataclass(frozen=True)
class PositionSample:
    """A position fix in the local frame (GNSS at the surface, USBL under water)."""

    kind: ClassVar[int] = SENSOR_POSITION
    t_us: int
    north_m: float
    east_m: float


@dataclass(frozen=True)
class HeadingSample:
    """Heading (yaw) from the AHRS, rad, wrapped to (-pi, pi]."""

    kind: ClassVar[int] = SENSOR_HEADING
    t_us: int
    heading_rad: float


@dataclass(frozen=True)
class SurgeSpeedSample:
    """Surge speed through the water (DVL or speed log), m/s."""

    kind: ClassVar[int] = SENSOR_SURGE_SPEED
    t_us: int
    surge_speed_m_s: float


@dataclass(frozen=True)
class YawRateSample:
    """Yaw rate from the gyro, rad/s."""

    kind: ClassVar[int] = SENSOR_YAW_RATE
    t_us: int
    yaw_rate_rad_s: float


#: One reading of the vehicle's navigation hardware, stamped with when it was taken.
SensorSample = PositionSample | HeadingSample | SurgeSpeedSample | YawRateSample


def _reading_values(r: SensorSample) -> tuple[float, float]:
    """The two wire values of a reading (the second is 0.0 for single-valued sensors)."""
    if isinstance(r, PositionSample):
        return r.north_m, r.east_m
    if isinstance(r, HeadingSample):
        return r.heading_rad, 0.0
    if isinstance(r, SurgeSpeedSample):
        return r.surge_speed_m_s, 0.0
    if isinstance(r, YawRateSample):
        return r.yaw_rate_rad_s, 0.0
    raise TypeError(f"not a sensor sample: {r!r}")


def _decode_reading(kind: int, t_us: int, value0: float, value1: float) -> SensorSample:
    if kind == SENSOR_POSITION:
        return PositionSample(t_us, north_m=value0, east_m=value1)
    if value1 != 0.0 or math.copysign(1.0, value1) < 0.0:
        # The encoder writes +0.0 there: anything else is a corrupt reading, not one to drop silently.
        raise ProtocolError(f"sensor kind {kind} in TICK has {value1!r} in its unused second value")
    if kind == SENSOR_HEADING:
        return HeadingSample(t_us, heading_rad=value0)
    if kind == SENSOR_SURGE_SPEED:
        return SurgeSpeedSample(t_us, surge_speed_m_s=value0)
    if kind == SENSOR_YAW_RATE:
        return YawRateSample(t_us, yaw_rate_rad_s=value0)
    raise ProtocolError(f"unknown sensor kind {kind} in TICK")


@dataclass(frozen=True)
class ModemRx:
    """Bytes a modem (acoustic or optical) received, stamped with the end of their reception."""

    rx_t_us: int
    data: bytes


@dataclass(frozen=True)
class ModemStatus:
    queue_len: int = 0
    sent: int = 0
    dropped: int = 0


@dataclass(frozen=True)
class OpticalPower:
    """One reading of the optical modem's photodiode front end: received power, dBm."""

    t_us: int
    power_dbm: float


@dataclass(frozen=True)
class Tick:
    seq: int
    t_us: int
    world_can_sender_id: int
    world_can_tx_count: int
    readings: tuple[SensorSample, ...]
    modem_rx: tuple[ModemRx, ...] = ()
    modem_status: ModemStatus = ModemStatus()
    optical_rx: tuple[ModemRx, ...] = ()
    optical_power: tuple[OpticalPower, ...] = ()
    optical_status: ModemStatus = ModemStatus()


@dataclass(frozen=True)
class Belief:
    north_m: float = 0.0
    east_m: float = 0.0
    psi_rad: float = 0.0
    u_m_s: float = 0.0
    s_m: float = 0.0
    path_length_m: float = 0.0
    cross_track_m: float = 0.0
    mission_state: int = MISSION_IDLE
    # Optical link, for the run log: the current optical partner's vehicle id (0: none),
    # the alignment state (a MEDUSA_ALIGN_STATE value of the dialect), and the bulk-data
    # counters of what this vehicle has pulled from its partners since boot.
    optical_partner: int = 0
    align_state: int = 0
    files_completed: int = 0
    bytes_delivered: int = 0
    bytes_corrupted: int = 0
    bytes_lost: int = 0
    resumes: int = 0
    # Acoustic link: coordination receptions refused since boot, one count per reason of
    # messages.coord_reject, in its order.
    coord_rejected: tuple[int, ...] = (0,) * len(COORD_REJECT_REASONS)


@dataclass(frozen=True)
class Done:
    seq: int
    can_tx_count: int
    belief: Belief
    modem_tx: tuple[bytes, ...] = ()    # frames handed to the acoustic modem this tick
    optical_tx: tuple[bytes, ...] = ()  # frames handed to the optical modem this tick


def encode_hello(h: Hello) -> bytes:
    return _frame(_HELLO.pack(FRAME_HELLO, PROTOCOL_VERSION, h.vehicle_id, h.can_sender_id, h.tick_period_us))


def encode_tick(t: Tick) -> bytes:
    return encode_tick_values(t.seq, t.t_us, t.world_can_sender_id, t.world_can_tx_count, t.readings, t.modem_rx,
                              t.modem_status, t.optical_rx, t.optical_power, t.optical_status)


def encode_tick_values(seq: int, t_us: int, world_can_sender_id: int, world_can_tx_count: int,
                       readings: Sequence[SensorSample], modem_rx: Sequence[ModemRx], modem_status: ModemStatus,
                       optical_rx: Sequence[ModemRx], optical_power: Sequence[OpticalPower],
                       optical_status: ModemStatus) -> bytes:
    """The TICK frame of those fields, the bytes of ``encode_tick(Tick(...))``, from any sequences
    (the world packs its pending lists without building a Tick)."""
    parts = [_TICK.pack(FRAME_TICK, seq, t_us, world_can_sender_id, world_can_tx_count, len(readings))]
    for r in readings:
        parts.append(_READING.pack(r.kind, r.t_us, *_reading_values(r)))
    _pack_modem_rx(parts, modem_rx)
    _pack_modem_status(parts, modem_status)
    _pack_modem_rx(parts, optical_rx)
    parts.append(_COUNT.pack(len(optical_power)))
    for p in optical_power:
        parts.append(_OPTICAL_POWER.pack(p.t_us, p.power_dbm))
    _pack_modem_status(parts, optical_status)
    return _frame(b"".join(parts))


def _pack_modem_rx(parts: list[bytes], frames: Sequence[ModemRx]) -> None:
    if not frames:
        parts.append(_NO_FRAMES)
        return
    parts.append(_COUNT.pack(len(frames)))
    for rx in frames:
        parts.append(_MODEM_RX.pack(rx.rx_t_us, _checked_len(rx.data)))
        parts.append(rx.data)


def _pack_modem_status(parts: list[bytes], st: ModemStatus) -> None:
    parts.append(_MODEM_STATUS.pack(st.queue_len, st.sent, st.dropped))


def _pack_belief_optical(b: Belief) -> bytes:
    try:
        return _BELIEF_OPTICAL.pack(b.optical_partner, b.align_state, b.files_completed, b.bytes_delivered,
                                    b.bytes_corrupted, b.bytes_lost, b.resumes)
    except struct.error as exc:
        raise ValueError(f"belief's optical fields do not fit the lockstep record: {exc}") from None


def _pack_belief_coord(b: Belief) -> bytes:
    try:
        return _BELIEF_COORD_REJECTED.pack(*b.coord_rejected)
    except struct.error as exc:
        raise ValueError(f"belief's coord_rejected does not fit the lockstep record: {exc}") from None


def _pack_modem_tx(frames: Sequence[bytes]) -> bytes:
    if not frames:
        return _NO_FRAMES
    return _COUNT.pack(len(frames)) + b"".join(_MODEM_TX.pack(_checked_len(f)) + f for f in frames)


def _checked_len(data: bytes) -> int:
    if len(data) > MAX_MODEM_FRAME_BYTES:
        raise ValueError(f"modem frame of {len(data)} bytes exceeds {MAX_MODEM_FRAME_BYTES}")
    return len(data)


def encode_done(d: Done) -> bytes:
    b = d.belief
    return _frame(
        _DONE.pack(FRAME_DONE, d.seq, d.can_tx_count)
        + _BELIEF.pack(b.north_m, b.east_m, b.psi_rad, b.u_m_s, b.s_m, b.path_length_m, b.cross_track_m,
                       b.mission_state)
        + _pack_belief_optical(b)
        + _pack_belief_coord(b)
        + _pack_modem_tx(d.modem_tx)
        + _pack_modem_tx(d.optical_tx)
    )


def encode_done_values(seq: int, can_tx_count: int, record: Sequence[float | int], coord_rejected: Sequence[int],
                       modem_tx: Sequence[bytes] = (), optical_tx: Sequence[bytes] = ()) -> bytes:
    """The DONE frame of a belief given as its values, the bytes of ``encode_done(Done(seq,
    can_tx_count, Belief(*record, coord_rejected=coord_rejected), modem_tx, optical_tx))``
    without building either (the autopilot answers every tick). ``record``: the Belief's fields
    before coord_rejected, in its order (which is the wire's)."""
    try:
        tx = _pack_modem_tx(modem_tx) + _pack_modem_tx(optical_tx)
        head = _DONE_FRAME_HEAD.pack(_DONE_HEAD_PAYLOAD_BYTES + len(tx), FRAME_DONE, seq, can_tx_count, *record,
                                     *coord_rejected)
    except (struct.error, ValueError):
        # Something does not fit (or a count is wrong): the reference encoder says what, as ever.
        encode_done(Done(seq, can_tx_count, Belief(*record, coord_rejected=tuple(coord_rejected)),
                         tuple(modem_tx), tuple(optical_tx)))
        raise
    return head + tx


def encode_bye() -> bytes:
    return _frame(_BYE.pack(FRAME_BYE))


def decode(payload: bytes) -> Hello | Tick | Done | None:
    """Decode one payload; None means BYE. Raises ProtocolError on anything malformed: what
    it accepts is exactly what the encoders write (tests/test_fuzz_lockstep.py)."""
    if not payload:
        raise ProtocolError("empty lockstep frame")
    kind = payload[0]
    try:
        if kind == FRAME_TICK:
            return _decode_tick(payload)
        if kind == FRAME_DONE:
            return _decode_done(payload)
        if kind == FRAME_HELLO:
            if len(payload) != _HELLO.size:
                raise ProtocolError(f"HELLO length {len(payload)}")
            _, version, vid, sid, period = _HELLO.unpack(payload)
            if version != PROTOCOL_VERSION:
                raise ProtocolError(f"lockstep protocol version {version}, expected {PROTOCOL_VERSION}")
            return Hello(vid, sid, period)
        if kind == FRAME_BYE:
            if len(payload) != _BYE.size:
                raise ProtocolError(f"BYE length {len(payload)}")
            return None
    except struct.error as exc:
        raise ProtocolError(f"truncated lockstep frame type {kind}: {exc}") from exc
    raise ProtocolError(f"unknown lockstep frame type {kind}")


def _decode_tick(payload: bytes) -> Tick:
    _, seq, t_us, sid, count, n = _TICK.unpack_from(payload, 0)
    pos = _TICK.size
    readings = []
    for _i in range(n):
        readings.append(_decode_reading(*_READING.unpack_from(payload, pos)))
        pos += _READING.size
    rx, pos = _unpack_modem_rx(payload, pos)
    status, pos = _unpack_modem_status(payload, pos)
    optical_rx, pos = _unpack_modem_rx(payload, pos)
    (n_power,) = _COUNT.unpack_from(payload, pos)
    pos += _COUNT.size
    power = []
    for _i in range(n_power):
        p_t_us, p_dbm = _OPTICAL_POWER.unpack_from(payload, pos)
        if not math.isfinite(p_dbm):
            raise ProtocolError(f"optical power reading {p_dbm} dBm is not a finite number")
        power.append(OpticalPower(p_t_us, p_dbm))
        pos += _OPTICAL_POWER.size
    optical_status, pos = _unpack_modem_status(payload, pos)
    if pos != len(payload):
        raise ProtocolError(f"TICK length {len(payload)} != {pos}")
    return Tick(seq, t_us, sid, count, tuple(readings), rx, status, optical_rx, tuple(power), optical_status)


def _decode_done(payload: bytes) -> Done:
    fields = _DONE_PAYLOAD_HEAD.unpack_from(payload, 0)
    belief = Belief(*fields[_DONE_BELIEF_FIRST:_DONE_COORD_FIRST], fields[_DONE_COORD_FIRST:])
    pos = _DONE_PAYLOAD_HEAD.size
    if payload[pos:] == _NO_MODEM_TX:
        return Done(fields[1], fields[2], belief)
    tx, pos = _unpack_modem_tx(payload, pos)
    optical_tx, pos = _unpack_modem_tx(payload, pos)
    if pos != len(payload):
        raise ProtocolError(f"DONE length {len(payload)} != {pos}")
    return Done(fields[1], fields[2], belief, tx, optical_tx)


def _unpack_modem_rx(payload: bytes, pos: int) -> tuple[tuple[ModemRx, ...], int]:
    (n_rx,) = _COUNT.unpack_from(payload, pos)
    pos += _COUNT.size
    rx = []
    for _i in range(n_rx):
        rx_t_us, size = _MODEM_RX.unpack_from(payload, pos)
        pos += _MODEM_RX.size
        rx.append(ModemRx(rx_t_us, _take(payload, pos, size)))
        pos += size
    return tuple(rx), pos


def _unpack_modem_status(payload: bytes, pos: int) -> tuple[ModemStatus, int]:
    fields = _MODEM_STATUS.unpack_from(payload, pos)
    status = _status_cache.get(fields)
    if status is None:
        if len(_status_cache) >= _STATUS_CACHE_ENTRIES:
            _status_cache.clear()
        status = _status_cache[fields] = ModemStatus(*fields)
    return status, pos + _MODEM_STATUS.size


#: Decoded modem statuses by their wire fields: a status changes only when the modem sends or
#: drops a frame, so most ticks repeat the last ones. A ModemStatus is frozen and equal to any
#: other of the same fields, so sharing one is the same as building it again; never stale, the
#: cache is only bounded (cleared when full).
_status_cache: dict[tuple[int, int, int], ModemStatus] = {}
_STATUS_CACHE_ENTRIES = 64


def _unpack_modem_tx(payload: bytes, pos: int) -> tuple[tuple[bytes, ...], int]:
    (n_tx,) = _COUNT.unpack_from(payload, pos)
    pos += _COUNT.size
    tx = []
    for _i in range(n_tx):
        (size,) = _MODEM_TX.unpack_from(payload, pos)
        pos += _MODEM_TX.size
        tx.append(_take(payload, pos, size))
        pos += size
    return tuple(tx), pos


def _take(payload: bytes, pos: int, size: int) -> bytes:
    if pos + size > len(payload):
        raise ProtocolError(f"modem frame of {size} bytes runs past the end of the lockstep frame")
    return bytes(payload[pos:pos + size])


def _frame(payload: bytes) -> bytes:
    return _LEN.pack(len(payload)) + payload


class FramedSocket:
    """Length-prefixed frames over a stream socket, with a reusable receive buffer."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        if sock.family in (socket.AF_INET, socket.AF_INET6):
            # Ticks are tiny and latency-bound: never let Nagle hold one back.
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = bytearray()

    def send(self, frame: bytes) -> None:
        self.sock.sendall(frame)

    def recv(self) -> Hello | Tick | Done | None:
        """Block until one whole frame has arrived (honours the socket's timeout)."""
        while True:
            if len(self._buf) >= _LEN.size:
                (n,) = _LEN.unpack_from(self._buf, 0)
                if n > MAX_FRAME_BYTES:
                    raise ProtocolError(f"lockstep frame of {n} bytes is too large")
                if len(self._buf) >= _LEN.size + n:
                    payload = bytes(self._buf[_LEN.size:_LEN.size + n])
                    del self._buf[:_LEN.size + n]
                    return decode(payload)
            chunk = self.sock.recv(_RECV_BYTES)
            if not chunk:
                raise PeerClosed("lockstep peer closed the connection")
            if not self._buf and _LEN.size <= len(chunk) <= _LEN.size + MAX_FRAME_BYTES:
                # In lockstep a chunk is mostly one whole frame: decode it without the buffer.
                (n,) = _LEN.unpack_from(chunk, 0)
                if len(chunk) == _LEN.size + n:
                    return decode(chunk[_LEN.size:])
            self._buf += chunk

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
