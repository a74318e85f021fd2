"""The actuator messages: uavcan.equipment.actuator.ArrayCommand and .Status.

Reads and writes nothing: constructors of payloads for ``broadcast.encode_broadcast``, with
their ranges and command types from the DSDL, and the priorities the two messages go at.
A decoded ArrayCommand's ``commands`` is a list of Command payloads (``actuator_id``,
``command_type``, ``command_value``); a decoded Status has the fields of ``actuator_status``.
Whether a value is linear or angular depends on the actuator: for a rotary axis such as a
pan axis, positions are in rad, forces in N m and speeds in rad/s. Parameters: none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

from .checks import check_float16, check_int
from .dsdl_compiler import DsdlPayload, field_spec, int_range, payload_class
from .transport import PRIORITY_HIGH, PRIORITY_MEDIUM

__all__ = [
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

ARRAY_COMMAND_TYPE_NAME = "uavcan.equipment.actuator.ArrayCommand"
ACTUATOR_STATUS_TYPE_NAME = "uavcan.equipment.actuator.Status"

#: The optical modem head's pan axis: its own node on the vehicle's bus (clear of the
#: autopilot's and the ESCs' ids) and the actuator id its ArrayCommand entries carry.
PAN_SERVO_NODE_ID = 30
PAN_ACTUATOR_ID = 0

# ArduPilot sends actuator commands at HIGH, one step below its esc RawCommand.
PRIORITY_ACTUATOR_COMMAND = PRIORITY_HIGH
# Feedback goes at the level of the ESCs' own Status.
PRIORITY_ACTUATOR_STATUS = PRIORITY_MEDIUM

_ArrayCommand = payload_class(ARRAY_COMMAND_TYPE_NAME)
_Command = payload_class("uavcan.equipment.actuator.Command")
_ActuatorStatus = payload_class(ACTUATOR_STATUS_TYPE_NAME)

ACTUATOR_COMMANDS_MAX_LEN = field_spec(_ArrayCommand, "commands").max_size

COMMAND_TYPE_UNITLESS = _Command.COMMAND_TYPE_UNITLESS
COMMAND_TYPE_POSITION = _Command.COMMAND_TYPE_POSITION
COMMAND_TYPE_FORCE = _Command.COMMAND_TYPE_FORCE
COMMAND_TYPE_SPEED = _Command.COMMAND_TYPE_SPEED
COMMAND_TYPE_PWM = _Command.COMMAND_TYPE_PWM
_COMMAND_TYPES = (COMMAND_TYPE_UNITLESS, COMMAND_TYPE_POSITION, COMMAND_TYPE_FORCE, COMMAND_TYPE_SPEED,
                  COMMAND_TYPE_PWM)

POWER_RATING_PCT_UNKNOWN = _ActuatorStatus.POWER_RATING_PCT_UNKNOWN
#: A known power rating runs from 0 (unloaded) to this (full load), in percent.
_POWER_RATING_FULL_PCT = 100

_ACTUATOR_ID_RANGE = int_range(_Command, "actuator_id")
_COMMAND_TYPE_RANGE = int_range(_Command, "command_type")
_STATUS_ACTUATOR_ID_RANGE = int_range(_ActuatorStatus, "actuator_id")
_POWER_PCT_RANGE = int_range(_ActuatorStatus, "power_rating_pct")


class ActuatorCommand(NamedTuple):
    """One entry of an ArrayCommand. ``command_value``'s unit follows ``command_type``:
    unitless in [-1, 1], position (m or rad), force (N or N m), speed (m/s or rad/s), PWM (us).
    """

    actuator_id: int
    command_type: int
    command_value: float


def actuator_array_command(commands: Sequence[ActuatorCommand | Sequence[Any]]) -> DsdlPayload:
    """uavcan.equipment.actuator.ArrayCommand of 1..15 (actuator_id, command_type, command_value).

    ``command_type`` is one of the COMMAND_TYPE_* constants; ``command_value`` must be a
    finite number that fits a float16 (it is sent rounded to one, as libuavcan rounds).
    """
    entries = list(commands)
    if not 1 <= len(entries) <= ACTUATOR_COMMANDS_MAX_LEN:
        raise ValueError(f"ArrayCommand needs 1..{ACTUATOR_COMMANDS_MAX_LEN} commands, got {len(entries)}")
    out = []
    for i, entry in enumerate(entries):
        try:
            actuator_id, command_type, command_value = entry
        except (TypeError, ValueError):
            raise ValueError(f"commands[{i}] must be (actuator_id, command_type, command_value), "
                             f"got {entry!r}") from None
        command = _Command.__new__(_Command)
        command.actuator_id = check_int(f"commands[{i}].actuator_id", actuator_id, *_ACTUATOR_ID_RANGE)
        command.command_type = check_int(f"commands[{i}].command_type", command_type, *_COMMAND_TYPE_RANGE)
        if command.command_type not in _COMMAND_TYPES:
            raise ValueError(f"commands[{i}].command_type = {command_type} is none of {_COMMAND_TYPES}")
        command.command_value = check_float16(f"commands[{i}].command_value", command_value, allow_nan=False)
        out.append(command)
    msg = _ArrayCommand.__new__(_ArrayCommand)
    msg.commands = out
    return msg


def actuator_status(
    actuator_id: int,
    position: float,
    force: float,
    speed: float,
    power_rating_pct: int,
) -> DsdlPayload:
    """uavcan.equipment.actuator.Status: position (m or rad), force (N or N m), speed (m/s or rad/s).

    Unknown floats are NaN, as the DSDL asks; ``power_rating_pct`` is 0..100 or
    POWER_RATING_PCT_UNKNOWN.
    """
    msg = _ActuatorStatus.__new__(_ActuatorStatus)
    msg.actuator_id = check_int("actuator_id", actuator_id, *_STATUS_ACTUATOR_ID_RANGE)
    msg.position = check_float16("position", position)
    msg.force = check_float16("force", force)
    msg.speed = check_float16("speed", speed)
    pct = check_int("power_rating_pct", power_rating_pct, *_POWER_PCT_RANGE)
    if _POWER_RATING_FULL_PCT < pct < POWER_RATING_PCT_UNKNOWN:
        raise ValueError(f"power_rating_pct = {pct}: 0..{_POWER_RATING_FULL_PCT} "
                         f"or {POWER_RATING_PCT_UNKNOWN} (unknown)")
    msg.power_rating_pct = pct
    return msg
