"""Inner loops: surge-speed PI and yaw-rate LQR (pure laws, called by the autopilot's control task).

Reads (per call): the speed / yaw-rate references from path following, the measured surge speed
and yaw rate (from the navigation filter), and dt from the simulated clock.
Writes: a surge force request in N and a yaw torque request in N m, for thrust allocation.
Rate: the task table calls them at 10-20 Hz; update() is plain float math (no numpy per call).
Parameters (every value is an argument; the defaults live in autopilot.params and
autopilot.law_config builds these from it):
  SurgePiGains    kp_N_s_m, ki_N_m, output_limit_N (SPD_KP, SPD_KI, SPD_FMAX_N).
  YawLqrWeights   LQR weights on sway, yaw rate, integral of yaw-rate error and torque (YAW_Q_*, YAW_R_N).
  YawLqrGains     result of design_yaw_rate_lqr: the gain row, the feed-forward gain and the
                  cruise speed it was designed for.
  YawLqrSchedule  YawLqrGains designed at increasing cruise speeds (YAW_SCHED_DU_M_S apart).
  output_limit_N_m of YawRateLqr (YAW_TMAX_NM).
  VehicleModel    the firmware's model (autopilot.control.vehicle_model).

Surge: force = steady drag of the model at u_ref (feed-forward) + PI on the speed error.
Yaw rate: as in the paper, an LQR designed on the sway-yaw model linearised at a constant cruise
speed u0 (states [v, r], input N), augmented with the integral of the yaw-rate error, solved
with scipy.linalg.solve_continuous_are. The reference enters through model-inversion
feed-forward: the steady-state torque that holds r_ref (a gain of the design, plus the
quadratic yaw drag the linear design leaves out) and the yaw inertia times the reference's
rate of change, so that the torque to turn faster is applied at
once instead of waiting for the error to build. The feedback alone then needs no more bandwidth
than the thrusters' 0.345 s delay allows with margin, while the path-following law sees a
yaw-rate response fast enough for the paper's heading gain (README, "Path following, inner
loops and limits", gives the margins). The linearised model changes markedly with u0 (the Munk
moment makes the hull directionally unstable above about 0.675 m/s), so one design does not
serve the whole speed range: the gains are scheduled on the measured surge speed, designed once at a grid of
speeds (at construction, never per call) and interpolated linearly between them; beyond the
grid's ends the end designs hold.
Both loops use conditional integration: the integrator is frozen while the output is saturated
and the error would drive it further into saturation, so a long saturation does not wind up.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from autopilot.control.vehicle_model import VehicleModel

#: Largest step the integrators take in one call. A longer gap (a stalled task) is not a
#: reason to dump seconds of error into the integrator at once.
MAX_INTEGRATION_STEP_S = 1.0


def _check_inputs(dt_s: float, **values: float) -> None:
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")


def _conditional_integral(
    integral: float, error: float, step_s: float, gain: float, output_without_integral: float, limit: float
) -> tuple[float, float]:
    """Integrate unless that pushes a saturated output further out; returns (integral, clipped output).

    gain >= 0. When integrating would cross the limit, the integral stops where the output just
    reaches it (never moving back), so the output sits on the limit rather than one step below it.
    """
    candidate = integral + error * step_s
    output = output_without_integral + gain * candidate
    if gain > 0.0:
        if output > limit and error > 0.0:
            candidate = max(integral, (limit - output_without_integral) / gain)
        elif output < -limit and error < 0.0:
            candidate = min(integral, (-limit - output_without_integral) / gain)
        output = output_without_integral + gain * candidate
    if output > limit:
        output = limit
    elif output < -limit:
        output = -limit
    return candidate, output


# --------------------------------------------------------------------------- surge


@dataclass(frozen=True)
class SurgePiGains:
    """Surge PI gains; force = ff(u_ref) + kp e + ki integral(e), e = u_ref - u."""

    kp_N_s_m: float
    ki_N_m: float
    output_limit_N: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kp_N_s_m) and self.kp_N_s_m >= 0.0):
            raise ValueError(f"kp_N_s_m must be finite and >= 0, got {self.kp_N_s_m!r}")
        if not (math.isfinite(self.ki_N_m) and self.ki_N_m >= 0.0):
            raise ValueError(f"ki_N_m must be finite and >= 0, got {self.ki_N_m!r}")
        if not (math.isfinite(self.output_limit_N) and self.output_limit_N > 0.0):
            raise ValueError(f"output_limit_N must be finite and > 0, got {self.output_limit_N!r}")


class SurgeSpeedPI:
    """Surge speed PI with model feed-forward and conditional-integration anti-windup."""

    def __init__(self, gains: SurgePiGains, model: VehicleModel) -> None:
        self._gains = gains
        self._model = model
        self._integral_m = 0.0

    @property
    def gains(self) -> SurgePiGains:
        return self._gains

    @property
    def integral_m(self) -> float:
        """Integral of the speed error (m)."""
        return self._integral_m

    def set_gains(self, gains: SurgePiGains) -> None:
        """New gains (e.g. a parameter changed); the integrator state is kept."""
        self._gains = gains

    def reset(self) -> None:
        """Forget the integrator (on arming, mode change)."""
        self._integral_m = 0.0

    def update(self, u_ref_m_s: float, u_m_s: float, dt_s: float) -> float:
        """Surge force request in N, within +/- output_limit_N."""
        _check_inputs(dt_s, u_ref_m_s=u_ref_m_s, u_m_s=u_m_s)
        g = self._gains
        error = u_ref_m_s - u_m_s
        feedforward_N = self._model.surge_drag_force_N(u_ref_m_s)
        step_s = dt_s if dt_s < MAX_INTEGRATION_STEP_S else MAX_INTEGRATION_STEP_S
        self._integral_m, force_N = _conditional_integral(
            self._integral_m, error, step_s, g.ki_N_m, feedforward_N + g.kp_N_s_m * error, g.output_limit_N
        )
        return force_N


# --------------------------------------------------------------------------- yaw rate


@dataclass(frozen=True)
class YawLqrWeights:
    """Diagonal LQR weights for x = [v, r, integral(r - r_ref)], input N.

    The registry's defaults (YAW_Q_V 0, YAW_Q_R 0.1, YAW_Q_INT 0.003, YAW_R_N 1/64) make a gentle
    feedback (k_r 1.5 N m s/rad, k_i 0.44 N m/rad at 0.5 m/s) beside the model-inversion feed-forward,
    leaving 89 deg of phase margin at 0.5 m/s and 35 deg at 1 m/s after the thrusters' 0.345 s
    delay and 7.2 rad/s lag (facts.md). Stiffer feedback (the real vehicles' yaw-rate PI, kp 9.2
    N m s/rad, is close to YAW_Q_R 1) limit-cycles behind that delay once path following runs
    the paper's heading gain k2 = 1.
    """

    sway_s2_m2: float
    yaw_rate_s2_rad2: float
    integral_1_rad2: float
    torque_1_N2_m2: float

    def __post_init__(self) -> None:
        for name in ("sway_s2_m2", "yaw_rate_s2_rad2", "integral_1_rad2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"LQR state weight {name} must be finite and >= 0, got {value!r}")
        if not self.integral_1_rad2 > 0.0:
            # Without it the integral state is undetectable and the Riccati equation has no stabilising root.
            raise ValueError("integral_1_rad2 must be > 0")
        if not (math.isfinite(self.torque_1_N2_m2) and self.torque_1_N2_m2 > 0.0):
            raise ValueError(f"torque_1_N2_m2 must be finite and > 0, got {self.torque_1_N2_m2!r}")


@dataclass(frozen=True)
class YawLqrGains:
    """N = k_ff r_ref - k_v v - k_r r + k_i integral(r_ref - r), designed at cruise_speed_m_s."""

    k_sway_N_s: float
    k_yaw_rate_N_m_s: float
    k_integral_N_m_per_rad: float
    k_feedforward_N_m_s: float
    cruise_speed_m_s: float
    weights: YawLqrWeights

    def __post_init__(self) -> None:
        for name in ("k_sway_N_s", "k_yaw_rate_N_m_s", "k_integral_N_m_per_rad", "k_feedforward_N_m_s",
                     "cruise_speed_m_s"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")

    @property
    def row(self) -> tuple[float, float, float]:
        """LQR gain row K for the augmented state [v, r, integral(r - r_ref)]: u = -K x."""
        return (self.k_sway_N_s, self.k_yaw_rate_N_m_s, self.k_integral_N_m_per_rad)


def linearised_sway_yaw(model: VehicleModel, cruise_speed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A 2x2, B 2x1) of the sway-yaw model linearised at (u0, v = 0, r = 0); states [v, r], input N.

    At v = r = 0 the quadratic damping has zero slope, so only the linear damping remains.
    """
    if not math.isfinite(cruise_speed_m_s):
        raise ValueError(f"cruise_speed_m_s must be finite, got {cruise_speed_m_s!r}")
    m_u, m_v, m_r = model.m_u_kg, model.m_v_kg, model.m_r_kg_m2
    u0 = cruise_speed_m_s
    a = np.array(
        [
            [model.yv_N_s_m / m_v, -m_u * u0 / m_v],
            [-(m_v - m_u) * u0 / m_r, model.nr_N_m_s / m_r],
        ]
    )
    b = np.array([[0.0], [1.0 / m_r]])
    return a, b


def augmented_sway_yaw(model: VehicleModel, cruise_speed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A 3x3, B 3x1) of the linearised sway-yaw model plus the integral of the yaw-rate error."""
    a, b = linearised_sway_yaw(model, cruise_speed_m_s)
    a_aug = np.zeros((3, 3))
    a_aug[:2, :2] = a
    a_aug[2, 1] = 1.0
    b_aug = np.vstack([b, [[0.0]]])
    return a_aug, b_aug


def design_yaw_rate_lqr(model: VehicleModel, cruise_speed_m_s: float, weights: YawLqrWeights) -> YawLqrGains:
    """LQR gains for the yaw-rate loop at cruise speed u0, plus the steady-state feed-forward gain."""
    a_aug, b_aug = augmented_sway_yaw(model, cruise_speed_m_s)
    q = np.diag([weights.sway_s2_m2, weights.yaw_rate_s2_rad2, weights.integral_1_rad2])
    r = np.array([[weights.torque_1_N2_m2]])
    try:
        p = scipy.linalg.solve_continuous_are(a_aug, b_aug, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"yaw-rate LQR design failed at cruise speed {cruise_speed_m_s} m/s: {exc}") from exc
    k = (b_aug.T @ p) / weights.torque_1_N2_m2
    k_v, k_r, k_z = (float(x) for x in k[0])
    if not np.all(np.linalg.eigvals(a_aug - b_aug @ k).real < 0.0):
        raise ValueError(f"yaw-rate LQR at cruise speed {cruise_speed_m_s} m/s is not stabilising")
    # Steady-state inversion: the (v_ss, r_ss = r_ref, N_ss) that the linear model holds still.
    a, b = linearised_sway_yaw(model, cruise_speed_m_s)
    kkt = np.block([[a, b], [np.array([[0.0, 1.0, 0.0]])]])
    v_ss, r_ss, n_ss = np.linalg.solve(kkt, np.array([0.0, 0.0, 1.0]))
    # With N = N_ss - K_x (x - x_ss) the integral state rests at zero when the model is exact.
    k_ff = float(n_ss + k_v * v_ss + k_r * r_ss)
    return YawLqrGains(
        k_sway_N_s=k_v,
        k_yaw_rate_N_m_s=k_r,
        k_integral_N_m_per_rad=k_z,
        k_feedforward_N_m_s=k_ff,
        cruise_speed_m_s=float(cruise_speed_m_s),
        weights=weights,
    )


@dataclass(frozen=True)
class YawLqrSchedule:
    """Yaw-rate LQR designs at strictly increasing cruise speeds, all with the same weights.

    Between two design speeds every gain is interpolated linearly in the surge speed; below
    the first and above the last the end design holds. One design is a fixed-gain LQR.
    """

    designs: tuple[YawLqrGains, ...]
    _speeds: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.designs:
            raise ValueError("a yaw-rate LQR schedule needs at least one design")
        speeds = tuple(g.cruise_speed_m_s for g in self.designs)
        if any(b <= a for a, b in itertools.pairwise(speeds)):
            raise ValueError(f"design speeds must increase strictly, got {speeds}")
        if any(g.weights != self.designs[0].weights for g in self.designs):
            raise ValueError("every design of a schedule must use the same LQR weights")
        object.__setattr__(self, "_speeds", speeds)  # frozen: set once, here

    @property
    def speeds_m_s(self) -> tuple[float, ...]:
        return self._speeds

    @property
    def weights(self) -> YawLqrWeights:
        return self.designs[0].weights

    def coefficients_at(self, u_m_s: float) -> tuple[float, float, float, float]:
        """(k_sway_N_s, k_yaw_rate_N_m_s, k_integral_N_m_per_rad, k_feedforward_N_m_s) at u_m_s."""
        designs = self.designs
        if u_m_s <= designs[0].cruise_speed_m_s:
            return _coefficients(designs[0])
        if u_m_s >= designs[-1].cruise_speed_m_s:
            return _coefficients(designs[-1])
        hi = bisect.bisect_right(self._speeds, u_m_s)
        lo_g, hi_g = designs[hi - 1], designs[hi]
        w = (u_m_s - lo_g.cruise_speed_m_s) / (hi_g.cruise_speed_m_s - lo_g.cruise_speed_m_s)
        (v0, r0, z0, f0), (v1, r1, z1, f1) = _coefficients(lo_g), _coefficients(hi_g)
        return v0 + w * (v1 - v0), r0 + w * (r1 - r0), z0 + w * (z1 - z0), f0 + w * (f1 - f0)

    def gains_at(self, u_m_s: float) -> YawLqrGains:
        """The interpolated gains at u_m_s, as a YawLqrGains whose cruise speed is u_m_s."""
        if not math.isfinite(u_m_s):
            raise ValueError(f"u_m_s must be finite, got {u_m_s!r}")
        k_v, k_r, k_z, k_ff = self.coefficients_at(u_m_s)
        return YawLqrGains(k_v, k_r, k_z, k_ff, float(u_m_s), self.weights)


def _coefficients(g: YawLqrGains) -> tuple[float, float, float, float]:
    return (g.k_sway_N_s, g.k_yaw_rate_N_m_s, g.k_integral_N_m_per_rad, g.k_feedforward_N_m_s)


#: Distinct (model, speeds, weights) designs kept: a vehicle has one; tests try a few.
SCHEDULE_CACHE_SIZE = 16


def design_yaw_rate_schedule(
    model: VehicleModel, speeds_m_s: Sequence[float], weights: YawLqrWeights
) -> YawLqrSchedule:
    """One LQR design per speed of ``speeds_m_s`` (strictly increasing).

    A pure function of frozen inputs with an immutable result, so designs are kept: the
    schedule (a Riccati solve per speed) was 0.3 s of every autopilot's start, and an
    autopilot forked from the launcher's fork server, which designs the default schedule
    once (``sitl.autopilot_process``), now starts with it done."""
    return _design_schedule(model, tuple(float(u) for u in speeds_m_s), weights)


@functools.lru_cache(maxsize=SCHEDULE_CACHE_SIZE)
def _design_schedule(model: VehicleModel, speeds_m_s: tuple[float, ...], weights: YawLqrWeights) -> YawLqrSchedule:
    return YawLqrSchedule(tuple(design_yaw_rate_lqr(model, u, weights) for u in speeds_m_s))


def schedule_speeds_m_s(top_speed_m_s: float, max_spacing_m_s: float) -> tuple[float, ...]:
    """Evenly spaced design speeds from 0 to top_speed_m_s, at most max_spacing_m_s apart."""
    if not (math.isfinite(top_speed_m_s) and top_speed_m_s > 0.0):
        raise ValueError(f"top_speed_m_s must be finite and > 0, got {top_speed_m_s!r}")
    if not (math.isfinite(max_spacing_m_s) and max_spacing_m_s > 0.0):
        raise ValueError(f"max_spacing_m_s must be finite and > 0, got {max_spacing_m_s!r}")
    intervals = math.ceil(top_speed_m_s / max_spacing_m_s)
    return tuple(top_speed_m_s * k / intervals for k in range(intervals + 1))


class YawRateLqr:
    """Yaw-rate LQR with integral action, feed-forward, anti-windup and gains scheduled on surge speed.

    Sway is not measured on MEDUSA, so the controller predicts it with the linearised sway
    equation m_v dv = Yv v - m_u u r, driven by the measured surge speed u and yaw rate r,
    integrated exactly over each dt with u and r held. The same measured u selects the gains.
    """

    def __init__(self, schedule: YawLqrSchedule, model: VehicleModel, output_limit_N_m: float) -> None:
        if not (math.isfinite(output_limit_N_m) and output_limit_N_m > 0.0):
            raise ValueError(f"output_limit_N_m must be finite and > 0, got {output_limit_N_m!r}")
        self._model = model
        self._schedule = schedule
        self._limit_N_m = float(output_limit_N_m)
        self._sway_pole_1_s = model.yv_N_s_m / model.m_v_kg
        self._sway_coupling = -model.m_u_kg / model.m_v_kg
        self._cached_dt_s = -1.0
        self._cached_decay = 1.0
        self._integral_rad = 0.0
        self._sway_m_s = 0.0
        self._scheduled_at_m_s = schedule.designs[0].cruise_speed_m_s
        self._inertia_kg_m2 = model.m_r_kg_m2
        self._nrr_N_m_s2 = model.nrr_N_m_s2
        # Before its first update the controller idled: its reference was zero.
        self._last_ref_rad_s = 0.0

    @property
    def schedule(self) -> YawLqrSchedule:
        return self._schedule

    @property
    def gains(self) -> YawLqrGains:
        """The gains the last update used (interpolated at the surge speed it was given)."""
        return self._schedule.gains_at(self._scheduled_at_m_s)

    @property
    def output_limit_N_m(self) -> float:
        return self._limit_N_m

    @property
    def feedforward_inertia_kg_m2(self) -> float:
        """Yaw inertia the feed-forward multiplies the reference's rate by (the model's)."""
        return self._inertia_kg_m2

    @property
    def sway_estimate_m_s(self) -> float:
        """The predictor's current sway speed."""
        return self._sway_m_s

    @property
    def integral_rad(self) -> float:
        """Integral of the yaw-rate error r_ref - r (rad)."""
        return self._integral_rad

    def set_schedule(self, schedule: YawLqrSchedule) -> None:
        """Use new designs; the integrator and sway predictor keep their state."""
        self._schedule = schedule

    def reset(self) -> None:
        """Forget the integrator and the sway prediction; the reference starts again from zero."""
        self._integral_rad = 0.0
        self._sway_m_s = 0.0
        self._last_ref_rad_s = 0.0

    def update(self, r_ref_rad_s: float, r_meas_rad_s: float, u_m_s: float, dt_s: float) -> float:
        """Yaw torque request in N m, within +/- output_limit_N_m, with the gains scheduled at u_m_s."""
        _check_inputs(dt_s, r_ref_rad_s=r_ref_rad_s, r_meas_rad_s=r_meas_rad_s, u_m_s=u_m_s)
        step_s = dt_s if dt_s < MAX_INTEGRATION_STEP_S else MAX_INTEGRATION_STEP_S
        self._predict_sway(u_m_s, r_meas_rad_s, step_s)
        self._scheduled_at_m_s = u_m_s
        k_v, k_r, k_z, k_ff = self._schedule.coefficients_at(u_m_s)
        error = r_ref_rad_s - r_meas_rad_s
        # The reference's rate over the last step (none over a zero step).
        ref_rate_rad_s2 = (r_ref_rad_s - self._last_ref_rad_s) / step_s if step_s > 0.0 else 0.0
        self._last_ref_rad_s = r_ref_rad_s
        # The linear design leaves out the quadratic yaw drag that the steady turn must overcome.
        quadratic_drag_N_m = -self._nrr_N_m_s2 * abs(r_ref_rad_s) * r_ref_rad_s
        without_integral_N_m = (k_ff * r_ref_rad_s + quadratic_drag_N_m + self._inertia_kg_m2 * ref_rate_rad_s2
                                - k_v * self._sway_m_s - k_r * r_meas_rad_s)
        self._integral_rad, torque_N_m = _conditional_integral(
            self._integral_rad, error, step_s, k_z, without_integral_N_m, self._limit_N_m
        )
        return torque_N_m

    def _predict_sway(self, u_m_s: float, r_rad_s: float, step_s: float) -> None:
        if step_s <= 0.0:
            return
        forcing = self._sway_coupling * u_m_s * r_rad_s  # m/s^2
        pole = self._sway_pole_1_s
        if pole == 0.0:
            self._sway_m_s += forcing * step_s
            return
        if step_s != self._cached_dt_s:
            self._cached_dt_s = step_s
            self._cached_decay = math.exp(pole * step_s)
        decay = self._cached_decay
        self._sway_m_s = decay * self._sway_m_s + (decay - 1.0) * forcing / pole
