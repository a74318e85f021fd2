"""Thrust allocation for the two stern thrusters, and the thrust <-> command conversions.

Reads: a body wrench request (surge force N, yaw torque N m) from the inner loops.
Writes: per-thruster thrusts (port, starboard) in N, command percentages, DroneCAN raw values.
Parameters: ThrusterGeometry (thruster lateral positions, max thrust), ThrusterCalibration
(thrust curve, RPM per percent, dead zone) from autopilot.control.vehicle_model.

Allocation: both thrusters push along +x, so the wrench is
    [X; N] = [[1, 1], [-y_port, -y_starboard]] [F_port; F_starboard]
and the (pseudo-)inverse of that 2x2 matrix gives the thrusts. If either exceeds the maximum,
both are scaled down by the same factor: the force/torque ratio, hence the direction of the
manoeuvre, is kept and only its magnitude shrinks (DSOR's static allocation does the same).
"""

from __future__ import annotations

import math
import operator

from autopilot.control.vehicle_model import ThrusterCalibration, ThrusterGeometry

#: DroneCAN esc.RawCommand full scale: 8191 counts is 100 % of command.
RAW_COMMAND_FULL_SCALE = 8191
RAW_COMMAND_FULL_SCALE_PERCENT = 100.0


def allocate(force_N: float, torque_N_m: float, geometry: ThrusterGeometry) -> tuple[float, float]:
    """Thrusts (port_N, starboard_N) producing the requested surge force and yaw torque.

    Scaled down uniformly so that neither exceeds geometry.max_thrust_N.
    """
    if not (math.isfinite(force_N) and math.isfinite(torque_N_m)):
        raise ValueError(f"allocate needs finite force and torque, got force_N={force_N!r}, torque_N_m={torque_N_m!r}")
    # Columns of B are (1, -y_i); B is 2x2 and invertible (geometry checks y_port != y_starboard),
    # so its pseudo-inverse is its inverse: inv([[1, 1], [a, b]]) = [[b, -1], [-a, 1]] / (b - a).
    a = -geometry.port_y_m
    b = -geometry.starboard_y_m
    det = b - a
    port_N = (b * force_N - torque_N_m) / det
    starboard_N = (torque_N_m - a * force_N) / det
    largest_N = max(abs(port_N), abs(starboard_N))
    if largest_N > geometry.max_thrust_N:
        scale = geometry.max_thrust_N / largest_N
        port_N *= scale
        starboard_N *= scale
    return port_N, starboard_N


def wrench_from_thrusts(port_N: float, starboard_N: float, geometry: ThrusterGeometry) -> tuple[float, float]:
    """(force_N, torque_N_m) produced by the two thrusts: the forward allocation matrix."""
    force_N = port_N + starboard_N
    torque_N_m = -geometry.port_y_m * port_N - geometry.starboard_y_m * starboard_N
    return force_N, torque_N_m


def thrust_to_percent(thrust_N: float, calib: ThrusterCalibration) -> float:
    """Command percent in [-max_percent, max_percent] giving thrust_N (sign-preserving).

    Inverts F = c RPM|RPM| with RPM = rpm_per_percent * percent. A thrust beyond the
    maximum clips to full command. Any thrust outside the zero band maps to at least the
    dead-zone edge, because below it the real ESC would not turn the propeller at all.
    """
    if not math.isfinite(thrust_N):
        raise ValueError(f"thrust_to_percent needs a finite thrust, got {thrust_N!r}")
    magnitude_N = abs(thrust_N)
    if magnitude_N <= calib.zero_thrust_band_N:
        return 0.0
    rpm = math.sqrt(magnitude_N / calib.thrust_coefficient_N_per_rpm2)
    percent = rpm / calib.rpm_per_percent
    percent = min(max(percent, calib.dead_zone_percent), calib.max_percent)
    return percent if thrust_N > 0.0 else -percent


def percent_to_thrust(percent: float, calib: ThrusterCalibration) -> float:
    """Steady thrust in N of a command percent, dead zone included (the forward curve)."""
    if not math.isfinite(percent):
        raise ValueError(f"percent_to_thrust needs a finite percent, got {percent!r}")
    percent = min(max(percent, -calib.max_percent), calib.max_percent)
    if abs(percent) < calib.dead_zone_percent:
        return 0.0
    rpm = calib.rpm_per_percent * percent
    return calib.thrust_coefficient_N_per_rpm2 * rpm * abs(rpm)


def percent_to_raw(percent: float) -> int:
    """DroneCAN RawCommand value in [-8191, 8191] for a command percent (clipped at +/-100 %)."""
    if not math.isfinite(percent):
        raise ValueError(f"percent_to_raw needs a finite percent, got {percent!r}")
    raw = round(percent * RAW_COMMAND_FULL_SCALE / RAW_COMMAND_FULL_SCALE_PERCENT)
    return max(-RAW_COMMAND_FULL_SCALE, min(RAW_COMMAND_FULL_SCALE, raw))


def raw_to_percent(raw: int) -> float:
    """Command percent for a DroneCAN RawCommand value (clipped to [-8191, 8191])."""
    if isinstance(raw, bool):
        raise ValueError(f"raw_to_percent needs an integer raw command, got {raw!r}")
    try:
        raw = operator.index(raw)  # accepts numpy integers too, refuses floats
    except TypeError:
        raise ValueError(f"raw_to_percent needs an integer raw command, got {raw!r}") from None
    raw = max(-RAW_COMMAND_FULL_SCALE, min(RAW_COMMAND_FULL_SCALE, raw))
    return raw * RAW_COMMAND_FULL_SCALE_PERCENT / RAW_COMMAND_FULL_SCALE
