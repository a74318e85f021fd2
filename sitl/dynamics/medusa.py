"""MEDUSA 3-DOF horizontal-plane dynamics (Fossen 2011), the world's truth model.

Reads:   vehicle state (N, 6) [X_M, Y_M, PSI_RAD, U_M_S, V_M_S, R_RAD_S], body wrench
         tau (N, 3) [X_N, Y_N, N_N_m], ocean current (2,) or (N, 2) [north, east] m/s.
Writes:  the state derivative (``derivative``) or the state one step later (``step``,
         classic RK4, psi wrapped to (-pi, pi] by messages.angles). Inputs are never modified.
Rate:    called by the world at its physics rate (default 100 Hz) for the whole fleet.
Params:  ``MedusaParams`` (mass, yaw inertia, added mass, linear and quadratic damping,
         from the DSOR-ISR MEDUSA simulator configuration, see facts.md).
         The hull's footprint (length, beam) and the margin plans keep around it are
         ``messages.hull.HullParams``, declared there because the ground tools plan with
         them too; the world checks separation with them (sitl.separation).

Frames: NED, x north, y east, psi measured from north, clockwise positive. Body frame
origin at the centre of gravity, x forward, y starboard.

Equations (nu = (u, v, r) is the velocity relative to the water):

    m_u du = X + m_v v r + Xu u + Xuu |u| u
    m_v dv = Y - m_u u r + Yv v + Yvv |v| v
    m_r dr = N - (m_v - m_u) u v + Nr r + Nrr |r| r
    dx = u cos psi - v sin psi + current_north
    dy = u sin psi + v cos psi + current_east
    dpsi = r

with m_u = m + |X_udot|, m_v = m + |Y_vdot|, m_r = Iz + |N_rdot|. The Coriolis terms
come from C(nu) = C_RB(nu) + C_A(nu) of Fossen (2011), eqs. 7.13 and 6.51 with x_g = 0
and Y_rdot = N_vdot = 0:

    C_RB = [[0, 0, -m v], [0, 0, m u], [m v, -m u, 0]]
    C_A  = [[0, 0, -|Y_vdot| v], [0, 0, |X_udot| u], [|Y_vdot| v, -|X_udot| u, 0]]

so C nu = (-m_v v r, m_u u r, (m_v - m_u) u v), which moves to the right-hand side with
the signs above (the last one is the destabilising Munk moment). The current is taken
as irrotational and slowly varying, so it enters only through the kinematics: the
relative-velocity form of Fossen's ch. 10 without the d(current)/dt term.

With the default parameters straight motion is directionally unstable above about
0.675 m/s (linearised sway-yaw determinant Yv Nr - m_u (m_v - m_u) u^2 < 0): open loop,
a 1e-16 N m yaw moment grows into a turn within tens of seconds at top speed. That is
the model, not a bug; the yaw-rate loop holds the heading.

Two evaluation paths with the same operation order: ``_rk4_float`` on Python floats
with ``math`` for up to FLOAT_PATH_MAX_VEHICLES vehicles (numpy's per-call overhead
dominates there) and ``_rk4_columns`` on a (6, N) numpy block above that. Each is
deterministic; they are bit-identical where numpy's sin/cos equal libm's (as on the
development machine) and otherwise agree to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from messages.angles import wrap_angle_array_rad, wrap_angle_rad

X_M = 0
Y_M = 1
PSI_RAD = 2
U_M_S = 3
V_M_S = 4
R_RAD_S = 5
STATE_DIM = 6

TAU_X_N = 0
TAU_Y_N = 1
TAU_N_N_M = 2
TAU_DIM = 3

CURRENT_DIM = 2

# Up to this many vehicles a per-vehicle loop over Python floats beats numpy's fixed
# per-call cost (measured: about 3 us per vehicle against about 50 us flat for numpy).
FLOAT_PATH_MAX_VEHICLES = 16


@dataclass(frozen=True)
class MedusaParams:
    """Rigid-body, added-mass and damping parameters, Fossen sign convention.

    Added masses are positive magnitudes (Fossen's X_udot etc. are their negatives).
    Damping coefficients are <= 0 (dissipative), as in Fossen.
    """

    mass_kg: float = 30.0
    yaw_inertia_kg_m2: float = 4.14
    added_mass_surge_kg: float = 20.0
    added_mass_sway_kg: float = 30.0
    added_inertia_yaw_kg_m2: float = 0.5
    lin_damping_surge_N_s_m: float = 0.0
    lin_damping_sway_N_s_m: float = -55.1
    lin_damping_yaw_N_m_s: float = -4.14
    quad_damping_surge_N_s2_m2: float = -27.5
    quad_damping_sway_N_s2_m2: float = -101.0
    quad_damping_yaw_N_m_s2: float = -6.23

    def __post_init__(self) -> None:
        for name in ("mass_kg", "yaw_inertia_kg_m2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MedusaParams.{name} must be finite and > 0, got {value!r}")
        for name in ("added_mass_surge_kg", "added_mass_sway_kg", "added_inertia_yaw_kg_m2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(
                    f"MedusaParams.{name} is a positive magnitude (>= 0), got {value!r}")
        for name in ("lin_damping_surge_N_s_m", "lin_damping_sway_N_s_m",
                     "lin_damping_yaw_N_m_s", "quad_damping_surge_N_s2_m2",
                     "quad_damping_sway_N_s2_m2", "quad_damping_yaw_N_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value <= 0.0):
                raise ValueError(
                    f"MedusaParams.{name} must be <= 0 (Fossen convention, dissipative), "
                    f"got {value!r}")

    @property
    def m_u_kg(self) -> float:
        return self.mass_kg + self.added_mass_surge_kg

    @property
    def m_v_kg(self) -> float:
        return self.mass_kg + self.added_mass_sway_kg

    @property
    def m_r_kg_m2(self) -> float:
        return self.yaw_inertia_kg_m2 + self.added_inertia_yaw_kg_m2

    @cached_property
    def _coeffs(self) -> _Coeffs:
        # Cached on the frozen instance so a step does no parameter arithmetic. Every
        # coefficient is pre-divided by its axis's mass so an acceleration is a plain sum.
        m_u = self.m_u_kg
        m_v = self.m_v_kg
        m_r = self.m_r_kg_m2
        return _Coeffs(
            inv_m_u=1.0 / m_u, xu=self.lin_damping_surge_N_s_m / m_u,
            xuu=self.quad_damping_surge_N_s2_m2 / m_u, cor_u=m_v / m_u,
            inv_m_v=1.0 / m_v, yv=self.lin_damping_sway_N_s_m / m_v,
            yvv=self.quad_damping_sway_N_s2_m2 / m_v, cor_v=-m_u / m_v,
            inv_m_r=1.0 / m_r, nr=self.lin_damping_yaw_N_m_s / m_r,
            nrr=self.quad_damping_yaw_N_m_s2 / m_r, cor_r=-(m_v - m_u) / m_r,
        )

    @cached_property
    def _columns(self) -> _ColumnCoeffs:
        c = self._coeffs
        return _ColumnCoeffs(
            inv_mass_col=np.array([[c.inv_m_u], [c.inv_m_v], [c.inv_m_r]]),
            lin_col=np.array([[c.xu], [c.yv], [c.nr]]),
            quad_col=np.array([[c.xuu], [c.yvv], [c.nrr]]),
            coriolis_col=np.array([[c.cor_u], [c.cor_v], [c.cor_r]]),
        )


class _Coeffs(NamedTuple):
    """Per-axis coefficients divided by the axis mass, in ``_rk4_float``'s order.

    du = X/m_u + xu u + xuu |u| u + cor_u v r      (cor_u = m_v / m_u)
    dv = Y/m_v + yv v + yvv |v| v + cor_v u r      (cor_v = -m_u / m_v)
    dr = N/m_r + nr r + nrr |r| r + cor_r u v      (cor_r = -(m_v - m_u) / m_r)
    """

    inv_m_u: float
    xu: float
    xuu: float
    cor_u: float
    inv_m_v: float
    yv: float
    yvv: float
    cor_v: float
    inv_m_r: float
    nr: float
    nrr: float
    cor_r: float


class _ColumnCoeffs(NamedTuple):
    """The same coefficients as (3, 1) columns over (surge, sway, yaw) for numpy."""

    inv_mass_col: np.ndarray
    lin_col: np.ndarray
    quad_col: np.ndarray
    coriolis_col: np.ndarray


def _rk4_float(x: float, y: float, psi: float, u: float, v: float, r: float,
               fx: float, fy: float, mz: float, cn: float, ce: float, dt: float,
               c: _Coeffs) -> tuple[float, float, float, float, float, float]:
    """One classic RK4 step on plain floats, tau and current held over the step.

    Written out with local names because attribute look-ups and calls are most of the
    cost of a scalar step in CPython. The operation order matches ``_rk4_columns``.
    A constant current adds exactly dt * current to the position, so it is added once.
    """
    inv_m_u, xu, xuu, cor_u, inv_m_v, yv, yvv, cor_v, inv_m_r, nr, nrr, cor_r = c
    cos = math.cos
    sin = math.sin
    au = fx * inv_m_u
    av = fy * inv_m_v
    ar = mz * inv_m_r
    h2 = 0.5 * dt
    # Stage 1
    cp = cos(psi)
    sp = sin(psi)
    k1x = u * cp - v * sp
    k1y = u * sp + v * cp
    k1u = au + xu * u + (xuu * abs(u)) * u + cor_u * (v * r)
    k1v = av + yv * v + (yvv * abs(v)) * v + cor_v * (u * r)
    k1r = ar + nr * r + (nrr * abs(r)) * r + cor_r * (u * v)
    # Stage 2
    p2 = psi + h2 * r
    u2 = u + h2 * k1u
    v2 = v + h2 * k1v
    r2 = r + h2 * k1r
    cp = cos(p2)
    sp = sin(p2)
    k2x = u2 * cp - v2 * sp
    k2y = u2 * sp + v2 * cp
    k2u = au + xu * u2 + (xuu * abs(u2)) * u2 + cor_u * (v2 * r2)
    k2v = av + yv * v2 + (yvv * abs(v2)) * v2 + cor_v * (u2 * r2)
    k2r = ar + nr * r2 + (nrr * abs(r2)) * r2 + cor_r * (u2 * v2)
    # Stage 3
    p3 = psi + h2 * r2
    u3 = u + h2 * k2u
    v3 = v + h2 * k2v
    r3 = r + h2 * k2r
    cp = cos(p3)
    sp = sin(p3)
    k3x = u3 * cp - v3 * sp
    k3y = u3 * sp + v3 * cp
    k3u = au + xu * u3 + (xuu * abs(u3)) * u3 + cor_u * (v3 * r3)
    k3v = av + yv * v3 + (yvv * abs(v3)) * v3 + cor_v * (u3 * r3)
    k3r = ar + nr * r3 + (nrr * abs(r3)) * r3 + cor_r * (u3 * v3)
    # Stage 4
    p4 = psi + dt * r3
    u4 = u + dt * k3u
    v4 = v + dt * k3v
    r4 = r + dt * k3r
    cp = cos(p4)
    sp = sin(p4)
    k4x = u4 * cp - v4 * sp
    k4y = u4 * sp + v4 * cp
    k4u = au + xu * u4 + (xuu * abs(u4)) * u4 + cor_u * (v4 * r4)
    k4v = av + yv * v4 + (yvv * abs(v4)) * v4 + cor_v * (u4 * r4)
    k4r = ar + nr * r4 + (nrr * abs(r4)) * r4 + cor_r * (u4 * v4)

    h6 = dt / 6.0
    return ((x + h6 * (k1x + 2.0 * (k2x + k3x) + k4x)) + dt * cn,
            (y + h6 * (k1y + 2.0 * (k2y + k3y) + k4y)) + dt * ce,
            wrap_angle_rad(psi + h6 * (r + 2.0 * (r2 + r3) + r4)),
            u + h6 * (k1u + 2.0 * (k2u + k3u) + k4u),
            v + h6 * (k1v + 2.0 * (k2v + k3v) + k4v),
            r + h6 * (k1r + 2.0 * (k2r + k3r) + k4r))


def _f_columns(s: np.ndarray, accel_tau: np.ndarray, c: _ColumnCoeffs) -> np.ndarray:
    """Derivative of a C-contiguous transposed state block s (6, N), without current.

    accel_tau (3, N) is tau already divided by the axis masses. The three body axes are
    one (3, N) block, so a stage costs about twenty numpy calls whatever the fleet size.
    """
    psi = s[PSI_RAD]
    u = s[U_M_S]
    v = s[V_M_S]
    r = s[R_RAD_S]
    nu = s[U_M_S:]
    cp = np.cos(psi)
    sp = np.sin(psi)
    k = np.empty_like(s)
    k[X_M] = u * cp - v * sp
    k[Y_M] = u * sp + v * cp
    k[PSI_RAD] = r
    cross = np.empty_like(nu)
    cross[0] = v * r
    cross[1] = u * r
    cross[2] = u * v
    k[U_M_S:] = (accel_tau + c.lin_col * nu + (c.quad_col * abs(nu)) * nu
                 + c.coriolis_col * cross)
    return k


def _rk4_columns(s: np.ndarray, tau: np.ndarray, cn: Any, ce: Any,
                 dt: float, c: _ColumnCoeffs) -> np.ndarray:
    """RK4 on a C-contiguous transposed state block (6, N); psi is not wrapped here."""
    accel_tau = tau * c.inv_mass_col
    h2 = 0.5 * dt
    k1 = _f_columns(s, accel_tau, c)
    k2 = _f_columns(s + h2 * k1, accel_tau, c)
    k3 = _f_columns(s + h2 * k2, accel_tau, c)
    k4 = _f_columns(s + dt * k3, accel_tau, c)
    new = s + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    new[X_M] += dt * cn
    new[Y_M] += dt * ce
    return new


def _as_batch(state: np.ndarray, tau: np.ndarray, current_ne_m_s: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Validate shapes; return 2-D state, tau, current ((1,2) or (N,2)) and a 1-D flag."""
    state = np.asarray(state, dtype=float)
    tau = np.asarray(tau, dtype=float)
    current = np.asarray(current_ne_m_s, dtype=float)
    single = state.ndim == 1
    if single:
        state = state.reshape(1, -1)
        if tau.ndim == 1:
            tau = tau.reshape(1, -1)
    if state.ndim != 2 or state.shape[1] != STATE_DIM:
        raise ValueError(f"state must have shape (N, {STATE_DIM}) or ({STATE_DIM},), "
                         f"got {state.shape}")
    n = state.shape[0]
    if tau.shape != (n, TAU_DIM):
        raise ValueError(f"tau must have shape ({n}, {TAU_DIM}) [X_N, Y_N, N_N_m], "
                         f"got {tau.shape}")
    if current.shape == (CURRENT_DIM,):
        current = current.reshape(1, CURRENT_DIM)
    elif current.shape != (n, CURRENT_DIM):
        raise ValueError(f"current_ne_m_s must have shape ({CURRENT_DIM},) or "
                         f"({n}, {CURRENT_DIM}), got {current.shape}")
    return state, tau, current, single


def derivative(t_s: float, state: np.ndarray, tau: np.ndarray,
               current_ne_m_s: np.ndarray, params: MedusaParams) -> np.ndarray:
    """State derivative, python-control ``updfcn(t, x, u, params)`` style.

    The model is time-invariant; ``t_s`` is accepted for that interface. state (N, 6) or
    (6,), tau (N, 3) or (3,), current (2,) or (N, 2). Returns a new array shaped like
    ``state``.
    """
    st, ta, cu, single = _as_batch(state, tau, current_ne_m_s)
    cols = params._columns
    k = _f_columns(np.ascontiguousarray(st.T), ta.T * cols.inv_mass_col, cols)
    k[X_M] += cu[:, 0]
    k[Y_M] += cu[:, 1]
    return k.T[0] if single else k.T


def _check_finite_result(ok: bool) -> None:
    if not ok:
        raise ValueError("MEDUSA step produced a non-finite state: "
                         "state, tau or current contains NaN/inf or is far out of range")


def step(state: np.ndarray, tau: np.ndarray, current_ne_m_s: np.ndarray,
         dt_s: float, params: MedusaParams) -> np.ndarray:
    """Advance every vehicle by ``dt_s`` with RK4; returns a new (N, 6) (or (6,)) array.

    tau and the current are held constant over the step (zero-order hold). psi is
    wrapped to (-pi, pi]. Raises ValueError on bad shapes, a bad dt_s, or a non-finite
    result. Large fleets get a Fortran-ordered (N, 6) result (a transposed view), which
    the next call consumes without a copy; index it like any (N, 6) array.
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    st, ta, cu, single = _as_batch(state, tau, current_ne_m_s)
    n = st.shape[0]
    if n <= FLOAT_PATH_MAX_VEHICLES:
        c = params._coeffs
        taus = ta.tolist()
        curs = cu.tolist()
        shared = len(curs) == 1
        out_rows = []
        for i, (x, y, psi, u, v, r) in enumerate(st.tolist()):
            fx, fy, mz = taus[i]
            cn, ce = curs[0] if shared else curs[i]
            row = _rk4_float(x, y, psi, u, v, r, fx, fy, mz, cn, ce, dt_s, c)
            # A sum is finite only if every term is (NaN and inf propagate).
            _check_finite_result(math.isfinite(sum(row)))
            out_rows.append(row)
        out = np.array(out_rows, dtype=float)
    else:
        # Contiguous (6, N) rows are markedly faster for numpy than strided columns.
        cut = cu.T
        new = _rk4_columns(np.ascontiguousarray(st.T), np.ascontiguousarray(ta.T),
                           cut[0], cut[1], dt_s, params._columns)
        new[PSI_RAD] = wrap_angle_array_rad(new[PSI_RAD])
        _check_finite_result(bool(np.isfinite(new).all()))
        out = new.T
    return out[0] if single else out


def _steady_speed(force: float, lin: float, quad: float, what: str) -> float:
    """Solve force + lin s + quad |s| s = 0 for s (lin, quad <= 0), sign-aware."""
    if not math.isfinite(force):
        raise ValueError(f"{what} must be finite, got {force!r}")
    if force == 0.0:
        return 0.0
    a = -quad          # >= 0
    b = -lin           # >= 0
    f = abs(force)
    if a == 0.0:
        if b == 0.0:
            raise ValueError(f"no damping in this axis: a constant {what} has no steady state")
        s = f / b
    else:
        # Root of a s^2 + b s - f = 0 in the stable (cancellation-free) form.
        s = 2.0 * f / (b + math.sqrt(b * b + 4.0 * a * f))
    return math.copysign(s, force)


def steady_surge_speed_m_s(thrust_N: float, params: MedusaParams) -> float:
    """Surge speed through water where X = -(Xu u + Xuu |u| u), with v = r = 0."""
    return _steady_speed(thrust_N, params.lin_damping_surge_N_s_m,
                         params.quad_damping_surge_N_s2_m2, "thrust_N")


def steady_yaw_rate_rad_s(yaw_moment_N_m: float, params: MedusaParams) -> float:
    """Yaw rate where N = -(Nr r + Nrr |r| r), with u = v = 0 (pure differential thrust)."""
    return _steady_speed(yaw_moment_N_m, params.lin_damping_yaw_N_m_s,
                         params.quad_damping_yaw_N_m_s2, "yaw_moment_N_m")
