"""Reboot and resume on one vehicle (virtual CAN bus, no socket): MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
is refused while a mission runs unless forced; accepted uploads and cooperative starts are
stored; a vehicle booted from that storage resumes from where its navigation puts it."""

from __future__ import annotations

import pytest

from autopilot.mavlink.command_server import REBOOT_FORCE_MAGIC
from autopilot.storage import VehicleStorage
from messages import lockstep as ls
from messages.dialect import load

from .test_ground_link import ack, command, texts
from .vehicle_rig import VehicleRig, mission_items

mav = load()
REBOOT = mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN


def _running(rig: VehicleRig) -> None:
    rig.ground.mission.load(mission_items())
    rig.step()
    command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack(command(rig, mav.MAV_CMD_MEDUSA_COOP_START, 0.0, 0.0, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
                       0.0)) == mav.MAV_RESULT_ACCEPTED
    rig.run_until(rig.t_us / 1e6 + 1.0)
    assert rig.vehicle.status().mission.state == ls.MISSION_ACTIVE


def test_reboot_is_refused_while_a_mission_runs_unless_forced(buses, tmp_path):
    rig = VehicleRig(*buses, storage=VehicleStorage(tmp_path / "v.param"))
    _running(rig)
    replies = command(rig, REBOOT, 1)
    assert ack(replies) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert any(t.startswith("reboot refused: mission running") for t in texts(replies))
    assert not rig.ground.reboot_requested
    assert ack(command(rig, REBOOT, 1, 0, 0, 0, 0, REBOOT_FORCE_MAGIC)) == mav.MAV_RESULT_ACCEPTED
    assert rig.ground.reboot_requested


def test_reboot_of_an_idle_vehicle_is_accepted(buses):
    rig = VehicleRig(*buses)
    assert ack(command(rig, REBOOT, 1)) == mav.MAV_RESULT_ACCEPTED
    assert rig.ground.reboot_requested


def test_uploads_and_starts_are_stored_and_a_disarm_forgets_the_start(buses, tmp_path):
    storage = VehicleStorage(tmp_path / "v.param")
    rig = VehicleRig(*buses, storage=storage)
    _running(rig)
    stored = storage.load()
    assert stored.mission == mission_items()
    assert stored.coop is not None and stored.coop.comms_mode == mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED
    command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert storage.load().coop is None and storage.load().mission == mission_items()


def test_a_vehicle_booted_from_storage_resumes_from_its_navigation(buses, tmp_path):
    storage = VehicleStorage(tmp_path / "v.param")
    rig = VehicleRig(*buses, storage=storage)
    _running(rig)
    stored = storage.load()
    # A new vehicle (a new process) where the old one was: 30 m up the first leg.
    rebooted = VehicleRig(*buses, storage=storage)
    rebooted.pose_ne_psi = (30.0, 0.3, 0.0)
    rebooted.t_us = rig.t_us + 20_000_000
    rebooted.vehicle.load_mission(rig.vehicle.mission._mission)
    assert rebooted.vehicle.resume_cooperative(stored.coop).accepted
    rebooted.run_until(rebooted.t_us / 1e6 + 1.0)
    status = rebooted.vehicle.status()
    assert status.mission.armed and status.mission.state == ls.MISSION_ACTIVE
    assert status.coordination.cooperative
    assert status.mission.s_m == pytest.approx(30.0, abs=1.0)
    # its fresh estimator broadcasts at the first ETC check
    assert rebooted.vehicle.coordination.take_modem_frames()
