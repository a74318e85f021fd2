"""sitl.compare_comms without running fleets: the runs it plans, the sensitivity grid and its
table, the shortening options and the rejection of bad options."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest

from autopilot.params import ParamStore
from sitl import compare_comms as cc
from sitl.scenario import load_scenario


@pytest.fixture(scope="module")
def base():
    return load_scenario(None)


def test_sensitivity_grid_is_theta_times_eps0_on_the_state_trigger(base):
    runs = cc.sensitivity_runs(base)
    points = [(sc.autopilot_params["ETC_THETA"], sc.autopilot_params["ETC_EPS0_M2"]) for _, sc in runs]
    assert points == list(itertools.product(cc.SENSITIVITY_THETAS, cc.SENSITIVITY_EPS0_M2))
    assert len(set(points)) == 9
    assert all(sc.comms == "state" for _, sc in runs)
    assert len({name for name, _ in runs}) == len(runs)  # one run folder each
    # every grid value is a value the autopilot accepts (the fleet passes them as --set)
    for theta, eps0_m2 in points:
        store = ParamStore(None, {"ETC_THETA": theta, "ETC_EPS0_M2": eps0_m2})
        assert (store["ETC_THETA"], store["ETC_EPS0_M2"]) == (theta, eps0_m2)


def test_sensitivity_keeps_the_scenarios_own_autopilot_parameters(base):
    tuned = replace(base, autopilot_params={"COOP_DELAY_COMP": 0, "ETC_THETA": 0.7})
    for _, sc in cc.sensitivity_runs(tuned):
        assert sc.autopilot_params["COOP_DELAY_COMP"] == 0
        assert sc.autopilot_params["ETC_THETA"] in cc.SENSITIVITY_THETAS  # the grid wins


@pytest.mark.parametrize("plan", [lambda b: cc.sensitivity_runs(b),
                                  lambda b: cc.mode_runs(b, list(cc.DEFAULT_MODES))])
def test_runs_that_go_side_by_side_use_disjoint_ports(base, plan):
    ports = []
    for _, sc in plan(base):
        assert sc.gcs_port == 0
        ports += [sc.can_port_base + i for i in range(1, sc.vehicles + 1)]
        ports += [sc.mavlink_port_base + i for i in range(1, sc.vehicles + 1)]
    assert len(ports) == len(set(ports))


def test_mode_runs_follow_the_modes_given(base):
    runs = cc.mode_runs(base, ["periodic:0.5", "time"])
    assert [(name, sc.comms) for name, sc in runs] == [("periodic_0.5", "periodic:0.5"), ("time", "time")]


def test_shortened_runs_fewer_legs_or_less_time(base):
    short = cc.shortened(base, legs=2, duration_s=None)
    assert short.lawnmower.legs == 2 and short.duration_s == base.duration_s
    capped = cc.shortened(base, legs=None, duration_s=300.0)
    assert capped.duration_s == 300.0 and capped.lawnmower == base.lawnmower
    assert cc.shortened(base, None, None) == base


def test_sensitivity_table_has_a_row_per_point_with_the_floor_in_metres():
    rows = [{"theta_i": 0.5, "eps0_m2": 0.25, "broadcasts": 16, "coordination_error_rms_m": 0.144,
             "coordination_error_max_m": 0.406, "converged_s": 24.1, "mission_time_s": 984.0},
            {"theta_i": 0.9, "eps0_m2": 1.0, "broadcasts": 8, "coordination_error_rms_m": None,
             "coordination_error_max_m": None, "converged_s": None, "mission_time_s": None}]
    lines = cc.sensitivity_table(rows).splitlines()
    assert len(lines) == 2 + len(rows)
    assert lines[2].split() == ["0.5", "0.25", "0.50", "16", "0.144", "0.406", "24.1", "984.0"]
    assert lines[3].split() == ["0.9", "1", "1.00", "8", "-", "-", "-", "-"]


@pytest.mark.parametrize("argv", [["--jobs", "0"], ["--legs", "0"], ["--duration", "-5"],
                                  ["--modes", "bogus"], ["--seed", "1", "--modes", "periodic:0"]])
def test_bad_options_rejected_before_any_run(argv, tmp_path, capsys):
    assert cc.main([*argv, "--out", str(tmp_path / "runs")]) == 2
    assert "compare_comms:" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
