"""DroneCAN (UAVCAN v0) broadcast messages over python-can, from dronecan's DSDL.

Reads:  ``can.Message`` frames (29-bit ids) fed one by one to ``TransferDecoder.feed``.
Writes: ``can.Message`` frames from ``encode_broadcast``; ``DecodedTransfer`` records.
Parameters: ``TransferDecoder(transfer_timeout_s=...)``.

The package has one module per concern, and this namespace gathers their public names:

- ``dsdl_compiler``: serialisers compiled from dronecan's parsed DSDL (payload <-> bytes),
  byte for byte as dronecan's own codec and several times faster
  (``python -m tests.benchmarks.bench_dronecan_codec`` measures it), with ``flat_layout``
  its one-pass path for fixed layouts (the stack's own types);
- ``transport``: CAN ids, framing, multi-frame reassembly and the transfer CRC (bytes <->
  frames), with every rejected frame counted by reason;
- ``broadcast``: the two joined (``encode_broadcast``, ``TransferDecoder``, ``describe``);
- ``node``, ``esc``, ``actuator``: constructors, ranges, node ids and priorities of the
  messages the stack sends (NodeStatus; esc RawCommand and Status; actuator ArrayCommand
  and Status).

dronecan's node stack is not used: the node logic (transfer ids, NodeStatus) is the callers'.
"""

from __future__ import annotations

from .actuator import (
    ACTUATOR_COMMANDS_MAX_LEN,
    ACTUATOR_STATUS_TYPE_NAME,
    ARRAY_COMMAND_TYPE_NAME,
    COMMAND_TYPE_FORCE,
    COMMAND_TYPE_POSITION,
    COMMAND_TYPE_PWM,
    COMMAND_TYPE_SPEED,
    COMMAND_TYPE_UNITLESS,
    PAN_ACTUATOR_ID,
    PAN_SERVO_NODE_ID,
    POWER_RATING_PCT_UNKNOWN,
    PRIORITY_ACTUATOR_COMMAND,
    PRIORITY_ACTUATOR_STATUS,
    ActuatorCommand,
    actuator_array_command,
    actuator_status,
)
from .broadcast import MAX_TRANSFER_BYTES, DecodedTransfer, Payload, TransferDecoder, describe, encode_broadcast
from .dsdl_compiler import DsdlPayload, payload_class
from .esc import (
    ESC_NODE_IDS,
    PRIORITY_ESC_STATUS,
    PRIORITY_RAW_COMMAND,
    RAW_COMMAND_MAX,
    RAW_COMMAND_MAX_LEN,
    RAW_COMMAND_MIN,
    esc_status,
    raw_command,
)
from .node import (
    AUTOPILOT_NODE_ID,
    HEALTH_CRITICAL,
    HEALTH_ERROR,
    HEALTH_OK,
    HEALTH_WARNING,
    MODE_INITIALIZATION,
    MODE_MAINTENANCE,
    MODE_OFFLINE,
    MODE_OPERATIONAL,
    MODE_SOFTWARE_UPDATE,
    PRIORITY_NODE_STATUS,
    node_status,
)
from .transport import (
    DEFAULT_TRANSFER_TIMEOUT_S,
    MAX_SESSIONS,
    PRIORITY_HIGH,
    PRIORITY_HIGHEST,
    PRIORITY_LOW,
    PRIORITY_LOWEST,
    PRIORITY_MEDIUM,
    TRANSFER_ID_MODULO,
    crc16_ccitt,
    next_transfer_id,
)

__all__ = [
    # transport
    "PRIORITY_HIGHEST",
    "PRIORITY_HIGH",
    "PRIORITY_MEDIUM",
    "PRIORITY_LOW",
    "PRIORITY_LOWEST",
    "TRANSFER_ID_MODULO",
    "DEFAULT_TRANSFER_TIMEOUT_S",
    "MAX_SESSIONS",
    "next_transfer_id",
    "crc16_ccitt",
    # compiler and broadcast
    "DsdlPayload",
    "payload_class",
    "Payload",
    "MAX_TRANSFER_BYTES",
    "DecodedTransfer",
    "TransferDecoder",
    "encode_broadcast",
    "describe",
    # node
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
    # esc
    "ESC_NODE_IDS",
    "RAW_COMMAND_MAX",
    "RAW_COMMAND_MIN",
    "RAW_COMMAND_MAX_LEN",
    "PRIORITY_RAW_COMMAND",
    "PRIORITY_ESC_STATUS",
    "raw_command",
    "esc_status",
    # actuator
    "ARRAY_COMMAND_TYPE_NAME",
    "ACTUATOR_STATUS_TYPE_NAME",
    "ACTUATOR_COMMANDS_MAX_LEN",
    "COMMAND_TYPE_UNITLESS",
    "COMMAND_TYPE_POSITION",
    "COMMAND_TYPE_FORCE",
    "COMMAND_TYPE_SPEED",
    "COMMAND_TYPE_PWM",
    "POWER_RATING_PCT_UNKNOWN",
    "PAN_SERVO_NODE_ID",
    "PAN_ACTUATOR_ID",
    "PRIORITY_ACTUATOR_COMMAND",
    "PRIORITY_ACTUATOR_STATUS",
    "ActuatorCommand",
    "actuator_array_command",
    "actuator_status",
]
