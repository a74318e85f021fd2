"""Ocean current over the operating area (truth side): uniform in space.

Reads:   nothing but its own parameters and a seeded numpy Generator.
Writes:  the current velocity [north, east] in m/s (``velocity_ne_m_s``), advanced by
         ``step(dt_s)`` once per world physics step.
Params:  mean_ne_m_s (constant part), walk_std_m_s_per_sqrt_s (random-walk intensity:
         the deviation of each axis gains N(0, std^2 dt) per step), walk_limit_m_s
         (bound on each axis's deviation from the mean).

Bounding: the deviation of each axis is a random walk *reflected* at +-walk_limit_m_s
(folded back into the band, however large the step), so the current never leaves
mean +- walk_limit_m_s per axis and has no pull towards the mean inside the band.
With walk_std_m_s_per_sqrt_s == 0 the current is exactly the mean and the generator is
never drawn from. The current is the same everywhere (no shear, no vorticity), as the
dynamics model assumes.
"""

from __future__ import annotations

import math

import numpy as np

_NE_DIM = 2


def _fold_into_band(value: float, limit: float) -> float:
    """Reflect ``value`` at +-limit until it lies in [-limit, limit] (triangle wave)."""
    if -limit <= value <= limit:
        return value
    period = 4.0 * limit
    shifted = (value + limit) % period
    if shifted > 2.0 * limit:
        shifted = period - shifted
    return shifted - limit


class OceanCurrent:
    """Constant current plus an optional bounded, seeded random walk per axis."""

    def __init__(self, mean_ne_m_s: tuple[float, float], walk_std_m_s_per_sqrt_s: float,
                 walk_limit_m_s: float, rng: np.random.Generator | None) -> None:
        mean = tuple(float(c) for c in mean_ne_m_s)
        if len(mean) != _NE_DIM or not all(math.isfinite(c) for c in mean):
            raise ValueError(f"mean_ne_m_s must be two finite numbers, got {mean_ne_m_s!r}")
        if not (math.isfinite(walk_std_m_s_per_sqrt_s) and walk_std_m_s_per_sqrt_s >= 0.0):
            raise ValueError("walk_std_m_s_per_sqrt_s must be finite and >= 0, "
                             f"got {walk_std_m_s_per_sqrt_s!r}")
        if not (math.isfinite(walk_limit_m_s) and walk_limit_m_s >= 0.0):
            raise ValueError(f"walk_limit_m_s must be finite and >= 0, got {walk_limit_m_s!r}")
        if walk_std_m_s_per_sqrt_s > 0.0:
            if walk_limit_m_s == 0.0:
                raise ValueError("a random walk (walk_std_m_s_per_sqrt_s > 0) needs "
                                 "walk_limit_m_s > 0")
            if not isinstance(rng, np.random.Generator):
                raise ValueError("a random walk needs a seeded numpy.random.Generator")
        self._mean_n, self._mean_e = mean
        self._std = float(walk_std_m_s_per_sqrt_s)
        self._limit = float(walk_limit_m_s)
        self._rng = rng
        self._dev_n = 0.0
        self._dev_e = 0.0

    @property
    def velocity_ne_m_s(self) -> np.ndarray:
        """Current [north, east] m/s now, a new (2,) array."""
        return np.array((self._mean_n + self._dev_n, self._mean_e + self._dev_e))

    @property
    def mean_ne_m_s(self) -> tuple[float, float]:
        return (self._mean_n, self._mean_e)

    @property
    def walk_limit_m_s(self) -> float:
        return self._limit

    def step(self, dt_s: float) -> np.ndarray:
        """Advance the walk by ``dt_s`` and return the new velocity (2,) m/s."""
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        if self._std > 0.0:
            scale = self._std * math.sqrt(dt_s)
            dn, de = self._rng.standard_normal(_NE_DIM).tolist()
            self._dev_n = _fold_into_band(self._dev_n + scale * dn, self._limit)
            self._dev_e = _fold_into_band(self._dev_e + scale * de, self._limit)
        return self.velocity_ne_m_s
