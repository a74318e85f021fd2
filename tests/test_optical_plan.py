"""The optical plan file: parser, writer, the default schedule, and bad lines refused by line."""

from __future__ import annotations

import pytest

from messages.optical_plan import (
    OpticalPlanError,
    PlanEntry,
    default_plan,
    format_optical_plan,
    parse_optical_plan,
    partner_on_leg,
    read_optical_plan,
    write_optical_plan,
)

PAPER_FLEET = 3
#: a 4-lane lawnmower: lane, crossing, lane, crossing, lane, crossing, lane
FOUR_LANE_LEGS = 7


def test_a_plan_with_comments_and_blank_lines_parses_in_file_order():
    text = "# vehicle 2's schedule\n\npartner 1 legs 0-1   # lane 0\npartner 3 legs 2-3\n"
    assert parse_optical_plan(text) == [PlanEntry(1, 0, 1), PlanEntry(3, 2, 3)]


def test_partner_on_leg_answers_the_line_that_covers_the_leg_and_none_elsewhere():
    plan = [PlanEntry(1, 0, 1), PlanEntry(3, 4, 6)]
    assert [partner_on_leg(plan, k) for k in range(8)] == [1, 1, None, None, 3, 3, 3, None]


@pytest.mark.parametrize("line, reason", [
    ("partner 2 legs 0", "not a range"),
    ("partner two legs 0-1", "partner 'two' is not a whole number"),
    ("partner 2 legs 0-x", "last leg 'x'"),
    ("partner -2 legs 0-1", "partner '-2'"),
    ("partner 0 legs 0-1", "not a vehicle id"),
    ("partner 256 legs 0-1", "not a vehicle id"),
    ("partner 2 legs 3-1", "run backwards"),
    ("partner 2 lanes 0-1", "expected 'partner <j> legs <a>-<b>'"),
    ("partner 2 legs 0-1 extra", "expected"),
    ("partner 2.5 legs 0-1", "not a whole number"),
    ("partner \u00b2 legs 0-1", "not a whole number"),
])
def test_a_bad_line_is_refused_naming_its_line_number(line, reason):
    text = f"# header\npartner 9 legs 10-11\n{line}\n"
    with pytest.raises(OpticalPlanError, match=rf"^line 3: .*{reason}"):
        parse_optical_plan(text)


def test_two_lines_naming_one_leg_are_refused_naming_both():
    with pytest.raises(OpticalPlanError, match=r"line 2: legs 3-5 overlap legs 0-3 of line 1"):
        parse_optical_plan("partner 1 legs 0-3\npartner 3 legs 3-5\n")
    with pytest.raises(OpticalPlanError, match=r"line 2: legs 1-2 overlap legs 0-3 of line 1"):
        parse_optical_plan("partner 1 legs 0-3\npartner 3 legs 1-2\n")


def test_the_reader_cannot_be_its_own_partner():
    with pytest.raises(OpticalPlanError, match=r"line 1: vehicle 2 cannot be its own optical partner"):
        parse_optical_plan("partner 2 legs 0-1\n", vehicle_id=2)
    assert parse_optical_plan("partner 2 legs 0-1\n", vehicle_id=1) == [PlanEntry(2, 0, 1)]


def test_the_writer_writes_what_the_parser_reads_back(tmp_path):
    entries = [(1, 0, 1), (3, 2, 3), (1, 4, 5)]
    path = tmp_path / "optical_plan.txt"
    write_optical_plan(path, entries, comment="vehicle 2\ndefault rule")
    text = path.read_text()
    assert text.startswith("# vehicle 2\n# default rule\n")
    assert read_optical_plan(path) == [PlanEntry(*e) for e in entries]
    assert not list(tmp_path.glob("*.tmp"))


def test_the_writer_refuses_a_plan_the_reader_would_refuse(tmp_path):
    with pytest.raises(OpticalPlanError, match="overlap"):
        format_optical_plan([(1, 0, 2), (3, 2, 3)])
    with pytest.raises(OpticalPlanError):
        write_optical_plan(tmp_path / "p.txt", [(0, 0, 1)])
    assert not (tmp_path / "p.txt").exists()


def test_reading_a_bad_file_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "optical_plan.txt"
    path.write_text("partner 1 legs 0-1\npartner x legs 2-3\n")
    with pytest.raises(OpticalPlanError, match=rf"^{path}: line 2: "):
        read_optical_plan(path)
    path.write_bytes(b"\xff\xfe\x00partner")
    with pytest.raises(OpticalPlanError, match="not a text file"):
        read_optical_plan(path)


def test_default_plan_of_the_paper_fleet_alternates_the_middle_vehicle_by_lane():
    # lanes 0..3 are legs (0, 1), (2, 3), (4, 5), (6)
    assert default_plan(2, PAPER_FLEET, FOUR_LANE_LEGS) == [
        PlanEntry(1, 0, 1), PlanEntry(3, 2, 3), PlanEntry(1, 4, 5), PlanEntry(3, 6, 6)]
    assert default_plan(1, PAPER_FLEET, FOUR_LANE_LEGS) == [PlanEntry(2, 0, 1), PlanEntry(2, 4, 5)]
    assert default_plan(3, PAPER_FLEET, FOUR_LANE_LEGS) == [PlanEntry(2, 2, 3), PlanEntry(2, 6, 6)]


def test_default_plans_of_a_fleet_are_mutual_on_every_leg():
    n_vehicles, n_legs = 6, 9
    plans = {v: default_plan(v, n_vehicles, n_legs) for v in range(1, n_vehicles + 1)}
    for leg in range(n_legs):
        for v, plan in plans.items():
            partner = partner_on_leg(plan, leg)
            if partner is not None:
                assert abs(partner - v) == 1
                assert partner_on_leg(plans[partner], leg) == v


def test_default_plan_merges_nothing_across_a_gap_and_handles_small_fleets():
    assert default_plan(1, 1, 5) == []
    assert default_plan(1, 2, 5) == [PlanEntry(2, 0, 1), PlanEntry(2, 4, 4)]
    assert default_plan(2, 3, 0) == []


@pytest.mark.parametrize("args", [(0, 3, 7), (4, 3, 7), (1, 0, 7), (1, 3, -1), (1.0, 3, 7), (True, 3, 7)])
def test_default_plan_refuses_bad_arguments(args):
    with pytest.raises(ValueError):
        default_plan(*args)


def test_the_default_plan_writes_and_reads_back(tmp_path):
    path = tmp_path / "optical_plan.txt"
    write_optical_plan(path, default_plan(2, PAPER_FLEET, FOUR_LANE_LEGS))
    assert read_optical_plan(path, vehicle_id=2) == default_plan(2, PAPER_FLEET, FOUR_LANE_LEGS)
