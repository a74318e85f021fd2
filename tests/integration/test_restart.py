"""Restart and resume of a whole autopilot process in a running fleet.

A scenario fault kills vehicle 2's autopilot and the launcher starts it again: the new
process rejoins the lockstep, reloads its mission and cooperative start from its own
storage and carries on from where its navigation puts it, the formation re-converging.
A ground station sets a parameter and reboots a vehicle with MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
over pymavlink: its heartbeat stops and comes back, and the parameter holds. In a running
mission the reboot is refused unless forced, and the forced one resumes the mission.
"""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink import mavutil

from autopilot.mavlink.command_server import REBOOT_FORCE_MAGIC
from autopilot.mavlink.telemetry import CUSTOM_MODE_COOP, DEFAULT_STREAM_RATES_HZ
from gcs_tools.client import param as param_proto
from messages import lockstep as ls
from messages.dialect import load
from messages.ports import LOOPBACK_HOST
from sitl.fleet import run_fleet
from sitl.scenario import FaultSpec
from sitl.world import REBOOT_BOOT_S

from .fleet_helpers import BackgroundFleet, read_csv, scenario

mav = load()
KILLED = 2
KILL_AT_S = 150.0
RESTART_AT_S = 170.0
RUN_S = 260.0
#: the formation is back within this coordination error this long after the restart
RECONVERGED_M = 1.0
RECONVERGE_WITHIN_S = 60.0
TEST_SPEEDUP = 10.0
LONG_RUN_S = 36000.0
STEP_TIMEOUT_S = 5.0
#: wall-time bound on waiting for the rebooted vehicle (a safety net, never the measurement)
REBOOT_WAIT_S = 60.0
HEARTBEAT_PERIOD_SIM_S = 1.0 / DEFAULT_STREAM_RATES_HZ["HEARTBEAT"]
GCS_HEARTBEAT_EVERY_S = 0.2
#: the test ground station's UDP receive buffer, bytes (see _ground_station)
GCS_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
NEW_TOLERANCE_M = 1.75


def test_a_killed_autopilot_restarts_and_carries_on_its_cooperative_mission(tmp_path):
    sc = scenario(seed=3, duration_s=RUN_S, can_port_base=41600, mavlink_port_base=21600,
                  faults=(FaultSpec(vehicle=KILLED, kill_at_s=KILL_AT_S, restart_at_s=RESTART_AT_S),))
    report = run_fleet(sc, tmp_path, quiet=True)
    v = report["vehicles"][str(KILLED)]
    assert v["restarts"] == 1 and v["down"] == [[KILL_AT_S, RESTART_AT_S]]
    assert v["autopilot_alive"]
    assert [report["vehicles"][str(i)]["restarts"] for i in (1, 3)] == [0, 0]
    rows = read_csv(tmp_path / f"vehicle_{KILLED}.csv")
    at_kill = next(r for r in rows if float(r["t_s"]) >= KILL_AT_S)
    back = [r for r in rows if float(r["t_s"]) >= RESTART_AT_S + 5.0]
    # progress re-acquired from its navigation, not from 0: on from where it was
    assert float(back[0]["est_s_m"]) >= float(at_kill["est_s_m"])
    assert float(back[-1]["est_s_m"]) > float(back[0]["est_s_m"]) + 20.0
    assert any(float(r["esc_cmd_port_pct"]) != 0.0 for r in back)  # its thrusters are commanded again
    # its first ETC check after the restart broadcasts (a fresh estimator), and the formation closes up
    coord = read_csv(tmp_path / f"vehicle_{KILLED}_coord.csv")
    first_after = next(r for r in coord if float(r["t_s"]) >= RESTART_AT_S)
    assert first_after["sent"] == "1"
    fleet_rows = read_csv(tmp_path / "fleet.csv")
    late = [float(r["coordination_error_m"]) for r in fleet_rows
            if float(r["t_s"]) >= RESTART_AT_S + RECONVERGE_WITHIN_S and r["coordination_error_m"]]
    assert late and max(late) < RECONVERGED_M


def _ground_station(port: int, source_system: int = 254):
    """A pymavlink ground station talking to the vehicle at ``port``, with room for the
    telemetry that piles up while the test sleeps (at 20x real time the vehicle streams about
    500 frames a wall second, enough to fill the default receive buffer in under a second and
    drop the COMMAND_ACK the test then waits for). The kernel caps the buffer at
    net.core.rmem_max; draining before each command (_drain) does not depend on it."""
    conn = mavutil.mavlink_connection(f"udpout:{LOOPBACK_HOST}:{port}", source_system=source_system,
                                      source_component=mav.MAV_COMP_ID_MISSIONPLANNER, dialect="common")
    conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, GCS_RECEIVE_BUFFER_BYTES)
    return conn


def _drain(conn) -> None:
    """Read what piled up, so that the answer to the next command finds room."""
    while conn.recv_match(blocking=False) is not None:
        pass


def _recv_until(conn, kind: str, deadline_s: float, heartbeat_to=None):
    """The next ``kind`` message before the wall deadline, announcing us every so often."""
    next_beat = 0.0
    while time.monotonic() < deadline_s:
        if heartbeat_to is not None and time.monotonic() >= next_beat:
            conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
            next_beat = time.monotonic() + GCS_HEARTBEAT_EVERY_S
        msg = conn.recv_match(type=kind, blocking=True, timeout=GCS_HEARTBEAT_EVERY_S)
        if msg is not None and msg.get_srcSystem() == heartbeat_to:
            return msg
    return None


def test_a_parameter_holds_across_a_reboot_over_mavlink(tmp_path):
    sc = scenario(vehicles=2, no_mission=True, speedup=TEST_SPEEDUP, duration_s=LONG_RUN_S,
                  can_port_base=41700, mavlink_port_base=21700)
    vehicle = 1
    with BackgroundFleet(sc, tmp_path / "run") as f:
        conn = _ground_station(f.port(vehicle), source_system=255)
        try:
            deadline = time.monotonic() + REBOOT_WAIT_S
            assert _recv_until(conn, "HEARTBEAT", deadline, heartbeat_to=vehicle) is not None
            assert param_proto.set_param(conn, vehicle, "MIS_END_TOL_M", NEW_TOLERANCE_M, STEP_TIMEOUT_S) \
                == pytest.approx(NEW_TOLERANCE_M)
            conn.mav.command_long_send(vehicle, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
                                       0, 1, 0, 0, 0, 0, 0, 0)
            ack = None
            while ack is None or ack.command != mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
                ack = _recv_until(conn, "COMMAND_ACK", deadline, heartbeat_to=vehicle)
                assert ack is not None, "no COMMAND_ACK for the reboot"
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            world = f.fleet.world
            # the heartbeat stops: the old process is gone from the lockstep ...
            while world.restarts[vehicle] == 0 and time.monotonic() < deadline:
                time.sleep(GCS_HEARTBEAT_EVERY_S)
            assert world.restarts[vehicle] == 1
            (down_from_s, down_to_s), = world.down_windows[vehicle]
            assert down_to_s - down_from_s == pytest.approx(REBOOT_BOOT_S)
            assert down_to_s - down_from_s > HEARTBEAT_PERIOD_SIM_S  # at least one heartbeat missed meanwhile
            # ... and comes back from the new process, which holds the new value
            assert _recv_until(conn, "HEARTBEAT", deadline, heartbeat_to=vehicle) is not None
            assert param_proto.get_param(conn, vehicle, "MIS_END_TOL_M", STEP_TIMEOUT_S) \
                == pytest.approx(NEW_TOLERANCE_M)
            assert f.fleet.processes[vehicle].poll() is None
        finally:
            conn.close()
    assert f.report["vehicles"][str(vehicle)]["restarts"] == 1


MISSION_SPEEDUP = 20.0
MISSION_RUN_S = 36000.0
REBOOTED = 2


def _coop_heartbeat(conn, vehicle: int, deadline_s: float):
    """The next HEARTBEAT of ``vehicle`` that says armed and in cooperative path following."""
    while (hb := _recv_until(conn, "HEARTBEAT", deadline_s, heartbeat_to=vehicle)) is not None:
        if hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == CUSTOM_MODE_COOP:
            return hb
    return None


def test_a_reboot_in_a_running_mission_is_refused_unless_forced_and_the_mission_resumes(tmp_path):
    sc = scenario(speedup=MISSION_SPEEDUP, duration_s=MISSION_RUN_S, can_port_base=41600, mavlink_port_base=21600)
    with BackgroundFleet(sc, tmp_path / "run") as f:
        conn = _ground_station(f.port(REBOOTED))
        try:
            deadline = time.monotonic() + REBOOT_WAIT_S
            assert _coop_heartbeat(conn, REBOOTED, deadline) is not None
            world = f.fleet.world
            while world.t_s < sc.coop_start_s + 10.0 and time.monotonic() < deadline:
                time.sleep(GCS_HEARTBEAT_EVERY_S)  # the mission runs
            results = []
            for force in (0.0, REBOOT_FORCE_MAGIC):
                _drain(conn)
                conn.mav.command_long_send(REBOOTED, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
                                           0, 1, 0, 0, 0, 0, force, 0)
                ack = None
                while ack is None or ack.command != mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
                    ack = _recv_until(conn, "COMMAND_ACK", deadline, heartbeat_to=REBOOTED)
                    assert ack is not None, "no COMMAND_ACK for the reboot"
                results.append(ack.result)
            assert results == [mav.MAV_RESULT_TEMPORARILY_REJECTED, mav.MAV_RESULT_ACCEPTED]
            while world.restarts[REBOOTED] == 0 and time.monotonic() < deadline:
                time.sleep(GCS_HEARTBEAT_EVERY_S)
            assert world.restarts[REBOOTED] == 1
            (down_from_s, _), = world.down_windows[REBOOTED]
            # the new process is armed and in cooperative path following again, further along
            assert _coop_heartbeat(conn, REBOOTED, deadline) is not None
            while world.t_s < down_from_s + 20.0 and time.monotonic() < deadline:
                time.sleep(GCS_HEARTBEAT_EVERY_S)
            ap = world.autopilots[REBOOTED - 1]
            assert ap.alive and ap.belief.mission_state == ls.MISSION_ACTIVE
            others = world.autopilots[0].belief.s_m
            assert abs(ap.belief.s_m - others) < 10.0  # with the fleet, not back at the start
        finally:
            conn.close()
