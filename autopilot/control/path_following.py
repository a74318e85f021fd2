"""Lapierre path following (Lapierre, Soetanto and Pascoal 2006), paper section 2.3.

Reads: the vehicle's position (north_m, east_m), COURSE over ground and GROUND speed, the
path (:class:`autopilot.mission.path.Path`), the current path parameter s_m and the gains.
Writes: :class:`PathFollowingOutput`, the yaw-rate reference and the rate s_dot at which the
caller advances the virtual target (s += s_dot dt, clamped to [0, L]).  Called at the
control-loop rate (10 Hz on the real vehicles).  The speed reference is the caller's
business (u = u_d, eq. 5).

Law (frames of :mod:`autopilot.mission.path`: NED, headings clockwise from north, curvature
c_c positive for right turns, y1 positive to the right of the path):

    [s1, y1] = R(theta_c) (p - p_d(s)),    theta = chi - theta_c,
    delta(y1) = -theta_a tanh(k_delta y1)                          (approach angle)
    s_dot = max(0, u cos(theta) + k1 s1)                           (eq. 4)
    r = delta_dot - gamma y1 u (sin theta - sin delta)/(theta - delta) - k2 (theta - delta)
        + c_c s_dot                                                (eq. 4)
    delta_dot = d delta/d y1 * y1_dot,  y1_dot = u sin(theta) - c_c s_dot s1   (eq. 3)

Gains, in the paper's symbols and dimensions: k1 (1/s) on the along-track error s1, k2 (1/s)
on the heading error theta - delta, gamma (1/m^2, since gamma y1 u is a rate) on the
cross-track coupling, theta_a (rad), k_delta (1/m).  DSOR's Lapierre.cpp names them
differently (its k1 is the paper's k2, its k2 the paper's gamma, its k3 the paper's k1); its
defaults, in the paper's names, are k1 = 0.3, k2 = 1.0, gamma = 0.3, theta_a = 0.8 rad,
k_delta = 1 1/m, and it clamps the surge reference to [0, 1.5] m/s (the caller's clamp here,
autopilot.law_config.speed_reference_limits_m_s).

Sign of the gamma term: the paper prints "+ gamma y1 u ..." in eq. (4), but with its own error
dynamics (eq. 3) and delta = -theta_a tanh(k_delta y1) the Lyapunov function
V = (s1^2 + y1^2)/2 + (theta - delta)^2/(2 gamma) decreases only with the minus sign:
V_dot = -k1 s1^2 + y1 u sin(delta) - (k2/gamma)(theta - delta)^2 <= 0.  With the plus sign the
cross-track error diverges (tests/test_path_following.py checks the convergence), so the
printed sign is taken as a typo of the paper's and the design's sign is used (DSOR's code
uses the minus sign too).

The ratio (sin theta - sin delta)/(theta - delta) is evaluated as
cos((theta + delta)/2) sinc((theta - delta)/2), which tends to cos(delta) as theta -> delta
with no division by zero.

Course and ground speed instead of heading and water speed: the error dynamics (eq. 3) are
kinematics of the velocity over ground, so feeding chi and the ground speed makes the law
reject a steady current (the vehicle crabs into it with zero cross-track error), at the cost
of the yaw-rate reference being a course-rate demand that the inner loop meets only
approximately while the crab angle changes.

s_dot is limited to be >= 0 so that mission progress never runs backwards; this departs from
the global-convergence proof only when the vehicle heads against the path behind its target,
where the approach angle turns it round anyway.

Parameters: LapierreGains, every field an argument (PF_K1, PF_K2, PF_GAMMA, PF_THETA_A_RAD,
PF_K_DELTA in autopilot.params, built by autopilot.law_config.lapierre_gains).  Pure: no IO,
no parameter store, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.mission.path import Path

_TWO_PI = 2.0 * math.pi
#: Below this half-angle the sinc series is used (its error is then below 1e-16).
_SINC_SERIES_BELOW_RAD = 1e-4


@dataclass(frozen=True)
class LapierreGains:
    """Gains of the Lapierre law, in the paper's symbols: k1, k2, gamma, theta_a, k_delta."""

    k1_1_s: float
    k2_1_s: float
    gamma_1_m2: float
    theta_a_rad: float
    k_delta_1_m: float

    def __post_init__(self) -> None:
        for name in ("k1_1_s", "k2_1_s", "gamma_1_m2", "k_delta_1_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"LapierreGains.{name} must be > 0, got {value}")
        if not (0.0 < self.theta_a_rad < 0.5 * math.pi):
            raise ValueError("LapierreGains.theta_a_rad must be in (0, pi/2) rad, "
                             f"got {self.theta_a_rad}")


@dataclass(frozen=True)
class PathFollowingOutput:
    """Result of one :func:`update` call."""

    yaw_rate_ref_rad_s: float
    s_dot_m_s: float
    s1_m: float
    y1_m: float
    theta_rad: float
    curvature_1_m: float


def _sin_diff_ratio(theta: float, delta: float) -> float:
    """(sin theta - sin delta) / (theta - delta), continuous at theta = delta."""
    half = 0.5 * (theta - delta)
    if abs(half) < _SINC_SERIES_BELOW_RAD:
        sinc = 1.0 - half * half / 6.0
    else:
        sinc = math.sin(half) / half
    return math.cos(0.5 * (theta + delta)) * sinc


def update(north_m: float, east_m: float, course_rad: float, ground_speed_m_s: float,
           path: Path, s_m: float, gains: LapierreGains) -> PathFollowingOutput:
    """One step of the Lapierre law for a vehicle at (north_m, east_m) and target s_m."""
    if not math.isfinite(north_m + east_m + course_rad + s_m):
        raise ValueError(f"path following inputs must be finite: p=({north_m}, {east_m}), "
                         f"course={course_rad}, s={s_m}")
    if not ground_speed_m_s >= 0.0:
        raise ValueError(f"ground speed must be >= 0 m/s, got {ground_speed_m_s}")
    pn, pe, theta_c, c_c = path.sample(s_m)
    cos_c, sin_c = math.cos(theta_c), math.sin(theta_c)
    dn, de = north_m - pn, east_m - pe
    s1 = cos_c * dn + sin_c * de
    y1 = -sin_c * dn + cos_c * de
    theta = math.remainder(course_rad - theta_c, _TWO_PI)
    u = ground_speed_m_s

    s_dot = u * math.cos(theta) + gains.k1_1_s * s1
    if s_dot < 0.0:
        s_dot = 0.0

    tanh_y = math.tanh(gains.k_delta_1_m * y1)
    delta = -gains.theta_a_rad * tanh_y
    y1_dot = u * math.sin(theta) - c_c * s_dot * s1
    delta_dot = -gains.theta_a_rad * gains.k_delta_1_m * (1.0 - tanh_y * tanh_y) * y1_dot

    r = (delta_dot
         - gains.gamma_1_m2 * y1 * u * _sin_diff_ratio(theta, delta)
         - gains.k2_1_s * (theta - delta)
         + c_c * s_dot)
    return PathFollowingOutput(r, s_dot, s1, y1, theta, c_c)
