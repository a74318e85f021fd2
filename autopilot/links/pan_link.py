"""DroneCAN pan-axis link: the optical head's servo, driven only through these CAN frames.

Broadcasts `uavcan.equipment.actuator.ArrayCommand` with one entry (actuator
``PAN_ACTUATOR_ID``, COMMAND_TYPE_POSITION, the head's angle from the bow in rad, positive
to starboard) from the autopilot's node at PRIORITY_ACTUATOR_COMMAND, and keeps the latest
`uavcan.equipment.actuator.Status` of that actuator from the servo's node
(``PAN_SERVO_NODE_ID``): its position, speed and the time it was sent.

The value goes on the wire as a float16; :func:`float16_toward_zero_within` picks the
float16 nearest the asked angle that is not beyond the travel, so that a command clamped to
the travel is never rounded past it (the servo refuses those).

Garbage is counted, never raised: frames the transfer decoder throws away (its
``rejected`` counters, by reason) and, in ``rejected`` here, Status transfers from the
servo's node that cannot be used: ``not_finite`` (a NaN or infinite position),
``other_actuator`` (an actuator id that is not the pan axis) and ``malformed`` (a payload
without the fields of an actuator Status).

Reads: frames from the bus (through the CAN bus port). Writes: ArrayCommand frames.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import can

from messages import dronecan as codec

_FLOAT16 = struct.Struct("<e")
_FLOAT16_BITS = struct.Struct("<H")
REJECT_REASONS = ("not_finite", "other_actuator", "malformed")


def float16_toward_zero_within(value: float, limit: float) -> float:
    """The float16 nearest ``value`` whose magnitude does not exceed ``limit`` (both finite,
    |value| <= limit): nearest rounding, stepped one float16 toward zero if it went past."""
    rounded = _FLOAT16.unpack(_FLOAT16.pack(value))[0]
    if abs(rounded) <= limit:
        return rounded
    # One step toward zero in the bit pattern (sign-magnitude: the magnitude bits minus one).
    (bits,) = _FLOAT16_BITS.unpack(_FLOAT16.pack(rounded))
    return _FLOAT16.unpack(_FLOAT16_BITS.pack(bits - 1))[0]


@dataclass(frozen=True)
class PanFeedback:
    """The pan servo's last Status: when it was sent, position (rad, + starboard), speed (rad/s)."""

    t_s: float
    position_rad: float
    speed_rad_s: float


class PanLink:
    def __init__(self, bus: can.BusABC, node_id: int, servo_node_id: int = codec.PAN_SERVO_NODE_ID,
                 actuator_id: int = codec.PAN_ACTUATOR_ID) -> None:
        self.bus = bus
        self.node_id = node_id
        self.servo_node_id = servo_node_id
        self.actuator_id = actuator_id
        self.decoder = codec.TransferDecoder()
        self._transfer_id = 0
        self.feedback: PanFeedback | None = None
        self.frames_sent = 0
        self.commands_sent = 0
        self.statuses = 0
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)

    @property
    def garbage(self) -> int:
        """Frames and Status transfers thrown away since boot (decoder's and ours)."""
        return sum(self.decoder.rejected.values()) + sum(self.rejected.values())

    def send_position(self, angle_rad: float, travel_rad: float, t_s: float) -> float:
        """Command the head to ``angle_rad`` (already within +-travel_rad); returns the value sent."""
        value = float16_toward_zero_within(angle_rad, travel_rad)
        payload = codec.actuator_array_command([(self.actuator_id, codec.COMMAND_TYPE_POSITION, value)])
        frames = codec.encode_broadcast(payload, source_node_id=self.node_id, transfer_id=self._transfer_id,
                                        priority=codec.PRIORITY_ACTUATOR_COMMAND, timestamp_s=t_s)
        self._transfer_id = codec.next_transfer_id(self._transfer_id)
        for f in frames:
            self.bus.send(f)
            self.frames_sent += 1
        self.commands_sent += 1
        return value

    def ingest(self, frame: can.Message) -> None:
        """One frame off the bus (when no CanBusPort decodes for this link)."""
        d = self.decoder.feed(frame)
        if d is not None:
            self.on_transfer(d)

    def on_transfer(self, d: codec.DecodedTransfer) -> None:
        if d.data_type_name != codec.ACTUATOR_STATUS_TYPE_NAME or d.source_node_id != self.servo_node_id:
            return
        try:
            actuator_id = int(d.payload.actuator_id)
            position_rad = float(d.payload.position)
            speed_rad_s = float(d.payload.speed)
        except (AttributeError, TypeError, ValueError):
            self.rejected["malformed"] += 1
            return
        if actuator_id != self.actuator_id:
            self.rejected["other_actuator"] += 1
            return
        if not math.isfinite(position_rad):
            self.rejected["not_finite"] += 1
            return
        self.statuses += 1
        self.feedback = PanFeedback(d.timestamp_s, position_rad, speed_rad_s)
