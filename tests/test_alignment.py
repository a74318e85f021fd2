"""Beam alignment laws (autopilot.control.alignment): rough (eqs. 16-20), refined (eq. 21)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control import alignment as al
from autopilot.control.alignment import AlignmentGains, AlignState, BeamAligner
from autopilot.mission.path import build_path
from autopilot.optical_config import alignment_gains
from autopilot.params import ParamStore

GAINS = AlignmentGains(sweep_slow_hz=0.25, sweep_a0_rad=math.radians(2.0),
                       sweep_amax_rad=math.radians(10.0), sweep_growth=2.0,
                       lock_power_W=1e-7, unlock_s=1.5)
ABOVE_W = 2e-7
BELOW_W = 1e-8
SLOW_PERIOD_S = 1.0 / GAINS.sweep_slow_hz


def paper_alpha_rad(p_t: tuple[float, float], p_r: tuple[float, float]) -> float:
    """Eqs. 16-18 as printed, x = north, y = east."""
    (x_t, y_t), (x_r, y_r) = p_t, p_r
    k = (x_r - x_t) / math.sqrt((y_r - y_t) ** 2 + (x_r - x_t) ** 2)
    return math.pi / 2 - math.asin(k) if y_r >= y_t else -math.pi / 2 + math.asin(k)


def paper_sigma_rad(p_r: tuple[float, float], p_t: tuple[float, float]) -> float:
    """Eq. 19 as printed (k still from eq. 18)."""
    (x_t, y_t), (x_r, y_r) = p_t, p_r
    k = (x_r - x_t) / math.sqrt((y_r - y_t) ** 2 + (x_r - x_t) ** 2)
    return 3 * math.pi / 2 - math.asin(k) if y_r >= y_t else math.pi / 2 + math.asin(k)


def same_angle(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) < tol


# --- rough alignment -----------------------------------------------------------------

def test_atan2_form_equals_the_papers_arcsin_forms() -> None:
    rng = np.random.default_rng(16)
    points = rng.uniform(-50.0, 50.0, size=(2000, 4))
    # Include the axis cases where eq. 16's branch and arcsin(+-1) matter.
    points[:8] = [[0, 0, 3, 0], [0, 0, -3, 0], [0, 0, 0, 3], [0, 0, 0, -3],
                  [1, 1, 2, 1], [1, 1, 0, 1], [2, -5, 2, 7], [2, 7, 2, -5]]
    for x_t, y_t, x_r, y_r in points:
        p_t, p_r = (x_t, y_t), (x_r, y_r)
        alpha = al.beam_angle_rad(p_t, p_r)
        sigma = al.beam_angle_rad(p_r, p_t)
        assert same_angle(alpha, paper_alpha_rad(p_t, p_r))
        assert same_angle(sigma, paper_sigma_rad(p_r, p_t))
        assert same_angle(sigma, alpha + math.pi)          # sigma = alpha + pi
        assert -math.pi < alpha <= math.pi and -math.pi < sigma <= math.pi


def test_beam_angle_is_the_ned_bearing_and_none_when_coincident() -> None:
    assert al.beam_angle_rad((0.0, 0.0), (1.0, 0.0)) == pytest.approx(0.0)          # north
    assert al.beam_angle_rad((0.0, 0.0), (0.0, 1.0)) == pytest.approx(math.pi / 2)  # east
    assert al.beam_angle_rad((0.0, 0.0), (-1.0, 0.0)) == pytest.approx(math.pi)     # south
    assert al.beam_angle_rad((1.0, 2.0), (1.0, 2.0)) is None


def test_neighbour_estimate_is_the_path_point_at_l_gamma_hat() -> None:
    path = build_path([(0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (0.0, 10.0)], [0.0, 5.0, 5.0, 0.0])
    for gamma_hat in (0.0, 0.1, 0.37, 0.5, 0.93, 1.0):
        est = al.neighbour_estimate_ne_m(path.point, path.length_m, gamma_hat)
        assert est == pytest.approx(path.point(path.length_m * gamma_hat))
    calls = []
    al.neighbour_estimate_ne_m(lambda s: calls.append(s) or (s, 0.0), 200.0, 0.25)
    assert calls == [50.0]
    with pytest.raises(ValueError):
        al.neighbour_estimate_ne_m(path.point, 0.0, 0.5)
    with pytest.raises(ValueError):
        al.neighbour_estimate_ne_m(path.point, path.length_m, math.nan)


def test_pan_command_is_relative_to_heading_and_wrapped() -> None:
    assert al.pan_command_rad(math.radians(100), math.radians(10)) == pytest.approx(math.radians(90))
    # Across the +-pi seam: beam 170 deg, heading -170 deg -> pan -20 deg.
    assert al.pan_command_rad(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(-20))
    assert al.pan_command_rad(math.pi / 2, -math.pi / 2) == math.pi       # (-pi, pi]
    rng = np.random.default_rng(3)
    for beam, heading in rng.uniform(-10.0, 10.0, size=(500, 2)):
        pan = al.pan_command_rad(beam, heading)
        assert -math.pi < pan <= math.pi
        assert same_angle(heading + pan, beam)


def test_clamp_pan_to_travel() -> None:
    travel = math.radians(170)
    assert al.clamp_pan_rad(math.radians(175), travel) == travel
    assert al.clamp_pan_rad(math.radians(-179), travel) == -travel
    assert al.clamp_pan_rad(0.3, travel) == 0.3
    with pytest.raises(ValueError):
        al.clamp_pan_rad(0.0, -1.0)


# --- refined alignment ---------------------------------------------------------------

def test_lower_system_id_takes_f_alpha() -> None:
    assert al.sweep_frequency_hz(1, 2, 0.2) == pytest.approx(0.4)
    assert al.sweep_frequency_hz(2, 1, 0.2) == pytest.approx(0.2)
    assert al.sweep_frequency_hz(3, 2, 0.2) == pytest.approx(0.2)
    assert al.sweep_frequency_hz(2, 3, 0.2) == pytest.approx(0.4)
    with pytest.raises(ValueError):
        al.sweep_frequency_hz(2, 2, 0.2)


def test_rough_only_never_sweeps() -> None:
    head = BeamAligner(GAINS, 0.5, refine=False)
    for k in range(200):
        assert head.update(0.1 * k, 0.7, BELOW_W) == pytest.approx(0.7)
    assert head.state is AlignState.ROUGH and head.locks == 0


def start_sweep(f_hz: float, rough: float = 0.3) -> tuple[BeamAligner, float]:
    """An aligner that has just entered SWEEPING; returns it and the sweep start time."""
    head = BeamAligner(GAINS, f_hz, refine=True)
    assert head.update(0.0, rough, BELOW_W) == pytest.approx(rough)
    assert head.state is AlignState.ROUGH
    head.update(GAINS.unlock_s - 0.01, rough, BELOW_W)
    assert head.state is AlignState.ROUGH
    t0 = GAINS.unlock_s
    assert head.update(t0, rough, BELOW_W) == pytest.approx(rough)   # starts on the rough angle
    assert head.state is AlignState.SWEEPING
    return head, t0


def test_rough_locks_at_once_when_power_is_already_there() -> None:
    head = BeamAligner(GAINS, 0.5, refine=True)
    assert head.update(0.0, 1.0, ABOVE_W) == pytest.approx(1.0)
    assert head.state is AlignState.LOCKED and head.offset_rad == 0.0
    assert head.locks == 1 and head.first_lock_s == 0.0


def test_sweep_is_a_sine_around_the_rough_angle() -> None:
    f_hz = 2 * GAINS.sweep_slow_hz
    head, t0 = start_sweep(f_hz)
    for dt in np.linspace(0.0, 0.99 * 2 * SLOW_PERIOD_S, 37):
        rough = 0.3 + 0.01 * dt                    # the rough angle moves: the sweep follows
        cmd = head.update(t0 + dt, rough, BELOW_W)
        assert cmd == pytest.approx(rough + GAINS.sweep_a0_rad * math.sin(2 * math.pi * f_hz * dt))


@pytest.mark.parametrize("f_hz", [GAINS.sweep_slow_hz, 2 * GAINS.sweep_slow_hz])
def test_amplitude_grows_after_two_slow_periods_up_to_the_max(f_hz: float) -> None:
    head, t0 = start_sweep(f_hz)
    a0, g = GAINS.sweep_a0_rad, GAINS.sweep_growth
    expected = []
    for _k, t in enumerate(np.arange(t0, t0 + 8 * SLOW_PERIOD_S, 0.05)):
        head.update(float(t), 0.3, BELOW_W)
        growths = math.floor((t - t0 + 1e-12) / (2 * SLOW_PERIOD_S))
        expected.append(min(a0 * g ** growths, GAINS.sweep_amax_rad))
        assert head.amplitude_rad == pytest.approx(expected[-1])
    # 2 -> 4 -> 8 -> 10 (capped) degrees, whichever end of the pair this is.
    assert sorted(set(round(math.degrees(a), 6) for a in expected)) == [2.0, 4.0, 8.0, 10.0]
    head.update(t0 + 1000.0, 0.3, BELOW_W)
    assert head.amplitude_rad == GAINS.sweep_amax_rad


def test_lock_holds_the_middle_of_the_lit_arc() -> None:
    """The sweep finds light, goes on while the light lasts, and locks on the middle of the
    offsets (of the commands each power was measured under) that were lit."""
    head, t0 = start_sweep(0.5)
    dt = 0.1
    t = t0
    previous = 0.0
    for _ in range(3):
        t += dt
        previous = head.update(t, 0.3, BELOW_W) - 0.3
    lit = []
    for _ in range(4):                         # four reports of light: the lit arc
        lit.append(previous)
        t += dt
        previous = head.update(t, 0.3, ABOVE_W) - 0.3
        assert head.state is AlignState.CENTRING and head.locks == 0
    assert max(lit) - min(lit) > 1e-3          # the sweep went on across the arc
    t += dt
    cmd = head.update(t, 0.3, BELOW_W)         # the light is gone: lock on the middle
    middle = 0.5 * (min(lit) + max(lit))
    assert head.state is AlignState.LOCKED and head.locks == 1
    assert head.first_lock_s == pytest.approx(t)
    assert head.offset_rad == pytest.approx(middle)
    assert cmd == pytest.approx(0.3 + middle)
    # Locked: tracks rough + the held offset, without sweeping.
    for k in range(50):
        t += dt
        rough = 0.3 + 0.02 * k
        assert head.update(t, rough, ABOVE_W) == pytest.approx(rough + middle)
    assert head.state is AlignState.LOCKED


def test_a_lost_lock_sweeps_again_around_the_offset_it_held() -> None:
    f_hz = 0.5
    head, t0 = start_sweep(f_hz)
    t = t0 + 0.5                       # a quarter period: the sweep at +A0
    head.update(t, 0.3, BELOW_W)
    t += 0.05
    head.update(t, 0.3, ABOVE_W)       # lit: centring
    t += 0.05
    head.update(t, 0.3, BELOW_W)       # dark again: locked on the lit offset
    assert head.state is AlignState.LOCKED
    held = head.offset_rad
    assert held == pytest.approx(GAINS.sweep_a0_rad, rel=0.05)
    t_dark = t + 0.05
    t = t_dark
    while head.state is AlignState.LOCKED:
        head.update(t, 0.3, BELOW_W)
        t += 0.05
    assert t - 0.05 - t_dark == pytest.approx(GAINS.unlock_s, abs=0.06)
    t_sweep = t - 0.05
    for dt in np.linspace(0.05, 1.95, 20):     # the new sweep: a sine around the held offset
        cmd = head.update(t_sweep + dt, 0.3, BELOW_W)
        assert cmd == pytest.approx(0.3 + held + GAINS.sweep_a0_rad * math.sin(2 * math.pi * f_hz * dt))
    head.reset()                               # a new partner: around the rough angle again
    assert head.update(t_sweep + 3.0, 0.3, BELOW_W) == pytest.approx(0.3)


def test_centring_ends_after_half_a_period_of_the_heads_sweep() -> None:
    """Light over the whole sweep (the arc wider than the sweep): lock after half a period,
    on the middle of the half-swing seen, not sweeping on for good."""
    f_hz = 0.5
    head, t0 = start_sweep(f_hz)
    dt = 0.05
    t = t0 + dt
    head.update(t, 0.3, ABOVE_W)
    assert head.state is AlignState.CENTRING
    t_found = t
    while head.state is AlignState.CENTRING:
        t += dt
        head.update(t, 0.3, ABOVE_W)
    assert head.state is AlignState.LOCKED
    assert t - t_found == pytest.approx(0.5 / f_hz, abs=dt + 1e-9)
    assert abs(head.offset_rad) <= GAINS.sweep_a0_rad


def test_sweeps_again_only_after_power_stays_below_for_the_timeout() -> None:
    head = BeamAligner(GAINS, 0.5, refine=True)
    head.update(0.0, 0.0, ABOVE_W)
    assert head.state is AlignState.LOCKED
    # Dips shorter than the timeout, with power back in between, keep the lock.
    t = 0.0
    for _ in range(5):
        for _ in range(int(GAINS.unlock_s / 0.1) - 2):
            t += 0.1
            head.update(t, 0.0, BELOW_W)
        t += 0.1
        head.update(t, 0.0, ABOVE_W)
        assert head.state is AlignState.LOCKED
    # A non-finite report counts as no light; below for unlock_s -> new sweep from A0.
    t += 0.1
    t_below = t
    head.update(t, 0.0, math.nan)
    while t < t_below + GAINS.unlock_s - 0.15:
        t += 0.1
        head.update(t, 0.0, BELOW_W)
        assert head.state is AlignState.LOCKED
    t = t_below + GAINS.unlock_s
    assert head.update(t, 0.2, BELOW_W) == pytest.approx(0.2)
    assert head.state is AlignState.SWEEPING
    head.update(t + 0.5, 0.2, BELOW_W)
    assert head.amplitude_rad == GAINS.sweep_a0_rad
    assert head.locks == 1


def test_reset_and_bad_input() -> None:
    head, t0 = start_sweep(0.5)
    head.reset()
    assert head.state is AlignState.ROUGH and head.offset_rad == 0.0
    with pytest.raises(ValueError):
        head.update(t0 - 1.0, 0.0, BELOW_W)
    with pytest.raises(ValueError):
        head.update(t0 + 1.0, math.inf, BELOW_W)
    with pytest.raises(ValueError):
        AlignmentGains(0.0, 0.1, 0.2, 2.0, 1e-7, 1.0)
    with pytest.raises(ValueError):
        AlignmentGains(0.2, 0.1, 0.2, 0.5, 1e-7, 1.0)
    # A_max below A0 is a legal pair of parameters: the sweep stays at A_max.
    small = BeamAligner(AlignmentGains(0.2, 0.2, 0.1, 2.0, 1e-7, 0.0), 0.4, refine=True)
    small.update(0.0, 0.0, BELOW_W)
    small.update(20.0, 0.0, BELOW_W)
    assert small.amplitude_rad == 0.1


def test_alignment_gains_equal_the_declared_parameters() -> None:
    store = ParamStore()
    gains = alignment_gains(store)
    d = ParamStore.definition
    assert gains == AlignmentGains(
        sweep_slow_hz=d("OPT_SWP_F_HZ").default,
        sweep_a0_rad=math.radians(d("OPT_SWP_A0_DEG").default),
        sweep_amax_rad=math.radians(d("OPT_SWP_AMAX_DEG").default),
        sweep_growth=d("OPT_SWP_GROWTH").default,
        lock_power_W=1e-3 * 10 ** (d("OPT_LOCK_DBM").default / 10),
        unlock_s=d("OPT_UNLOCK_S").default)
    changed = ParamStore(overrides={"OPT_LOCK_DBM": -30.0, "OPT_SWP_A0_DEG": 5.0})
    assert alignment_gains(changed).lock_power_W == pytest.approx(1e-6)
    assert alignment_gains(changed).sweep_a0_rad == pytest.approx(math.radians(5.0))


# --- the pair on the SITL's optical channel ----------------------------------------

def run_pair(refine: bool, duration_s: float = 150.0):
    """Two heads 1.5 m apart whose neighbour estimates are off (a constant bearing error),
    each driven by its aligner at OPT_PAN_RATE_HZ with the declared parameters, on the
    SITL's link budget and medium; returns per-step true errors (deg) and powers (W)."""
    from sitl.optical.medium import OpticalMedium, OpticalParams

    store = ParamStore()
    gains = alignment_gains(store)
    dt_s = 1.0 / store["OPT_PAN_RATE_HZ"]
    true_ne = [(0.0, 0.0), (1.5, 0.0)]
    believed_partner = [(1.5, 0.35), (0.0, -0.25)]        # estimate errors of 0.35 m, 0.25 m
    ids = (1, 2)
    rough = [al.beam_angle_rad(true_ne[i], believed_partner[i]) for i in range(2)]
    heads = [BeamAligner(gains, al.sweep_frequency_hz(ids[i], ids[1 - i], gains.sweep_slow_hz),
                         refine) for i in range(2)]
    medium = OpticalMedium(2, OpticalParams(), np.random.default_rng(5))
    axes = np.array(rough)
    errors, powers, delivered, sent = [], [], 0, 0
    for k in range(round(duration_s / dt_s)):
        t_us = round(k * dt_s * 1e6)
        if k * dt_s > duration_s - 30.0:
            medium.send(0, bytes(200), t_us)
            sent += 1
        delivered += len(medium.advance(t_us, np.array(true_ne), axes))
        p_rx = [medium.received_power_W(i) for i in range(2)]
        axes = np.array([heads[i].update(k * dt_s, rough[i], p_rx[i]) for i in range(2)])
        errors.append([math.degrees(medium.pointing_error_rad(0, 1)),
                       math.degrees(medium.pointing_error_rad(1, 0))])
        powers.append(p_rx)
    return np.array(errors), np.array(powers), heads, gains, delivered, sent


def test_refinement_removes_most_of_a_constant_bearing_error() -> None:
    tail = slice(-300, None)                                    # the last 30 s
    err_rough, p_rough, _, gains, got_rough, sent = run_pair(refine=False)
    err_ref, p_ref, heads, _, got_ref, _ = run_pair(refine=True)
    rms_rough = math.sqrt(np.mean(err_rough[tail] ** 2))
    rms_ref = math.sqrt(np.mean(err_ref[tail] ** 2))
    assert rms_rough > 9.0                                      # the estimate errors
    assert rms_ref < 0.5 * rms_rough
    assert np.all(p_rough[tail] < gains.lock_power_W)           # rough alone: no link
    assert np.all(p_ref[tail] >= gains.lock_power_W)            # refined: both heads see light
    assert all(h.state is AlignState.LOCKED for h in heads)
    assert got_rough == 0 and got_ref >= 0.99 * (sent - 1)      # and frames get through
