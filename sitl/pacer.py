"""Wall-clock pacing of the lockstep loop: the one place in sitl/ that reads the wall clock.

With a speed-up factor X the world never runs ahead of X times real time (X = 1 is real
time, for a person at a ground station). Without one (`max`) it runs as fast as the
machine allows and this object does nothing. Simulated results never depend on it:
it only delays the loop.
"""

from __future__ import annotations

import time


class Pacer:
    def __init__(self, speedup: float | None) -> None:
        self.speedup = speedup
        self._wall_start_s = time.monotonic()
        self._sim_start_s: float | None = None

    def wait_until(self, sim_t_s: float) -> None:
        if self.speedup is None:
            return
        if self._sim_start_s is None:
            self._sim_start_s = sim_t_s
            self._wall_start_s = time.monotonic()
            return
        target_wall_s = self._wall_start_s + (sim_t_s - self._sim_start_s) / self.speedup
        ahead_s = target_wall_s - time.monotonic()
        if ahead_s > 0:
            time.sleep(ahead_s)


def wall_clock_s() -> float:
    """Monotonic wall time, for measuring the real-time factor only."""
    return time.monotonic()
