"""MEDUSA 3-DOF model (sitl.dynamics.medusa) and ocean current (sitl.dynamics.current).

Closed-form checks within 1 %, exact drift from a current, determinism, the vectorised
path against per-vehicle steps, RK4 order, and the Coriolis signs through the fact that
Coriolis forces do no work.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from messages.angles import wrap_angle_array_rad, wrap_angle_rad
from sitl.dynamics import medusa
from sitl.dynamics.current import OceanCurrent
from sitl.dynamics.medusa import (
    PSI_RAD,
    R_RAD_S,
    U_M_S,
    V_M_S,
    X_M,
    Y_M,
    MedusaParams,
    derivative,
    steady_surge_speed_m_s,
    steady_yaw_rate_rad_s,
    step,
)
from sitl.dynamics.thrusters import ThrusterParams, body_wrench

DT_S = 0.01
PARAMS = MedusaParams()
THRUSTERS = ThrusterParams()
NO_CURRENT = np.zeros(2)
FULL_THRUST_N = 36.0
# Hand value for 2 x 36 N with Xu = 0: 72 = 27.5 u^2.
HAND_TOP_SPEED_M_S = math.sqrt(2.0 * FULL_THRUST_N / 27.5)
REL_TOL_CLOSED_FORM = 0.01


def _simulate(state: np.ndarray, tau: np.ndarray, duration_s: float, dt_s: float = DT_S,
              current: np.ndarray = NO_CURRENT, params: MedusaParams = PARAMS) -> np.ndarray:
    n_steps = round(duration_s / dt_s)
    for _ in range(n_steps):
        state = step(state, tau, current, dt_s, params)
    return state


def _random_fleet(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    state = np.column_stack([
        rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-math.pi, math.pi, n),
        rng.uniform(-0.5, 1.6, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.5, 0.5, n)])
    tau = np.column_stack([rng.uniform(-72, 72, n), rng.uniform(-5, 5, n),
                           rng.uniform(-10, 10, n)])
    return state, tau


def test_steady_surge_speed_full_equal_thrust_matches_closed_form_and_hand_value() -> None:
    thrust = np.array([[FULL_THRUST_N, FULL_THRUST_N]])
    tau = body_wrench(thrust, THRUSTERS)
    final = _simulate(np.zeros((1, 6)), tau, duration_s=30.0)
    closed = steady_surge_speed_m_s(2.0 * FULL_THRUST_N, PARAMS)
    assert closed == pytest.approx(HAND_TOP_SPEED_M_S, rel=1e-12)
    assert HAND_TOP_SPEED_M_S == pytest.approx(1.618, abs=1e-3)
    assert final[0, U_M_S] == pytest.approx(closed, rel=REL_TOL_CLOSED_FORM)
    assert final[0, U_M_S] == pytest.approx(HAND_TOP_SPEED_M_S, rel=REL_TOL_CLOSED_FORM)
    # Equal thrust: no turn, no sway, straight north.
    assert final[0, R_RAD_S] == 0.0 and final[0, V_M_S] == 0.0
    assert final[0, Y_M] == 0.0 and final[0, X_M] > 40.0


def test_steady_surge_speed_with_linear_damping_and_reverse_thrust() -> None:
    params = MedusaParams(lin_damping_surge_N_s_m=-0.2)
    for thrust_N in (10.0, -10.0, 50.0):
        u = steady_surge_speed_m_s(thrust_N, params)
        residual = thrust_N + params.lin_damping_surge_N_s_m * u \
            + params.quad_damping_surge_N_s2_m2 * abs(u) * u
        assert abs(residual) < 1e-9
        assert math.copysign(1.0, u) == math.copysign(1.0, thrust_N)
        final = _simulate(np.zeros(6), np.array([thrust_N, 0.0, 0.0]), 30.0, params=params)
        assert final[U_M_S] == pytest.approx(u, rel=REL_TOL_CLOSED_FORM)
    assert steady_surge_speed_m_s(0.0, params) == 0.0


def test_steady_yaw_rate_differential_thrust_matches_closed_form() -> None:
    force_N = 20.0
    tau = body_wrench(np.array([[force_N, -force_N]]), THRUSTERS)
    yaw_moment_N_m = 2.0 * 0.15 * force_N
    assert tau[0, 0] == 0.0 and tau[0, 2] == pytest.approx(yaw_moment_N_m)
    final = _simulate(np.zeros((1, 6)), tau, duration_s=20.0)
    closed = steady_yaw_rate_rad_s(yaw_moment_N_m, PARAMS)
    nr, nrr = -PARAMS.lin_damping_yaw_N_m_s, -PARAMS.quad_damping_yaw_N_m_s2
    hand = (-nr + math.sqrt(nr * nr + 4.0 * nrr * yaw_moment_N_m)) / (2.0 * nrr)
    assert closed == pytest.approx(hand, rel=1e-12)
    assert final[0, R_RAD_S] == pytest.approx(closed, rel=REL_TOL_CLOSED_FORM)
    # Port pushing forward turns the bow to starboard: r > 0. It spins in place.
    assert final[0, R_RAD_S] > 0.0
    assert final[0, U_M_S] == 0.0 and final[0, V_M_S] == 0.0
    assert steady_yaw_rate_rad_s(-yaw_moment_N_m, PARAMS) == pytest.approx(-closed)


def test_open_loop_straight_run_is_unstable_above_critical_speed() -> None:
    # The Munk moment -(m_v - m_u) u v makes straight motion directionally unstable
    # once (m_u u)(m_v - m_u) u > Yv Nr (linearised sway-yaw determinant < 0). With the
    # facts.md numbers that is u above about 0.675 m/s: the yaw-rate loop must hold it.
    m_u, m_v = PARAMS.m_u_kg, PARAMS.m_v_kg
    critical_u_m_s = math.sqrt(PARAMS.lin_damping_sway_N_s_m * PARAMS.lin_damping_yaw_N_m_s
                               / (m_u * (m_v - m_u)))
    assert critical_u_m_s == pytest.approx(0.675, abs=1e-3)
    kick_r_rad_s = 1e-4
    grown = {}
    for u0_m_s in (0.4, 1.2):
        thrust_N = -(PARAMS.quad_damping_surge_N_s2_m2 * u0_m_s * u0_m_s)
        start = np.array([[0.0, 0.0, 0.0, u0_m_s, 0.0, kick_r_rad_s]])
        final = _simulate(start, np.array([[thrust_N, 0.0, 0.0]]), duration_s=10.0)
        grown[u0_m_s] = abs(final[0, R_RAD_S]) / kick_r_rad_s
    assert grown[0.4] < 0.1       # perturbation decays
    assert grown[1.2] > 100.0     # perturbation grows


def test_current_adds_drift_exactly() -> None:
    current = np.array([0.3, -0.2])
    duration_s = 10.0
    still = _simulate(np.zeros(6), np.zeros(3), duration_s, current=current)
    assert still[X_M] == pytest.approx(0.3 * duration_s, abs=1e-9)
    assert still[Y_M] == pytest.approx(-0.2 * duration_s, abs=1e-9)
    assert still[U_M_S] == 0.0 and still[V_M_S] == 0.0 and still[R_RAD_S] == 0.0
    # A manoeuvring vehicle: same relative motion, positions shifted by current * t.
    start = np.array([1.0, 2.0, 0.3, 0.5, 0.05, 0.1])
    tau = np.array([40.0, 1.0, 2.0])
    with_current = _simulate(start, tau, duration_s, current=current)
    without = _simulate(start, tau, duration_s)
    np.testing.assert_allclose(with_current[[PSI_RAD, U_M_S, V_M_S, R_RAD_S]],
                               without[[PSI_RAD, U_M_S, V_M_S, R_RAD_S]], atol=1e-12)
    np.testing.assert_allclose(with_current[[X_M, Y_M]] - without[[X_M, Y_M]],
                               current * duration_s, atol=1e-9)


def test_coriolis_does_no_work_without_damping() -> None:
    # d/dt of 0.5 (m_u u^2 + m_v v^2 + m_r r^2) is zero for C(nu) skew-symmetric; a
    # wrong Coriolis sign breaks this.
    lossless = MedusaParams(lin_damping_surge_N_s_m=0.0, lin_damping_sway_N_s_m=0.0,
                            lin_damping_yaw_N_m_s=0.0, quad_damping_surge_N_s2_m2=0.0,
                            quad_damping_sway_N_s2_m2=0.0, quad_damping_yaw_N_m_s2=0.0)
    state, _ = _random_fleet(20, seed=3)
    d = derivative(0.0, state, np.zeros((20, 3)), NO_CURRENT, lossless)
    power = (lossless.m_u_kg * state[:, U_M_S] * d[:, U_M_S]
             + lossless.m_v_kg * state[:, V_M_S] * d[:, V_M_S]
             + lossless.m_r_kg_m2 * state[:, R_RAD_S] * d[:, R_RAD_S])
    np.testing.assert_allclose(power, 0.0, atol=1e-12)
    # Not trivially zero: the velocities really are exchanged between axes.
    assert np.abs(d[:, U_M_S]).max() > 1e-3


def test_derivative_signs_of_coriolis_and_munk_terms() -> None:
    u, v, r = 1.0, 0.2, 0.3
    d = derivative(0.0, np.array([0.0, 0.0, 0.0, u, v, r]), np.zeros(3), NO_CURRENT, PARAMS)
    m_u, m_v, m_r = PARAMS.m_u_kg, PARAMS.m_v_kg, PARAMS.m_r_kg_m2
    assert (m_u, m_v, m_r) == (50.0, 60.0, 4.64)
    expected_du = (m_v * v * r - 27.5 * u * u) / m_u
    expected_dv = (-m_u * u * r - 55.1 * v - 101.0 * v * v) / m_v
    expected_dr = (-(m_v - m_u) * u * v - 4.14 * r - 6.23 * r * r) / m_r
    assert d[U_M_S] == pytest.approx(expected_du, rel=1e-12)
    assert d[V_M_S] == pytest.approx(expected_dv, rel=1e-12)
    assert d[R_RAD_S] == pytest.approx(expected_dr, rel=1e-12)
    # Heading east (psi = +pi/2, clockwise from north): surge moves the vehicle east.
    d_east = derivative(0.0, np.array([0.0, 0.0, math.pi / 2, 1.0, 0.0, 0.0]),
                        np.zeros(3), NO_CURRENT, PARAMS)
    assert d_east[X_M] == pytest.approx(0.0, abs=1e-15)
    assert d_east[Y_M] == pytest.approx(1.0)


def test_step_agrees_with_derivative_for_small_dt() -> None:
    state, tau = _random_fleet(5, seed=11)
    tiny_dt_s = 1e-6
    fd = (step(state, tau, NO_CURRENT, tiny_dt_s, PARAMS) - state) / tiny_dt_s
    d = derivative(0.0, state, tau, NO_CURRENT, PARAMS)
    np.testing.assert_allclose(fd, d, rtol=1e-4, atol=1e-6)


def test_step_is_deterministic_and_does_not_modify_inputs() -> None:
    state, tau = _random_fleet(3, seed=5)
    state_copy, tau_copy = state.copy(), tau.copy()
    a = _simulate(state, tau, 2.0)
    b = _simulate(state, tau, 2.0)
    assert np.array_equal(a, b)
    assert np.array_equal(state, state_copy) and np.array_equal(tau, tau_copy)


@pytest.mark.parametrize("n_vehicles", [5, 30])
def test_vectorised_step_equals_single_vehicle_steps(n_vehicles: int) -> None:
    state, tau = _random_fleet(n_vehicles, seed=n_vehicles)
    currents = np.random.default_rng(99).uniform(-0.3, 0.3, (n_vehicles, 2))
    fleet = step(state, tau, currents, DT_S, PARAMS)
    singles = np.array([step(state[i:i + 1], tau[i:i + 1], currents[i], DT_S, PARAMS)[0]
                        for i in range(n_vehicles)])
    # Below FLOAT_PATH_MAX_VEHICLES both go through the same float code: bit-exact.
    # Above it the numpy path may differ from libm's sin/cos by rounding only.
    if n_vehicles <= medusa.FLOAT_PATH_MAX_VEHICLES:
        assert np.array_equal(fleet, singles)
    else:
        np.testing.assert_allclose(fleet, singles, rtol=1e-13, atol=1e-13)
    assert fleet.shape == (n_vehicles, 6)


def test_float_and_numpy_paths_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    state, tau = _random_fleet(8, seed=21)
    current = np.array([0.1, -0.05])
    monkeypatch.setattr(medusa, "FLOAT_PATH_MAX_VEHICLES", 0)
    numpy_path = _simulate(state, tau, 1.0, current=current)
    monkeypatch.setattr(medusa, "FLOAT_PATH_MAX_VEHICLES", 1000)
    float_path = _simulate(state, tau, 1.0, current=current)
    np.testing.assert_allclose(numpy_path, float_path, rtol=1e-11, atol=1e-11)


def test_rk4_converges_at_fourth_order() -> None:
    start = np.array([[0.0, 0.0, 0.2, 0.3, 0.0, 0.0]])
    tau = np.array([[60.0, 0.0, 8.0]])   # accelerate into a tight turn: all terms active
    duration_s = 4.0
    coarse = _simulate(start, tau, duration_s, dt_s=0.04)
    mid = _simulate(start, tau, duration_s, dt_s=0.02)
    fine = _simulate(start, tau, duration_s, dt_s=0.01)
    err_coarse = np.abs(coarse - mid).max()
    err_mid = np.abs(mid - fine).max()
    assert err_mid < 1e-6
    # Fourth order: halving dt divides the change by about 16.
    assert err_coarse / err_mid > 10.0


def test_psi_wrapped_to_half_open_interval() -> None:
    start = np.array([[0.0, 0.0, math.pi - 1e-3, 0.0, 0.0, 0.5]])
    after = step(start, np.zeros((1, 3)), NO_CURRENT, DT_S, PARAMS)
    assert -math.pi < after[0, PSI_RAD] < -math.pi + 0.01
    assert wrap_angle_rad(-math.pi) == math.pi
    assert wrap_angle_rad(math.pi) == math.pi
    assert wrap_angle_rad(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(0.1) == 0.1
    wrapped = wrap_angle_array_rad(np.array([-math.pi, 4.0, -4.0, 0.1]))
    np.testing.assert_allclose(wrapped, [math.pi, 4.0 - 2 * math.pi, 2 * math.pi - 4.0, 0.1])


def test_bad_inputs_raise_value_error() -> None:
    with pytest.raises(ValueError, match="state"):
        step(np.zeros((2, 5)), np.zeros((2, 3)), NO_CURRENT, DT_S, PARAMS)
    with pytest.raises(ValueError, match="tau"):
        step(np.zeros((2, 6)), np.zeros((3, 3)), NO_CURRENT, DT_S, PARAMS)
    with pytest.raises(ValueError, match="current"):
        step(np.zeros((2, 6)), np.zeros((2, 3)), np.zeros(3), DT_S, PARAMS)
    with pytest.raises(ValueError, match="dt_s"):
        step(np.zeros((1, 6)), np.zeros((1, 3)), NO_CURRENT, 0.0, PARAMS)
    with pytest.raises(ValueError, match="non-finite"):
        step(np.zeros((1, 6)), np.array([[math.nan, 0.0, 0.0]]), NO_CURRENT, DT_S, PARAMS)
    # The numpy path (many vehicles) may warn on the way; the error is what matters.
    with pytest.raises(ValueError, match="non-finite"), np.errstate(all="ignore"):
        step(np.zeros((20, 6)), np.full((20, 3), math.inf), NO_CURRENT, DT_S, PARAMS)
    with pytest.raises(ValueError, match="dissipative"):
        MedusaParams(quad_damping_surge_N_s2_m2=27.5)
    with pytest.raises(ValueError, match="mass_kg"):
        MedusaParams(mass_kg=0.0)
    lossless_surge = MedusaParams(lin_damping_surge_N_s_m=0.0, quad_damping_surge_N_s2_m2=0.0)
    with pytest.raises(ValueError, match="no damping"):
        steady_surge_speed_m_s(10.0, lossless_surge)
    with pytest.raises(ValueError, match="finite"):
        steady_yaw_rate_rad_s(math.nan, PARAMS)


# ---------------------------------------------------------------- ocean current

def test_current_without_walk_is_constant_and_draws_nothing() -> None:
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    current = OceanCurrent((0.2, -0.1), 0.0, 0.0, rng)
    for _ in range(100):
        v = current.step(DT_S)
    np.testing.assert_array_equal(v, [0.2, -0.1])
    np.testing.assert_array_equal(current.velocity_ne_m_s, [0.2, -0.1])
    assert rng.bit_generator.state == before


def test_current_walk_is_bounded_seeded_and_moves() -> None:
    def run(seed: int) -> np.ndarray:
        current = OceanCurrent((0.1, 0.0), 0.05, 0.08, np.random.default_rng(seed))
        return np.array([current.step(DT_S) for _ in range(20000)])

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    dev = a - np.array([0.1, 0.0])
    assert np.abs(dev).max() <= 0.08 + 1e-15
    # It explores the band (reaches near both edges) rather than sitting at the mean.
    assert dev.max() > 0.06 and dev.min() < -0.06


def test_current_walk_increment_std_matches_parameter() -> None:
    std = 0.02
    current = OceanCurrent((0.0, 0.0), std, 1e3, np.random.default_rng(3))
    samples = np.array([current.step(DT_S) for _ in range(5000)])
    increments = np.diff(samples, axis=0)
    assert increments.std() == pytest.approx(std * math.sqrt(DT_S), rel=0.05)


def test_current_large_steps_fold_back_into_band() -> None:
    current = OceanCurrent((0.0, 0.0), 10.0, 0.05, np.random.default_rng(4))
    for _ in range(1000):
        v = current.step(1.0)
        assert np.abs(v).max() <= 0.05 + 1e-12


def test_current_bad_inputs() -> None:
    with pytest.raises(ValueError):
        OceanCurrent((0.1,), 0.0, 0.0, None)
    with pytest.raises(ValueError):
        OceanCurrent((0.1, 0.0), -1.0, 0.1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="walk_limit"):
        OceanCurrent((0.1, 0.0), 0.01, 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="Generator"):
        OceanCurrent((0.1, 0.0), 0.01, 0.1, None)
    with pytest.raises(ValueError, match="dt_s"):
        OceanCurrent((0.1, 0.0), 0.0, 0.0, None).step(-0.01)
