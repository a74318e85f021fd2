"""A killed vehicle pushed by a cross current onto its neighbour's lane: the world records the
hull contact at the instant the truth says, and stop_on_contact ends the run there."""

from __future__ import annotations

import math

import pytest

from messages.hull import DEFAULT_HULL
from sitl.fleet import main, run_fleet
from sitl.scenario import CurrentSpec, FaultSpec, VehicleStart
from sitl.separation import CONTACT_CSV_COLUMNS

from ..test_separation import reference_overlap
from .fleet_helpers import read_csv, scenario

# Two lanes 1.2 m apart (the paper's spacing, legal: 1.0 + 0.15 <= 1.2). Vehicle 1 starts 25 m
# ahead on the left lane and is killed at once, so it never moves through the water: the
# current carries it east, exactly, onto vehicle 2's lane, and vehicle 2 sails into its stern.
OFFSETS_M = (-0.6, 0.6)
AHEAD_M = 25.0
CURRENT_EAST_M_S = 0.02
DEAD, LIVE = 1, 2
RUN_S = 70.0
#: the CSV prints positions with 4 decimals
CSV_RESOLUTION_M = 1e-4
#: vehicle 2's cruise speed, m/s, and how far its truth speed may be from it when it hits
CRUISE_M_S = 0.5
CRUISE_TOLERANCE_M_S = 0.05


def crossing_scenario(**overrides):
    return scenario(vehicles=2, duration_s=RUN_S, mission_upload="file", formation_offsets_m=OFFSETS_M,
                    starts=(VehicleStart(along_m=AHEAD_M), VehicleStart()),
                    faults=(FaultSpec(vehicle=DEAD, kill_at_s=0.0),),
                    current=CurrentSpec(east_m_s=CURRENT_EAST_M_S), **overrides)


def dead_pose(t_s: float) -> tuple[float, float]:
    """Vehicle 1 by hand: at rest in the water, carried by the current from its start."""
    return AHEAD_M, OFFSETS_M[0] + CURRENT_EAST_M_S * t_s


def overlap_in_row(row: dict[str, str]) -> bool:
    """Footprints at a logged instant: vehicle 2 from the truth, vehicle 1 computed by hand."""
    t_s = float(row["t_s"])
    n1, e1 = dead_pose(t_s)
    return reference_overlap(float(row["north_m"]) - n1, float(row["east_m"]) - e1, 0.0, float(row["psi_rad"]),
                             0.5 * DEFAULT_HULL.length_m, 0.5 * DEFAULT_HULL.beam_m)


def test_drifting_dead_vehicle_is_hit_at_the_instant_the_truth_says(tmp_path):
    report = run_fleet(crossing_scenario(), tmp_path, quiet=True)
    dead_rows = read_csv(tmp_path / f"vehicle_{DEAD}.csv")
    for row in dead_rows:   # the current and nothing else moves the dead vehicle
        n1, e1 = dead_pose(float(row["t_s"]))
        assert float(row["north_m"]) == n1 and abs(float(row["east_m"]) - e1) <= CSV_RESOLUTION_M
    fleet = report["fleet"]
    assert fleet["contacts"] == 1
    assert report["vehicles"]["1"]["contacts"] == report["vehicles"]["2"]["contacts"] == 1
    first = fleet["first_contact"]
    assert first["pair"] == "1-2"
    # the lanes' footprints overlap only once the current has closed the 0.2 m gap between them
    assert first["t_s"] > (OFFSETS_M[1] - OFFSETS_M[0] - DEFAULT_HULL.beam_m) / CURRENT_EAST_M_S
    # and the contact is between the last logged instant without overlap and the first with it
    live_rows = read_csv(tmp_path / f"vehicle_{LIVE}.csv")
    k = next(k for k, row in enumerate(live_rows) if overlap_in_row(row))
    assert float(live_rows[k - 1]["t_s"]) < first["t_s"] <= float(live_rows[k]["t_s"])
    assert abs(first["closing_speed_m_s"] - CRUISE_M_S) < CRUISE_TOLERANCE_M_S
    assert fleet["min_separation_m"] < DEFAULT_HULL.beam_m and fleet["min_separation_pair"] == "1-2"
    rows = read_csv(tmp_path / "contacts.csv")
    assert len(rows) == 1 and tuple(rows[0]) == CONTACT_CSV_COLUMNS
    assert rows[0]["pair"] == "1-2" and float(rows[0]["t_s"]) == round(first["t_s"], 2)
    n2, e2 = float(live_rows[k]["north_m"]), float(live_rows[k]["east_m"])
    n1, e1 = dead_pose(float(live_rows[k]["t_s"]))
    # within the 5 cm vehicle 2 moves in a log period
    assert float(rows[0]["separation_m"]) == pytest.approx(math.hypot(n2 - n1, e2 - e1), abs=0.06)
    assert report["sim_time_s"] >= RUN_S   # recording only: the run went on


def test_stop_on_contact_ends_the_run_there_with_exit_1_and_the_same_files(tmp_path, capsys):
    sc = crossing_scenario()
    run_fleet(sc, tmp_path / "a", quiet=True)
    toml = tmp_path / "stop.toml"
    toml.write_text(
        f"vehicles = 2\nduration_s = {RUN_S}\nmission_upload = \"file\"\nstop_on_contact = true\n"
        f"can_port_base = {sc.can_port_base + 10}\nmavlink_port_base = {sc.mavlink_port_base + 10}\ngcs_port = 0\n"
        f"formation_offsets_m = [{OFFSETS_M[0]}, {OFFSETS_M[1]}]\n"
        f"[[starts]]\nalong_m = {AHEAD_M}\n[[starts]]\nalong_m = 0.0\n"
        f"[[faults]]\nvehicle = {DEAD}\nkill_at_s = 0.0\n[current]\neast_m_s = {CURRENT_EAST_M_S}\n")
    rc = main(["--scenario", str(toml), "--out", str(tmp_path / "b"), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "CONTACTS: 1 hull contact (first 1-2" in out
    first_a = read_csv(tmp_path / "a" / "contacts.csv")[0]
    assert ("stopped at the first hull contact (stop_on_contact = true): "
            f"vehicles 1 and 2 at t={first_a['t_s']} s") in err
    # same seed: the same contact, byte for byte, and the same truth up to it
    assert (tmp_path / "a" / "contacts.csv").read_bytes() == (tmp_path / "b" / "contacts.csv").read_bytes()
    for vid in (DEAD, LIVE):
        a = (tmp_path / "a" / f"vehicle_{vid}.csv").read_text().splitlines()
        b = (tmp_path / "b" / f"vehicle_{vid}.csv").read_text().splitlines()
        assert float(b[-1].split(",")[0]) <= float(first_a["t_s"]) + 0.1
        assert b[:-1] == a[:len(b) - 1]
    assert (tmp_path / "b" / "report.json").exists()
