"""The two horizontal stern thrusters of every MEDUSA vehicle (truth side).

Reads:   thruster commands in percent [-100, 100] with the time they were issued
         (``ThrusterBank.set_command_percent``, fed by the ESC device models).
Writes:  thrust per thruster, (n_vehicles, 2) newtons, once per physics step
         (``ThrusterBank.step``); ``body_wrench`` maps thrust to [X_N, Y_N, N_N_m].
Rate:    ``step`` once per world physics step of ``dt_s`` (default 0.01 s).
Params:  ``ThrusterParams`` (facts.md): positions, thrust coefficient, RPM per percent,
         dead zone, pure delay, first-order RPM lag pole, thrust saturation.

Signal chain per thruster, in this order:
  command % --clip [-100, 100]--> pure delay --> dead zone and gain (RPM reference)
  --> first-order lag on RPM --> F = c RPM |RPM| --> clip to +-max_thrust_N.

Timing conventions (integer microseconds, as the world keeps time):
  - A command issued at ``t_us`` takes effect at the first step whose ``t_us`` is
    >= t_us + delay_us, i.e. the delay is rounded up to the step grid.
  - ``step(t_us)`` covers the interval [t_us, t_us + dt]: commands effective at or
    before t_us drive the lag over it, discretised exactly (zero-order-hold reference,
    rpm += (1 - exp(-pole dt)) (ref - rpm)); the returned thrust is the value at
    t_us + dt, for the world to hold over that interval.
Thruster index 0 is port (y = -0.15 m), 1 is starboard (y = +0.15 m).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from messages.units import US_PER_S

PORT = 0
STARBOARD = 1
THRUSTERS_PER_VEHICLE = 2
PERCENT_LIMIT = 100.0
# A dt that is not a whole number of microseconds would make the step grid drift.
_DT_ROUNDING_TOLERANCE_US = 1e-3


@dataclass(frozen=True)
class ThrusterParams:
    """Thruster geometry and dynamics; both thrusters push along body +x."""

    positions_body_m: tuple[tuple[float, float], tuple[float, float]] = (
        (-0.25, -0.15), (-0.25, 0.15))
    thrust_coeff_N_per_rpm2: float = 1.77778e-6
    rpm_per_percent: float = 45.0
    dead_zone_percent: float = 8.6
    delay_s: float = 0.345
    lag_pole_rad_s: float = 7.2115
    max_thrust_N: float = 36.0

    def __post_init__(self) -> None:
        pos = self.positions_body_m
        if (len(pos) != THRUSTERS_PER_VEHICLE
                or any(len(p) != 2 or not all(math.isfinite(c) for c in p) for p in pos)):
            raise ValueError("positions_body_m must be two finite (x_m, y_m) pairs, "
                             f"got {pos!r}")
        checks = (
            ("thrust_coeff_N_per_rpm2", self.thrust_coeff_N_per_rpm2 > 0.0),
            ("rpm_per_percent", self.rpm_per_percent > 0.0),
            ("dead_zone_percent", 0.0 <= self.dead_zone_percent < PERCENT_LIMIT),
            ("delay_s", self.delay_s >= 0.0),
            ("lag_pole_rad_s", self.lag_pole_rad_s > 0.0),
            ("max_thrust_N", self.max_thrust_N > 0.0),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"ThrusterParams.{name} out of range: {value!r}")

    @cached_property
    def wrench_matrix(self) -> np.ndarray:
        """(2, 3) map from thrust (row vector) to [X_N, Y_N, N_N_m]: N = x Fy - y Fx."""
        b = np.zeros((THRUSTERS_PER_VEHICLE, 3))
        for i, (_x_m, y_m) in enumerate(self.positions_body_m):
            b[i, 0] = 1.0
            b[i, 2] = -y_m
        b.setflags(write=False)
        return b

    def rpm_reference(self, percent: float) -> float:
        """Static map from an (already clipped) command to the RPM the lag tends to."""
        if abs(percent) < self.dead_zone_percent:
            return 0.0
        return self.rpm_per_percent * percent


def body_wrench(thrust_N: np.ndarray, params: ThrusterParams) -> np.ndarray:
    """Body wrench (N, 3) [X_N, Y_N, N_N_m] from thrust (N, 2) [port, starboard].

    Elementwise rather than a matrix product: BLAS may fuse multiply-adds, and then
    equal thrusts on symmetric thrusters leave a ~1e-16 N m yaw moment, which the
    directionally unstable fast vehicle amplifies into a visible turn.
    """
    thrust_N = np.asarray(thrust_N, dtype=float)
    if thrust_N.ndim != 2 or thrust_N.shape[1] != THRUSTERS_PER_VEHICLE:
        raise ValueError(f"thrust_N must have shape (N, {THRUSTERS_PER_VEHICLE}), "
                         f"got {thrust_N.shape}")
    (_x0_m, y0_m), (_x1_m, y1_m) = params.positions_body_m
    f0 = thrust_N[:, PORT]
    f1 = thrust_N[:, STARBOARD]
    out = np.zeros((thrust_N.shape[0], 3))
    out[:, 0] = f0 + f1
    out[:, 2] = -(y0_m * f0 + y1_m * f1)
    return out


class ThrusterBank:
    """Delay, dead zone, RPM lag and saturation of every thruster of a fleet."""

    def __init__(self, n_vehicles: int, params: ThrusterParams, dt_s: float) -> None:
        if not (isinstance(n_vehicles, (int, np.integer)) and n_vehicles >= 1):
            raise ValueError(f"n_vehicles must be an int >= 1, got {n_vehicles!r}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        dt_us = round(dt_s * US_PER_S)
        if dt_us < 1 or abs(dt_s * US_PER_S - dt_us) > _DT_ROUNDING_TOLERANCE_US:
            raise ValueError(f"dt_s must be a whole number of microseconds, got {dt_s!r}")
        self._n = int(n_vehicles)
        self._params = params
        self._dt_us = dt_us
        self._delay_us = round(params.delay_s * US_PER_S)
        self._lag_gain = 1.0 - math.exp(-params.lag_pole_rad_s * dt_us / US_PER_S)
        shape = (self._n, THRUSTERS_PER_VEHICLE)
        self._rpm = np.zeros(shape)
        self._rpm_ref = np.zeros(shape)
        self._percent = np.zeros(shape)
        # Min-heap of (effective_t_us, seq, vehicle, thruster, percent): seq keeps
        # commands with the same effective time in issue order, so the last one wins.
        self._pending: list[tuple[int, int, int, int, float]] = []
        self._seq = 0
        self._last_step_t_us: int | None = None

    @property
    def n_vehicles(self) -> int:
        return self._n

    @property
    def dt_us(self) -> int:
        return self._dt_us

    @property
    def delay_us(self) -> int:
        return self._delay_us

    @property
    def rpm(self) -> np.ndarray:
        """RPM of every thruster at the end of the last step, (n_vehicles, 2), a copy."""
        return self._rpm.copy()

    @property
    def commanded_percent(self) -> np.ndarray:
        """Last command (clipped percent) that took effect, (n_vehicles, 2), a copy."""
        return self._percent.copy()

    @property
    def pending_commands(self) -> int:
        return len(self._pending)

    def set_command_percent(self, vehicle: int, thruster: int, percent: float,
                            t_us: int) -> None:
        """Queue a command issued at ``t_us``; it takes effect ``delay_s`` later."""
        if not isinstance(vehicle, (int, np.integer)) or not (0 <= vehicle < self._n):
            raise ValueError(f"vehicle index {vehicle!r} out of range [0, {self._n})")
        if (not isinstance(thruster, (int, np.integer))
                or not (0 <= thruster < THRUSTERS_PER_VEHICLE)):
            raise ValueError(f"thruster index {thruster!r} out of range "
                             f"[0, {THRUSTERS_PER_VEHICLE})")
        percent = float(percent)
        if not math.isfinite(percent):
            raise ValueError(f"thruster command must be finite, got {percent!r}")
        if not isinstance(t_us, (int, np.integer)) or t_us < 0:
            raise ValueError(f"t_us must be an int >= 0 (microseconds), got {t_us!r}")
        percent = min(PERCENT_LIMIT, max(-PERCENT_LIMIT, percent))
        heapq.heappush(self._pending, (int(t_us) + self._delay_us, self._seq,
                                       int(vehicle), int(thruster), percent))
        self._seq += 1

    def cut(self, vehicle: int, thruster: int, t_us: int) -> None:
        """The ESC cuts motor drive now (its command timeout fired), bypassing the delay.

        The command delay models the path from a command to the motor; an ESC's own
        decision to stop acts at the motor at once. Commands still in flight are
        discarded, and the rotor then spins down through the first-order lag.
        """
        if not (0 <= vehicle < self._n) or not (0 <= thruster < THRUSTERS_PER_VEHICLE):
            raise ValueError(f"no thruster ({vehicle}, {thruster})")
        self._pending = [c for c in self._pending if not (c[2] == vehicle and c[3] == thruster)]
        heapq.heapify(self._pending)
        self._percent[vehicle, thruster] = 0.0
        self._rpm_ref[vehicle, thruster] = 0.0

    def step(self, t_us: int) -> np.ndarray:
        """Advance over [t_us, t_us + dt]; returns thrust (n_vehicles, 2) at t_us + dt."""
        if self._last_step_t_us is not None and t_us <= self._last_step_t_us:
            raise ValueError(f"step times must increase: got {t_us} after "
                             f"{self._last_step_t_us}")
        self._last_step_t_us = t_us
        pending = self._pending
        if pending and pending[0][0] <= t_us:
            params = self._params
            while pending and pending[0][0] <= t_us:
                _eff, _seq, vehicle, thruster, percent = heapq.heappop(pending)
                self._percent[vehicle, thruster] = percent
                self._rpm_ref[vehicle, thruster] = params.rpm_reference(percent)
        rpm = self._rpm
        rpm += self._lag_gain * (self._rpm_ref - rpm)
        limit = self._params.max_thrust_N
        thrust = self._params.thrust_coeff_N_per_rpm2 * rpm * np.abs(rpm)
        np.minimum(thrust, limit, out=thrust)
        np.maximum(thrust, -limit, out=thrust)
        return thrust
