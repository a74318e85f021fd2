"""A sniffer on a running vehicle's bus sees the DroneCAN schedule.

The sniffer is the real tool (``python -m gcs_tools.candump``) in its own process, on
vehicle 1's bus while the fleet runs; its ``.log`` is read back with python-can and every
transfer in it is reassembled and decoded by dronecan's own transport code, not ours.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import can
import dronecan
import dronecan.transport as T

from messages.dronecan import AUTOPILOT_NODE_ID, ESC_NODE_IDS
from sitl.fleet import run_fleet

from .fleet_helpers import scenario

RUN_S = 40.0
RAW_COMMAND_RATE_HZ = 20.0
RATE_TOLERANCE = 0.05
#: generous: only there so that a broken sniffer cannot hang the suite
SNIFFER_STOP_TIMEOUT_S = 60.0
SNIFFER_START_TIMEOUT_S = 30.0


def _start_sniffer(port: int, log_path) -> subprocess.Popen:
    # No idle timeout: on a loaded machine the fleet may take longer to send its first
    # frame than any idle limit; the test stops the sniffer with SIGTERM when the run ends.
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs_tools.candump", str(port), "-t", "--decode",
         "--log", str(log_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready = proc.stderr.readline()  # blocks until the bus is open
    assert ready.startswith("candump: listening on"), ready
    return proc


def _dronecan_transfers(log_path):
    """(timestamp_s, source node, dronecan payload) for every transfer in a candump .log."""
    manager = T.TransferManager()
    transfers = []
    for msg in can.LogReader(str(log_path)):
        frame = T.Frame(msg.arbitration_id, bytearray(msg.data), ts_monotonic=msg.timestamp, ts_real=msg.timestamp)
        frames = manager.receive_frame(frame)
        if frames is None:
            continue
        transfer = T.Transfer()
        transfer.from_frames(frames)  # raises TransferError on any bad frame or CRC
        transfers.append((frames[0].ts_real, transfer.source_node_id, transfer.payload))
    return transfers


def test_sniffer_sees_raw_command_at_its_rate_and_every_esc_reporting(tmp_path):
    sc = scenario(vehicles=2, duration_s=RUN_S)
    port = sc.can_port_base + 1
    log_path = tmp_path / "sniffed.log"
    sniffer = _start_sniffer(port, log_path)
    try:
        run_fleet(sc, tmp_path / "run", quiet=True)
        sniffer.send_signal(signal.SIGTERM)
        stdout, stderr = sniffer.communicate(timeout=SNIFFER_STOP_TIMEOUT_S)
    finally:
        sniffer.kill()
    assert sniffer.returncode == 0, stderr

    # Live view: candump layout with the decoded transfer beside its last frame.
    lines = stdout.splitlines()
    assert any(f"  {port}  " in line and "   [5]  " in line and "uavcan.equipment.esc.RawCommand src=10 cmd=[" in line
               for line in lines)
    for node in ESC_NODE_IDS:
        assert any(f"uavcan.equipment.esc.Status src={node}" in line for line in lines), node
        assert any(f"uavcan.protocol.NodeStatus src={node}" in line for line in lines), node

    transfers = _dronecan_transfers(log_path)
    by_kind: dict[tuple[str, int], list[float]] = {}
    for t_s, node, payload in transfers:
        by_kind.setdefault((dronecan.get_dronecan_data_type(payload).full_name, node), []).append(t_s)

    raw = by_kind[("uavcan.equipment.esc.RawCommand", AUTOPILOT_NODE_ID)]
    rate_hz = (len(raw) - 1) / (raw[-1] - raw[0])
    assert abs(rate_hz - RAW_COMMAND_RATE_HZ) <= RATE_TOLERANCE * RAW_COMMAND_RATE_HZ, rate_hz
    # Timestamps are simulated time: the run covers RUN_S seconds from t = 0.
    assert raw[0] < 1.0 and RUN_S - 1.0 < raw[-1] <= RUN_S
    for node in ESC_NODE_IDS:
        status = by_kind[("uavcan.equipment.esc.Status", node)]
        heartbeat = by_kind[("uavcan.protocol.NodeStatus", node)]
        assert len(status) / RUN_S >= 10.0 * (1 - RATE_TOLERANCE), (node, len(status))
        assert len(heartbeat) / RUN_S >= 1.0 * (1 - RATE_TOLERANCE), (node, len(heartbeat))
    assert {kind for kind, _ in by_kind} == {"uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status",
                                             "uavcan.protocol.NodeStatus"}
