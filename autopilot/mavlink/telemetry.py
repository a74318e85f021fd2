"""Telemetry message builders: pure functions from a VehicleSnapshot to MAVLink messages.

Reads:  a frozen VehicleSnapshot (the ground link builds it from the vehicle's status snapshot:
        navigation estimate, mission state, ESC status) and, for GLOBAL_POSITION_INT, the
        mission's GeodeticOrigin.
Writes: MAVLink message objects of the project dialect (nothing is sent here); the
        ``*_fields`` functions give the same messages' field values (the arguments of the
        dialect's ``*_encode``), which the ground link packs without building the objects.
Parameters: DEFAULT_STREAM_RATES_HZ (message name -> rate), the custom_mode values below,
        REQUIRED_CAPABILITIES, STATUSTEXT_DEFAULT_ID, MAX_STATUSTEXT_CHUNKS.

Every builder takes ``mav``, the dialect module (default ``messages.dialect.load()``), and builds
through a socket-less encoder so that field defaults (e.g. HEARTBEAT.mavlink_version) come from
the dialect. Values are clamped to their wire type instead of raising, so a wild estimate can
never stop telemetry. Builders of navigation messages return None while the navigation estimate
is not valid: a ground station then shows a stale position rather than a wrong one.

HEARTBEAT.
- type MAV_TYPE_SUBMARINE: MEDUSA-class vehicles are surface/diving marine vehicles (3-DOF in
  the simulation); there is no better-fitting MAV_TYPE for an AUV-capable hull.
- autopilot MAV_AUTOPILOT_GENERIC: this is neither PX4 nor ArduPilot, and naming either would
  make a GCS decode custom_mode and parameters with that firmware's tables. GENERIC tells the
  GCS to use only the standard protocols (mission, parameters, commands), which is what we speak.
- base_mode: CUSTOM_MODE_ENABLED always (custom_mode below is meaningful); SAFETY_ARMED when the
  thrusters may be driven; AUTO_ENABLED and STABILIZE_ENABLED while the mission runs (the
  vehicle follows its path on its own and its heading/yaw-rate loops are closed only then).
  Never GUIDED (no external setpoints are accepted), MANUAL, HIL or TEST.
- custom_mode: CUSTOM_MODE_HOLD 0 (thrusters idle), CUSTOM_MODE_AUTO 1 (path following alone),
  CUSTOM_MODE_COOP 2 (cooperative path following, progress synchronised with the fleet).
- system_status: the snapshot's MAV_STATE_*; ``derive_system_status`` gives STANDBY / ACTIVE /
  CRITICAL from arming, mission and fault state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import metadata
from types import ModuleType
from typing import Any

from messages.dialect import load
from messages.geodesy import GeodeticOrigin

_mav = load()

CUSTOM_MODE_HOLD = 0
CUSTOM_MODE_AUTO = 1
CUSTOM_MODE_COOP = 2

#: MISSION_CURRENT.mission_mode values (common.xml gives them as numbers in the description).
MISSION_MODE_IN_MISSION = 1
MISSION_MODE_SUSPENDED = 2

DEFAULT_STREAM_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "ATTITUDE": 10.0,
    "LOCAL_POSITION_NED": 5.0,
    "GLOBAL_POSITION_INT": 5.0,
    "MISSION_CURRENT": 1.0,
    "MEDUSA_COORD_STATE": 1.0,   # the coordination state, for the ground station's view
    "MEDUSA_MODEM_STATUS": 1.0,  # the acoustic modem's queue and counters
    "MEDUSA_OPTICAL_STATUS": 1.0,  # the optical head, its partner and the bulk link
}

# Wire type limits (properties of C integer types, not MAVLink numbers).
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
INT16_MIN = -0x8000
UINT32_MODULUS = 1 << 32
UINT64_MAX = (1 << 64) - 1
#: "Unknown" markers of SYS_STATUS for current_battery and battery_remaining.
UNKNOWN_SIGNED = -1

MS_PER_S = 1000
MM_PER_M = 1000
CM_PER_M = 100
CDEG_PER_DEG = 100
DEGE7_PER_DEG = 10_000_000
MV_PER_V = 1000
CA_PER_A = 100
DPCT_PER_PCT = 10       # SYS_STATUS.load is in d% (0.1 %)
CPCT_PER_PCT = 100      # SYS_STATUS.drop_rate_comm is in c% (0.01 %)
LOAD_MAX_DPCT = 1000
DROP_RATE_MAX_CPCT = 10_000
PERCENT_MAX = 100
FULL_TURN_DEG = 360.0

#: STATUSTEXT.text is 50 bytes; a longer text goes out in chunks sharing a non-zero id.
STATUSTEXT_TEXT_BYTES = 50
STATUSTEXT_DEFAULT_ID = 1
STATUSTEXT_ID_MAX = UINT16_MAX
#: chunk_seq is a uint8; texts longer than this many chunks are cut.
MAX_STATUSTEXT_CHUNKS = 256

PACKAGE_NAME = "medusa-fleet"
_VERSION_PARTS = 3
_VERSION_BYTE_SHIFTS = (24, 16, 8)
_BYTE_MAX = 0xFF


@dataclass(frozen=True, kw_only=True)
class VehicleSnapshot:
    """What telemetry reports, sampled at one simulated instant. Angles in rad, NED frame."""

    time_boot_ms: int
    armed: bool = False
    system_status: int = _mav.MAV_STATE_STANDBY  # MAV_STATE_*; see derive_system_status
    mission_active: bool = False        # the mission (path following) is running
    coop_active: bool = False           # ... cooperatively, synchronised with the fleet
    nav_valid: bool = False
    north_m: float = 0.0
    east_m: float = 0.0
    depth_m: float = 0.0                # positive down; 0 at the surface
    psi_rad: float = 0.0                # heading (yaw), any range
    u_m_s: float = 0.0                  # surge speed through the water
    v_m_s: float = 0.0                  # sway speed, 0 if not estimated
    r_rad_s: float = 0.0                # yaw rate
    course_rad: float = 0.0             # course over ground
    ground_speed_m_s: float = 0.0
    mission_seq: int = 0                # current mission item (MISSION_CURRENT.seq)
    mission_count: int = 0              # items as in the mission protocol, home (seq 0) included; 0 = none
    mission_state: int = _mav.MISSION_STATE_NO_MISSION  # MISSION_STATE_*
    battery_voltage_V: float | None = None   # from ESC status; None = unknown
    battery_current_A: float | None = None
    battery_remaining_pct: float | None = None
    escs_healthy: bool = True           # every ESC reported within its timeout
    load_pct: float = 0.0               # main loop usage
    comm_errors: int = 0                # e.g. the MAVLink endpoint's malformed frame count
    comm_drop_rate_pct: float = 0.0
    optical_partner: int = 0            # system id of the scheduled optical partner; 0 = none
    pan_angle_rad: float = 0.0          # optical head's pan axis from the bow, + to starboard
    optical_rx_power_dbm: float = math.nan  # photodiode reading; NaN before the first
    align_state: int = _mav.MEDUSA_ALIGN_STATE_IDLE  # MEDUSA_ALIGN_STATE_*
    optical_link_up: bool = False       # frames from the partner decode over the optical link
    bulk_bytes_rx: int = 0              # bulk data received and verified since boot
    bulk_bytes_tx: int = 0              # bulk data served to optical partners since boot


def derive_system_status(armed: bool, mission_active: bool, critical: bool, mav: ModuleType | None = None) -> int:
    """MAV_STATE for HEARTBEAT: CRITICAL on a fault (e.g. ESC lost), ACTIVE when armed and
    running a mission, STANDBY otherwise."""
    mav = mav or load()
    if critical:
        return mav.MAV_STATE_CRITICAL
    if armed and mission_active:
        return mav.MAV_STATE_ACTIVE
    return mav.MAV_STATE_STANDBY


@functools.cache
def _encoder(mav: ModuleType) -> Any:
    # Only the *_encode methods are used: they hold no link state.
    return mav.MAVLink(None)


def _clamp(value: float, lowest: int, highest: int) -> int:
    if not math.isfinite(value):
        return 0
    return int(min(highest, max(lowest, round(value))))


def _wrap_pi(angle_rad: float) -> float:
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


def _time_boot_ms(snap: VehicleSnapshot) -> int:
    return int(snap.time_boot_ms) % UINT32_MODULUS


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def heartbeat(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any:
    """HEARTBEAT of a MEDUSA autopilot (see the module docstring for each field)."""
    mav = mav or load()
    return _encoder(mav).heartbeat_encode(*heartbeat_fields(snap, mav))


def heartbeat_fields(snap: VehicleSnapshot, mav: ModuleType | None = None) -> tuple:
    """HEARTBEAT's field values, the arguments of ``heartbeat_encode``."""
    mav = mav or load()
    base_mode = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if snap.armed:
        base_mode |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    if snap.mission_active:
        base_mode |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if not snap.mission_active:
        custom_mode = CUSTOM_MODE_HOLD
    elif snap.coop_active:
        custom_mode = CUSTOM_MODE_COOP
    else:
        custom_mode = CUSTOM_MODE_AUTO
    return (mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, base_mode, custom_mode, snap.system_status)


def sys_status(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any:
    """SYS_STATUS: sensors (position fix, compass, gyro), control loops, ESCs, battery.

    Present: GPS (position), 3D_MAG (heading), 3D_GYRO (yaw rate), MOTOR_OUTPUTS (ESCs),
    ANGULAR_RATE_CONTROL / YAW_POSITION / XY_POSITION_CONTROL (yaw-rate, heading and path
    loops), BATTERY when a voltage is known. The surge-speed sensor has no MAV_SYS_STATUS bit.
    Enabled: sensors always; control loops while the mission runs; motor outputs when armed.
    Healthy: sensors and loops while the navigation estimate is valid; motors when every ESC
    reports.
    """
    mav = mav or load()
    return _encoder(mav).sys_status_encode(*sys_status_fields(snap, mav))


def sys_status_fields(snap: VehicleSnapshot, mav: ModuleType | None = None) -> tuple:
    """SYS_STATUS's field values, the arguments of ``sys_status_encode`` (see sys_status)."""
    mav = mav or load()
    sensors = mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    loops = (mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
             | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
    motors = mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    battery_known = snap.battery_voltage_V is not None and math.isfinite(snap.battery_voltage_V)
    battery = mav.MAV_SYS_STATUS_SENSOR_BATTERY if battery_known else 0
    present = sensors | loops | motors | battery
    enabled = sensors | battery | (loops if snap.mission_active else 0) | (motors if snap.armed else 0)
    health = battery | ((sensors | loops) if snap.nav_valid else 0) | (motors if snap.escs_healthy else 0)
    voltage_mV = _clamp(snap.battery_voltage_V * MV_PER_V, 0, UINT16_MAX - 1) if battery_known else UINT16_MAX
    current = snap.battery_current_A
    current_cA = (_clamp(current * CA_PER_A, 0, INT16_MAX)
                  if current is not None and math.isfinite(current) else UNKNOWN_SIGNED)
    remaining = snap.battery_remaining_pct
    remaining_pct = (_clamp(remaining, 0, PERCENT_MAX)
                     if remaining is not None and math.isfinite(remaining) else UNKNOWN_SIGNED)
    return (present, enabled, health,
            _clamp(snap.load_pct * DPCT_PER_PCT, 0, LOAD_MAX_DPCT),
            voltage_mV, current_cA, remaining_pct,
            _clamp(snap.comm_drop_rate_pct * CPCT_PER_PCT, 0, DROP_RATE_MAX_CPCT),
            _clamp(snap.comm_errors, 0, UINT16_MAX),
            0, 0, 0, 0)


def attitude(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any | None:
    """ATTITUDE: roll = pitch = 0 (3-DOF surface model), yaw wrapped to -pi..pi, yaw rate."""
    mav = mav or load()
    fields = attitude_fields(snap)
    return None if fields is None else _encoder(mav).attitude_encode(*fields)


def attitude_fields(snap: VehicleSnapshot) -> tuple | None:
    """ATTITUDE's field values (see attitude); None while navigation is not valid."""
    if not snap.nav_valid or not _finite(snap.psi_rad, snap.r_rad_s):
        return None
    return (_time_boot_ms(snap), 0.0, 0.0, _wrap_pi(snap.psi_rad), 0.0, 0.0, snap.r_rad_s)


def _velocity_ne_m_s(snap: VehicleSnapshot) -> tuple[float, float]:
    return (snap.ground_speed_m_s * math.cos(snap.course_rad),
            snap.ground_speed_m_s * math.sin(snap.course_rad))


def local_position_ned(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any | None:
    """LOCAL_POSITION_NED: x north, y east, z depth (m); velocity over ground (m/s)."""
    mav = mav or load()
    fields = local_position_ned_fields(snap)
    return None if fields is None else _encoder(mav).local_position_ned_encode(*fields)


def local_position_ned_fields(snap: VehicleSnapshot) -> tuple | None:
    """LOCAL_POSITION_NED's field values (see local_position_ned); None while not valid."""
    if not snap.nav_valid or not _finite(snap.north_m, snap.east_m, snap.depth_m,
                                         snap.ground_speed_m_s, snap.course_rad):
        return None
    vn, ve = _velocity_ne_m_s(snap)
    return (_time_boot_ms(snap), snap.north_m, snap.east_m, snap.depth_m, vn, ve, 0.0)


def heading_cdeg(psi_rad: float) -> int:
    """GLOBAL_POSITION_INT.hdg: heading in 0..35999 cdeg; UINT16_MAX if not finite."""
    if not math.isfinite(psi_rad):
        return UINT16_MAX
    deg = math.degrees(psi_rad) % FULL_TURN_DEG
    return round(deg * CDEG_PER_DEG) % round(FULL_TURN_DEG * CDEG_PER_DEG)


def global_position_int(snap: VehicleSnapshot, origin: GeodeticOrigin,
                        mav: ModuleType | None = None) -> Any | None:
    """GLOBAL_POSITION_INT from the local estimate: lat/lon degE7 through ``origin``, alt mm
    above MSL (origin altitude minus depth), relative_alt mm above the origin, vx/vy cm/s
    north/east over ground, hdg cdeg. None if the estimate is not valid or out of range."""
    mav = mav or load()
    fields = global_position_int_fields(snap, origin)
    return None if fields is None else _encoder(mav).global_position_int_encode(*fields)


def global_position_int_fields(snap: VehicleSnapshot, origin: GeodeticOrigin) -> tuple | None:
    """GLOBAL_POSITION_INT's field values (see global_position_int); None when it has none."""
    if not snap.nav_valid or not _finite(snap.ground_speed_m_s, snap.course_rad, snap.depth_m):
        return None
    try:
        lat_deg, lon_deg = origin.to_geodetic(snap.north_m, snap.east_m)
    except ValueError:  # non-finite or beyond the local frame's range
        return None
    vn, ve = _velocity_ne_m_s(snap)
    return (_time_boot_ms(snap),
            round(lat_deg * DEGE7_PER_DEG), round(lon_deg * DEGE7_PER_DEG),
            round((origin.alt_m - snap.depth_m) * MM_PER_M), round(-snap.depth_m * MM_PER_M),
            _clamp(vn * CM_PER_M, INT16_MIN, INT16_MAX), _clamp(ve * CM_PER_M, INT16_MIN, INT16_MAX), 0,
            heading_cdeg(snap.psi_rad))


def mission_current(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any:
    """MISSION_CURRENT. total excludes home (seq 0) as common.xml asks, so on the last item
    seq == total; UINT16_MAX when no mission is loaded (and mission_state NO_MISSION)."""
    mav = mav or load()
    if snap.mission_count <= 0:
        total, state = UINT16_MAX, mav.MISSION_STATE_NO_MISSION
    else:
        total, state = _clamp(snap.mission_count - 1, 0, UINT16_MAX - 1), snap.mission_state
    mode = MISSION_MODE_IN_MISSION if snap.mission_active else MISSION_MODE_SUSPENDED
    return _encoder(mav).mission_current_encode(_clamp(snap.mission_seq, 0, UINT16_MAX), total, state, mode)


REQUIRED_CAPABILITY_NAMES = ("MAV_PROTOCOL_CAPABILITY_MISSION_INT", "MAV_PROTOCOL_CAPABILITY_COMMAND_INT",
                             "MAV_PROTOCOL_CAPABILITY_MAVLINK2")


def required_capabilities(mav: ModuleType | None = None) -> int:
    """Capabilities every MEDUSA autopilot has: MISSION_INT, COMMAND_INT, MAVLINK2."""
    mav = mav or load()
    bits = 0
    for name in REQUIRED_CAPABILITY_NAMES:
        bits |= getattr(mav, name)
    return bits


def firmware_version(mav: ModuleType | None = None) -> int:
    """flight_sw_version: (major)(minor)(patch)(FIRMWARE_VERSION_TYPE_DEV) of this package."""
    mav = mav or load()
    try:
        text = metadata.version(PACKAGE_NAME)
    except metadata.PackageNotFoundError:
        return mav.FIRMWARE_VERSION_TYPE_DEV
    parts = [int(p) if p.isdigit() else 0 for p in text.split(".")[:_VERSION_PARTS]]
    parts += [0] * (_VERSION_PARTS - len(parts))
    version = mav.FIRMWARE_VERSION_TYPE_DEV
    for part, shift in zip(parts, _VERSION_BYTE_SHIFTS, strict=True):
        version |= min(part, _BYTE_MAX) << shift
    return version


def autopilot_version(system_id: int, capabilities: int, mav: ModuleType | None = None) -> Any:
    """AUTOPILOT_VERSION: required_capabilities() | ``capabilities`` (e.g. the parameter
    server's PARAM_ENCODE_C_CAST). uid = system_id: a SITL vehicle has no hardware UID and the
    system id is unique in the fleet, which lets a GCS keying on uid tell vehicles apart."""
    mav = mav or load()
    if isinstance(capabilities, bool) or not isinstance(capabilities, int) or not 0 <= capabilities <= UINT64_MAX:
        raise ValueError(f"capabilities must be a uint64 bitmap, got {capabilities!r}")
    both = mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    if capabilities & both == both:
        raise ValueError("PARAM_ENCODE_BYTEWISE and PARAM_ENCODE_C_CAST are mutually exclusive")
    cls = mav.MAVLink_autopilot_version_message
    # The *_custom_version fields hold a git hash prefix; we have none to report.
    no_hash = [0] * dict(zip(cls.ordered_fieldnames, cls.lengths, strict=True))["flight_custom_version"]
    return _encoder(mav).autopilot_version_encode(
        required_capabilities(mav) | capabilities, firmware_version(mav), 0, 0, 0,
        no_hash, no_hash, no_hash, 0, 0, system_id)


def medusa_optical_status(snap: VehicleSnapshot, mav: ModuleType | None = None) -> Any:
    """MEDUSA_OPTICAL_STATUS: the optical head (pan angle, power, alignment state), its
    partner and the bulk link (up, bytes moved; counts saturate at the uint32 limit)."""
    mav = mav or load()
    return _encoder(mav).medusa_optical_status_encode(*medusa_optical_status_fields(snap))


def medusa_optical_status_fields(snap: VehicleSnapshot) -> tuple:
    """MEDUSA_OPTICAL_STATUS's field values (see medusa_optical_status)."""
    return (_time_boot_ms(snap), float(snap.pan_angle_rad), float(snap.optical_rx_power_dbm),
            _clamp(snap.bulk_bytes_rx, 0, UINT32_MODULUS - 1), _clamp(snap.bulk_bytes_tx, 0, UINT32_MODULUS - 1),
            _clamp(snap.optical_partner, 0, _BYTE_MAX), _clamp(snap.align_state, 0, _BYTE_MAX),
            int(bool(snap.optical_link_up)))


def next_statustext_id(previous: int) -> int:
    """The id after ``previous`` for a multi-chunk STATUSTEXT: 1..65535, never 0 (0 = single)."""
    return previous % STATUSTEXT_ID_MAX + 1


def _chunks(text: str) -> list[bytes]:
    """UTF-8 chunks of at most STATUSTEXT_TEXT_BYTES, never splitting a character."""
    chunks: list[bytes] = []
    current = b""
    for char in text:
        encoded = char.encode("utf-8")
        if len(current) + len(encoded) > STATUSTEXT_TEXT_BYTES:
            chunks.append(current)
            current = b""
        current += encoded
    chunks.append(current)
    return chunks


def statustext(severity: int, text: str, mav: ModuleType | None = None, *,
               text_id: int = STATUSTEXT_DEFAULT_ID) -> list[Any]:
    """STATUSTEXT message(s) for ``text``.

    Up to 50 bytes: one message with id 0 (a complete text). Longer: chunks of at most 50 bytes
    with id ``text_id`` (non-zero; keep a counter with next_statustext_id) and chunk_seq 0, 1, ...;
    a receiver knows the last chunk by a NUL in its text, so a text filling its last chunk exactly
    gets an empty terminating chunk. At most MAX_STATUSTEXT_CHUNKS chunks; the rest is cut.
    """
    mav = mav or load()
    if severity not in mav.enums["MAV_SEVERITY"] or severity == getattr(mav, "MAV_SEVERITY_ENUM_END", None):
        raise ValueError(f"severity must be a MAV_SEVERITY value, got {severity!r}")
    if not 1 <= text_id <= STATUSTEXT_ID_MAX:
        raise ValueError(f"text_id must be in 1..{STATUSTEXT_ID_MAX}, got {text_id!r}")
    enc = _encoder(mav)
    # A NUL would end the text early at the receiver.
    chunks = _chunks(str(text).replace("\0", ""))
    if len(chunks) == 1:
        return [enc.statustext_encode(severity, chunks[0], 0, 0)]
    if len(chunks[-1]) == STATUSTEXT_TEXT_BYTES:
        chunks.append(b"")
    if len(chunks) > MAX_STATUSTEXT_CHUNKS:
        chunks = chunks[:MAX_STATUSTEXT_CHUNKS - 1] + [b""]
    return [enc.statustext_encode(severity, chunk, text_id, seq) for seq, chunk in enumerate(chunks)]
