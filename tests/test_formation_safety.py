"""Unsafe formations are refused before anything starts (launcher, scenario, survey planner,
ground tool), and the report, summary and progress display flag hull contacts."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from gcs_tools import mission as gcs_mission
from gcs_tools.survey import write_formation_missions
from messages.geodesy import DEFAULT_ORIGIN
from messages.hull import HullParams
from sitl import fleet
from sitl.fleet_report import separation_line, summary_table
from sitl.progress import ProgressSample
from sitl.scenario import VehicleStart, load_scenario

PAPER = Path(__file__).resolve().parents[1] / "sitl" / "scenarios" / "paper.toml"
LEG_M = 50.0


def demo():
    return load_scenario(None)


def test_demo_and_paper_scenarios_are_legal_and_carry_the_hull():
    for sc in (demo(), load_scenario(PAPER)):
        assert sc.hull == HullParams() and sc.stop_on_contact is False
    assert load_scenario(PAPER).offsets_m() == [-1.2, 0.0, 1.2]


def test_close_formation_offsets_are_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"^formation_offsets_m: vehicles 1 and 2 are 0.8 m apart, closer than "
                                         r"the hull beam 1 m \+ margin 0.15 m; widen formation_offsets_m"):
        replace(demo(), formation_offsets_m=(-0.8, 0.0, 3.0)).validate()


def test_close_formation_spacing_is_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"^formation_spacing_m: .* widen formation_spacing_m"):
        replace(demo(), formation_spacing_m=1.1).validate()
    replace(demo(), formation_spacing_m=1.15).validate()


def test_a_wider_hull_or_margin_of_the_scenario_is_the_one_applied():
    with pytest.raises(ValueError, match=r"beam 1.3 m \+ margin 0.15 m"):
        replace(load_scenario(PAPER), hull=HullParams(beam_m=1.3)).validate()
    with pytest.raises(ValueError, match="margin 0.3 m"):
        replace(load_scenario(PAPER), hull=HullParams(margin_m=0.3)).validate()


def test_overlapping_start_poses_are_refused():
    # demo lanes are 3 m apart; vehicle 2 moved 2.4 m left is on top of vehicle 1 (6 m ahead of it: moved back)
    starts = (VehicleStart(), VehicleStart(along_m=0.5, right_m=-2.4), VehicleStart(along_m=3.0))
    with pytest.raises(ValueError, match=r"^\[\[starts\]\]: vehicles 1 and 2 start with their hulls closer"):
        replace(demo(), starts=starts).validate()
    # abreast 1.2 m but vehicle 2 turned 40 degrees
    paper = load_scenario(PAPER)
    turned = (VehicleStart(), VehicleStart(heading_error_deg=40.0), VehicleStart())
    with pytest.raises(ValueError, match="vehicles 1 and 2"):
        replace(paper, starts=turned).validate()


def test_hull_table_in_a_scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[hull]\nbeam_m = 0.8\nmargin_m = 0.1\n")
    assert load_scenario(path).hull == HullParams(length_m=1.0, beam_m=0.8, margin_m=0.1)
    path.write_text("[hull]\nbeam_m = -0.8\n")
    with pytest.raises(ValueError, match=r"\[hull\] beam_m must be"):
        load_scenario(path)
    path.write_text("[hull]\nwidth_m = 1.0\n")
    with pytest.raises(ValueError, match=r"\[hull\]: unknown key"):
        load_scenario(path)
    path.write_text('stop_on_contact = "yes"\n')
    with pytest.raises(ValueError, match="stop_on_contact must be true or false"):
        load_scenario(path)


def test_launcher_exits_2_before_anything_starts(tmp_path, capsys):
    path = tmp_path / "tight.toml"
    path.write_text("formation_offsets_m = [-0.5, 0.0, 0.5]\n")
    out = tmp_path / "run"
    rc = fleet.main(["--scenario", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "fleet: formation_offsets_m: vehicles 1 and 2 are 0.5 m apart" in err and "widen formation_offsets_m" in err
    assert not out.exists()


def test_survey_refuses_a_tight_formation_and_writes_nothing(tmp_path):
    kw = dict(legs=2, leg_length_m=LEG_M, lane_spacing_m=20.0, turn_radius_m=10.0, speed_m_s=0.5,
              origin=DEFAULT_ORIGIN)
    with pytest.raises(ValueError, match=r"^offsets_m: vehicles 2 and 3 are 1 m apart.*widen offsets_m"):
        write_formation_missions(tmp_path, [-3.0, 0.0, 1.0], **kw)
    with pytest.raises(ValueError, match=r"^my_key: .*beam 0.5 m \+ margin 0.1 m; widen my_key"):
        write_formation_missions(tmp_path, [0.0, 0.5], hull=HullParams(beam_m=0.5, margin_m=0.1),
                                 offsets_key="my_key", **kw)
    assert list(tmp_path.iterdir()) == []
    assert len(write_formation_missions(tmp_path, [-1.2, 0.0, 1.2], **kw)) == 3


def test_ground_tool_plan_refuses_a_tight_formation(tmp_path, capsys):
    rc = gcs_mission.main(["plan", "--out", str(tmp_path / "p"), "--vehicles", "2", "--offsets", "0,0.9",
                           "--legs", "2", "--leg-length", "40"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "--offsets: vehicles 1 and 2 are 0.9 m apart" in err and "widen --offsets" in err
    assert not (tmp_path / "p").exists()


# --------------------------------------------------------------------------- report, summary, progress


def _report(fleet_keys: dict) -> dict:
    return {"vehicles": {"1": {"cross_track_rms_m": 0.1, "cross_track_max_m": 0.2, "progress_m": 10.0,
                               "mission_complete": True, "autopilot_alive": True, "contacts": 0}},
            "fleet": fleet_keys, "real_time_factor": 10.0, "sim_time_s": 100.0, "wall_time_s": 10.0}


def test_summary_flags_contacts_or_gives_the_closest_approach():
    apart = {"min_separation_m": 1.15, "min_separation_pair": "1-2", "min_separation_t_s": 12.34, "contacts": 0,
             "first_contact": None}
    assert separation_line(apart) == "no hull contacts, min separation 1.15 m (1-2 at t=12.3 s)"
    hit = dict(apart, contacts=2, first_contact={"t_s": 123.44, "pair": "2-3", "closing_speed_m_s": 0.51})
    assert separation_line(hit) == "CONTACTS: 2 hull contacts (first 2-3 at t=123.4 s, closing at 0.51 m/s)"
    assert "CONTACTS: 2 hull contacts" in summary_table(_report(hit))
    assert separation_line({"min_separation_m": None, "contacts": 0}) == "no hull contacts (a single vehicle)"
    json.dumps(hit)   # report-ready


def test_progress_shows_contacts_only_when_there_are_some():
    base = dict(t_s=50.0, wall_s=5.0, progress_min_pct=1.0, progress_max_pct=2.0, vehicles_down=0,
                coordination_error_m=0.1, broadcasts=3)
    assert "CONTACTS" not in ProgressSample(**base).fields()
    assert ProgressSample(**base, contacts=2).fields().startswith("CONTACTS 2  10.0x")
    assert math.isclose(ProgressSample(**base, contacts=2).real_time_factor, 10.0)
