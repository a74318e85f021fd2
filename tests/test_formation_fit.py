"""The launcher fits the default formation and lawnmower to the fleet size, keeps what the
user set, and refuses (naming the keys) what cannot fit."""

from __future__ import annotations

from dataclasses import replace

import pytest

from gcs_tools.survey import write_formation_missions
from messages.hull import DEFAULT_HULL
from sitl.formation_fit import LANE_CLEARANCE_M, MAX_OFFSET_TURN_SHARE, fit_formation
from sitl.scenario import load_scenario

DEMO_SPACING_M, DEMO_TURN_RADIUS_M, DEMO_LANE_SPACING_M = 3.0, 10.0, 20.0


def _file(tmp_path, text: str):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("vehicles", [1, 2, 3, 7])
def test_a_fleet_that_fits_keeps_the_demo_geometry_exactly(vehicles):
    sc = load_scenario(None, vehicles=vehicles)
    assert sc == replace(load_scenario(None), vehicles=vehicles)
    assert (sc.formation_spacing_m, sc.lawnmower.turn_radius_m, sc.lawnmower.lane_spacing_m) == (
        DEMO_SPACING_M, DEMO_TURN_RADIUS_M, DEMO_LANE_SPACING_M)


@pytest.mark.parametrize("vehicles", [8, 10, 12, 30, 60])
def test_a_wide_fleet_gets_a_geometry_that_fits_and_plans(vehicles, tmp_path):
    sc = load_scenario(None, vehicles=vehicles)
    widest_m = max(abs(o) for o in sc.offsets_m())
    assert widest_m <= MAX_OFFSET_TURN_SHARE * sc.lawnmower.turn_radius_m
    assert sc.formation_spacing_m >= DEFAULT_HULL.min_lateral_spacing_m + LANE_CLEARANCE_M
    assert sc.formation_spacing_m <= DEMO_SPACING_M
    assert sc.lawnmower.lane_spacing_m >= 2.0 * sc.lawnmower.turn_radius_m
    lm = sc.lawnmower
    files = write_formation_missions(tmp_path, sc.offsets_m(), legs=lm.legs, leg_length_m=lm.leg_length_m,
                                     lane_spacing_m=lm.lane_spacing_m, turn_radius_m=lm.turn_radius_m,
                                     speed_m_s=lm.speed_m_s)
    assert len(files) == vehicles


def test_spacing_shrinks_first_then_the_turn_grows():
    ten = load_scenario(None, vehicles=10)
    assert (ten.formation_spacing_m, ten.lawnmower.turn_radius_m) == (2.0, DEMO_TURN_RADIUS_M)
    thirty = load_scenario(None, vehicles=30)
    assert thirty.formation_spacing_m == 2.0
    assert (thirty.lawnmower.turn_radius_m, thirty.lawnmower.lane_spacing_m) == (32.5, 65.0)


def test_a_spacing_the_user_set_is_kept_and_the_turn_grows_around_it(tmp_path):
    sc = load_scenario(_file(tmp_path, "formation_spacing_m = 1.5\n"), vehicles=30)
    assert sc.formation_spacing_m == 1.5
    assert 14.5 * 1.5 <= MAX_OFFSET_TURN_SHARE * sc.lawnmower.turn_radius_m


def test_a_turn_radius_the_user_set_is_kept_and_the_spacing_shrinks_to_fit(tmp_path):
    sc = load_scenario(_file(tmp_path, "[lawnmower]\nturn_radius_m = 15.0\n"), vehicles=12)
    assert sc.lawnmower.turn_radius_m == 15.0
    assert sc.formation_spacing_m < DEMO_SPACING_M
    assert max(abs(o) for o in sc.offsets_m()) <= MAX_OFFSET_TURN_SHARE * 15.0


@pytest.mark.parametrize("text, keys", [
    ("formation_spacing_m = 3.0\n[lawnmower]\nturn_radius_m = 10.0\n",
     ["turn_radius_m to at least 48.3 m", "narrow formation_spacing_m"]),
    ("[lawnmower]\nturn_radius_m = 10.0\n", ["turn_radius_m to at least 32.2 m"]),
    ("[lawnmower]\nlane_spacing_m = 20.0\n", ["lane_spacing_m to at least 64.4 m"]),
])
def test_what_the_user_set_and_cannot_fit_is_refused_naming_the_keys(tmp_path, text, keys):
    with pytest.raises(ValueError, match="the inside vehicle could not turn") as info:
        load_scenario(_file(tmp_path, text), vehicles=30)
    for key in keys:
        assert key in str(info.value)


def test_explicit_offsets_are_never_moved():
    sc = replace(load_scenario(None), vehicles=3, formation_offsets_m=(-12.0, 0.0, 12.0))
    fitted = fit_formation(sc, explicit={"formation_offsets_m"})
    assert fitted.offsets_m() == [-12.0, 0.0, 12.0]
    assert 12.0 <= MAX_OFFSET_TURN_SHARE * fitted.lawnmower.turn_radius_m


def test_a_start_time_the_user_set_is_a_hard_one(tmp_path):
    assert load_scenario(None).coop_start_fixed is False
    assert load_scenario(_file(tmp_path, "coop_start_s = 30.0\n")).coop_start_fixed is True
