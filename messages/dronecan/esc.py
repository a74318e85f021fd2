"""The ESC messages: uavcan.equipment.esc.RawCommand and uavcan.equipment.esc.Status.

Reads and writes nothing: constructors of payloads for ``broadcast.encode_broadcast``, with
their ranges from the DSDL, the ESC node ids and the priorities the two messages go at.
Used by the autopilot's ESC link (sends RawCommand at its command rate) and the simulated
ESC nodes (send Status at theirs). Parameters: none.
"""

from __future__ import annotations

from collections.abc import Sequence

from .checks import check_float16, check_int
from .dsdl_compiler import DsdlPayload, field_spec, int_range, payload_class
from .transport import PRIORITY_HIGH, PRIORITY_MEDIUM

__all__ = [
    "ESC_NODE_IDS",
    "RAW_COMMAND_MAX",
    "RAW_COMMAND_MIN",
    "RAW_COMMAND_MAX_LEN",
    "PRIORITY_RAW_COMMAND",
    "PRIORITY_ESC_STATUS",
    "raw_command",
    "esc_status",
]

ESC_NODE_IDS = (21, 22)

# ArduPilot sends esc RawCommand one step above HIGH so it wins arbitration over actuators.
PRIORITY_RAW_COMMAND = PRIORITY_HIGH - 1
PRIORITY_ESC_STATUS = PRIORITY_MEDIUM

_RawCommand = payload_class("uavcan.equipment.esc.RawCommand")
_EscStatus = payload_class("uavcan.equipment.esc.Status")

_CMD_SPEC = field_spec(_RawCommand, "cmd")
RAW_COMMAND_MIN, RAW_COMMAND_MAX = int(_CMD_SPEC.item.low), int(_CMD_SPEC.item.high)
RAW_COMMAND_MAX_LEN = _CMD_SPEC.max_size

_U32_RANGE = int_range(_EscStatus, "error_count")
_RPM_RANGE = int_range(_EscStatus, "rpm")
_POWER_PCT_RANGE = int_range(_EscStatus, "power_rating_pct")
_ESC_INDEX_RANGE = int_range(_EscStatus, "esc_index")


def raw_command(cmd: Sequence[int]) -> DsdlPayload:
    """uavcan.equipment.esc.RawCommand; each command in [RAW_COMMAND_MIN, RAW_COMMAND_MAX]."""
    values = list(cmd)
    if not 1 <= len(values) <= RAW_COMMAND_MAX_LEN:
        raise ValueError(f"RawCommand needs 1..{RAW_COMMAND_MAX_LEN} commands, got {len(values)}")
    for i, v in enumerate(values):
        if type(v) is not int or not RAW_COMMAND_MIN <= v <= RAW_COMMAND_MAX:
            values[i] = check_int(f"cmd[{i}]", v, RAW_COMMAND_MIN, RAW_COMMAND_MAX)
    msg = _RawCommand.__new__(_RawCommand)
    msg.cmd = values
    return msg


def esc_status(
    esc_index: int,
    rpm: int,
    voltage_V: float,
    current_A: float,
    temperature_K: float,
    power_rating_pct: int,
    error_count: int,
) -> DsdlPayload:
    """uavcan.equipment.esc.Status. Float fields may be NaN (unknown), as DroneCAN allows."""
    msg = _EscStatus.__new__(_EscStatus)
    msg.error_count = check_int("error_count", error_count, *_U32_RANGE)
    msg.voltage = check_float16("voltage_V", voltage_V)
    msg.current = check_float16("current_A", current_A)
    msg.temperature = check_float16("temperature_K", temperature_K)
    msg.rpm = check_int("rpm", rpm, *_RPM_RANGE)
    msg.power_rating_pct = check_int("power_rating_pct", power_rating_pct, *_POWER_PCT_RANGE)
    msg.esc_index = check_int("esc_index", esc_index, *_ESC_INDEX_RANGE)
    return msg
