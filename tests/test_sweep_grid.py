"""What a sweep runs (sitl.sweep.grid) and the NAME=VALUE settings under it (sitl.scenario_settings)."""

from __future__ import annotations

import pytest

from sitl.scenario import load_scenario
from sitl.scenario_settings import SettingError, parse_value, split_setting, split_values
from sitl.sweep import grid


def test_seeds_take_ranges_and_lists_in_order_each_once():
    assert grid.parse_seeds("1-4") == [1, 2, 3, 4]
    assert grid.parse_seeds("5,1-3,2") == [5, 1, 2, 3]


@pytest.mark.parametrize("text", ["", "a", "3-1", "-2", "1-", "1-20000"])
def test_bad_seeds_are_refused(text):
    with pytest.raises(ValueError, match="--seeds"):
        grid.parse_seeds(text)


def test_schemes_are_checked_as_the_fleet_checks_them():
    assert grid.parse_comms_list("state,periodic:0.25") == ["state", "periodic:0.25"]
    with pytest.raises(ValueError, match="--comms"):
        grid.parse_comms_list("state,perodic:2")


def test_values_parse_as_toml_else_bare_words():
    assert parse_value("2") == 2 and isinstance(parse_value("2"), int)
    assert parse_value("0.5") == 0.5
    assert parse_value("true") is True
    assert parse_value("[-1.2, 0.0, 1.2]") == [-1.2, 0.0, 1.2]
    assert parse_value("periodic:2") == "periodic:2"


def test_value_lists_keep_commas_inside_brackets_and_quotes():
    assert split_values("1,2,[3,4]") == ["1", "2", "[3,4]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]
    with pytest.raises(SettingError):
        split_values("1,,2")
    with pytest.raises(SettingError):
        split_setting("legs")


def test_grid_names_are_checked_before_any_run():
    assert grid.parse_grid(["lawnmower.legs=1,2", "ETC_THETA=0.25,0.5"]) == [
        ("lawnmower.legs", ["1", "2"]), ("ETC_THETA", ["0.25", "0.5"])]
    for bad, what in [("lawnmower.legz=1", "no key 'legz'"), ("lawnmoover.legs=1", "no scenario table"),
                      ("ETC_THETTA=1", "not a scenario key"), ("seed=1,2", "--seeds"), ("comms=state", "--comms")]:
        with pytest.raises(ValueError, match=what):
            grid.parse_grid([bad])
    with pytest.raises(ValueError, match="set twice"):
        grid.parse_grid(["ETC_THETA=1", "ETC_THETA=2"])


def test_expand_is_the_product_with_seeds_innermost():
    points = grid.expand([1, 2], ["state", "time"], [("lawnmower.legs", ["1", "2"])])
    assert len(points) == 2 * 2 * 2
    assert [p.seed for p in points[:2]] == [1, 2]
    assert points[0].config() == {"comms": "state", "lawnmower.legs": "1"}
    assert points[2].config() == {"comms": "state", "lawnmower.legs": "2"}
    assert points[4].config_key() == "comms=time,lawnmower.legs=1"
    assert len({p.run_name() for p in points}) == len(points)
    assert all("/" not in p.run_name() and ":" not in p.run_name() for p in points)


def test_settings_reach_the_scenario_as_a_file_would():
    sc = load_scenario(None, {"lawnmower.legs": 2, "ETC_THETA": 0.5, "duration_s": 77.0})
    assert sc.lawnmower.legs == 2
    assert sc.autopilot_params["ETC_THETA"] == 0.5
    assert sc.duration_s == 77.0


def test_a_bad_setting_value_gets_the_scenario_files_own_error():
    with pytest.raises(ValueError, match="gcs_port"):
        load_scenario(None, {"gcs_port": 5})
