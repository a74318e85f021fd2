"""Neighbours from who is heard, or from an uploaded graph file: the heard graph's joins and
timeouts, the keep-alive, eq. 15's sigma_i following the degree, the graph file format, and
the session's refusals."""

from __future__ import annotations

import math

import pytest

from autopilot.coop.coordination import CoordinationParams, Coordinator
from autopilot.coop.session import NBR_MODE_EXPLICIT, NBR_MODE_HEARD, CoopCommand, CoopSession
from autopilot.coop.triggers import StateTrigger, StateTriggerParams, TriggerState
from autopilot.links.acoustic_link import AcousticLink, mav
from autopilot.params import ParamStore
from messages.coord_graph import CoordGraphError, neighbours_of, parse_coord_graph, write_coord_graph

U_L = 1e-3
TIMEOUT_S = 60.0
PATH_LENGTH_M = 500.0
START_S = 20.0
CRUISE_M_S = 0.5


def heard_coordinator(vehicle_id: int = 2) -> Coordinator:
    params = CoordinationParams(u_L_per_s=U_L, k_xi_per_s=0.5 * U_L, k_gamma=200.0, use_mean=True,
                                delay_compensation=True)
    trigger = StateTrigger(params=StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=1e-6), sigma_i=None,
                           start_time_s=0.0, min_inter_event_s=1.0)
    return Coordinator(vehicle_id, None, params, trigger, heard_timeout_s=TIMEOUT_S)


def test_every_vehicle_heard_joins_and_a_silent_one_leaves_after_the_timeout():
    c = heard_coordinator()
    assert c.on_receive(7, 0.10, 1.0, 1.5) and c.on_receive(30, 0.11, 2.0, 2.5)
    assert not c.on_receive(2, 0.5, 3.0, 3.5)           # its own echo
    assert not c.on_receive(True, 0.5, 3.0, 3.5)        # not an id
    assert sorted(c.neighbour_estimates(10.0)) == [7, 30]
    assert c.on_receive(30, 0.12, 50.0, 50.5)
    # 7 last heard at 1.5 s: gone once more than the timeout has passed, 30 stays
    assert sorted(c.neighbour_estimates(1.5 + TIMEOUT_S)) == [7, 30]
    assert sorted(c.neighbour_estimates(1.5 + TIMEOUT_S + 0.1)) == [30]
    assert (c.joins, c.leaves) == (2, 1)
    assert c.on_receive(7, 0.2, 70.0, 70.2)             # heard again: joins again
    assert sorted(c.neighbour_estimates(71.0)) == [7, 30] and c.joins == 3


def test_a_bad_first_frame_does_not_make_a_neighbour():
    c = heard_coordinator()
    assert not c.on_receive(5, math.nan, 1.0, 1.5)
    assert not c.on_receive(5, 0.1, 9.0, 1.0)           # sampled in the future
    assert c.neighbour_estimates(2.0) == {} and c.joins == 0


def test_the_speed_law_averages_whatever_the_degree():
    # The same disagreement (everyone 1 m ahead) gives the same correction with 1 or 29 neighbours.
    speeds = []
    for n in (1, 29):
        c = heard_coordinator(vehicle_id=100)
        for j in range(1, n + 1):
            c.on_receive(j, 0.1 + 1.0 / PATH_LENGTH_M, 10.0, 10.0)
        speeds.append(c.update(10.0, 0.1 * PATH_LENGTH_M, PATH_LENGTH_M))
    assert speeds[0] == pytest.approx(speeds[1], rel=1e-12)
    assert speeds[0] > PATH_LENGTH_M * U_L  # behind the others: faster than the formation


def test_sigma_i_follows_the_neighbours_heard():
    p = StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=1e-6)
    dynamic = StateTrigger(params=p, sigma_i=None, start_time_s=0.0, min_inter_event_s=0.0)
    for n in (1, 4, 29):
        state = TriggerState(own_error=0.0, own_estimate=0.2, neighbour_estimates=(0.1,) * n)
        fixed = StateTrigger(params=p, sigma_i=float(n), start_time_s=0.0, min_inter_event_s=0.0)
        assert dynamic.threshold(state) == pytest.approx(fixed.threshold(state))
        # the threshold is the mean squared spread: the same for any degree
        assert dynamic.threshold(state) == pytest.approx(0.5 * 0.25 * 0.1 ** 2 + 1e-6)


def test_keep_alive_sends_after_the_longest_silence_even_with_h_below_zero():
    p = StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=1.0)
    trigger = StateTrigger(params=p, sigma_i=None, start_time_s=0.0, min_inter_event_s=1.0, max_inter_event_s=120.0)
    quiet = TriggerState(own_error=0.0, own_estimate=0.1, neighbour_estimates=(0.1,), last_sent_s=10.0)
    assert trigger.value(100.0, quiet) < 0
    assert not trigger.should_send(129.9, quiet)
    assert trigger.should_send(130.0, quiet)
    with pytest.raises(ValueError, match="max_inter_event_s"):
        StateTrigger(params=p, sigma_i=None, start_time_s=0.0, min_inter_event_s=5.0, max_inter_event_s=1.0)


def session(mode: int, tmp_path=None, vehicle_id: int = 2, **params) -> CoopSession:
    store = ParamStore(None, {"SYSID_THISMAV": vehicle_id, "COOP_NBR_MODE": mode, **params})
    cmd = CoopCommand(START_S, U_L, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0)
    graph_file = None if tmp_path is None else tmp_path / "coord_graph.txt"
    return CoopSession(vehicle_id, store, cmd, PATH_LENGTH_M, CRUISE_M_S, AcousticLink(vehicle_id),
                       graph_file=graph_file)


def test_heard_session_takes_strangers_as_neighbours_and_keeps_alive():
    s = session(NBR_MODE_HEARD, ETC_MAX_GAP_S=30.0, COOP_NBR_TOUT_S=90.0)
    assert s.coordinator.graph is None and s.coordinator.params.use_mean
    assert s.coordinator.trigger.max_inter_event_s == 30.0
    assert s.coordinator.on_receive(17, 0.0, START_S, START_S)


def test_heard_session_refuses_a_keep_alive_no_shorter_than_the_timeout():
    with pytest.raises(ValueError, match="ETC_MAX_GAP_S"):
        session(NBR_MODE_HEARD, ETC_MAX_GAP_S=120.0, COOP_NBR_TOUT_S=100.0)


def test_line_session_keeps_the_paper_sum_and_no_keep_alive():
    s = session(0)
    assert not s.coordinator.params.use_mean
    assert s.coordinator.trigger.max_inter_event_s == math.inf
    assert sorted(s.coordinator.neighbours) == [1, 3]


def test_explicit_session_reads_its_neighbours_from_the_graph_file(tmp_path):
    write_coord_graph(tmp_path / "coord_graph.txt", [(1, 2), (2, 40), (3, 40)], comment="test graph")
    s = session(NBR_MODE_EXPLICIT, tmp_path)
    assert sorted(s.coordinator.neighbours) == [1, 40] and s.coordinator.params.use_mean
    assert not s.coordinator.on_receive(3, 0.0, START_S, START_S)  # not its neighbour


@pytest.mark.parametrize("content, what", [(None, "no graph file"), ("1 3\n", "no neighbour"),
                                           ("1 2 3\n", "line 1")])
def test_explicit_session_refuses_a_missing_bad_or_foreign_graph(tmp_path, content, what):
    if content is not None:
        (tmp_path / "coord_graph.txt").write_text(content)
    with pytest.raises(ValueError, match=what):
        session(NBR_MODE_EXPLICIT, tmp_path)


def test_graph_file_format():
    assert parse_coord_graph("# ring\n1 2\n\n2 3  # and back\n3 1\n2 1\n") == [(1, 2), (2, 3), (1, 3)]
    assert neighbours_of(2, [(1, 2), (2, 3), (1, 3)]) == [1, 3]
    for bad, what in [("1\n", "two vehicle ids"), ("1 x\n", "two vehicle ids"), ("0 2\n", "vehicle id 0"),
                      ("4 4\n", "own neighbour"), ("# nothing\n", "no edge"), ("1 256\n", "256")]:
        with pytest.raises(CoordGraphError, match=what):
            parse_coord_graph(bad)
