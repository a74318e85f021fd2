"""Tests of autopilot.coop.coordination: graph, speed law (eqs. 6-11), estimators (eqs. 12-13)
and the Coordinator closed over a simulated fleet (gamma_dot = u_i / L_i, eq. 8)."""

import math
import random
from collections import deque

import pytest

from autopilot.coop.coordination import (
    FUTURE_SAMPLE_TOLERANCE_S,
    PAPER_K_GAMMA,
    CommGraph,
    CoordinationParams,
    Coordinator,
    NeighbourEstimator,
    OwnEstimator,
    coordination_correction_per_s,
    disagreement,
    k_gamma_from_arc_length,
    normalised_progress,
    paper_fig6_graph,
    speed_reference_bounds_m_s,
    speed_reference_m_s,
)
from autopilot.coop.triggers import (
    ContinuousTrigger,
    StateTrigger,
    StateTriggerParams,
    TimeTrigger,
    TimeTriggerParams,
    trigger_for_mode,
)
from messages.dialect import load

mav = load()

DT_S = 0.1                  # control-loop period of the vehicles
U_L_PER_S = 0.01            # formation speed: a 50 m path at 0.5 m/s
K_XI_PER_S = 0.5 * U_L_PER_S
# k_gamma steepens the tanh so that a test fleet agrees within a few minutes of simulated time.
K_GAMMA = 20.0
PATH_LENGTHS_M = {1: 50.0, 2: 60.0, 3: 45.0}
INITIAL_GAMMAS = {1: 0.0, 2: 0.08, 3: 0.2}
# deliveries due within this of a step time happen at that step (step times are float sums)
DELIVERY_TOLERANCE_S = 1e-9
# The laws have no defaults: every test names what it runs.
BASE = dict(u_L_per_s=U_L_PER_S, k_xi_per_s=K_XI_PER_S, k_gamma=K_GAMMA, use_mean=False,
            delay_compensation=False)
PARAMS = CoordinationParams(**BASE)
# State-trigger constants in gamma^2 (sqrt(eps0) = 1e-3 is 5 cm on these 50 m paths).
EQ15 = StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=1e-6)
NOW = {"start_time_s": 0.0, "min_inter_event_s": 0.0}


def params(**kw):
    return CoordinationParams(**{**BASE, **kw})


def continuous():
    return ContinuousTrigger(**NOW)


def simulate_fleet(graph, params, make_trigger, duration_s, gammas=None, lengths=None,
                   delay_s=0.0, drift_per_s=None):
    """Run a fleet of Coordinators on ideal on-path progress, gamma += dt u / L.

    Each step: compute the speeds, let each vehicle broadcast (delivered to its neighbours
    after delay_s), deliver the messages due, integrate.  Returns (coordinators,
    gamma history [(t, {id: gamma})], check log [(id, h, sent)]).
    """
    gammas = dict(gammas or INITIAL_GAMMAS)
    lengths = lengths or PATH_LENGTHS_M
    drift_per_s = drift_per_s or {}
    coords = {i: Coordinator(i, graph, params, make_trigger(i)) for i in graph.ids}
    in_flight = deque()
    history, checks = [], []
    steps = round(duration_s / DT_S)
    for k in range(steps + 1):
        t = k * DT_S
        speeds = {i: c.update(t, gammas[i] * lengths[i], lengths[i]) for i, c in coords.items()}
        for i, c in coords.items():
            h = c.trigger_value(t)
            sent = c.wants_to_send(t)
            checks.append((i, h, sent))
            if sent:
                gamma, t_sampled = c.broadcast_state()
                c.mark_sent(t)
                for j in graph.neighbours(i):
                    in_flight.append((t + delay_s, j, i, gamma, t_sampled))
        # deliveries after the sends, so that a zero delay means within the same step
        while in_flight and in_flight[0][0] <= t + DELIVERY_TOLERANCE_S:
            _, receiver, sender, gamma, t_sampled = in_flight.popleft()
            assert coords[receiver].on_receive(sender, gamma, t_sampled, t)
        history.append((t, dict(gammas)))
        for i in gammas:
            gammas[i] += DT_S * (speeds[i] / lengths[i] + drift_per_s.get(i, 0.0))
    return coords, history, checks


def spread(gammas):
    return max(gammas.values()) - min(gammas.values())


def continuous_sends(graph, duration_s):
    """Broadcasts of a continuous exchange: every vehicle at every step of simulate_fleet."""
    return len(graph.ids) * (round(duration_s / DT_S) + 1)


def rate_at_end(history, window_s=10.0):
    n = round(window_s / DT_S)
    (t0, g0), (t1, g1) = history[-1 - n], history[-1]
    return {i: (g1[i] - g0[i]) / (t1 - t0) for i in g1}


# --- graph ---------------------------------------------------------------------------------


def test_paper_fig6_graph_is_the_line_1_2_3():
    g = paper_fig6_graph()
    assert g.ids == (1, 2, 3)
    assert g.neighbours(1) == (2,) and g.neighbours(2) == (1, 3) and g.neighbours(3) == (2,)
    assert g.matrix() == [[0, 1, 0], [1, 0, 1], [0, 1, 0]]
    assert g.a(1, 3) == 0 and g.a(3, 2) == 1


def test_graph_from_symmetric_matrix_numbers_vehicles_from_1():
    g = CommGraph.from_matrix([[0, 1, 1], [1, 0, 0], [1, 0, 0]])
    assert g.ids == (1, 2, 3) and g.neighbours(1) == (2, 3) and g.degree(2) == 1
    assert CommGraph.from_matrix([[0, 1], [1, 0]], ids=[7, 9]).neighbours(9) == (7,)


def test_graph_from_edges_is_undirected():
    g = CommGraph.from_edges([(3, 1), (1, 2)])
    assert g.ids == (1, 2, 3) and g.neighbours(1) == (2, 3) and g.neighbours(3) == (1,)
    assert g.is_connected()


def test_asymmetric_matrix_rejected():
    with pytest.raises(ValueError, match="symmetric"):
        CommGraph.from_matrix([[0, 1, 0], [0, 0, 1], [0, 1, 0]])


@pytest.mark.parametrize("make", [
    lambda: CommGraph.from_matrix([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]),
    lambda: CommGraph.from_edges([(1, 2)], ids=[1, 2, 3]),
    lambda: CommGraph([1, 2], []),
])
def test_disconnected_graph_rejected(make):
    with pytest.raises(ValueError, match="not connected"):
        make()


@pytest.mark.parametrize("make", [
    lambda: CommGraph.from_matrix([[1, 1], [1, 0]]),            # self-loop
    lambda: CommGraph.from_matrix([[0, 2], [2, 0]]),            # not 0/1
    lambda: CommGraph.from_matrix([[0, 1], [1, 0], [0, 0]]),    # not square
    lambda: CommGraph.from_matrix([[0, 1], [1, 0]], ids=[1]),   # ids do not match
    lambda: CommGraph.from_edges([(1, 1)]),                     # self-loop
    lambda: CommGraph.from_edges([(1, 4)], ids=[1, 2]),         # unknown vehicle
    lambda: CommGraph([1, 1], [(1, 1)]),                        # duplicate id
    lambda: CommGraph([], []),                                  # empty
])
def test_malformed_graph_rejected(make):
    with pytest.raises(ValueError):
        make()


# --- parameters and the speed law --------------------------------------------------------


def test_normalised_progress_is_arc_length_over_path_length():
    assert normalised_progress(25.0, 100.0) == 0.25
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError):
            normalised_progress(1.0, bad)
    with pytest.raises(ValueError):
        normalised_progress(math.nan, 100.0)


def test_speed_law_without_neighbours_is_formation_speed():
    assert speed_reference_m_s(0.3, [], 80.0, PARAMS) == pytest.approx(80.0 * U_L_PER_S)


def test_speed_law_sum_and_mean_follow_eqs_9_to_11():
    gamma_i, est = 0.30, [0.28, 0.25]
    d_sum = (0.30 - 0.28) + (0.30 - 0.25)
    p_sum = params(u_L_per_s=0.01, k_xi_per_s=0.004, k_gamma=PAPER_K_GAMMA)
    p_mean = params(u_L_per_s=0.01, k_xi_per_s=0.004, k_gamma=PAPER_K_GAMMA, use_mean=True)
    assert disagreement(gamma_i, est, use_mean=False) == pytest.approx(d_sum)
    assert disagreement(gamma_i, est, use_mean=True) == pytest.approx(d_sum / 2)
    assert coordination_correction_per_s(gamma_i, est, p_sum) == pytest.approx(-0.004 * math.tanh(d_sum))
    assert speed_reference_m_s(gamma_i, est, 50.0, p_mean) == pytest.approx(
        50.0 * (0.01 - 0.004 * math.tanh(d_sum / 2)))


def test_vehicle_ahead_slows_down_and_vehicle_behind_speeds_up():
    nominal = 50.0 * U_L_PER_S
    assert speed_reference_m_s(0.5, [0.4], 50.0, PARAMS) < nominal
    assert speed_reference_m_s(0.3, [0.4], 50.0, PARAMS) > nominal


def test_tanh_bound_keeps_speed_reference_positive_for_any_disagreement():
    rng = random.Random(6)
    L_m = 120.0
    low, high = speed_reference_bounds_m_s(L_m, PARAMS)
    assert low == pytest.approx(L_m * (U_L_PER_S - K_XI_PER_S)) and low > 0.0
    gammas = [rng.uniform(-5, 5) * 10 ** rng.randint(-6, 9) for _ in range(2000)] + [1e300, -1e300]
    for g in gammas:
        for est in ([0.0], [0.0, 0.1], [-g, g, 0.5]):
            for p in (PARAMS, params(k_xi_per_s=0.999 * U_L_PER_S, k_gamma=PAPER_K_GAMMA)):
                u = speed_reference_m_s(g, est, L_m, p)
                assert 0.0 < u <= L_m * (p.u_L_per_s + p.k_xi_per_s)


def test_gain_at_or_above_formation_speed_rejected_unless_allowed():
    with pytest.raises(ValueError, match="negative"):
        params(u_L_per_s=0.01, k_xi_per_s=0.01)
    with pytest.raises(ValueError):
        params(u_L_per_s=0.01, k_xi_per_s=0.02)
    loose = params(u_L_per_s=0.01, k_xi_per_s=0.02, allow_nonpositive_speed=True)
    # the flag really lifts the guarantee: a vehicle far ahead is told to back up
    assert speed_reference_m_s(1.0, [0.0], 50.0, loose) < 0.0
    assert speed_reference_bounds_m_s(50.0, loose)[0] < 0.0


@pytest.mark.parametrize("kwargs", [
    dict(u_L_per_s=0.0, k_xi_per_s=0.001), dict(u_L_per_s=-0.01, k_xi_per_s=0.001),
    dict(u_L_per_s=math.nan, k_xi_per_s=0.001), dict(u_L_per_s=math.inf, k_xi_per_s=0.001),
    dict(u_L_per_s=0.01, k_xi_per_s=0.0), dict(u_L_per_s=0.01, k_xi_per_s=-0.001),
    dict(u_L_per_s=0.01, k_xi_per_s=0.001, k_gamma=0.0), dict(u_L_per_s=True, k_xi_per_s=0.001),
    dict(u_L_per_s="0.01", k_xi_per_s=0.001),
])
def test_bad_coordination_parameters_rejected(kwargs):
    with pytest.raises(ValueError):
        params(**kwargs)


def test_gain_from_ratio_of_formation_speed():
    p = CoordinationParams.from_ratio(0.01, 0.5, k_gamma=K_GAMMA, use_mean=True, delay_compensation=False)
    assert p.k_xi_per_s == pytest.approx(0.005) and p.use_mean


def test_the_laws_have_no_defaults_of_their_own():
    """Every gain comes from the registry through law_config: leaving one out is an error."""
    with pytest.raises(TypeError):
        CoordinationParams(u_L_per_s=0.01, k_xi_per_s=0.005)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        NeighbourEstimator(U_L_PER_S)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        disagreement(0.3, [0.2])  # type: ignore[call-arg]


def test_arc_length_gain_is_the_slope_on_metres_of_disagreement():
    k_s_per_m = 0.4
    for L_m in (231.4, 1019.9):
        k_gamma = k_gamma_from_arc_length(k_s_per_m, L_m)
        # 2 m of disagreement is 2 / L in gamma: the tanh sees 0.8 on any path
        assert k_gamma * (2.0 / L_m) == pytest.approx(k_s_per_m * 2.0)
    for bad in ((0.4, 0.0), (0.4, math.inf), (0.0, 100.0), (math.nan, 100.0)):
        with pytest.raises(ValueError):
            k_gamma_from_arc_length(*bad)


# --- estimators ------------------------------------------------------------------------------


def test_own_estimator_integrates_at_u_L_and_resets_on_broadcast():
    est = OwnEstimator(U_L_PER_S)
    assert est.estimate(1.0) is None and est.error(0.2, 1.0) == math.inf
    est.reset(0.2, 1.0)
    assert est.estimate(1.0) == 0.2
    assert est.estimate(31.0) == pytest.approx(0.2 + 30.0 * U_L_PER_S)
    assert est.error(0.45, 31.0) == pytest.approx(0.2 + 0.3 - 0.45)  # e_i = gammahat_i - gamma_i
    est.reset(0.45, 31.0)
    assert est.error(0.45, 31.0) == 0.0


def test_neighbour_estimator_without_compensation_resets_to_received_gamma():
    est = NeighbourEstimator(U_L_PER_S, delay_compensation=False)
    assert est.estimate(0.0) is None
    assert est.receive(0.3, t_sampled_s=8.0, t_now_s=10.0)
    assert est.estimate(10.0) == pytest.approx(0.3)
    assert est.estimate(25.0) == pytest.approx(0.3 + 15.0 * U_L_PER_S)


def test_neighbour_estimator_with_compensation_adds_u_L_times_age():
    est = NeighbourEstimator(U_L_PER_S, delay_compensation=True)
    assert est.receive(0.3, t_sampled_s=8.0, t_now_s=10.0)
    assert est.estimate(10.0) == pytest.approx(0.3 + U_L_PER_S * 2.0)
    assert est.estimate(25.0) == pytest.approx(0.3 + 17.0 * U_L_PER_S)


@pytest.mark.parametrize("compensate", [False, True])
def test_neighbour_estimator_ignores_out_of_order_duplicate_future_and_bad(compensate):
    est = NeighbourEstimator(U_L_PER_S, delay_compensation=compensate)
    assert est.receive(0.5, 20.0, 21.0)
    before = est.estimate(30.0)
    assert not est.receive(0.4, 19.0, 22.0)     # sampled before the one applied
    assert not est.receive(0.4, 20.0, 22.0)     # same sample again
    assert not est.receive(0.9, 30.0, 22.0)     # sampled in the receiver's future
    for bad in ((math.nan, 25.0, 26.0), (0.6, math.inf, 26.0), ("x", 25.0, 26.0), (None, 25.0, 26.0)):
        assert not est.receive(*bad)
    assert est.estimate(30.0) == before and est.receptions == 1
    # a sample stamped a rounding error after the reception (time_boot_ms) is accepted
    assert est.receive(0.6, 26.0 + 0.5 * FUTURE_SAMPLE_TOLERANCE_S, 26.0)


def test_coordinator_ignores_non_neighbours_and_bad_input_without_raising():
    c = Coordinator(1, paper_fig6_graph(), PARAMS, continuous())
    assert not c.on_receive(3, 0.5, 1.0, 1.0)        # 3 is not a neighbour of 1 in the line
    assert not c.on_receive(1, 0.5, 1.0, 1.0)        # itself
    assert not c.on_receive("2", 0.5, 1.0, 1.0)
    assert not Coordinator(2, paper_fig6_graph(), PARAMS, continuous()).on_receive(True, 0.5, 1.0, 1.0)
    assert not c.on_receive(2, float("nan"), 1.0, 1.0)
    assert c.neighbour_estimates(5.0) == {}
    assert c.on_receive(2, 0.5, 1.0, 1.0)
    assert c.neighbour_estimates(5.0) == {2: pytest.approx(0.5 + 4.0 * U_L_PER_S)}


def test_coordinator_update_rejects_bad_path_length():
    c = Coordinator(1, paper_fig6_graph(), PARAMS, continuous())
    with pytest.raises(ValueError):
        c.update(0.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        Coordinator(4, paper_fig6_graph(), PARAMS, continuous())


def test_coordinator_mark_sent_resets_own_estimator_to_broadcast_gamma():
    c = Coordinator(2, paper_fig6_graph(), PARAMS, continuous())
    assert not c.wants_to_send(0.0)                  # nothing sampled yet
    with pytest.raises(RuntimeError):
        c.broadcast_state()
    c.update(4.0, 12.0, 60.0)
    assert c.own_error() == math.inf and c.wants_to_send(4.0)
    assert c.broadcast_state() == (pytest.approx(0.2), 4.0)
    c.mark_sent(4.0)
    assert c.own_error() == 0.0 and c.sends == 1 and c.last_sent_s == 4.0
    c.update(14.0, 0.25 * 60.0, 60.0)
    assert c.own_error() == pytest.approx(0.2 + 10.0 * U_L_PER_S - 0.25)


@pytest.mark.parametrize("delay_s", [0.0, 2.0])
def test_delay_compensation_makes_neighbour_estimate_equal_senders_own_estimate(delay_s):
    """e_ij = e_j (paper, after eq. 13): exact for any delay with compensation, only for no
    delay without it."""
    g = paper_fig6_graph()
    for compensate in (False, True):
        p = params(delay_compensation=compensate)
        sender, receiver = Coordinator(1, g, p, continuous()), Coordinator(2, g, p, continuous())
        sender.update(10.0, 0.3 * 50.0, 50.0)
        gamma, t_sampled = sender.broadcast_state()
        sender.mark_sent(10.0)
        receiver.on_receive(1, gamma, t_sampled, 10.0 + delay_s)
        t = 40.0
        gap = receiver.neighbour_estimates(t)[1] - sender.own.estimate(t)
        expected = 0.0 if compensate else -U_L_PER_S * delay_s
        assert gap == pytest.approx(expected, abs=1e-12)


# --- closed loop -----------------------------------------------------------------------------


@pytest.mark.parametrize("use_mean", [False, True])
def test_consensus_converges_on_line_graph_with_continuous_exchange(use_mean):
    p = params(use_mean=use_mean)
    _, history, _ = simulate_fleet(paper_fig6_graph(), p, lambda i: continuous(), 400.0)
    assert spread(history[0][1]) == pytest.approx(0.2)
    assert spread(history[-1][1]) < 1e-4
    for rate in rate_at_end(history).values():
        assert rate == pytest.approx(U_L_PER_S, rel=1e-3)


def test_consensus_converges_with_the_papers_unit_tanh_slope():
    p = params(k_gamma=PAPER_K_GAMMA)
    _, history, _ = simulate_fleet(paper_fig6_graph(), p, lambda i: continuous(), 1500.0)
    assert spread(history[-1][1]) < 0.01 * spread(history[0][1])
    for rate in rate_at_end(history).values():
        assert rate == pytest.approx(U_L_PER_S, rel=1e-2)


def test_consensus_converges_on_five_vehicle_ring():
    ring = CommGraph.from_edges([(1, 2), (2, 3), (3, 4), (4, 5), (5, 1)])
    gammas = {1: 0.0, 2: 0.3, 3: 0.1, 4: 0.25, 5: 0.05}
    lengths = {i: 40.0 + 10.0 * i for i in ring.ids}
    _, history, _ = simulate_fleet(ring, PARAMS, lambda i: continuous(), 400.0, gammas, lengths)
    assert spread(history[-1][1]) < 1e-4


def test_state_triggered_etc_converges_with_far_fewer_sends_than_continuous():
    graph = paper_fig6_graph()

    def state_trigger(i):
        return trigger_for_mode(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0, periodic_rate_hz=0.0,
                                n_neighbours=graph.degree(i), min_inter_event_s=0.0,
                                time_template=TimeTriggerParams(c1=1e-3, c2=0.02, alpha_per_s=0.2),
                                state_template=EQ15)

    duration_s = 400.0
    cont, cont_hist, _ = simulate_fleet(graph, PARAMS, lambda i: continuous(), duration_s)
    etc, etc_hist, checks = simulate_fleet(graph, PARAMS, state_trigger, duration_s)
    continuous_sends = sum(c.sends for c in cont.values())
    etc_sends = sum(c.sends for c in etc.values())
    assert continuous_sends == len(graph.ids) * (round(duration_s / DT_S) + 1)
    assert etc_sends < 0.05 * continuous_sends
    assert spread(etc_hist[-1][1]) < 1e-3
    for rate in rate_at_end(etc_hist).values():
        assert rate == pytest.approx(U_L_PER_S, rel=1e-2)
    # every check sent exactly when h >= 0 (no minimum inter-event time here)
    assert all(sent == (h >= 0.0) for _, h, sent in checks)


def test_time_triggered_etc_converges_with_fewer_sends():
    graph = paper_fig6_graph()
    duration_s = 400.0
    eta = TimeTriggerParams(c1=1e-3, c2=0.02, alpha_per_s=0.2)
    etc, hist, _ = simulate_fleet(graph, PARAMS, lambda i: TimeTrigger(params=eta, **NOW), duration_s)
    assert sum(c.sends for c in etc.values()) < 0.05 * continuous_sends(graph, duration_s)
    assert spread(hist[-1][1]) < 1e-3


def test_etc_with_delay_converges_at_formation_speed_only_with_compensation():
    """A 1.5 s acoustic delay: compensated estimates keep the fleet at u_L with few sends;
    uncompensated ones lag by u_L * delay, which reads as "I am ahead" to every vehicle, so
    the fleet runs slow and the triggers keep firing."""
    graph = paper_fig6_graph()
    duration_s, delay_s = 400.0, 1.5
    results = {}
    for compensate in (True, False):
        p = params(delay_compensation=compensate)
        coords, hist, _ = simulate_fleet(graph, p, lambda i: StateTrigger(params=EQ15, sigma_i=graph.degree(i), **NOW),
                                         duration_s, delay_s=delay_s)
        results[compensate] = (sum(c.sends for c in coords.values()), hist)
    sends, hist = results[True]
    assert spread(hist[-1][1]) < 1e-3
    assert sends < 0.05 * continuous_sends(graph, duration_s)
    for rate in rate_at_end(hist).values():
        assert rate == pytest.approx(U_L_PER_S, rel=1e-3)
    sends_uncompensated, hist_uncompensated = results[False]
    assert all(rate < 0.95 * U_L_PER_S for rate in rate_at_end(hist_uncompensated).values())
    assert sends_uncompensated > 5 * sends
