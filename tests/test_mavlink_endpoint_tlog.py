"""The MavlinkEndpoint's .tlog: every frame sent and accepted, stamped with simulated time,
readable by pymavlink and mavlogdump (split from test_mavlink_endpoint.py, whose fixtures it uses)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import pytest

from autopilot.mavlink import endpoint as ep_mod

from . import test_mavlink_endpoint as endpoint_tests
from .test_mavlink_endpoint import KEY, Gcs, command_long, heartbeat, mav, pump

# The endpoint tests' fixtures, under their own names so that pytest finds them here.
make_ep, gcs, listener = endpoint_tests.make_ep, endpoint_tests.gcs, endpoint_tests.listener


# -------------------------------------------------------------------- tlog
def run_exchange(e, gcs):
    """Two frames in, three out (one a MEDUSA message, id > 255); returns (type, t_us) sent+received."""
    log = []
    gcs.send(e, heartbeat())
    pump(e, 1_000_000)
    log.append(("HEARTBEAT", 1_000_000))
    gcs.send(e, command_long())
    pump(e, 1_200_000)
    log.append(("COMMAND_LONG", 1_200_000))
    e.send(heartbeat(), 1_300_000)
    e.send(mav.MAVLink_medusa_coord_state_message(1300, 0.25), 1_400_000)
    e.send(mav.MAVLink_attitude_message(1500, 0, 0, 1.0, 0, 0, 0.1), 1_500_000)
    log += [("HEARTBEAT", 1_300_000), ("MEDUSA_COORD_STATE", 1_400_000), ("ATTITUDE", 1_500_000)]
    return log


@pytest.mark.parametrize("key", [None, KEY])
def test_tlog_holds_every_frame_sent_and_accepted_readable_by_pymavlink(make_ep, tmp_path, key):
    from pymavlink import mavutil

    from messages.dialect import DIALECT_NAME, install

    path = tmp_path / "logs" / "vehicle_1.tlog"
    g = Gcs(key=key)
    try:
        e = make_ep(signing_key=key, tlog_path=path)
        g.send_raw(e, b"\x00garbage")   # not a frame: not in the tlog
        expected = run_exchange(e, g)
        e.close()
    finally:
        g.close()
    raw = path.read_bytes()
    # Record layout: 8-byte big-endian us timestamp, then the frame.
    (first_us,) = struct.unpack(">Q", raw[:8])
    assert first_us == ep_mod.SIM_EPOCH_UNIX_US + 1_000_000
    assert raw[8] == mav.PROTOCOL_MARKER_V2
    install()
    log = mavutil.mavlink_connection(str(path), dialect=DIALECT_NAME)
    got = []
    while (m := log.recv_match()) is not None:
        got.append((m.get_type(), round(m._timestamp * 1e6) - ep_mod.SIM_EPOCH_UNIX_US))
    log.close()
    assert got == expected


def test_tlog_is_appended_not_overwritten(make_ep, tmp_path, listener):
    path = tmp_path / "v.tlog"
    for _ in range(2):
        e = make_ep(tlog_path=path)
        e.send(heartbeat(), 0)
        e.close()
    assert path.read_bytes().count(bytes([mav.PROTOCOL_MARKER_V2])) >= 2
    assert len(path.read_bytes()) == 2 * (8 + len(listener.recv_raw()))


def test_mavlogdump_reads_the_tlog(make_ep, tmp_path, gcs):
    path = tmp_path / "vehicle_1.tlog"
    e = make_ep(tlog_path=path)
    run_exchange(e, gcs)
    e.close()
    # mavlogdump prints local time; pin the zone so the date check holds anywhere.
    out = subprocess.run([sys.executable, "-m", "messages.mavlogdump", str(path)],
                         capture_output=True, text=True, timeout=60, env={**os.environ, "TZ": "UTC"})
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.strip()]
    assert len(lines) == 5
    for name in ("HEARTBEAT", "COMMAND_LONG", "MEDUSA_COORD_STATE", "ATTITUDE"):
        assert name in out.stdout
    assert "2025-01-01" in out.stdout
