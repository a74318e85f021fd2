"""The cooperative laws' configurations built from the registry (autopilot.law_config):
they carry exactly the registry's declared values, converted from metres to gamma with the
vehicle's own path length, so that one parameter value means the same distance on any path."""

from __future__ import annotations

import math

import pytest

from autopilot import law_config
from autopilot.coop.coordination import (
    PAPER_K_GAMMA,
    coordination_correction_per_s,
    speed_reference_m_s,
)
from autopilot.coop.triggers import StateTrigger, TimeTrigger, TriggerState
from autopilot.mission.path import build_path
from autopilot.params import PARAMETERS, ParamStore
from gcs_tools.survey import plan_lawnmower

DECLARED = {d.name: d for d in PARAMETERS}
# The parameters the three builders read; COOP_NBR_MASK, ETC_CHECK_HZ and ETC_MIN_GAP_S are
# read by the session and the task table instead.
LAW_PARAMS = ("COOP_KXI_RATIO", "COOP_PAPER_LAW", "COOP_K_ARC_PER_M", "COOP_USE_MEAN", "COOP_DELAY_COMP",
              "ETC_C1_M", "ETC_C2_M", "ETC_ALPHA", "ETC_THETA", "ETC_SIGMA", "ETC_EPS0_M2")
DEMO_PATH_LENGTH_M = 493.8   # the demo's middle vehicle (four 100 m legs, 10 m turns)
CRUISE_M_S = 0.5
# The demo's lawnmower geometry, with 2 and with 8 legs.
LEG_LENGTH_M, LANE_SPACING_M, TURN_RADIUS_M = 100.0, 20.0, 10.0


def lawnmower_length_m(legs: int) -> float:
    waypoints, radii = plan_lawnmower(legs, LEG_LENGTH_M, LANE_SPACING_M, TURN_RADIUS_M)
    return build_path(waypoints, radii).length_m


SHORT_M, LONG_M = lawnmower_length_m(2), lawnmower_length_m(8)


def other_value(name: str) -> float:
    """A value of the parameter other than its default, within its range."""
    d = DECLARED[name]
    if name == "COOP_USE_MEAN":
        return law_config.USE_MEAN_MEAN  # the default (by mode) sums on the line, as 0 does
    if d.integer:
        return d.maximum if d.default != d.maximum else d.minimum
    value = d.default * 0.7 if d.default * 0.7 >= d.minimum else 0.5 * (d.default + d.maximum)
    assert d.minimum <= value <= d.maximum and value != d.default
    return value


def configs(store: ParamStore, L_m: float = DEMO_PATH_LENGTH_M) -> tuple:
    u_L = CRUISE_M_S / L_m
    return (law_config.coordination_params(store, u_L, L_m), law_config.time_trigger_template(store, L_m),
            law_config.state_trigger_template(store, L_m))


# --- equal to the registry's declared values ------------------------------------------------------


def expected(values: dict[str, float], L_m: float, u_L: float) -> dict[str, object]:
    """Each field of the three configurations, computed from the parameter values by hand."""
    paper = bool(values["COOP_PAPER_LAW"])
    return {
        "u_L_per_s": u_L,
        "k_xi_per_s": values["COOP_KXI_RATIO"] * u_L,
        "k_gamma": PAPER_K_GAMMA if paper else values["COOP_K_ARC_PER_M"] * L_m,
        # 2 (by mode): the line, which built() asks for, sums
        "use_mean": values["COOP_USE_MEAN"] == law_config.USE_MEAN_MEAN,
        "delay_compensation": bool(values["COOP_DELAY_COMP"]),
        "c1": values["ETC_C1_M"] / L_m,
        "c2": values["ETC_C2_M"] / L_m,
        "alpha_per_s": values["ETC_ALPHA"],
        "theta_i": values["ETC_THETA"],
        "sigma": values["ETC_SIGMA"],
        "eps0": values["ETC_EPS0_M2"] / L_m ** 2,
    }


def built(store: ParamStore, L_m: float, u_L: float) -> dict[str, object]:
    coord = law_config.coordination_params(store, u_L, L_m)
    eta = law_config.time_trigger_template(store, L_m)
    eq15 = law_config.state_trigger_template(store, L_m)
    return {"u_L_per_s": coord.u_L_per_s, "k_xi_per_s": coord.k_xi_per_s, "k_gamma": coord.k_gamma,
            "use_mean": coord.use_mean, "delay_compensation": coord.delay_compensation,
            "c1": eta.c1, "c2": eta.c2, "alpha_per_s": eta.alpha_per_s,
            "theta_i": eq15.theta_i, "sigma": eq15.sigma, "eps0": eq15.eps0}


@pytest.mark.parametrize("L_m", [SHORT_M, DEMO_PATH_LENGTH_M, LONG_M])
def test_configurations_from_the_defaults_equal_the_declared_defaults(L_m):
    u_L = CRUISE_M_S / L_m
    declared = {name: DECLARED[name].default for name in LAW_PARAMS}
    got, want = built(ParamStore(None), L_m, u_L), expected(declared, L_m, u_L)
    assert got == pytest.approx(want, rel=1e-12)
    assert not got["k_gamma"] == PAPER_K_GAMMA  # the default is the arc-length law


@pytest.mark.parametrize("paper_law", [0, 1])
def test_configurations_follow_every_set_value(paper_law):
    values = {name: other_value(name) for name in LAW_PARAMS}
    values["COOP_PAPER_LAW"] = paper_law
    store = ParamStore(None, values)
    u_L = CRUISE_M_S / DEMO_PATH_LENGTH_M
    assert built(store, DEMO_PATH_LENGTH_M, u_L) == pytest.approx(expected(values, DEMO_PATH_LENGTH_M, u_L),
                                                                  rel=1e-12)


@pytest.mark.parametrize("name", [n for n in LAW_PARAMS if n != "COOP_K_ARC_PER_M"])
def test_each_law_parameter_reaches_a_configuration(name):
    assert configs(ParamStore(None, {name: other_value(name)})) != configs(ParamStore(None))


def test_arc_length_gain_reaches_the_law_and_is_ignored_by_the_papers_law():
    arc = ParamStore(None, {"COOP_K_ARC_PER_M": other_value("COOP_K_ARC_PER_M")})
    assert configs(arc) != configs(ParamStore(None))
    paper = {"COOP_PAPER_LAW": 1}
    assert configs(ParamStore(None, {**paper, "COOP_K_ARC_PER_M": other_value("COOP_K_ARC_PER_M")})) \
        == configs(ParamStore(None, paper))


def test_bad_path_length_rejected():
    for bad in (0.0, -5.0, math.inf, math.nan):
        for build in (law_config.time_trigger_template, law_config.state_trigger_template):
            with pytest.raises(ValueError):
                build(ParamStore(None), bad)
        with pytest.raises(ValueError):
            law_config.coordination_params(ParamStore(None), 0.001, bad)


# --- the paper's literal law ---------------------------------------------------------------------


def test_papers_law_is_eq_11_as_printed():
    """COOP_PAPER_LAW 1: u_c = -k_xi tanh(sum_j (gamma_i - gammahat_ij)), on any path."""
    store = ParamStore(None, {"COOP_PAPER_LAW": 1})
    gamma_i, estimates = 0.31, [0.30, 0.27]
    for L_m in (SHORT_M, LONG_M):
        p = law_config.coordination_params(store, CRUISE_M_S / L_m, L_m)
        k_xi = store["COOP_KXI_RATIO"] * CRUISE_M_S / L_m
        assert coordination_correction_per_s(gamma_i, estimates, p) == pytest.approx(
            -k_xi * math.tanh((0.31 - 0.30) + (0.31 - 0.27)), rel=1e-12)


# --- one value, the same metres on a 2-leg and an 8-leg mission -----------------------------------


def correction_m_s(store: ParamStore, L_m: float, ahead_m: float) -> float:
    """Speed correction (m/s) of a vehicle ahead_m metres ahead of its one neighbour."""
    p = law_config.coordination_params(store, CRUISE_M_S / L_m, L_m)
    gamma_j = 0.3
    return speed_reference_m_s(gamma_j + ahead_m / L_m, [gamma_j], L_m, p) - CRUISE_M_S


@pytest.mark.parametrize("ahead_m", [-6.0, -0.5, 0.2, 1.0, 3.0])
def test_same_correction_for_the_same_arc_length_disagreement_on_2_and_8_legs(ahead_m):
    store = ParamStore(None)
    short, long = correction_m_s(store, SHORT_M, ahead_m), correction_m_s(store, LONG_M, ahead_m)
    assert short == pytest.approx(long, rel=1e-9)
    assert math.copysign(1.0, short) == -math.copysign(1.0, ahead_m)  # ahead slows down
    # and the paper's law does not: its gain in m/s per metre falls with the path length
    paper = ParamStore(None, {"COOP_PAPER_LAW": 1})
    assert abs(correction_m_s(paper, LONG_M, ahead_m)) < 0.3 * abs(correction_m_s(paper, SHORT_M, ahead_m))


def test_same_time_trigger_threshold_in_metres_on_2_and_8_legs():
    store = ParamStore(None)
    triggers = {L_m: TimeTrigger(params=law_config.time_trigger_template(store, L_m), start_time_s=0.0,
                                 min_inter_event_s=0.0) for L_m in (SHORT_M, LONG_M)}
    for t_s in (0.0, 3.0, 10.0, 60.0, 600.0):
        eta_m = {L_m: trig.eta(t_s) * L_m for L_m, trig in triggers.items()}
        assert eta_m[SHORT_M] == pytest.approx(eta_m[LONG_M], rel=1e-12)
        declared_m = store["ETC_C1_M"] + store["ETC_C2_M"] * math.exp(-store["ETC_ALPHA"] * t_s)
        assert eta_m[SHORT_M] == pytest.approx(declared_m)
    # the floor: an error of 0.99 c1 metres never fires, 1.01 c1 metres always does
    late_s = 1e4
    for L_m, trig in triggers.items():
        for scale, fires in ((0.99, False), (1.01, True)):
            state = TriggerState(own_error=scale * store["ETC_C1_M"] / L_m, own_estimate=0.0)
            assert trig.should_send(late_s, state) is fires


@pytest.mark.parametrize("own_error_m, neighbour_gap_m", [(0.4, 0.0), (0.6, 0.0), (0.8, 2.0), (0.9, 2.0)])
def test_same_state_trigger_decision_in_metres_on_2_and_8_legs(own_error_m, neighbour_gap_m):
    store = ParamStore(None)
    decisions, thresholds_m2 = [], []
    for L_m in (SHORT_M, LONG_M):
        trig = StateTrigger(params=law_config.state_trigger_template(store, L_m), sigma_i=1.0,
                            start_time_s=0.0, min_inter_event_s=0.0)
        state = TriggerState(own_error=own_error_m / L_m, own_estimate=0.5,
                             neighbour_estimates=(0.5 - neighbour_gap_m / L_m,), last_sent_s=0.0)
        decisions.append(trig.should_send(10.0, state))
        thresholds_m2.append(trig.threshold(state) * L_m ** 2)
    assert decisions[0] == decisions[1]
    assert thresholds_m2[0] == pytest.approx(thresholds_m2[1], rel=1e-9)
    theta_sigma = store["ETC_THETA"] * store["ETC_SIGMA"]
    assert thresholds_m2[0] == pytest.approx(theta_sigma * neighbour_gap_m ** 2 + store["ETC_EPS0_M2"])
    assert decisions[0] == (own_error_m ** 2 >= thresholds_m2[0])


@pytest.mark.parametrize("use_mean, mode, want", [(0, 1, False), (1, 0, True), (2, 0, False), (2, 1, True),
                                                  (2, 2, True)])
def test_mean_or_sum_follows_the_parameter_or_the_neighbour_mode(use_mean, mode, want):
    store = ParamStore(None, {"COOP_USE_MEAN": use_mean})
    assert law_config.coordination_params(store, 1e-3, DEMO_PATH_LENGTH_M, mode).use_mean is want
