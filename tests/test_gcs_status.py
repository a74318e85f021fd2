"""`python -m gcs_tools.mission status` and the fleet status table, against scripted
telemetry (split from test_gcs_mission.py, whose CLI runner and timeouts it uses)."""

from __future__ import annotations

import socket
import threading
import time

from gcs_tools.status import FleetStatus
from messages import dialect

from .test_gcs_mission import (
    AUTOPILOT,
    EXPIRING_TIMEOUT_S,
    REPLY_TIMEOUT_S,
    SIGNING_KEY_HEX,
    TELEMETRY_PERIOD_S,
    mav,
    run,
)

# --------------------------------------------------------------------------- status


class Telemetry:
    """Streams a vehicle's telemetry to a port, as the vehicles do to 127.0.0.1:14550."""

    def __init__(self, port: int, system_ids: tuple[int, ...], signing_key: bytes | None = None) -> None:
        self.port, self.system_ids, self.signing_key = port, system_ids, signing_key
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        parsers = {sid: dialect.mav_parser(sid, AUTOPILOT) for sid in self.system_ids}
        if self.signing_key is not None:
            for p in parsers.values():
                # A simulated clock far behind the wall clock, as a vehicle no GCS has talked to.
                p.signing.secret_key, p.signing.sign_outgoing, p.signing.timestamp = self.signing_key, True, 1
        t_ms = 0
        while not self._stop.is_set():
            for sid, p in parsers.items():
                for msg in (
                    mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_GENERIC,
                                                  mav.MAV_MODE_FLAG_SAFETY_ARMED, 0, mav.MAV_STATE_ACTIVE, 3),
                    mav.MAVLink_global_position_int_message(t_ms, 386936000 + sid, -92232000, 0, 0, 30, 40, 0, 0),
                    mav.MAVLink_local_position_ned_message(t_ms, 1.5 * sid, -2.0, 0.0, 0.3, 0.4, 0.0),
                    mav.MAVLink_mission_current_message(4, 12, 0, 0),
                    mav.MAVLink_sys_status_message(1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                ):
                    self.sock.sendto(msg.pack(p), ("127.0.0.1", self.port))
            t_ms += int(TELEMETRY_PERIOD_S * 1000)
            time.sleep(TELEMETRY_PERIOD_S)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_status_once_prints_every_vehicle(capsys):
    port = _free_port()
    tx = Telemetry(port, (1, 2))
    try:
        rc, out, err = run(capsys, "status", "--vehicles", "1,2", "--once", "--listen",
                           f"127.0.0.1:{port}", "--timeout", str(REPLY_TIMEOUT_S))
    finally:
        tx.close()
    assert rc == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert set(rows) == {"1", "2"}
    assert rows["2"][1] == "38.6936002" and rows["2"][3] == "3.00"
    assert rows["1"][5] == "0.50" and rows["1"][6] == "4/12" and rows["1"][9] == "ARMED"
    assert rows["1"][7] == "-"  # the scripted vehicle sends no MEDUSA_COORD_STATE
    assert rows["1"][10] == "ACTIVE" and rows["1"][11] == "ok"


def test_status_once_with_signing_accepts_signed_telemetry_from_a_lagging_clock(capsys):
    port = _free_port()
    tx = Telemetry(port, (1,), signing_key=bytes.fromhex(SIGNING_KEY_HEX))
    try:
        rc, out, err = run(capsys, "status", "--vehicles", "1", "--once", "--listen",
                           f"127.0.0.1:{port}", "--timeout", str(REPLY_TIMEOUT_S),
                           "--signing-key", SIGNING_KEY_HEX)
    finally:
        tx.close()
    assert rc == 0, err
    assert out.splitlines()[1].split()[9] == "ARMED"


def test_status_once_names_silent_vehicles(capsys):
    port = _free_port()
    tx = Telemetry(port, (1,))
    try:
        rc, out, err = run(capsys, "status", "--vehicles", "1,3", "--once", "--listen",
                           f"127.0.0.1:{port}", "--timeout", str(EXPIRING_TIMEOUT_S))
    finally:
        tx.close()
    assert rc == 1 and "vehicle(s) 3" in err
    assert "no link" in out


def test_fleet_status_table_without_telemetry_shows_dashes():
    status = FleetStatus([5])
    row = status.table(0.0).splitlines()[1].split()
    assert row[0] == "5" and row[1] == "-" and "no" in row
    assert status.silent() == [5]


def test_fleet_status_table_shows_the_optical_head_and_bulk_link():
    status = FleetStatus([2, 3])
    status.update(_from(2, mav.MAVLink_medusa_optical_status_message(
        1000, 0.5, -31.54, 123_456, 0, 3, mav.MEDUSA_ALIGN_STATE_LOCKED, 1)), 1.0)
    status.update(_from(3, mav.MAVLink_medusa_optical_status_message(
        1000, 0.0, float("nan"), 0, 0, 0, mav.MEDUSA_ALIGN_STATE_IDLE, 0)), 1.0)
    lines = status.table(1.5).splitlines()
    head = lines[0].split()
    rows = {line.split()[0]: dict(zip(head, line.split(), strict=False)) for line in lines[1:]}
    assert [rows["2"][k] for k in ("optical", "link", "opt_dbm", "bulk_kB")] == ["3:LOCKED", "up", "-31.5", "123.5"]
    assert [rows["3"][k] for k in ("optical", "link", "opt_dbm", "bulk_kB")] == ["none", "down", "-", "0.0"]
    assert rows["2"]["age_s"] == "0.5"


def _from(system_id: int, msg):
    """``msg`` as a ground station receives it from vehicle ``system_id``."""
    packer = mav.MAVLink(None, srcSystem=system_id, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
    (out,) = mav.MAVLink(None).parse_buffer(msg.pack(packer))
    return out
