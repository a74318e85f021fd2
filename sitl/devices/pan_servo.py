"""Simulated DroneCAN pan servo: the axis the optical modem head turns on, on the vehicle's bus.

What the node does, as a DroneCAN actuator node (a servo with a position loop) would:

- takes the entries of `uavcan.equipment.actuator.ArrayCommand` addressed to its
  ``actuator_id`` with command_type POSITION: the head's angle relative to the bow, rad,
  positive to starboard (clockwise seen from above, like the heading);
- turns the head toward the last accepted target at most at ``max_rate_deg_s`` (a slew
  limit: the servo's speed is the limit, its acceleration is not modelled), within its
  travel of +-``travel_deg``;
- broadcasts `uavcan.equipment.actuator.Status` (actuator id, position rad, speed rad/s,
  force NaN: the servo has no torque sensor, power_rating_pct = speed over the slew limit)
  at ``status_rate_hz`` and `uavcan.protocol.NodeStatus` at ``node_status_rate_hz`` from
  node ``messages.dronecan.PAN_SERVO_NODE_ID``;
- holds the last target until a new command; when no valid command has come for
  ``command_timeout_s`` (its autopilot died or the bus failed) it stops where the head is
  at that instant and holds that position (it does not return to the bow: a head that
  swings around on its own helps no one, and a servo holds under power), reporting
  HEALTH_WARNING in NodeStatus until the next valid command.

Refused commands change nothing and are counted in ``rejected`` by reason: ``command_type``
(an entry for this actuator that is not POSITION), ``not_finite`` (NaN or infinite value,
which a float16 can carry), ``out_of_travel`` (beyond +-travel: refused rather than clamped,
so a controller that asks for the impossible sees its head stop, not silently go elsewhere;
the autopilot clamps its commands to OPT_PAN_MAX_DEG, which must not exceed the travel) and
``malformed`` (a payload without the fields of an ArrayCommand). Entries for other
actuators are normal traffic on a shared bus; they are counted in ``other_actuator`` only.
Transfers of other types are not looked at.

Timing: a command decoded at ``t_us`` takes effect at ``t_us`` or, if the servo's motion has
already been advanced past that instant (the world steps a pipelined tick's physics before
it reads the tick's CAN frames), at the servo's current time: the past is not rewritten.
Motion is exact between calls (piecewise linear), so the result does not depend on how often
``advance`` is called.

Reads: decoded transfers handed to ``on_transfer`` by the world. Writes: CAN frames returned
from ``step``; the true pan angle (``position_rad``) the world uses to point the head.
Parameters: ``PanServoParams`` (the scenario's ``[pan]`` table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can

from messages import dronecan as codec
from messages.units import US_PER_S

DEFAULT_MAX_RATE_DEG_S = 90.0       # the refined sweep needs about 50 deg/s
DEFAULT_TRAVEL_DEG = 170.0          # as OPT_PAN_MAX_DEG: the cable wrap stops short of astern
DEFAULT_COMMAND_TIMEOUT_S = 1.0     # ten periods of the 10 Hz pan command (OPT_PAN_RATE_HZ)
DEFAULT_STATUS_RATE_HZ = 10.0
DEFAULT_NODE_STATUS_RATE_HZ = 1.0
#: Full scale of power_rating_pct: the servo at its slew limit.
FULL_POWER_PCT = 100
#: Largest travel a pan axis can have: a full turn either way would be the same angle.
MAX_TRAVEL_DEG = 180.0

REJECT_REASONS = ("command_type", "not_finite", "out_of_travel", "malformed")


@dataclass(frozen=True)
class PanServoParams:
    """The pan servo (scenario table ``[pan]``); units in the names."""

    max_rate_deg_s: float = DEFAULT_MAX_RATE_DEG_S
    travel_deg: float = DEFAULT_TRAVEL_DEG
    command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S
    status_rate_hz: float = DEFAULT_STATUS_RATE_HZ
    node_status_rate_hz: float = DEFAULT_NODE_STATUS_RATE_HZ

    def __post_init__(self) -> None:
        for name in ("max_rate_deg_s", "command_timeout_s", "status_rate_hz",
                     "node_status_rate_hz", "travel_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.travel_deg > MAX_TRAVEL_DEG:
            raise ValueError(f"travel_deg must be <= {MAX_TRAVEL_DEG:g}, got {self.travel_deg!r}")

    @property
    def max_rate_rad_s(self) -> float:
        return math.radians(self.max_rate_deg_s)

    @property
    def travel_rad(self) -> float:
        return math.radians(self.travel_deg)


class PanServoNode:
    """One vehicle's pan servo. The world owns the bus and asks it for the head's angle."""

    def __init__(self, params: PanServoParams, node_id: int = codec.PAN_SERVO_NODE_ID,
                 actuator_id: int = codec.PAN_ACTUATOR_ID, start_us: int = 0,
                 initial_position_rad: float = 0.0) -> None:
        if not isinstance(params, PanServoParams):
            raise ValueError("params must be a PanServoParams")
        if abs(initial_position_rad) > params.travel_rad:
            raise ValueError("initial_position_rad is outside the servo's travel")
        self.node_id = node_id
        self.actuator_id = actuator_id
        self.params = params
        self._rate_rad_per_us = params.max_rate_rad_s / US_PER_S
        self._travel_rad = params.travel_rad
        self._status_period_us = round(US_PER_S / params.status_rate_hz)
        self._node_status_period_us = round(US_PER_S / params.node_status_rate_hz)
        self._timeout_us = round(params.command_timeout_s * US_PER_S)
        self._start_us = start_us
        self._next_status_us = start_us
        self._next_node_status_us = start_us
        self._transfer_ids: dict[str, int] = {}
        self._t_us = start_us
        self._position_rad = float(initial_position_rad)
        self._target_rad = float(initial_position_rad)
        self._speed_rad_s = 0.0
        self.last_command_us: int | None = None
        self.holding_after_timeout = False
        self.commands_applied = 0
        self.timeouts = 0
        self.other_actuator = 0
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)

    # ------------------------------------------------------------------ state
    @property
    def position_rad(self) -> float:
        """True pan angle at the servo's current time, rad from the bow, + to starboard."""
        return self._position_rad

    @property
    def target_rad(self) -> float:
        return self._target_rad

    @property
    def speed_rad_s(self) -> float:
        """Signed angular speed over the last advance, rad/s."""
        return self._speed_rad_s

    # ----------------------------------------------------------------- input
    def on_transfer(self, t_us: int, decoded: codec.DecodedTransfer) -> None:
        if decoded.data_type_name != codec.ARRAY_COMMAND_TYPE_NAME:
            return
        try:
            entries = [(int(c.actuator_id), int(c.command_type), float(c.command_value))
                       for c in decoded.payload.commands]
        except (AttributeError, TypeError, ValueError):
            self.rejected["malformed"] += 1
            return
        accepted: float | None = None
        for actuator_id, command_type, value in entries:
            if actuator_id != self.actuator_id:
                self.other_actuator += 1
            elif command_type != codec.COMMAND_TYPE_POSITION:
                self.rejected["command_type"] += 1
            elif not math.isfinite(value):
                self.rejected["not_finite"] += 1
            elif abs(value) > self._travel_rad:
                self.rejected["out_of_travel"] += 1
            else:
                accepted = value   # the last valid entry for this actuator wins
        if accepted is None:
            return
        self.advance(t_us)
        self._target_rad = accepted
        self.last_command_us = max(t_us, self._t_us)
        self.holding_after_timeout = False
        self.commands_applied += 1

    # ------------------------------------------------------------------ time
    def advance(self, t_us: int) -> float:
        """Move the head to where it is at ``t_us`` (no-op for a time already passed);
        returns the pan angle, rad. Applies the command timeout at its exact instant."""
        if self.last_command_us is not None and not self.holding_after_timeout:
            timeout_at_us = self.last_command_us + self._timeout_us
            if timeout_at_us <= t_us:
                self._move_to(timeout_at_us)
                self._target_rad = self._position_rad
                self.holding_after_timeout = True
                self.timeouts += 1
        self._move_to(t_us)
        return self._position_rad

    def next_event_us(self) -> int:
        """Earliest time at which ``step`` has a broadcast to send."""
        return min(self._next_status_us, self._next_node_status_us)

    def step(self, t_us: int) -> list[can.Message]:
        """Advance to ``t_us``; return the frames the node broadcasts now."""
        self.advance(t_us)
        frames: list[can.Message] = []
        if t_us >= self._next_status_us:
            self._next_status_us += self._status_period_us
            frames += self._broadcast(self._status(), t_us, codec.PRIORITY_ACTUATOR_STATUS)
        if t_us >= self._next_node_status_us:
            self._next_node_status_us += self._node_status_period_us
            uptime_s = (t_us - self._start_us) // US_PER_S
            health = codec.HEALTH_WARNING if self.holding_after_timeout else codec.HEALTH_OK
            status = codec.node_status(uptime_sec=uptime_s, health=health, mode=codec.MODE_OPERATIONAL)
            frames += self._broadcast(status, t_us, codec.PRIORITY_NODE_STATUS)
        return frames

    # ------------------------------------------------------------- internals
    def _move_to(self, t_us: int) -> None:
        dt_us = t_us - self._t_us
        if dt_us <= 0:
            return
        error_rad = self._target_rad - self._position_rad
        step_rad = math.copysign(min(abs(error_rad), self._rate_rad_per_us * dt_us), error_rad)
        self._position_rad += step_rad
        self._speed_rad_s = step_rad * US_PER_S / dt_us
        self._t_us = t_us

    def _status(self):
        power_pct = round(min(float(FULL_POWER_PCT),
                              FULL_POWER_PCT * abs(self._speed_rad_s) / self.params.max_rate_rad_s))
        return codec.actuator_status(actuator_id=self.actuator_id, position=self._position_rad,
                                     force=math.nan, speed=self._speed_rad_s,
                                     power_rating_pct=power_pct)

    def _broadcast(self, payload, t_us: int, priority: int) -> list[can.Message]:
        # DroneCAN keeps one transfer-id counter per data type and node.
        key = type(payload).__name__
        tid = self._transfer_ids.get(key, 0)
        self._transfer_ids[key] = codec.next_transfer_id(tid)
        return codec.encode_broadcast(payload, source_node_id=self.node_id, transfer_id=tid,
                                      priority=priority, timestamp_s=t_us / US_PER_S)
