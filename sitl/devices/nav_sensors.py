"""Navigation sensors of one vehicle: what its hardware reports, never the truth itself.

Reads:   the vehicle's true state row (6,) [X_M, Y_M, PSI_RAD, U_M_S, V_M_S, R_RAD_S]
         (see sitl.dynamics.medusa) at every physics step, with the step time t_us.
Writes:  ``Reading`` records when each sensor's schedule is due (``lockstep_sample`` gives
         each as the typed sample the lockstep wire carries):
           POSITION     (north_m, east_m)   GNSS at the surface / USBL fix
           HEADING      (psi_rad,)          AHRS, wrapped to (-pi, pi]
           SURGE_SPEED  (u_m_s,)            speed through water (DVL / speed log)
           YAW_RATE     (r_rad_s,)          gyro
Rate:    ``sample`` is called at the physics rate (default 100 Hz); each sensor fires
         at its own rate on an integer-microsecond grid phase_us + k * period_us.
Params:  ``NavSensorParams``: rate (Hz) and Gaussian noise std per sensor,
         noise_enabled. A rate of 0 Hz disables that sensor.

A reading is stamped with the time of the step that produced it (the first step at or
after its due time), values = truth at that step + independent N(0, std^2) noise per
value. Periods are round(1e6 / rate_hz) microseconds. If the caller steps more coarsely
than a sensor's period, missed samples are dropped (one reading per call at most per
sensor), not bunched up. Noise comes only from the suite's own Generator, in a fixed
order, so the same seed and the same truth give the same readings.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from messages import lockstep as ls
from sitl.dynamics.medusa import PSI_RAD, R_RAD_S, STATE_DIM, U_M_S, X_M, Y_M, wrap_angle_rad

US_PER_S = 1_000_000
# Normals are drawn from the Generator in blocks: one numpy call per block instead of
# one per reading. The sequence is the same Generator stream either way.
_NOISE_BLOCK = 256


class SensorKind(enum.IntEnum):
    # The numbers are the lockstep wire's, declared once in messages.lockstep.
    POSITION = ls.SENSOR_POSITION
    HEADING = ls.SENSOR_HEADING
    SURGE_SPEED = ls.SENSOR_SURGE_SPEED
    YAW_RATE = ls.SENSOR_YAW_RATE


@dataclass(frozen=True, slots=True)
class Reading:
    kind: SensorKind
    t_us: int
    values: tuple[float, ...]


def lockstep_sample(r: Reading) -> ls.SensorSample:
    """The reading as the lockstep TICK carries it to the autopilot, each value named."""
    if r.kind is SensorKind.POSITION:
        return ls.PositionSample(r.t_us, north_m=r.values[0], east_m=r.values[1])
    if r.kind is SensorKind.HEADING:
        return ls.HeadingSample(r.t_us, heading_rad=r.values[0])
    if r.kind is SensorKind.SURGE_SPEED:
        return ls.SurgeSpeedSample(r.t_us, surge_speed_m_s=r.values[0])
    return ls.YawRateSample(r.t_us, yaw_rate_rad_s=r.values[0])


@dataclass(frozen=True)
class NavSensorParams:
    """Rates and 1-sigma noise of the navigation sensors (defaults: typical hardware)."""

    position_rate_hz: float = 1.0
    position_std_m: float = 0.3
    heading_rate_hz: float = 10.0
    heading_std_rad: float = math.radians(0.5)
    surge_speed_rate_hz: float = 5.0
    surge_speed_std_m_s: float = 0.02
    yaw_rate_rate_hz: float = 10.0
    yaw_rate_std_rad_s: float = math.radians(0.2)
    noise_enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("position_rate_hz", "heading_rate_hz", "surge_speed_rate_hz",
                     "yaw_rate_rate_hz", "position_std_m", "heading_std_rad",
                     "surge_speed_std_m_s", "yaw_rate_std_rad_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"NavSensorParams.{name} must be finite and >= 0, "
                                 f"got {value!r}")
        for name in ("position_rate_hz", "heading_rate_hz", "surge_speed_rate_hz",
                     "yaw_rate_rate_hz"):
            value = getattr(self, name)
            if value > 0.0 and round(US_PER_S / value) < 1:
                raise ValueError(f"NavSensorParams.{name} = {value!r} Hz is faster than "
                                 "the 1 us time grid")

    def period_us(self, kind: SensorKind) -> int | None:
        """Sampling period in microseconds, or None when the sensor is disabled."""
        rate_hz = self._rate_std(kind)[0]
        return None if rate_hz == 0.0 else round(US_PER_S / rate_hz)

    def std(self, kind: SensorKind) -> float:
        """Noise standard deviation of each of the sensor's values (SI units)."""
        return self._rate_std(kind)[1]

    def _rate_std(self, kind: SensorKind) -> tuple[float, float]:
        if kind is SensorKind.POSITION:
            return self.position_rate_hz, self.position_std_m
        if kind is SensorKind.HEADING:
            return self.heading_rate_hz, self.heading_std_rad
        if kind is SensorKind.SURGE_SPEED:
            return self.surge_speed_rate_hz, self.surge_speed_std_m_s
        if kind is SensorKind.YAW_RATE:
            return self.yaw_rate_rate_hz, self.yaw_rate_std_rad_s
        raise ValueError(f"unknown sensor kind {kind!r}")


class NavSensorSuite:
    """The sensor set of one vehicle, with its own seeded noise stream."""

    def __init__(self, params: NavSensorParams, rng: np.random.Generator,
                 phase_us: int = 0) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a seeded numpy.random.Generator")
        if not isinstance(phase_us, (int, np.integer)) or phase_us < 0:
            raise ValueError(f"phase_us must be an int >= 0, got {phase_us!r}")
        self._params = params
        self._rng = rng
        self._noise_on = bool(params.noise_enabled)
        # One [next_due_us, period_us, kind, std] per enabled sensor, in SensorKind order
        # so that noise draws happen in a fixed order.
        self._schedule: list[list] = []
        for kind in SensorKind:
            period = params.period_us(kind)
            if period is not None:
                self._schedule.append([int(phase_us), period, kind, params.std(kind)])
        self._next_any = min((s[0] for s in self._schedule), default=None)
        self._noise: list[float] = []
        self._noise_i = 0

    @property
    def params(self) -> NavSensorParams:
        return self._params

    def _normal(self) -> float:
        if self._noise_i >= len(self._noise):
            self._noise = self._rng.standard_normal(_NOISE_BLOCK).tolist()
            self._noise_i = 0
        value = self._noise[self._noise_i]
        self._noise_i += 1
        return value

    @property
    def next_due_us(self) -> int | None:
        """When the next reading is due (None: no sensor is on): `sample` before then returns []."""
        return self._next_any

    def sample(self, t_us: int, truth_row: np.ndarray) -> list[Reading]:
        """Readings due at ``t_us`` (often none), from the true state row (6,)."""
        next_any = self._next_any
        if next_any is None or t_us < next_any:
            return []
        if len(truth_row) != STATE_DIM:
            raise ValueError(f"truth_row must have {STATE_DIM} values, got {len(truth_row)}")
        truth = [float(x) for x in truth_row]
        if not all(math.isfinite(x) for x in truth):
            raise ValueError(f"truth_row contains non-finite values: {truth!r}")
        noise_on = self._noise_on
        readings: list[Reading] = []
        next_any = None
        for entry in self._schedule:
            due, period, kind, std = entry
            if t_us >= due:
                if kind is SensorKind.POSITION:
                    n, e = truth[X_M], truth[Y_M]
                    if noise_on:
                        n += std * self._normal()
                        e += std * self._normal()
                    values: tuple[float, ...] = (n, e)
                elif kind is SensorKind.HEADING:
                    psi = truth[PSI_RAD]
                    if noise_on:
                        psi += std * self._normal()
                    values = (wrap_angle_rad(psi),)
                elif kind is SensorKind.SURGE_SPEED:
                    u = truth[U_M_S]
                    if noise_on:
                        u += std * self._normal()
                    values = (u,)
                else:
                    r = truth[R_RAD_S]
                    if noise_on:
                        r += std * self._normal()
                    values = (r,)
                readings.append(Reading(kind, int(t_us), values))
                due += period
                if due <= t_us:
                    due += period * ((t_us - due) // period + 1)
                entry[0] = due
            if next_any is None or due < next_any:
                next_any = due
        self._next_any = next_any
        return readings
