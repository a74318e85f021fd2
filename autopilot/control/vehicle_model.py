"""The firmware's own copy of the MEDUSA model numbers (horizontal plane, 3 DOF).

Reads: nothing (pure data and pure functions).
Writes: nothing; returns accelerations and forces.
Parameters (all SI, see /work/shared/reference/facts.md for sources):
  VehicleModel        rigid-body mass and yaw inertia, added mass, linear and quadratic damping.
  ThrusterCalibration thrust curve F = c RPM|RPM|, RPM per percent of command, dead zone.
  ThrusterGeometry    positions of the two stern thrusters (both push along body +x), max thrust.

Hardware limits are derived here, never declared: the largest pure surge force and pure yaw
torque the two saturating thrusters give (2 x 36 N = 72 N; 36 N x 0.3 m = 10.8 N m), and the
top speed that force holds against the hull's drag (about 1.62 m/s). `autopilot.params`
bounds the surge and yaw limits and the speed parameters by them, so a parameter can only
reduce a limit below what the hardware gives, never claim more.

The firmware keeps its own copy rather than importing sitl/: on a real vehicle the
controller's model is a belief about the hull, and it may differ from the truth the world
simulates. Body frame: x forward, y starboard, yaw positive clockwise seen from above (NED).

Model, nu = (u, v, r) relative to the water:
  m_u du = X + m_v v r + Xu u + Xuu |u| u
  m_v dv = Y - m_u u r + Yv v + Yvv |v| v
  m_r dr = N - (m_v - m_u) u v + Nr r + Nrr |r| r
with m_u = m + X_udot, m_v = m + Y_vdot, m_r = Iz + N_rdot (added masses as magnitudes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MEDUSA_MASS_KG = 30.0
MEDUSA_YAW_INERTIA_KG_M2 = 4.14
MEDUSA_ADDED_MASS_SURGE_KG = 20.0
MEDUSA_ADDED_MASS_SWAY_KG = 30.0
MEDUSA_ADDED_INERTIA_YAW_KG_M2 = 0.5
MEDUSA_XU_N_S_M = 0.0
MEDUSA_YV_N_S_M = -55.1
MEDUSA_NR_N_M_S = -4.14
MEDUSA_XUU_N_S2_M2 = -27.5
MEDUSA_YVV_N_S2_M2 = -101.0
MEDUSA_NRR_N_M_S2 = -6.23

THRUST_COEFFICIENT_N_PER_RPM2 = 1.77778e-6
RPM_PER_PERCENT = 45.0
DEAD_ZONE_PERCENT = 8.6
FULL_COMMAND_PERCENT = 100.0
#: Thrust at full command: 1.77778e-6 * 4500^2 = 36 N. Derived so that it is declared once.
MAX_THRUST_N = THRUST_COEFFICIENT_N_PER_RPM2 * (RPM_PER_PERCENT * FULL_COMMAND_PERCENT) ** 2

THRUSTER_X_M = -0.25
PORT_THRUSTER_Y_M = -0.15
STARBOARD_THRUSTER_Y_M = 0.15


def _require_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


def _require_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class VehicleModel:
    """MEDUSA hull: masses, inertias and damping (damping coefficients carry their sign, <= 0)."""

    mass_kg: float = MEDUSA_MASS_KG
    yaw_inertia_kg_m2: float = MEDUSA_YAW_INERTIA_KG_M2
    added_mass_surge_kg: float = MEDUSA_ADDED_MASS_SURGE_KG
    added_mass_sway_kg: float = MEDUSA_ADDED_MASS_SWAY_KG
    added_inertia_yaw_kg_m2: float = MEDUSA_ADDED_INERTIA_YAW_KG_M2
    xu_N_s_m: float = MEDUSA_XU_N_S_M
    yv_N_s_m: float = MEDUSA_YV_N_S_M
    nr_N_m_s: float = MEDUSA_NR_N_M_S
    xuu_N_s2_m2: float = MEDUSA_XUU_N_S2_M2
    yvv_N_s2_m2: float = MEDUSA_YVV_N_S2_M2
    nrr_N_m_s2: float = MEDUSA_NRR_N_M_S2

    def __post_init__(self) -> None:
        _require_positive("mass_kg", self.mass_kg)
        _require_positive("yaw_inertia_kg_m2", self.yaw_inertia_kg_m2)
        for name in ("added_mass_surge_kg", "added_mass_sway_kg", "added_inertia_yaw_kg_m2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} is a magnitude and must be finite and >= 0, got {value!r}")
        for name in ("xu_N_s_m", "yv_N_s_m", "nr_N_m_s", "xuu_N_s2_m2", "yvv_N_s2_m2", "nrr_N_m_s2"):
            value = getattr(self, name)
            # A positive damping coefficient would inject energy: almost surely a sign slip.
            if not (math.isfinite(value) and value <= 0.0):
                raise ValueError(f"damping {name} must be finite and <= 0, got {value!r}")

    @property
    def m_u_kg(self) -> float:
        """Surge mass including added mass."""
        return self.mass_kg + self.added_mass_surge_kg

    @property
    def m_v_kg(self) -> float:
        """Sway mass including added mass."""
        return self.mass_kg + self.added_mass_sway_kg

    @property
    def m_r_kg_m2(self) -> float:
        """Yaw inertia including added inertia."""
        return self.yaw_inertia_kg_m2 + self.added_inertia_yaw_kg_m2

    def accelerations(
        self, u_m_s: float, v_m_s: float, r_rad_s: float, force_x_N: float, force_y_N: float, torque_N_m: float
    ) -> tuple[float, float, float]:
        """(du/dt m/s^2, dv/dt m/s^2, dr/dt rad/s^2) of the nonlinear model, velocities relative to water."""
        m_u = self.m_u_kg
        m_v = self.m_v_kg
        du = (force_x_N + m_v * v_m_s * r_rad_s + self.xu_N_s_m * u_m_s + self.xuu_N_s2_m2 * abs(u_m_s) * u_m_s) / m_u
        dv = (force_y_N - m_u * u_m_s * r_rad_s + self.yv_N_s_m * v_m_s + self.yvv_N_s2_m2 * abs(v_m_s) * v_m_s) / m_v
        dr = (
            torque_N_m
            - (m_v - m_u) * u_m_s * v_m_s
            + self.nr_N_m_s * r_rad_s
            + self.nrr_N_m_s2 * abs(r_rad_s) * r_rad_s
        ) / self.m_r_kg_m2
        return du, dv, dr

    def surge_drag_force_N(self, u_m_s: float) -> float:
        """Force needed to hold surge speed u in straight motion (v = r = 0): -(Xu u + Xuu |u| u)."""
        return -(self.xu_N_s_m * u_m_s + self.xuu_N_s2_m2 * abs(u_m_s) * u_m_s)

    def surge_speed_held_m_s(self, force_N: float) -> float:
        """Steady surge speed that a constant force holds in straight motion: inverse of surge_drag_force_N."""
        if not math.isfinite(force_N):
            raise ValueError(f"force_N must be finite, got {force_N!r}")
        a = -self.xuu_N_s2_m2  # >= 0
        b = -self.xu_N_s_m     # >= 0
        f = abs(force_N)
        if f == 0.0:
            return 0.0
        if a == 0.0:
            if b == 0.0:
                raise ValueError("a hull with no surge damping holds no steady speed")
            speed = f / b
        else:
            # Positive root of a u^2 + b u - f = 0, in the form without cancellation.
            speed = 2.0 * f / (b + math.sqrt(b * b + 4.0 * a * f))
        return math.copysign(speed, force_N)


@dataclass(frozen=True)
class ThrusterCalibration:
    """Thrust curve of one thruster: F = c RPM|RPM|, RPM = rpm_per_percent * command percent.

    Commands with |percent| below dead_zone_percent produce no thrust on the real ESC.
    zero_thrust_band_N: requested thrusts this small are treated as zero, so that numerical
    noise around zero does not make the motor chatter between +/- the dead-zone edge.
    """

    thrust_coefficient_N_per_rpm2: float = THRUST_COEFFICIENT_N_PER_RPM2
    rpm_per_percent: float = RPM_PER_PERCENT
    dead_zone_percent: float = DEAD_ZONE_PERCENT
    max_percent: float = FULL_COMMAND_PERCENT
    zero_thrust_band_N: float = 1e-3

    def __post_init__(self) -> None:
        _require_positive("thrust_coefficient_N_per_rpm2", self.thrust_coefficient_N_per_rpm2)
        _require_positive("rpm_per_percent", self.rpm_per_percent)
        _require_positive("max_percent", self.max_percent)
        if not (math.isfinite(self.dead_zone_percent) and 0.0 <= self.dead_zone_percent < self.max_percent):
            raise ValueError(
                f"dead_zone_percent must be in [0, max_percent={self.max_percent}), got {self.dead_zone_percent!r}"
            )
        if not (math.isfinite(self.zero_thrust_band_N) and self.zero_thrust_band_N >= 0.0):
            raise ValueError(f"zero_thrust_band_N must be finite and >= 0, got {self.zero_thrust_band_N!r}")

    @property
    def max_thrust_N(self) -> float:
        """Thrust at full command."""
        rpm = self.rpm_per_percent * self.max_percent
        return self.thrust_coefficient_N_per_rpm2 * rpm * rpm


@dataclass(frozen=True)
class ThrusterGeometry:
    """Two stern thrusters, both pushing along body +x; positions in the body frame."""

    port_x_m: float = THRUSTER_X_M
    port_y_m: float = PORT_THRUSTER_Y_M
    starboard_x_m: float = THRUSTER_X_M
    starboard_y_m: float = STARBOARD_THRUSTER_Y_M
    max_thrust_N: float = MAX_THRUST_N

    def __post_init__(self) -> None:
        for name in ("port_x_m", "port_y_m", "starboard_x_m", "starboard_y_m"):
            _require_finite(name, getattr(self, name))
        _require_positive("max_thrust_N", self.max_thrust_N)
        if self.port_y_m == self.starboard_y_m:
            raise ValueError("thrusters on the same body line (port_y_m == starboard_y_m) cannot produce yaw torque")

    @property
    def max_surge_force_N(self) -> float:
        """Largest surge force with no yaw torque: the thrust each thruster then needs is
        F |y_other| / |y_port - y_starboard|, and the busier one saturates first."""
        arm_m = abs(self.port_y_m - self.starboard_y_m)
        return self.max_thrust_N * arm_m / max(abs(self.port_y_m), abs(self.starboard_y_m))

    @property
    def max_yaw_torque_N_m(self) -> float:
        """Largest yaw torque with no surge force: the thrusters at +/- max thrust, in opposition."""
        return self.max_thrust_N * abs(self.port_y_m - self.starboard_y_m)


#: The default vehicle's derived hardware limits (what autopilot.params bounds its limits by).
HARDWARE_SURGE_FORCE_N = ThrusterGeometry().max_surge_force_N
HARDWARE_YAW_TORQUE_N_M = ThrusterGeometry().max_yaw_torque_N_m
HARDWARE_TOP_SPEED_M_S = VehicleModel().surge_speed_held_m_s(HARDWARE_SURGE_FORCE_N)
