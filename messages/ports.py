"""Where every link of the stack listens on loopback, declared once.

Reads and writes nothing; constants and the two port rules. Every socket of the stack is on
127.0.0.1 (or, for the virtual CAN bus, the loopback broadcast address): nothing binds
0.0.0.0. Vehicle i (MAVLink system id i, 1..255) answers MAVLink on UDP
127.0.0.1:(MAVLINK_PORT_BASE + i), its virtual CAN bus is UDP port CAN_PORT_BASE + i, and
every vehicle streams telemetry to 127.0.0.1:GCS_PORT, the port QGroundControl and MAVProxy
listen on. A scenario may move the bases (``mavlink_port_base``, ``can_port_base``,
``gcs_port``); these are the defaults.
"""

from __future__ import annotations

LOOPBACK_HOST = "127.0.0.1"
#: Lowest and highest UDP port numbers.
PORT_MIN = 1
PORT_MAX = 65535
#: Ports below this need privileges; the stack's defaults and scenarios stay above it.
UNPRIVILEGED_PORT_MIN = 1024
#: Vehicle i's MAVLink endpoint is UDP 127.0.0.1:(MAVLINK_PORT_BASE + i).
MAVLINK_PORT_BASE = 14600
#: Vehicle i's virtual CAN bus (sitl/vcan) is UDP port CAN_PORT_BASE + i.
CAN_PORT_BASE = 42000
#: Every vehicle streams telemetry to 127.0.0.1:GCS_PORT (the ground stations' usual port).
GCS_PORT = 14550


def _port_of(vehicle_id: int, base: int, what: str) -> int:
    port = base + vehicle_id
    if not PORT_MIN <= port <= PORT_MAX:
        raise ValueError(f"{what} port {base} + {vehicle_id} is not a UDP port ({PORT_MIN}..{PORT_MAX})")
    return port


def mavlink_port(vehicle_id: int, base: int = MAVLINK_PORT_BASE) -> int:
    """UDP port of vehicle ``vehicle_id``'s MAVLink endpoint. ValueError if off the port range."""
    return _port_of(vehicle_id, base, "MAVLink")


def can_port(vehicle_id: int, base: int = CAN_PORT_BASE) -> int:
    """UDP port (python-can channel) of vehicle ``vehicle_id``'s virtual CAN bus."""
    return _port_of(vehicle_id, base, "CAN")
