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
#: The paper scenario's first lane alone, where pair 1-2 sails abreast 1.2 m apart (the
#: full mission, 865 simulated seconds, is measured by hand: see the README's figures).
#: Long enough that the start, from rest, is a small part of the in-range time: the
#: neighbours' gamma estimates run ahead of the accelerating vehicles for about 12 s there.
LANES = 1
LANE_M = 250.0
DURATION_S = 600.0
#: Vehicle 2 serves vehicle 1; vehicle 3 has no partner and keeps its head parked.
PLAN = {"1": "partner 2 legs 0-0", "2": "partner 1 legs 0-0"}
VEHICLES = (1, 2, 3)


def paper_scenario(align: str):
    ports = scenario()   # ports of this test's own
    sc = load_scenario(PAPER)
    sc = replace(sc, align=align, can_port_base=ports.can_port_base, mavlink_port_base=ports.mavlink_port_base,
                 gcs_port=0, duration_s=DURATION_S, optical_plan=PLAN,
                 lawnmower=replace(sc.lawnmower, legs=LANES, leg_length_m=LANE_M))
    return sc.validate()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, align in (("refined", "refined"), ("rough", "rough"), ("refined_again", "refined")):
        folder = tmp_path_factory.mktemp(name)
        out[name] = (run_fleet(paper_scenario(align), folder, quiet=True), folder)
    return out


def test_same_seed_gives_byte_identical_run_files_the_optical_ones_included(runs):
    """Everything the world and the autopilots write in simulated time; the tlogs differ by
    design (the ground station's setup runs on the wall clock, so its packets' arrival
    times do) and the autopilot logs print process ids."""
    (_, a), (_, b) = runs["refined"], runs["refined_again"]
    names = sorted(str(f.relative_to(a)) for f in a.rglob("*") if f.is_file()
                   and not f.name.endswith((".tlog", "_autopilot.log", "report.json")))
    assert "optical.csv" in names and "vehicle_2_transfers.csv" in names
    assert any(n.startswith("vehicle_2_fs/received/") for n in names)
    assert names == sorted(str(f.relative_to(b)) for f in b.rglob("*") if f.is_file()
                           and not f.name.endswith((".tlog", "_autopilot.log", "report.json")))
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_every_mission_completes_and_the_scheduled_pair_comes_in_range(runs):
    for report, _ in runs.values():
        assert all(v["mission_complete"] for v in report["vehicles"].values())
        pairs = report["optical"]["pairs"]
        assert pairs["1-2"]["in_range_s"] > 0.8 * LANE_M / report_speed_m_s()
        assert pairs["1-3"]["in_range_s"] == 0 and pairs["2-3"]["in_range_s"] == 0   # never scheduled


def report_speed_m_s() -> float:
    return load_scenario(PAPER).lawnmower.speed_m_s


def test_refined_locks_and_points_better_than_rough_on_the_same_seed(runs):
    refined = runs["refined"][0]["optical"]["pairs"]
    rough = runs["rough"][0]["optical"]["pairs"]
    for key in ("1-2",):
        assert refined[key]["locks"] >= 1 and refined[key]["first_lock_s"] is not None
        assert rough[key]["locks"] == 0
        assert refined[key]["misalignment_rms_deg"] < rough[key]["misalignment_rms_deg"]


def test_refined_halves_the_misalignment_and_keeps_every_pair_up(runs):
    """Issue 8's acceptance, on the paper scenario's first lane (the full one: README)."""
    refined = runs["refined"][0]["optical"]["pairs"]
    rough = runs["rough"][0]["optical"]["pairs"]
    for key in ("1-2",):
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


def test_each_head_serves_only_its_scheduled_partner(runs):
    _, folder = runs["refined"]
    rows = read_csv(folder / "optical.csv")
    partners_2 = [int(r["partner_i"]) for r in rows if r["pair"] == "2-3" and r["partner_i"]]
    changes = [p for k, p in enumerate(partners_2) if k == 0 or p != partners_2[k - 1]]
    assert changes[:2] == [0, 1]            # parked before the start, then vehicle 1
    assert {int(r["partner_j"]) for r in rows if r["pair"] == "2-3" and r["partner_j"]} == {0}
    for r in rows:
        if r["pair"] == "2-3" and r["align_state_j"]:
            assert int(r["align_state_j"]) == MEDUSA_ALIGN_STATE_IDLE   # vehicle 3: no partner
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
        # the scheduled heads turned: the servo reported angles well away from the bow;
        # vehicle 3's, with no partner, stayed parked on it
        farthest_rad = max(abs(float(d.payload.position)) for d in status)
        if vid in (1, 2):
            assert farthest_rad > math.radians(45.0)
        else:
            assert farthest_rad < math.radians(1.0)


#: The tail byte of a DroneCAN frame: start and end of transfer, and the transfer id.
TAIL_START = 0x80
TAIL_END = 0x40
TAIL_TRANSFER_ID = 0x1F


def dronecan_library_transfers(log_path: Path) -> tuple[dict[str, int], int]:
    """Every transfer of a CAN log decoded by the dronecan library itself (not our codec):
    counts by DSDL type name, and the transfers it refused."""
    from tests.dronecan_reference import dronecan_decode

    open_transfers: dict[tuple[int, int], list[can.Message]] = {}
    counts: dict[str, int] = {}
    refused = 0
    for frame in can.LogReader(str(log_path)):
        tail = frame.data[-1]
        key = (frame.arbitration_id, tail & TAIL_TRANSFER_ID)
        if tail & TAIL_START:
            open_transfers[key] = []
        if key not in open_transfers:
            continue   # the log began mid-transfer
        open_transfers[key].append(frame)
        if tail & TAIL_END:
            try:
                value = dronecan_decode(open_transfers.pop(key))
            except Exception:   # any refusal of the library counts
                refused += 1
                continue
            name = value._type.full_name
            counts[name] = counts.get(name, 0) + 1
    return counts, refused


def test_optical_and_esc_frames_decode_with_the_dronecan_library(runs):
    _, folder = runs["refined"]
    for vid in VEHICLES:
        counts, refused = dronecan_library_transfers(folder / f"vehicle_{vid}_can.log")
        assert refused == 0
        for name in ("uavcan.equipment.actuator.ArrayCommand", "uavcan.equipment.actuator.Status",
                     "uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status"):
            assert counts.get(name, 0) > 0, (vid, name, counts)
