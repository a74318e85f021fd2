"""The autopilot's storage (autopilot/storage.py): the mission and cooperative start across reboots."""

from __future__ import annotations

from pathlib import Path

from autopilot.coop.session import CoopCommand
from autopilot.storage import VehicleStorage, format_coop, parse_coop
from messages.dialect import load

from .vehicle_rig import mission_items

mav = load()
COMMAND = CoopCommand(20.0, 0.0010116383200511336, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0)


def test_mission_and_cooperative_start_come_back_exactly(tmp_path: Path):
    storage = VehicleStorage(tmp_path / "vehicle_2.param")
    storage.save_mission(mission_items())
    storage.save_coop(COMMAND)
    assert storage.mission_path == tmp_path / "vehicle_2_mission.waypoints"
    again = VehicleStorage(tmp_path / "vehicle_2.param").load()
    assert again.mission == mission_items()
    assert again.coop == COMMAND
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vehicle_2_coop.txt", "vehicle_2_mission.waypoints"]


def test_a_new_mission_drops_the_old_cooperative_start_and_clearing_drops_the_mission(tmp_path: Path):
    storage = VehicleStorage(tmp_path / "v.param")
    storage.save_mission(mission_items())
    storage.save_coop(COMMAND)
    storage.save_mission(mission_items()[:3])
    stored = storage.load()
    assert stored.mission == mission_items()[:3] and stored.coop is None
    storage.save_mission([])
    assert storage.load().mission is None


def test_a_cooperative_start_without_a_mission_is_not_resumed(tmp_path: Path):
    storage = VehicleStorage(tmp_path / "v.param")
    storage.save_coop(COMMAND)
    assert storage.load().coop is None


def test_a_malformed_file_is_ignored_not_fatal(tmp_path: Path):
    storage = VehicleStorage(tmp_path / "v.param")
    storage.mission_path.write_text("not a mission\n")
    storage.coop_path.write_text("start_time_s = 1\n")
    stored = storage.load()
    assert stored.mission is None and stored.coop is None
    storage.save_mission(mission_items())
    storage.coop_path.write_text(format_coop(COMMAND).replace("20.0", "nan"))
    assert storage.load().coop is None


def test_coop_text_round_trips_and_rejects_unknown_keys():
    assert parse_coop(format_coop(COMMAND)) == COMMAND
    try:
        parse_coop(format_coop(COMMAND) + "speed = 3\n")
    except ValueError as exc:
        assert "line 5" in str(exc)
    else:
        raise AssertionError("an unknown key was accepted")
