"""Navigation: the vehicle's belief about where it is, from its own sensors only.

Feeds every reading of a tick (position fixes, heading, surge speed, yaw rate; typed
lockstep samples) into the navigation filter, and answers the estimate at a given time.
The control task asks once per control step; that estimate is the one the vehicle
reports, so telemetry shows exactly what the controller used.

Reads: the tick's sensor readings. Writes: nothing; `status` holds the last estimate.
Rate: readings as they come (about 30 per simulated second); estimates at the control rate.
Parameters: the filter's noise model (NavFilterParams defaults, matching the sensors).
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.nav.filter import NavEstimate, NavFilter, NavFilterParams
from autopilot.scheduler import Task
from messages import lockstep as ls

S_PER_US = 1e-6


@dataclass(frozen=True)
class NavigationStatus:
    estimate: NavEstimate | None   # the last one the control task used; None before the first
    readings_rejected: int         # readings the filter refused (non-finite, out of order)


class Navigation:
    def __init__(self, params: NavFilterParams | None = None) -> None:
        self._filter = NavFilter(params if params is not None else NavFilterParams())
        self._latest: NavEstimate | None = None

    def ingest(self, r: ls.SensorSample) -> None:
        t_s = r.t_us * S_PER_US
        if isinstance(r, ls.PositionSample):
            self._filter.update_position(t_s, r.north_m, r.east_m)
        elif isinstance(r, ls.HeadingSample):
            self._filter.update_heading(t_s, r.heading_rad)
        elif isinstance(r, ls.SurgeSpeedSample):
            self._filter.update_surge_speed(t_s, r.surge_speed_m_s)
        elif isinstance(r, ls.YawRateSample):
            self._filter.update_yaw_rate(t_s, r.yaw_rate_rad_s)

    def estimate(self, t_s: float) -> NavEstimate:
        """The belief at ``t_s``; it becomes the one the status reports."""
        self._latest = self._filter.estimate(t_s)
        return self._latest

    def status(self) -> NavigationStatus:
        return NavigationStatus(self._latest, self._filter.rejected)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return []

    def on_tick(self, tick: ls.Tick) -> None:
        for reading in tick.readings:
            self.ingest(reading)

    def on_param_changed(self, name: str) -> None:
        pass
