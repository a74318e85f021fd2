"""ESC output: the thruster command onto the CAN bus, and the watch on the ESCs' status.

The command task broadcasts DroneCAN `esc.RawCommand` with what the last control step
commanded (zero when idle). The monitor task lists the ESCs whose `esc.Status` is overdue
(older than ESC_STATUS_TMO_S, or never heard): telemetry reports them, and an armed
vehicle with a lost ESC is CRITICAL. The battery voltage and current come from the same
status messages (both ESCs hang on one battery).

Reads: ESC status through `autopilot.links.esc_link.EscLink` (fed by the CAN bus port).
Writes: RawCommand frames through the ESC link.
Rate: ESC_CMD_RATE_HZ (command), ESC_MON_RATE_HZ (monitor). Parameters: ESC_STATUS_TMO_S.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from autopilot.links.esc_link import EscLink
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from messages import lockstep as ls

#: ESCs on the bus, by esc_index: port (0) and starboard (1) thruster, as allocation orders them
ESC_COUNT = 2


class ThrustCommandSource(Protocol):
    def raw_command(self) -> tuple[int, int]: ...


@dataclass(frozen=True)
class EscStatus:
    battery_voltage_V: float | None    # None until an ESC has reported
    battery_current_A: float | None    # sum over the ESCs heard
    lost: tuple[int, ...]              # esc_index of every ESC whose status is overdue


class EscOutput:
    def __init__(self, params: ParamStore, link: EscLink, thrust: ThrustCommandSource) -> None:
        self._params = params
        self._link = link
        self._thrust = thrust
        self._lost: tuple[int, ...] = ()

    def command_task(self, t_s: float, dt_s: float) -> None:
        self._link.send_raw_command(list(self._thrust.raw_command()), t_s)

    def monitor_task(self, t_s: float, dt_s: float) -> None:
        heard = self._link.esc
        timeout_s = self._params["ESC_STATUS_TMO_S"]
        self._lost = tuple(k for k in range(ESC_COUNT) if k not in heard or t_s - heard[k].t_s > timeout_s)

    def status(self) -> EscStatus:
        # The ESC first heard gives the voltage: both read the same battery.
        heard = list(self._link.esc.values())
        return EscStatus(heard[0].voltage_V if heard else None,
                         sum(s.current_A for s in heard) if heard else None,
                         self._lost)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [Task("esc_command", self._params["ESC_CMD_RATE_HZ"], self.command_task),
                Task("esc_monitor", self._params["ESC_MON_RATE_HZ"], self.monitor_task)]

    def on_tick(self, tick: ls.Tick) -> None:
        pass  # status frames arrive through the CAN bus port

    def on_param_changed(self, name: str) -> None:
        pass
