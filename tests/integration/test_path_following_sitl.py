"""One vehicle follows a 4-leg, 100 m lawnmower at 0.5 m/s with the full stack in the loop."""

from dataclasses import replace

from sitl.devices.nav_sensors import NavSensorParams
from sitl.fleet import run_fleet
from sitl.scenario import CurrentSpec, LawnmowerSpec

from .fleet_helpers import scenario

LAWNMOWER = LawnmowerSpec(legs=4, leg_length_m=100.0, lane_spacing_m=20.0, turn_radius_m=10.0, speed_m_s=0.5)


def test_cross_track_without_noise_or_current(tmp_path):
    sc = scenario(vehicles=1, lawnmower=LAWNMOWER, sensors=replace(NavSensorParams(), noise_enabled=False))
    report = run_fleet(sc, tmp_path, quiet=True)
    v = report["vehicles"]["1"]
    assert v["mission_complete"]
    assert v["cross_track_samples"] > 1000
    assert v["cross_track_rms_m"] <= 0.05


def test_cross_track_with_noise_and_cross_current(tmp_path):
    # Legs run north-south, so an eastward current is a cross current.
    sc = scenario(vehicles=1, lawnmower=LAWNMOWER, current=CurrentSpec(east_m_s=0.1))
    report = run_fleet(sc, tmp_path, quiet=True)
    v = report["vehicles"]["1"]
    assert v["mission_complete"]
    assert v["cross_track_rms_m"] <= 0.3
