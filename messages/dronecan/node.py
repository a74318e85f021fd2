"""uavcan.protocol.NodeStatus, which every node on a vehicle's bus sends, and the node ids.

Reads and writes nothing: constructors of payloads for ``broadcast.encode_broadcast``, and
the constants a node's NodeStatus carries (health and mode, from the DSDL).
Parameters: none; the node ids are fixed by the bus layout (the autopilot is node 10).
"""

from __future__ import annotations

from .checks import check_int
from .dsdl_compiler import DsdlPayload, int_range, payload_class
from .transport import PRIORITY_LOW

__all__ = [
    "AUTOPILOT_NODE_ID",
    "PRIORITY_NODE_STATUS",
    "HEALTH_OK",
    "HEALTH_WARNING",
    "HEALTH_ERROR",
    "HEALTH_CRITICAL",
    "MODE_OPERATIONAL",
    "MODE_INITIALIZATION",
    "MODE_MAINTENANCE",
    "MODE_SOFTWARE_UPDATE",
    "MODE_OFFLINE",
    "node_status",
]

AUTOPILOT_NODE_ID = 10
PRIORITY_NODE_STATUS = PRIORITY_LOW

_NodeStatus = payload_class("uavcan.protocol.NodeStatus")

HEALTH_OK = _NodeStatus.HEALTH_OK
HEALTH_WARNING = _NodeStatus.HEALTH_WARNING
HEALTH_ERROR = _NodeStatus.HEALTH_ERROR
HEALTH_CRITICAL = _NodeStatus.HEALTH_CRITICAL
MODE_OPERATIONAL = _NodeStatus.MODE_OPERATIONAL
MODE_INITIALIZATION = _NodeStatus.MODE_INITIALIZATION
MODE_MAINTENANCE = _NodeStatus.MODE_MAINTENANCE
MODE_SOFTWARE_UPDATE = _NodeStatus.MODE_SOFTWARE_UPDATE
MODE_OFFLINE = _NodeStatus.MODE_OFFLINE

_UPTIME_RANGE = int_range(_NodeStatus, "uptime_sec")
_HEALTH_RANGE = int_range(_NodeStatus, "health")
_MODE_RANGE = int_range(_NodeStatus, "mode")
_SUB_MODE_RANGE = int_range(_NodeStatus, "sub_mode")
_VENDOR_CODE_RANGE = int_range(_NodeStatus, "vendor_specific_status_code")


def node_status(
    uptime_sec: int,
    health: int,
    mode: int,
    sub_mode: int = 0,
    vendor_specific_status_code: int = 0,
) -> DsdlPayload:
    """uavcan.protocol.NodeStatus (see the HEALTH_* and MODE_* constants); uptime in s."""
    msg = _NodeStatus.__new__(_NodeStatus)
    msg.uptime_sec = check_int("uptime_sec", uptime_sec, *_UPTIME_RANGE)
    msg.health = check_int("health", health, *_HEALTH_RANGE)
    msg.mode = check_int("mode", mode, *_MODE_RANGE)
    msg.sub_mode = check_int("sub_mode", sub_mode, *_SUB_MODE_RANGE)
    msg.vendor_specific_status_code = check_int(
        "vendor_specific_status_code", vendor_specific_status_code, *_VENDOR_CODE_RANGE
    )
    return msg
