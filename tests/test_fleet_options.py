"""The launcher's options without running a fleet: --set on top of the scenario file, and
what it refuses (exit 2, before anything starts)."""

from __future__ import annotations

import pytest

from sitl import fleet


def test_set_reaches_scenario_keys_tables_and_autopilot_parameters(tmp_path):
    args = fleet.parse_args(["--set", "lawnmower.legs=2", "--set", "ETC_THETA=0.25", "--set", "duration_s=77",
                             "--set", "coop_neighbours=heard", "--seed", "5"])
    sc = fleet.scenario_from_args(args)
    assert sc.lawnmower.legs == 2 and sc.autopilot_params["ETC_THETA"] == 0.25
    assert sc.duration_s == 77.0 and sc.neighbour_mode() == "heard" and sc.seed == 5


def test_an_option_wins_over_a_setting_of_the_same_key():
    sc = fleet.scenario_from_args(fleet.parse_args(["--set", "duration_s=77", "--duration", "12"]))
    assert sc.duration_s == 12.0


@pytest.mark.parametrize("setting, what", [("lawnmower.legz=2", "no key 'legz'"), ("FOO=1", "not a scenario key"),
                                           ("gcs_port=5", "gcs_port"), ("legs", "NAME=VALUE"),
                                           ("coop_neighbours=ring", "coop_neighbours")])
def test_bad_settings_exit_2_naming_the_problem(setting, what, capsys):
    assert fleet.main(["--set", setting, "--duration", "1"]) == 2
    assert what in capsys.readouterr().err
