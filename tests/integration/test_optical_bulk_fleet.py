"""A fleet with the optical link on: every autopilot runs its bulk-transfer subsystem on its
FTP root, writes its transfer log, streams MEDUSA_OPTICAL_STATUS, and keeps the optical link
silent while no optical partner is scheduled. Same seed, same run files.

Transfers themselves need the heads aimed at each other (the beam alignment subsystem and
an optical plan); without them the heads stay at the bow and two vehicles side by side
cannot see each other. tests/test_bulk_transfer.py runs the transfers in process over the
same optical medium.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.mavlink.endpoint import SIM_EPOCH_UNIX_S
from autopilot.subsystems.bulk_transfer import TRANSFER_LOG_COLUMNS
from messages.dialect import install, load
from sitl.fleet import run_fleet
from sitl.optical.spec import OpticalSpec

from .fleet_helpers import scenario

mav = load()
#: Two vehicles on parallel lanes, within the 2 m optical range of each other.
LANE_SPACING_M = 1.4
DURATION_S = 40.0
VEHICLES = (1, 2)


def optical_scenario(seed: int = 3):
    sc = scenario(vehicles=len(VEHICLES), seed=seed, duration_s=DURATION_S, mission_upload="file")
    return replace(sc, formation_spacing_m=LANE_SPACING_M, optical=OpticalSpec(enabled=True)).validate()


def optical_status(tlog_path, system_id):
    install()
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog_path))
    out = []
    while (m := log.recv_match(type="MEDUSA_OPTICAL_STATUS")) is not None:
        if m.get_srcSystem() == system_id:
            out.append((m._timestamp - SIM_EPOCH_UNIX_S, m))
    return out


def test_an_optical_fleet_runs_its_bulk_subsystems_and_logs_them(tmp_path):
    report = run_fleet(optical_scenario(), tmp_path / "a", quiet=True)
    run_fleet(optical_scenario(), tmp_path / "b", quiet=True)
    assert report["optical"]["bulk"]["files_completed"] == 0
    assert report["optical"]["bulk"]["bytes_lost"] == report["optical"]["bulk"]["bytes_corrupted"] == 0
    for vid in VEHICLES:
        log_a = (tmp_path / "a" / f"vehicle_{vid}_transfers.csv").read_text()
        assert log_a.splitlines() == [",".join(TRANSFER_LOG_COLUMNS)]  # nobody to pull from
        assert (tmp_path / "a" / f"vehicle_{vid}_fs").is_dir()
        # no partner scheduled: the head stays dark, no keep-alive, no request
        assert report["optical"]["vehicles"][str(vid)]["handed_to_modem"] == 0
        statuses = optical_status(tmp_path / "a" / f"vehicle_{vid}.tlog", vid)
        assert len(statuses) >= DURATION_S / 2  # about 1 Hz
        assert all((m.partner, m.link_up, m.bytes_rx) == (0, 0, 0) for _, m in statuses)
        assert "Traceback" not in (tmp_path / "a" / f"vehicle_{vid}_autopilot.log").read_text()
    for name in ("optical.csv", "vehicle_1_transfers.csv", "vehicle_1.csv", "vehicle_2.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
