"""How well the fleet keeps formation: the coordination error, measured on the truth.

Each vehicle's true progress along its own path is gamma_i = s_i / L_i, with s_i the arc
length of the path point closest to the vehicle's true position (not the autopilot's
virtual target). While every vehicle's mission runs, the coordination error is

    e(t) = max over pairs |gamma_i - gamma_j| * mean(L)      (metres)

the distance, along a typical path, between the most advanced and the most delayed
vehicle. The fleet has converged at the first time after which e stays at or below
`converged_m` until the end; the steady RMS and maximum are taken from `steady_after_s`
later (right after the crossing, e is by definition just under the threshold, which says
nothing about the steady state).

After a known disturbance that ends at t_d (an outage of the acoustic channel), the fleet has
re-converged at the first time t >= t_d after which e stays at or below `converged_m` until
the end: `reconverged_after_s(t_d)` is t - t_d (0 if it never left the threshold).

Reads: per-row gammas from the run log. Writes: nothing (the run log writes the series).
Parameters: converged_m, steady_after_s (scenario `coord_converged_m`, `coord_steady_after_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class CoordinationMetrics:
    converged_m: float
    steady_after_s: float = 0.0
    start_s: float | None = None           # first instant with every mission running
    times_s: list[float] = field(default_factory=list)
    errors_m: list[float] = field(default_factory=list)

    def add(self, t_s: float, gammas: list[float], mean_length_m: float) -> float:
        """Record one instant where every mission runs; returns the error in metres."""
        if self.start_s is None:
            self.start_s = t_s
        error_m = (max(gammas) - min(gammas)) * mean_length_m
        self.times_s.append(t_s)
        self.errors_m.append(error_m)
        return error_m

    def _converged_index(self) -> int | None:
        k = len(self.errors_m)
        while k > 0 and self.errors_m[k - 1] <= self.converged_m:
            k -= 1
        return k if k < len(self.errors_m) else None

    def reconverged_after_s(self, t_s: float) -> float | None:
        """Seconds from ``t_s`` until the error is within ``converged_m`` for good; None if it
        is not by the end of the record, or nothing was recorded from ``t_s`` on."""
        k = self._converged_index()
        if k is None or self.times_s[-1] < t_s:
            return None
        return max(0.0, self.times_s[k] - t_s)

    def summary(self) -> dict:
        k = self._converged_index()
        if k is None or self.start_s is None:
            return {"coordination_error_rms_m": None, "coordination_error_max_m": None, "converged_s": None,
                    "coordination_samples": len(self.errors_m), "converged_threshold_m": self.converged_m}
        steady_from_s = self.times_s[k] + self.steady_after_s
        tail = [e for t, e in zip(self.times_s[k:], self.errors_m[k:], strict=True) if t >= steady_from_s]
        if not tail:
            tail = self.errors_m[k:]  # converged too late for a steady window: use what there is
        return {
            "coordination_error_rms_m": math.sqrt(sum(e * e for e in tail) / len(tail)),
            "coordination_error_max_m": max(tail),
            # seconds from the moment every mission was running
            "converged_s": self.times_s[k] - self.start_s,
            "coordination_samples": len(self.errors_m),
            "converged_threshold_m": self.converged_m,
            "steady_samples": len(tail),
        }
