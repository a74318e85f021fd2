"""Angle wrapping, declared once: every heading and heading difference is wrapped here.

Reads and writes nothing. ``wrap_angle_rad`` maps any finite angle to (-pi, pi] and returns an
angle already in that range unchanged, bit for bit, so wrapping an in-range heading never
moves it. ``wrap_angle_array_rad`` is the same arithmetic elementwise, so the plant's float
path and its numpy path (sitl/dynamics/medusa.py) agree to the last bit.
"""

from __future__ import annotations

import math

import numpy as np

PI_RAD = math.pi
TWO_PI_RAD = 2.0 * math.pi


def wrap_angle_rad(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]. Identity (bit-exact) for angles already in range."""
    if -PI_RAD < angle_rad <= PI_RAD:
        return angle_rad
    return PI_RAD - (PI_RAD - angle_rad) % TWO_PI_RAD


def wrap_angle_array_rad(angle_rad: np.ndarray) -> np.ndarray:
    """Vector form of ``wrap_angle_rad``; elementwise the same arithmetic."""
    out = (angle_rad > PI_RAD) | (angle_rad <= -PI_RAD)
    if out.any():
        angle_rad = np.where(out, PI_RAD - (PI_RAD - angle_rad) % TWO_PI_RAD, angle_rad)
    return angle_rad
