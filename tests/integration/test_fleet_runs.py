"""The demo fleet completes its missions, the same seed gives the same run, and the run report keeps its contract."""

import json
import math

import pytest

from messages import lockstep as ls
from messages.hull import DEFAULT_HULL
from sitl.fleet import run_fleet
from sitl.run_log import CROSS_TRACK_SETTLE_S
from sitl.scenario import FaultSpec
from sitl.separation import CONTACT_CSV_COLUMNS

from .fleet_helpers import read_csv, scenario

SHORT_S = 120.0
#: Path-following target of the demo (sensor noise on): truth cross-track RMS on the legs, m.
DEMO_CROSS_TRACK_RMS_M = 0.3
#: The CSV prints the cross-track with 4 decimals.
CSV_RESOLUTION_M = 1e-4


def _cross_track_from_csv(rows):
    """The report's cross-track statistics, recomputed from the truth column of the CSV:
    straight legs only, from CROSS_TRACK_SETTLE_S after the mission started."""
    active = [r for r in rows if r["mission_state"] == str(ls.MISSION_ACTIVE)]
    started_s = float(active[0]["t_s"])
    errors = [float(r["cross_track_m"]) for r in active
              if r["on_straight"] == "1" and r["cross_track_m"] != ""
              and float(r["t_s"]) - started_s >= CROSS_TRACK_SETTLE_S]
    return math.sqrt(sum(e * e for e in errors) / len(errors)), max(map(abs, errors)), len(errors)


def test_demo_fleet_completes_and_writes_the_run_folder(tmp_path):
    report = run_fleet(scenario(), tmp_path, quiet=True)
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk == json.loads(json.dumps(report))
    for key in ("seed", "sim_time_s", "wall_time_s", "real_time_factor", "vehicles"):
        assert key in on_disk
    assert set(on_disk["vehicles"]) == {"1", "2", "3"}
    for vid, v in on_disk["vehicles"].items():
        assert v["mission_complete"], vid
        rows = read_csv(tmp_path / f"vehicle_{vid}.csv")
        rms_m, max_m, samples = _cross_track_from_csv(rows)
        assert v["cross_track_samples"] == samples > 0
        assert v["cross_track_rms_m"] == pytest.approx(rms_m, abs=CSV_RESOLUTION_M)
        assert v["cross_track_max_m"] == pytest.approx(max_m, abs=CSV_RESOLUTION_M)
        assert 0.0 < v["cross_track_rms_m"] <= DEMO_CROSS_TRACK_RMS_M, vid
        assert rows[0]["est_north_m"] != ""  # belief beside truth
        assert (tmp_path / f"vehicle_{vid}_can.log").stat().st_size > 0
    # the run ends when the missions do, well before the scenario's duration limit
    assert on_disk["sim_time_s"] < 1500.0
    # the formation keeps its hulls apart: no contact, the closest approach wider than a hull
    fleet = on_disk["fleet"]
    assert fleet["contacts"] == 0 and fleet["first_contact"] is None
    assert all(v["contacts"] == 0 for v in on_disk["vehicles"].values())
    assert fleet["min_separation_m"] > DEFAULT_HULL.beam_m
    assert fleet["min_separation_pair"] in ("1-2", "1-3", "2-3")
    assert 0.0 <= fleet["min_separation_t_s"] <= on_disk["sim_time_s"]
    assert (tmp_path / "contacts.csv").read_text() == ",".join(CONTACT_CSV_COLUMNS) + "\n"


def _csvs(path):
    return {p.name: p.read_bytes() for p in sorted(path.glob("vehicle_*.csv"))}


def _run_files(path):
    """Every CSV of the run folder: the vehicles', fleet.csv, acoustic.csv and contacts.csv."""
    return {p.name: p.read_bytes() for p in sorted(path.glob("*.csv"))}


def test_same_seed_gives_identical_csv_and_other_seed_differs(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    c = tmp_path / "c"
    run_fleet(scenario(seed=7, duration_s=SHORT_S), a, quiet=True)
    run_fleet(scenario(seed=7, duration_s=SHORT_S), b, quiet=True)
    run_fleet(scenario(seed=8, duration_s=SHORT_S), c, quiet=True)
    ca, cb, cc = _csvs(a), _csvs(b), _csvs(c)
    assert len(ca) == 6  # truth/belief CSV and the autopilot's coordination log per vehicle
    assert ca == cb
    assert all(ca[name] != cc[name] for name in ca)
    fa, fb = _run_files(a), _run_files(b)
    assert {"contacts.csv", "fleet.csv"} <= set(fa)
    assert fa == fb


KILL_AT_S = 60.0
ESC_TIMEOUT_S = 0.5
KILLED = 2


def test_killed_autopilot_stops_its_thrusters_and_the_others_go_on(tmp_path):
    sc = scenario(duration_s=SHORT_S, faults=(FaultSpec(vehicle=KILLED, kill_at_s=KILL_AT_S),))
    report = run_fleet(sc, tmp_path, quiet=True)
    rows = read_csv(tmp_path / f"vehicle_{KILLED}.csv")
    before = [r for r in rows if float(r["t_s"]) < KILL_AT_S]
    after = [r for r in rows if float(r["t_s"]) >= KILL_AT_S + ESC_TIMEOUT_S]
    assert any(float(r["esc_cmd_port_pct"]) != 0.0 for r in before)
    assert after and all(float(r["esc_cmd_port_pct"]) == 0.0 and float(r["esc_cmd_stbd_pct"]) == 0.0 for r in after)
    assert all(r["autopilot_alive"] in ("0", "False") for r in after)
    # the rotor spins down through its lag: no thrust left by the end of the run
    assert abs(float(rows[-1]["thrust_port_N"])) < 0.01 and abs(float(rows[-1]["thrust_stbd_N"])) < 0.01
    assert report["sim_time_s"] >= SHORT_S  # the run went on after the kill
    for vid in (1, 3):
        others = read_csv(tmp_path / f"vehicle_{vid}.csv")
        late = [r for r in others if float(r["t_s"]) >= SHORT_S - 10.0]
        assert late and all(r["autopilot_alive"] in ("1", "True") for r in late)
        assert all(float(r["esc_cmd_port_pct"]) != 0.0 for r in late)
        at_kill = next(r for r in others if float(r["t_s"]) >= KILL_AT_S)
        assert float(late[-1]["est_s_m"]) > float(at_kill["est_s_m"]) + 20.0
