"""Beam alignment in the multi-process fleet: the paper scenario, shortened, rough against refined.

Both runs have the same seed and the plain launcher: its ground station uploads each
vehicle's optical plan and its partners' paths over MAVLink FTP before the cooperative
start, as for any run. What the heads did is read back from the run folder: report.json's
optical metrics, optical.csv (each autopilot's partner and alignment state beside the
truth) and the CAN logs (the pan commands and the servo's answers, decoded as DroneCAN).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import can
import pytest

from messages import dronecan as codec
from messages.medusa_dialect import MEDUSA_ALIGN_STATE_IDLE, MEDUSA_ALIGN_STATE_LOCKED
from sitl.fleet import run_fleet
from sitl.scenario import load_scenario

from .fleet_helpers import read_csv, scenario

PAPER = Path(__file__).resolve().parents[2] / "sitl" / "scenarios" / "paper.toml"
#: two 120 m lanes: pair 1-2 on the first, pair 2-3 on the second (the default lane rule,
#: which for two lanes is the paper scenario's own rule: each pair where it is abreast)
LANES = 2
LANE_M = 120.0
DURATION_S = 700.0
VEHICLES = (1, 2, 3)


def paper_scenario(align: str):
    ports = scenario()   # ports of this test's own
    sc = load_scenario(PAPER)
    sc = replace(sc, align=align, can_port_base=ports.can_port_base, mavlink_port_base=ports.mavlink_port_base,
                 gcs_port=0, duration_s=DURATION_S, optical_plan={},
                 lawnmower=replace(sc.lawnmower, legs=LANES, leg_length_m=LANE_M))
    return sc.validate()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for align in ("refined", "rough"):
        folder = tmp_path_factory.mktemp(align)
        out[align] = (run_fleet(paper_scenario(align), folder, quiet=True), folder)
    return out


def test_every_mission_completes_and_each_pair_comes_in_range(runs):
    for report, _ in runs.values():
        assert all(v["mission_complete"] for v in report["vehicles"].values())
        pairs = report["optical"]["pairs"]
        assert pairs["1-2"]["in_range_s"] > 0 and pairs["2-3"]["in_range_s"] > 0
        assert pairs["1-3"]["in_range_s"] == 0     # never scheduled together


def test_refined_locks_and_points_better_than_rough_on_the_same_seed(runs):
    refined = runs["refined"][0]["optical"]["pairs"]
    rough = runs["rough"][0]["optical"]["pairs"]
    for key in ("1-2", "2-3"):
        assert refined[key]["locks"] >= 1 and refined[key]["first_lock_s"] is not None
        assert rough[key]["locks"] == 0
        assert refined[key]["misalignment_rms_deg"] < rough[key]["misalignment_rms_deg"]


def test_refined_halves_the_misalignment_and_keeps_every_pair_up(runs):
    """Issue 8's acceptance, on the shortened paper scenario (the full one: README)."""
    refined = runs["refined"][0]["optical"]["pairs"]
    rough = runs["rough"][0]["optical"]["pairs"]
    for key in ("1-2", "2-3"):
        assert refined[key]["misalignment_rms_deg"] <= 0.5 * rough[key]["misalignment_rms_deg"], key
        assert refined[key]["uptime_percent"] >= 95.0, key


def test_bulk_transfers_complete_with_nothing_corrupted_or_lost(runs):
    bulk = runs["refined"][0]["optical"]["bulk"]
    assert bulk["files_completed"] > 0 and bulk["bytes_delivered"] > 0
    assert bulk["bytes_corrupted"] == 0 and bulk["bytes_lost"] == 0
    _, folder = runs["refined"]
    received = sorted((folder / "vehicle_2_fs" / "received").rglob("*.bin"))   # not the .part in flight
    assert received, "vehicle 2 pulled its partners' survey files"
    for file in received:    # byte for byte the sender's file
        sender = int(file.parent.name.removeprefix("from_"))
        original = folder / f"vehicle_{sender}_fs" / "survey" / file.name
        assert file.read_bytes() == original.read_bytes()


def test_the_middle_vehicle_serves_vehicle_1_then_vehicle_3(runs):
    _, folder = runs["refined"]
    rows = read_csv(folder / "optical.csv")
    partners_2 = [int(r["partner_i"]) for r in rows if r["pair"] == "2-3" and r["partner_i"]]
    changes = [p for k, p in enumerate(partners_2) if k == 0 or p != partners_2[k - 1]]
    assert changes[:3] == [0, 1, 3]         # parked before the start, lane 0 with 1, lane 1 with 3
    for r in rows:
        if r["pair"] == "1-2" and r["partner_i"] == "0":
            assert int(r["align_state_i"]) == MEDUSA_ALIGN_STATE_IDLE
    assert any(r["align_state_i"] == str(MEDUSA_ALIGN_STATE_LOCKED) for r in rows if r["pair"] == "1-2")


def _decoded(log_path: Path) -> list[codec.DecodedTransfer]:
    decoder = codec.TransferDecoder()
    out = []
    for frame in can.LogReader(str(log_path)):
        d = decoder.feed(frame)
        if d is not None:
            out.append(d)
    return out


def test_pan_commands_and_servo_status_decode_in_every_can_log(runs):
    sc = paper_scenario("refined")
    travel_rad = math.radians(sc.pan.travel_deg)
    _, folder = runs["refined"]
    for vid in VEHICLES:
        transfers = _decoded(folder / f"vehicle_{vid}_can.log")
        commands = [d for d in transfers if d.data_type_name == codec.ARRAY_COMMAND_TYPE_NAME]
        status = [d for d in transfers if d.data_type_name == codec.ACTUATOR_STATUS_TYPE_NAME]
        assert commands and status
        assert {d.source_node_id for d in commands} == {codec.AUTOPILOT_NODE_ID}
        assert {d.source_node_id for d in status} == {codec.PAN_SERVO_NODE_ID}
        for d in commands:
            (c,) = d.payload.commands
            assert (int(c.actuator_id), int(c.command_type)) == (codec.PAN_ACTUATOR_ID, codec.COMMAND_TYPE_POSITION)
            assert abs(float(c.command_value)) <= travel_rad
        # the head turned: the servo reported angles well away from the bow
        assert max(abs(float(d.payload.position)) for d in status) > math.radians(45.0)
