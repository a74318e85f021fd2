"""Simulated DroneCAN ESC nodes: one per thruster, on the vehicle's CAN bus.

Each node does what a real DroneCAN ESC does:
- applies `uavcan.equipment.esc.RawCommand` element `esc_index` (-8191..8191 = -100..100 %
  of its input range) to its thruster;
- broadcasts `uavcan.equipment.esc.Status` at `status_rate_hz` and
  `uavcan.protocol.NodeStatus` at `node_status_rate_hz`;
- stops its motor when no valid command has arrived for `command_timeout_s`, as real
  ESCs do when their autopilot dies or the bus fails.

Reads: decoded transfers handed to `on_transfer` by the world. Writes: CAN frames
returned from `step`, thruster commands into the world's `ThrusterBank`.
"""

from __future__ import annotations

from dataclasses import dataclass

import can

from messages import dronecan as codec

US_PER_S = 1_000_000
RAW_COMMAND_DATA_TYPE = "uavcan.equipment.esc.RawCommand"


@dataclass(frozen=True)
class EscParams:
    status_rate_hz: float = 10.0
    node_status_rate_hz: float = 1.0
    command_timeout_s: float = 0.5
    bus_voltage_V: float = 16.0
    # Electrical current drawn per newton of thrust to the power 1.5 (momentum theory:
    # shaft power grows with thrust^1.5). Calibrated so that 36 N draws about 12 A at 16 V,
    # the order of a small marine thruster; only informative, nothing controls on it.
    current_per_thrust_1_5_A_per_N1_5: float = 0.055
    water_temperature_K: float = 288.15


class EscNode:
    """One ESC on one vehicle's bus. The world owns the bus and the thruster bank."""

    def __init__(self, node_id: int, esc_index: int, vehicle_index: int, bank, params: EscParams,
                 start_us: int = 0) -> None:
        self.node_id = node_id
        self.esc_index = esc_index
        self.vehicle_index = vehicle_index
        self.bank = bank
        self.params = params
        self._status_period_us = round(US_PER_S / params.status_rate_hz)
        self._node_status_period_us = round(US_PER_S / params.node_status_rate_hz)
        self._timeout_us = round(params.command_timeout_s * US_PER_S)
        self._next_status_us = start_us
        self._next_node_status_us = start_us
        self._start_us = start_us
        self._transfer_ids: dict[str, int] = {}
        self.last_command_us: int | None = None
        self.running = False
        self.commands_applied = 0
        self.timeouts = 0
        #: next_event_us(), kept up to date by the methods that change it (on_transfer, step):
        #: the world reads it at every physics step of every ESC
        self.due_us = self.next_event_us()
        self.stopped_at_us: int | None = None

    def on_transfer(self, t_us: int, decoded: codec.DecodedTransfer) -> None:
        if decoded.data_type_name != RAW_COMMAND_DATA_TYPE:
            return
        cmd = list(decoded.payload.cmd)
        if self.esc_index >= len(cmd):
            return  # a shorter command array does not address this ESC
        raw = max(-codec.RAW_COMMAND_MAX, min(codec.RAW_COMMAND_MAX, int(cmd[self.esc_index])))
        percent = 100.0 * raw / codec.RAW_COMMAND_MAX
        self.bank.set_command_percent(self.vehicle_index, self.esc_index, percent, t_us)
        self.last_command_us = t_us
        self.running = True
        self.stopped_at_us = None
        self.commands_applied += 1
        self.due_us = self.next_event_us()

    def next_event_us(self) -> int:
        """Earliest time at which `step` has something to do (a broadcast or the timeout)."""
        t = min(self._next_status_us, self._next_node_status_us)
        if self.running and self.last_command_us is not None:
            t = min(t, self.last_command_us + self._timeout_us)
        return t

    def step(self, t_us: int, thrust_N: float) -> list[can.Message]:
        """Advance the node's own timers to t_us; return the frames it broadcasts now."""
        if self.running and self.last_command_us is not None and t_us - self.last_command_us >= self._timeout_us:
            self.bank.cut(self.vehicle_index, self.esc_index, t_us)
            self.running = False
            self.stopped_at_us = t_us
            self.timeouts += 1
        frames: list[can.Message] = []
        if t_us >= self._next_status_us:
            self._next_status_us += self._status_period_us
            frames += self._broadcast(self._status(thrust_N), t_us, codec.PRIORITY_ESC_STATUS)
        if t_us >= self._next_node_status_us:
            self._next_node_status_us += self._node_status_period_us
            uptime_s = (t_us - self._start_us) // US_PER_S
            status = codec.node_status(uptime_sec=uptime_s, health=codec.HEALTH_OK, mode=codec.MODE_OPERATIONAL)
            frames += self._broadcast(status, t_us, codec.PRIORITY_NODE_STATUS)
        self.due_us = self.next_event_us()
        return frames

    def _status(self, thrust_N: float):
        p = self.params
        rpm = float(self.bank.rpm[self.vehicle_index, self.esc_index])
        current_A = p.current_per_thrust_1_5_A_per_N1_5 * abs(thrust_N) ** 1.5
        power_pct = abs(self.bank.commanded_percent[self.vehicle_index, self.esc_index])
        return codec.esc_status(
            esc_index=self.esc_index,
            rpm=int(round(rpm)),
            voltage_V=p.bus_voltage_V,
            current_A=current_A,
            temperature_K=p.water_temperature_K,
            power_rating_pct=int(round(min(100.0, power_pct))),
            error_count=self.timeouts,
        )

    def _broadcast(self, payload, t_us: int, priority: int) -> list[can.Message]:
        # DroneCAN keeps one transfer-id counter per data type and node.
        key = type(payload).__name__
        tid = self._transfer_ids.get(key, 0)
        self._transfer_ids[key] = codec.next_transfer_id(tid)
        return codec.encode_broadcast(payload, source_node_id=self.node_id, transfer_id=tid,
                                      priority=priority, timestamp_s=t_us / US_PER_S)
