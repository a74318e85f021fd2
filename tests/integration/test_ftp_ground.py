"""MAVLink FTP over the ground link of running SITL vehicles, with pymavlink's own client.

A fleet with the optical link on (its ground setup puts each vehicle's optical plan and its
partners' paths on board over FTP) runs its mission while the tests talk to the vehicles as
a ground station would: pymavlink's mavftp lists a vehicle's root and fetches its largest
survey file; path traversal is refused and the vehicle goes on. Every wait is on the
vehicle's own clock (time_boot_ms in its telemetry), never on the wall clock.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import replace

import pytest

from autopilot.mavlink.ftp_manifest import MANIFEST_NAME, PARTIAL_SUFFIX, read_manifest
from autopilot.mavlink.ftp_wire import OP_LIST_DIRECTORY, FtpFrame, file_crc32, frame_of
from gcs_tools.client import core as link
from gcs_tools.client.ftp import ftp_settings
from messages.dialect import load
from messages.optical_plan import default_plan, parse_optical_plan
from messages.ports import LOOPBACK_HOST
from messages.survey_record import iter_records
from messages.wpl import read_wpl
from sitl.ground_setup import mission_legs
from sitl.optical.spec import OpticalSpec
from sitl.scenario import LawnmowerSpec

from .fleet_helpers import BackgroundFleet, scenario

mavftp = pytest.importorskip("pymavlink.mavftp")

mav = load()
TEST_SPEEDUP = 10.0
LONG_RUN_S = 36000.0
#: Budget of one ground-station step, s (a step ends at its reply).
STEP_TIMEOUT_S = 5.0
#: mavftp ends a refused request (it has no other end for one) after this much link silence,
#: s; short, so that the attacks take little of the mission.
REFUSAL_IDLE_S = 1.5
#: A mission long enough to be still running when the last test ends.
LAWNMOWER = replace(LawnmowerSpec(), legs=8, leg_length_m=200.0)
#: Short survey files, so that several are complete soon after the start, s.
SURVEY_FILE_S = 10.0
COMPLETE_FILES = 3
VEHICLES = 3
VEHICLE = 2
#: A whole get may take this long before mavftp gives up, s; it ends at the last packet.
GET_TIMEOUT_S = 120.0
#: Window of vehicle time over which the vehicle must be seen working after the attacks, s.
ALIVE_WINDOW_S = 5.0
MS_PER_S = 1000


def wait_for_vehicle_time(conn, t_s: float) -> int:
    """Read telemetry until the vehicle's clock reaches t_s; returns its time_boot_ms."""
    while True:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=STEP_TIMEOUT_S)
        assert msg is not None, "the vehicle stopped streaming ATTITUDE"
        if msg.time_boot_ms >= t_s * MS_PER_S:
            return msg.time_boot_ms


def connect(fleet, vehicle_id=VEHICLE):
    return link.vehicle_connection(vehicle_id, LOOPBACK_HOST, fleet.scenario.mavlink_port_base)


def client(conn, vehicle_id=VEHICLE, step_s=STEP_TIMEOUT_S):
    return mavftp.MAVFTP(conn, vehicle_id, mav.MAV_COMP_ID_AUTOPILOT1, settings=ftp_settings(step_s))


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    sc = scenario(vehicles=VEHICLES, speedup=TEST_SPEEDUP, duration_s=LONG_RUN_S,
                  optical=replace(OpticalSpec(), enabled=True), lawnmower=LAWNMOWER,
                  autopilot_params={"SURVEY_FILE_S": SURVEY_FILE_S})
    with BackgroundFleet(sc, tmp_path_factory.mktemp("ftp") / "run") as f:
        conn = connect(f)
        try:
            wait_for_vehicle_time(conn, sc.coop_start_s + (COMPLETE_FILES + 0.5) * SURVEY_FILE_S)
        finally:
            conn.close()
        yield f


def fs_root(fleet, vehicle_id=VEHICLE):
    return fleet.out_dir / f"vehicle_{vehicle_id}_fs"


def test_the_ground_setup_put_each_plan_and_the_partners_paths_on_board(fleet):
    missions = fleet.out_dir / "missions"
    for vid in range(1, VEHICLES + 1):
        upload = fs_root(fleet, vid) / "upload"
        plan_text = (upload / "optical_plan.txt").read_text()
        assert plan_text == (missions / f"vehicle_{vid}_optical_plan.txt").read_text()
        plan = parse_optical_plan(plan_text, vid)
        assert plan == default_plan(vid, VEHICLES, mission_legs(read_wpl(missions / f"vehicle_{vid}.waypoints")))
        partners = sorted({e.partner for e in plan})
        assert sorted(os.listdir(upload / "paths")) == [f"vehicle_{j}.waypoints" for j in partners]
        for j in partners:
            assert (upload / "paths" / f"vehicle_{j}.waypoints").read_bytes() == \
                (missions / f"vehicle_{j}.waypoints").read_bytes()
    assert sorted({e.partner for e in parse_optical_plan((fs_root(fleet) / "upload" / "optical_plan.txt")
                                                         .read_text())}) == [1, 3]  # the middle one serves both


def test_mavftp_lists_the_root_and_fetches_the_largest_survey_file(fleet, tmp_path, caplog):
    conn = connect(fleet)
    try:
        ftp = client(conn)
        ret = ftp.cmd_list(["/"])
        assert ret.error_code == mavftp.FtpError.Success
        assert {(e.name, e.is_dir) for e in ret.directory_listing} == {("survey", True), ("upload", True)}
        ret = ftp.cmd_list(["/survey"])
        assert ret.error_code == mavftp.FtpError.Success
        listed = {e.name: e.size_b for e in ret.directory_listing}
        survey = fs_root(fleet) / "survey"
        complete = {e.name: e.size_bytes for e in read_manifest(survey)}
        assert len(complete) >= COMPLETE_FILES
        # complete files are listed at their size; the file being written may have grown since
        assert {n: s for n, s in listed.items() if n in complete} == complete
        assert set(listed) - set(complete) <= {MANIFEST_NAME} | {n for n in listed if n.endswith(PARTIAL_SUFFIX)}
        largest = max(complete, key=lambda n: (complete[n], n))
        local = tmp_path / largest
        # one get, not retried: the vehicle's short ground bursts keep mavftp's idle timer
        # (wall time, which runs on while the simulation is slow) from ending the read
        assert ftp.cmd_get([f"/survey/{largest}", str(local)]).error_code == mavftp.FtpError.Success
        assert ftp.process_ftp_reply("get", timeout=GET_TIMEOUT_S).error_code == mavftp.FtpError.Success
        on_disk = (survey / largest).read_bytes()
        assert local.read_bytes() == on_disk
        assert [r.vehicle_id for r in iter_records(on_disk)] == [VEHICLE] * len(list(iter_records(on_disk)))
        with caplog.at_level(logging.INFO):
            assert ftp.cmd_crc([f"/survey/{largest}"]).error_code == mavftp.FtpError.Success
        (reported,) = re.findall(r"crc: \S+ 0x([0-9a-f]{8})", caplog.text)
        assert int(reported, 16) == file_crc32(survey / largest)
    finally:
        conn.close()


def _coord_gamma_and_heartbeats(conn, window_s: float) -> tuple[float, float, int]:
    """gamma at the start and end of ``window_s`` of vehicle time, and heartbeats within it."""
    start_ms = wait_for_vehicle_time(conn, 0)
    first = last = None
    heartbeats = 0
    while True:
        msg = conn.recv_match(type=["MEDUSA_COORD_STATE", "HEARTBEAT", "ATTITUDE"], blocking=True,
                              timeout=STEP_TIMEOUT_S)
        assert msg is not None, "the vehicle went silent"
        if msg.get_srcSystem() != VEHICLE:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            heartbeats += 1
            assert msg.system_status == mav.MAV_STATE_ACTIVE
        elif kind == "MEDUSA_COORD_STATE":
            first = msg.gamma if first is None else first
            last = msg.gamma
        elif msg.time_boot_ms >= start_ms + window_s * MS_PER_S:
            return first, last, heartbeats


@pytest.mark.parametrize("attack", ["../", "absolute", "symlink", "write outside upload"])
def test_path_traversal_is_refused_and_the_vehicle_keeps_working(fleet, tmp_path, attack):
    root = fs_root(fleet)
    secret = fleet.out_dir / f"vehicle_{VEHICLE}.csv"  # beside the root: the run's truth
    assert secret.exists()
    conn = connect(fleet)
    try:
        ftp = client(conn, step_s=REFUSAL_IDLE_S)
        stolen = tmp_path / "stolen"
        if attack == "../":
            for name in (f"/../{secret.name}", f"/survey/../../{secret.name}", f"../{secret.name}"):
                ftp.cmd_get([name, str(stolen)])
                assert ftp.process_ftp_reply("get", timeout=GET_TIMEOUT_S).error_code == mavftp.FtpError.FileProtected
            assert ftp.cmd_list(["/../"]).error_code == mavftp.FtpError.FileProtected
        elif attack == "absolute":
            # root-relative whatever the slashes: an absolute host path names nothing of ours
            for name in (str(secret), f"//{secret}", "/etc/passwd"):
                ftp.cmd_get([name, str(stolen)])
                assert ftp.process_ftp_reply("get", timeout=GET_TIMEOUT_S).error_code == mavftp.FtpError.FileNotFound
        elif attack == "symlink":
            link_path = root / "upload" / "escape.csv"
            link_path.symlink_to(secret)  # planted on the vehicle's disk, pointing out of the root
            try:
                ftp.cmd_get(["/upload/escape.csv", str(stolen)])
                assert ftp.process_ftp_reply("get", timeout=GET_TIMEOUT_S).error_code == mavftp.FtpError.FileProtected
                assert ftp.cmd_crc(["/upload/escape.csv"]).error_code == mavftp.FtpError.FileProtected
            finally:
                link_path.unlink()
        else:
            src = tmp_path / "evil.bin"
            src.write_bytes(b"\0" * 100)
            for remote in ("/survey/sss_9999.bin", "/upload/../survey/sss_9999.bin", "/../evil.bin"):
                assert ftp.cmd_put([str(src), remote]).error_code == mavftp.FtpError.Success  # sent
                # mavftp may send its first writes before CreateFile's NAK is in; those find
                # no session (InvalidSession), and the result is whichever came last
                assert ftp.process_ftp_reply("put", timeout=GET_TIMEOUT_S).error_code in (
                    mavftp.FtpError.FileProtected, mavftp.FtpError.InvalidSession)
            assert ftp.cmd_rm([f"/survey/{MANIFEST_NAME}"]).error_code == mavftp.FtpError.FileProtected
            assert not (root / "survey" / "sss_9999.bin").exists() and not (fleet.out_dir / "evil.bin").exists()
            assert (root / "survey" / MANIFEST_NAME).exists()
        assert not stolen.exists()
        # and the vehicle goes on: heartbeats, the mission, the file server
        first, last, heartbeats = _coord_gamma_and_heartbeats(conn, ALIVE_WINDOW_S)
        assert heartbeats >= ALIVE_WINDOW_S - 1 and last > first
        assert ftp.cmd_list(["/upload"]).error_code == mavftp.FtpError.Success
    finally:
        conn.close()


def test_a_request_for_another_vehicle_gets_no_answer(fleet):
    conn = connect(fleet)
    try:
        name = b"/"
        frame = FtpFrame(0, 0, OP_LIST_DIRECTORY, len(name), data=name)
        now_ms = wait_for_vehicle_time(conn, 0)
        conn.mav.file_transfer_protocol_send(0, VEHICLE + 1, mav.MAV_COMP_ID_AUTOPILOT1, frame.encode())
        answers = []
        while True:
            msg = conn.recv_match(type=["FILE_TRANSFER_PROTOCOL", "ATTITUDE"], blocking=True, timeout=STEP_TIMEOUT_S)
            assert msg is not None
            if msg.get_type() == "FILE_TRANSFER_PROTOCOL":
                answers.append(msg)
            elif msg.time_boot_ms >= now_ms + ALIVE_WINDOW_S * MS_PER_S:
                break
        assert answers == []
        conn.mav.file_transfer_protocol_send(0, VEHICLE, mav.MAV_COMP_ID_AUTOPILOT1, frame.encode())
        reply = conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=STEP_TIMEOUT_S)
        assert reply is not None and reply.get_srcSystem() == VEHICLE and frame_of(reply).seq == 1
    finally:
        conn.close()
