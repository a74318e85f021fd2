"""Pan axis: the optical head's servo on the vehicle's CAN bus, commanded at a fixed rate.

The command task sends the pan target of the beam alignment (`PanTargetSource`) as a
DroneCAN ArrayCommand position, clamped to +-OPT_PAN_MAX_DEG; when the alignment has no new
target it repeats the last one (0, the bow, at first), so the servo never reaches its
command timeout while the axis is in use. The axis is commanded only once its servo has been
heard on the bus (an actuator Status from its node): a vehicle without an optical head gets
no pan traffic on its bus. The servo's Status gives the head's position and the age of that
feedback, which telemetry and the alignment report.

Reads: the servo's Status through `autopilot.links.pan_link.PanLink` (fed by the CAN bus
port), the alignment's target. Writes: ArrayCommand frames through the pan link.
Rate: OPT_PAN_RATE_HZ (command). Parameters: OPT_PAN_RATE_HZ, OPT_PAN_MAX_DEG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from autopilot import optical_config
from autopilot.links.pan_link import PanLink
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from messages import lockstep as ls
from messages.units import US_PER_S

#: The head's parked position: along the bow.
PARKED_RAD = 0.0


class PanTargetSource(Protocol):
    def pan_target_rad(self) -> float | None:
        """The head's desired angle from the bow (rad, + starboard), or None to hold the last."""
        ...


@dataclass(frozen=True)
class PanStatus:
    position_rad: float            # the servo's last reported position; NaN before the first
    feedback_age_s: float | None   # simulated seconds since that report; None before it
    commanded_rad: float | None    # the last value sent; None before the first command
    commands_sent: int
    garbage: int                   # frames and Status transfers thrown away


class PanAxis:
    def __init__(self, params: ParamStore, link: PanLink, targets: PanTargetSource) -> None:
        self._params = params
        self._link = link
        self._targets = targets
        self._last_rad = PARKED_RAD
        self._commanded_rad: float | None = None
        self._now_s = 0.0

    @property
    def position_rad(self) -> float:
        """The head's angle from the servo's feedback, rad (NaN before the first)."""
        fb = self._link.feedback
        return fb.position_rad if fb is not None else math.nan

    def command_task(self, t_s: float, dt_s: float) -> None:
        if self._link.feedback is None:
            return  # no servo heard on the bus: nothing to drive
        target = self._targets.pan_target_rad()
        if target is not None and math.isfinite(target):
            self._last_rad = target
        travel_rad = optical_config.pan_travel_rad(self._params)
        self._commanded_rad = self._link.send_position(
            min(max(self._last_rad, -travel_rad), travel_rad), travel_rad, t_s)

    def status(self) -> PanStatus:
        fb = self._link.feedback
        return PanStatus(fb.position_rad if fb is not None else math.nan,
                         self._now_s - fb.t_s if fb is not None else None,
                         self._commanded_rad, self._link.commands_sent, self._link.garbage)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [Task("pan_command", optical_config.pan_rate_hz(self._params), self.command_task)]

    def on_tick(self, tick: ls.Tick) -> None:
        self._now_s = tick.t_us / US_PER_S   # status frames arrive through the CAN bus port

    def on_param_changed(self, name: str) -> None:
        pass  # the travel is read at every command; the rate is the task table's (fixed at boot)
