"""Linear model of the whole steering cascade on a straight path, for stability tests.

Lapierre path following, the scheduled yaw-rate LQR with its model-inversion feed-forward and
sway predictor, the thrusters' pure delay (a Pade approximant, plus half a control period for
the sample-and-hold) and first-order lag, and the linearised sway-yaw hull at surge speed u.
The law is fed what the vehicle's navigation filter gives it: a course built from the heading
and the current estimate (the filter neglects sway, as the paper does), so with no current the
course is the heading, while the true cross-track error also moves with the hull's sway. The
linearisation is about the path (y1 = 0, heading along it, c_c = 0), where
delta = -theta_a k_delta y1 and the sine ratio is 1.

States: v, r, psi, y1 (hull and kinematics), z (integral of yaw-rate error), v_hat (the
controller's sway prediction), thrust lag, then the delay's states. Returns the eigenvalues.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.inner_loops import YawRateLqr, linearised_sway_yaw
from autopilot.control.path_following import LapierreGains
from autopilot.control.vehicle_model import VehicleModel
from sitl.dynamics.thrusters import ThrusterParams

PADE_ORDER = 3
_V, _R, _PSI, _Y1, _Z, _V_HAT, _LAG = range(7)
_PLANT_STATES = 7


def pade_delay(delay_s: float, order: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D) of the (order, order) Pade approximant of exp(-delay_s s), controllable form."""
    c = [math.factorial(2 * order - k) * math.factorial(order)
         / (math.factorial(2 * order) * math.factorial(k) * math.factorial(order - k)) * delay_s ** k
         for k in range(order + 1)]
    den = np.array(c[::-1])              # highest power first
    num = np.array([(-1) ** k * ck for k, ck in enumerate(c)][::-1])
    num, den = num / den[0], den / den[0]
    a = np.zeros((order, order))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(order - 1)
    b = np.zeros(order)
    b[0] = 1.0
    d = num[0]
    cvec = num[1:] - d * den[1:]
    return a, b, cvec, d


def cascade_eigenvalues(u_m_s: float, lapierre: LapierreGains, yaw: YawRateLqr, model: VehicleModel,
                        control_period_s: float, thrusters: ThrusterParams | None = None) -> np.ndarray:
    thrusters = ThrusterParams() if thrusters is None else thrusters
    u = u_m_s
    a_hull, b_hull = linearised_sway_yaw(model, u)
    k_v, k_r, k_z, k_ff = yaw.schedule.coefficients_at(u)
    pa, pb, pc, pd = pade_delay(thrusters.delay_s + 0.5 * control_period_s)
    n = _PLANT_STATES + PADE_ORDER
    delay = slice(_PLANT_STATES, n)

    def unit(i: int) -> np.ndarray:
        e = np.zeros(n)
        e[i] = 1.0
        return e

    # Kinematics and the law, as rows over the state.
    y1_dot = u * unit(_PSI) + unit(_V)                    # the truth
    theta = unit(_PSI)                                    # the believed course, relative to the path
    believed_y1_dot = u * theta                           # the law's u sin(theta)
    slope = lapierre.theta_a_rad * lapierre.k_delta_1_m   # delta = -slope * y1
    r_ref = (-slope * believed_y1_dot - lapierre.gamma_1_m2 * u * unit(_Y1)
             - lapierre.k2_1_s * (theta + slope * unit(_Y1)))
    m = np.zeros((n, n))
    m[_V, _V], m[_V, _R] = a_hull[0, 0], a_hull[0, 1]
    m[_PSI, _R] = 1.0
    m[_Y1] = y1_dot
    # r_ref depends on v, psi and y1 only, so its rate is the same combination of their rates.
    r_ref_rate = r_ref[_V] * m[_V] + r_ref[_PSI] * m[_PSI] + r_ref[_Y1] * m[_Y1]
    torque = (k_ff * r_ref + yaw.feedforward_inertia_kg_m2 * r_ref_rate
              - k_v * unit(_V_HAT) - k_r * unit(_R) + k_z * unit(_Z))
    m[delay] += np.outer(pb, torque)
    m[delay, delay] += pa
    delayed = pd * torque
    delayed[delay] += pc
    m[_LAG] += thrusters.lag_pole_rad_s * delayed
    m[_LAG, _LAG] -= thrusters.lag_pole_rad_s
    m[_R, _V], m[_R, _R] = a_hull[1, 0], a_hull[1, 1]
    m[_R, _LAG] += b_hull[1, 0]
    m[_Z] = r_ref - unit(_R)
    m[_V_HAT, _V_HAT], m[_V_HAT, _R] = a_hull[0, 0], a_hull[0, 1]
    return np.linalg.eigvals(m)
