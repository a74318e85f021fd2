"""Telemetry streams keep their rates in simulated time, and MAV_CMD_SET_MESSAGE_INTERVAL
changes them.

Rates are measured from the vehicle's own .tlog, whose timestamps are simulated time, so
the result does not depend on how fast the machine ran the fleet. The test waits on the
vehicle's clock (time_boot_ms in its telemetry), never on a wall-clock sleep.
"""

from __future__ import annotations

import pytest

from autopilot.mavlink.endpoint import SIM_EPOCH_UNIX_S
from autopilot.mavlink.telemetry import DEFAULT_STREAM_RATES_HZ
from gcs_tools.client import command
from gcs_tools.client import core as link
from messages.dialect import install, load

from .fleet_helpers import BackgroundFleet, scenario

mav = load()
RATE_TOLERANCE = 0.05
TEST_SPEEDUP = 20.0
STEP_TIMEOUT_S = 5.0
VEHICLE = 1
MS_PER_S = 1000
US_PER_S = 1_000_000
#: navigation (and so the position streams) is valid after the first fixes
SETTLE_S = 5.0
DEFAULT_WINDOW_S = 60.0
NEW_ATTITUDE_HZ = 4.0
AFTER_CHANGE_S = 60.0


def wait_for_vehicle_time(conn, t_s: float) -> int:
    """Read telemetry until the vehicle's clock reaches t_s; returns its time_boot_ms."""
    while True:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=STEP_TIMEOUT_S)
        assert msg is not None, "the vehicle stopped streaming ATTITUDE"
        if msg.time_boot_ms >= t_s * MS_PER_S:
            return msg.time_boot_ms


def sent_times_s(tlog_path, system_id):
    """Message type -> simulated send times of the vehicle's own messages in a tlog."""
    install()
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog_path))
    out: dict[str, list[float]] = {}
    while (m := log.recv_match()) is not None:
        if m.get_srcSystem() == system_id:
            out.setdefault(m.get_type(), []).append(m._timestamp - SIM_EPOCH_UNIX_S)
    return out


def rate_hz(times, lo_s, hi_s):
    inside = [t for t in times if lo_s <= t <= hi_s]
    assert len(inside) >= 2
    return (len(inside) - 1) / (inside[-1] - inside[0])


def set_interval(conn, message_id: int, interval_us: int) -> int:
    """MAV_CMD_SET_MESSAGE_INTERVAL for one message; returns the vehicle's MAV_RESULT."""
    return command.send_command(conn, VEHICLE, mav.MAV_CMD_SET_MESSAGE_INTERVAL, [message_id, interval_us],
                                STEP_TIMEOUT_S)


@pytest.fixture(scope="module")
def schedule_run(tmp_path_factory):
    sc = scenario(vehicles=1, no_mission=True, speedup=TEST_SPEEDUP, duration_s=3600.0)
    out = tmp_path_factory.mktemp("schedule") / "run"
    with BackgroundFleet(sc, out) as fleet:
        conn = link.vehicle_connection(VEHICLE, "127.0.0.1", fleet.scenario.mavlink_port_base)
        try:
            wait_for_vehicle_time(conn, SETTLE_S + DEFAULT_WINDOW_S)
            interval_us = round(US_PER_S / NEW_ATTITUDE_HZ)
            assert set_interval(conn, mav.MAVLINK_MSG_ID_ATTITUDE, interval_us) == mav.MAV_RESULT_ACCEPTED
            assert set_interval(conn, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1) == mav.MAV_RESULT_ACCEPTED
            # Faster than the 20 Hz base loop cannot be honoured: refused, nothing changes.
            assert set_interval(conn, mav.MAVLINK_MSG_ID_SYS_STATUS, 10_000) == mav.MAV_RESULT_DENIED
            changed_ms = wait_for_vehicle_time(conn, 0)
            wait_for_vehicle_time(conn, changed_ms / MS_PER_S + AFTER_CHANGE_S + 2.0)
        finally:
            conn.close()
    times = sent_times_s(out / f"vehicle_{VEHICLE}.tlog", VEHICLE)
    acks = times["COMMAND_ACK"]
    return times, acks[0], acks[-1]


@pytest.mark.parametrize("name", sorted(DEFAULT_STREAM_RATES_HZ))
def test_each_stream_has_its_default_rate(schedule_run, name):
    times, first_change_s, _ = schedule_run
    measured = rate_hz(times[name], SETTLE_S, min(first_change_s, SETTLE_S + DEFAULT_WINDOW_S))
    expected = DEFAULT_STREAM_RATES_HZ[name]
    assert abs(measured - expected) <= RATE_TOLERANCE * expected, (name, measured)


def test_set_message_interval_changes_the_rate(schedule_run):
    times, _, last_change_s = schedule_run
    lo, hi = last_change_s + 1.0, last_change_s + 1.0 + AFTER_CHANGE_S
    assert abs(rate_hz(times["ATTITUDE"], lo, hi) - NEW_ATTITUDE_HZ) <= RATE_TOLERANCE * NEW_ATTITUDE_HZ
    assert not [t for t in times["GLOBAL_POSITION_INT"] if t > last_change_s]  # disabled
    # the refused request left SYS_STATUS at its default
    assert abs(rate_hz(times["SYS_STATUS"], lo, hi) - 1.0) <= RATE_TOLERANCE
