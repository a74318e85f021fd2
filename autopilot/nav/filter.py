"""Navigation filter: what the vehicle believes about its position, heading, speeds and the current.

Reads: sensor readings as the vehicle's hardware gives them, each with its own timestamp t_s,
in time order: POSITION fixes (north_m, east_m; ~1 Hz), HEADING (psi_rad; ~10 Hz), SURGE_SPEED
through the water (u_m_s; ~5 Hz), YAW_RATE (r_rad_s; ~10 Hz). Never the world's truth.
Writes: NavEstimate on request, predicted to the asked time without changing the filter.
Rate: about 30 readings per simulated second; each call is a few microseconds of float math.
Parameters: NavFilterParams (measurement noise stds matching the sensors, process noises,
initial uncertainties).

Design, three small decoupled filters (cheap, and each easy to reason about):
- position/current: Kalman filter on x = [north, east, current_north, current_east] with
  dead reckoning p_dot = u [cos psi, sin psi] + current (sway neglected, as in the paper),
  current a random walk; position fixes are the updates. Sway in turns and speed/heading
  errors are absorbed by the position process noise.
- heading/yaw rate: 2-state Kalman filter [psi, r], constant rate with white yaw acceleration;
  heading (wrapped innovation) and yaw-rate readings are both updates.
- surge speed: scalar Kalman filter, random walk with white surge acceleration.
Readings with non-finite values or a timestamp earlier than the last accepted one are ignored
and counted in `rejected`; the update methods return whether the reading was used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from messages.angles import wrap_angle_rad

POSITION_NOISE_STD_M = 0.3
HEADING_NOISE_STD_RAD = math.radians(0.5)
SURGE_SPEED_NOISE_STD_M_S = 0.02
YAW_RATE_NOISE_STD_RAD_S = math.radians(0.2)


@dataclass(frozen=True)
class NavFilterParams:
    """Noise model of the navigation filter (stds of readings; spectral densities of process noise)."""

    position_noise_std_m: float = POSITION_NOISE_STD_M
    heading_noise_std_rad: float = HEADING_NOISE_STD_RAD
    surge_speed_noise_std_m_s: float = SURGE_SPEED_NOISE_STD_M_S
    yaw_rate_noise_std_rad_s: float = YAW_RATE_NOISE_STD_RAD_S
    #: Growth of position variance between fixes from dead-reckoning errors (speed, heading, sway).
    position_random_walk_m2_s: float = 0.003
    #: Growth of current variance: how fast the believed current may drift.
    current_random_walk_m2_s3: float = 1e-5
    #: White yaw acceleration driving the [psi, r] filter.
    yaw_accel_psd_rad2_s3: float = 0.01
    #: White surge acceleration driving the surge-speed filter.
    surge_accel_psd_m2_s3: float = 0.01
    initial_current_std_m_s: float = 0.3
    initial_yaw_rate_std_rad_s: float = 0.5
    initial_surge_speed_std_m_s: float = 1.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"NavFilterParams.{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """The vehicle's belief at t_s. course_rad/ground_speed_m_s are of the velocity over ground."""

    t_s: float
    north_m: float
    east_m: float
    psi_rad: float
    u_m_s: float
    r_rad_s: float
    current_north_m_s: float
    current_east_m_s: float
    course_rad: float
    ground_speed_m_s: float
    position_std_m: float
    valid: bool


class NavFilter:
    """Fuses position, heading, surge-speed and yaw-rate readings into a NavEstimate."""

    def __init__(self, params: NavFilterParams) -> None:
        self._params = params
        self._r_pos_m2 = params.position_noise_std_m ** 2
        self._r_psi_rad2 = params.heading_noise_std_rad ** 2
        self._r_u_m2_s2 = params.surge_speed_noise_std_m_s ** 2
        self._r_r_rad2_s2 = params.yaw_rate_noise_std_rad_s ** 2
        self.rejected = 0
        self._t_s: float | None = None
        self._has_position = False
        self._has_heading = False
        self._has_surge = False
        # position / current filter, P as a flat row-major 4x4 list
        self._x = [0.0, 0.0, 0.0, 0.0]
        c0 = params.initial_current_std_m_s ** 2
        self._p = [
            0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, c0, 0.0,
            0.0, 0.0, 0.0, c0,
        ]
        # heading / yaw-rate filter
        self._psi = 0.0
        self._r = 0.0
        self._p_psi = 0.0
        self._p_psi_r = 0.0
        self._p_r = params.initial_yaw_rate_std_rad_s ** 2
        # surge speed filter
        self._u = 0.0
        self._p_u = params.initial_surge_speed_std_m_s ** 2

    @property
    def params(self) -> NavFilterParams:
        return self._params

    @property
    def valid(self) -> bool:
        """True once the filter has had a position fix and a heading."""
        return self._has_position and self._has_heading

    # ------------------------------------------------------------------ readings

    def update_position(self, t_s: float, north_m: float, east_m: float) -> bool:
        """Position fix in the local NE frame; returns False if rejected."""
        if not self._accept(t_s, north_m + east_m):
            return False
        x, p = self._x, self._p
        r = self._r_pos_m2
        if not self._has_position:
            # First fix: it is the position; keep whatever the current prior is.
            x[0], x[1] = north_m, east_m
            for i in range(4):
                p[i] = p[4 + i] = p[4 * i] = p[4 * i + 1] = 0.0
            p[0] = p[5] = r
            self._has_position = True
            return True
        s00, s01, s11 = p[0] + r, p[1], p[5] + r
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        y0, y1 = north_m - x[0], east_m - x[1]
        # K = P[:, :2] S^-1; then x += K y and P -= K P[:2, :]
        k = []
        for i in range(4):
            a, b = p[4 * i], p[4 * i + 1]
            k0, k1 = a * i00 + b * i01, a * i01 + b * i11
            k.append((k0, k1))
            x[i] += k0 * y0 + k1 * y1
        row0, row1 = p[0:4], p[4:8]
        for i in range(4):
            k0, k1 = k[i]
            base = 4 * i
            for j in range(4):
                p[base + j] -= k0 * row0[j] + k1 * row1[j]
        return True

    def update_heading(self, t_s: float, psi_rad: float) -> bool:
        """Heading reading (rad, NED yaw); returns False if rejected."""
        if not self._accept(t_s, psi_rad):
            return False
        if not self._has_heading:
            self._psi = wrap_angle_rad(psi_rad)
            self._p_psi = self._r_psi_rad2
            self._p_psi_r = 0.0
            self._has_heading = True
            return True
        s = self._p_psi + self._r_psi_rad2
        k_psi, k_r = self._p_psi / s, self._p_psi_r / s
        y = wrap_angle_rad(psi_rad - self._psi)
        self._psi = wrap_angle_rad(self._psi + k_psi * y)
        self._r += k_r * y
        p_psi, p_psi_r = self._p_psi, self._p_psi_r
        self._p_psi = p_psi - k_psi * p_psi
        self._p_psi_r = p_psi_r - k_psi * p_psi_r
        self._p_r -= k_r * p_psi_r
        return True

    def update_yaw_rate(self, t_s: float, r_rad_s: float) -> bool:
        """Yaw-rate reading (rad/s); returns False if rejected."""
        if not self._accept(t_s, r_rad_s):
            return False
        s = self._p_r + self._r_r_rad2_s2
        k_psi, k_r = self._p_psi_r / s, self._p_r / s
        y = r_rad_s - self._r
        self._psi = wrap_angle_rad(self._psi + k_psi * y)
        self._r += k_r * y
        p_psi_r, p_r = self._p_psi_r, self._p_r
        self._p_psi -= k_psi * p_psi_r
        self._p_psi_r = p_psi_r - k_r * p_psi_r
        self._p_r = p_r - k_r * p_r
        return True

    def update_surge_speed(self, t_s: float, u_m_s: float) -> bool:
        """Surge speed through the water (m/s); returns False if rejected."""
        if not self._accept(t_s, u_m_s):
            return False
        if not self._has_surge:
            self._u = u_m_s
            self._p_u = self._r_u_m2_s2
            self._has_surge = True
            return True
        k = self._p_u / (self._p_u + self._r_u_m2_s2)
        self._u += k * (u_m_s - self._u)
        self._p_u -= k * self._p_u
        return True

    # ------------------------------------------------------------------ output

    def estimate(self, t_s: float) -> NavEstimate:
        """Belief predicted to t_s; the filter is not changed.

        A t_s earlier than the last reading gives the belief at that last reading (the filter does
        not run backwards).
        """
        if not math.isfinite(t_s):
            raise ValueError(f"estimate needs a finite t_s, got {t_s!r}")
        dt = 0.0 if self._t_s is None or t_s <= self._t_s else t_s - self._t_s
        north, east, psi, r = self._predicted_kinematics(dt)
        u = self._u
        cn, ce = self._x[2], self._x[3]
        vn = u * math.cos(psi) + cn
        ve = u * math.sin(psi) + ce
        q = self._params.position_random_walk_m2_s * dt
        p = self._p
        pos_var = 0.5 * (p[0] + p[5]) + dt * (p[2] + p[7]) + dt * dt * 0.5 * (p[10] + p[15]) + q
        return NavEstimate(
            t_s=t_s,
            north_m=north,
            east_m=east,
            psi_rad=psi,
            u_m_s=u,
            r_rad_s=r,
            current_north_m_s=cn,
            current_east_m_s=ce,
            course_rad=math.atan2(ve, vn),
            ground_speed_m_s=math.hypot(vn, ve),
            position_std_m=math.sqrt(pos_var) if pos_var > 0.0 else 0.0,
            valid=self._has_position and self._has_heading,
        )

    # ------------------------------------------------------------------ internals

    def _accept(self, t_s: float, value: float) -> bool:
        """Predict to t_s; False (and counted) when t_s or the reading's value is unusable.

        value may be a sum of the reading's fields: a sum is finite only if every field is.
        """
        if not (math.isfinite(t_s) and math.isfinite(value)) or (self._t_s is not None and t_s < self._t_s):
            self.rejected += 1
            return False
        if self._t_s is not None and t_s > self._t_s:
            self._predict(t_s - self._t_s)
        self._t_s = t_s
        return True

    def _predicted_kinematics(self, dt: float) -> tuple[float, float, float, float]:
        """(north, east, psi, r) after dt of dead reckoning with the current beliefs."""
        x = self._x
        north = x[0] + dt * x[2]
        east = x[1] + dt * x[3]
        psi = self._psi
        if self._has_heading:
            # Mid-interval heading: second-order accurate while turning at rate r.
            psi_mid = psi + 0.5 * dt * self._r
            north += dt * self._u * math.cos(psi_mid)
            east += dt * self._u * math.sin(psi_mid)
            psi = wrap_angle_rad(psi + dt * self._r)
        return north, east, psi, self._r

    def _predict(self, dt: float) -> None:
        x = self._x
        x[0], x[1], self._psi, _ = self._predicted_kinematics(dt)
        prm = self._params
        # Position/current covariance with F = [[I, dt I], [0, I]], blocks pp, pc, cc.
        p = self._p
        q_pos = prm.position_random_walk_m2_s * dt
        q_cur = prm.current_random_walk_m2_s3 * dt
        dt2 = dt * dt
        p00 = p[0] + dt * (p[2] + p[8]) + dt2 * p[10] + q_pos
        p01 = p[1] + dt * (p[3] + p[9]) + dt2 * p[11]
        p11 = p[5] + dt * (p[7] + p[13]) + dt2 * p[15] + q_pos
        p02 = p[2] + dt * p[10]
        p03 = p[3] + dt * p[11]
        p12 = p[6] + dt * p[14]
        p13 = p[7] + dt * p[15]
        p22 = p[10] + q_cur
        p23 = p[11]
        p33 = p[15] + q_cur
        self._p = [
            p00, p01, p02, p03,
            p01, p11, p12, p13,
            p02, p12, p22, p23,
            p03, p13, p23, p33,
        ]
        # Heading/yaw-rate covariance, F = [[1, dt], [0, 1]], white yaw acceleration.
        qa = prm.yaw_accel_psd_rad2_s3
        pp, ppr, prr = self._p_psi, self._p_psi_r, self._p_r
        self._p_psi = pp + 2.0 * dt * ppr + dt2 * prr + qa * dt2 * dt / 3.0
        self._p_psi_r = ppr + dt * prr + qa * dt2 * 0.5
        self._p_r = prr + qa * dt
        self._p_u += prm.surge_accel_psd_m2_s3 * dt
