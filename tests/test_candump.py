"""Tests of the candump-style sniffer (gcs_tools.candump)."""

from __future__ import annotations

import io
import math
import signal
import subprocess
import sys
import threading

import can
import pytest

from gcs_tools.candump import format_candump_line, run
from messages import dronecan as dc
from sitl.vcan import LoopbackUdpBus

from .vcan_ports import pick_port, port  # noqa: F401 (port is a fixture)

RECV_TIMEOUT_S = 2.0
THREAD_WAIT_S = 5.0
RETRY_PERIOD_S = 0.01




def vehicle_traffic() -> list[can.Message]:
    """One tick of a vehicle's bus: a RawCommand, two ESC Status, a NodeStatus, in sim time."""
    frames = dc.encode_broadcast(dc.raw_command([1000, -2000]), dc.AUTOPILOT_NODE_ID, 7, 20, 1.5)
    for k, node in enumerate(dc.ESC_NODE_IDS):
        status = dc.esc_status(k, 1500 * (k + 1), 16.0, 2.5, 305.0, 40, 0)
        frames += dc.encode_broadcast(status, node, 3, dc.PRIORITY_ESC_STATUS, 1.55)
    node_status = dc.node_status(12, dc.HEALTH_OK, dc.MODE_OPERATIONAL)
    frames += dc.encode_broadcast(node_status, 21, 12, dc.PRIORITY_NODE_STATUS, 2.0)
    return frames


def send_and_sniff(port: int, frames: list[can.Message], extra_args: list[str], tmp_log: str | None = None):
    out, err = io.StringIO(), io.StringIO()
    with LoopbackUdpBus(port) as tx, LoopbackUdpBus(port) as rx:
        for f in frames:
            tx.send(f)
        args = [str(port), "-n", str(len(frames)), "--timeout", str(RECV_TIMEOUT_S)] + extra_args
        if tmp_log:
            args += ["--log", tmp_log]
        rc = run(args, out=out, err=err, bus=rx)
    return rc, out.getvalue().splitlines(), err.getvalue()


# ---- line format ---------------------------------------------------------------------------


def test_extended_frame_line_matches_candump() -> None:
    msg = can.Message(arbitration_id=0x1404060A, data=bytes.fromhex("E80CC380C7"), is_extended_id=True)
    assert format_candump_line(msg, "vcan0") == "  vcan0  1404060A   [5]  E8 0C C3 80 C7"


def test_standard_remote_empty_and_fd_lines_match_candump() -> None:
    std = can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False)
    assert format_candump_line(std, "can0") == "  can0  123   [2]  01 02"
    assert format_candump_line(std, "can0", indent_sff=True) == "  can0       123   [2]  01 02"
    rtr = can.Message(arbitration_id=0x400, dlc=2, is_remote_frame=True, is_extended_id=False)
    assert format_candump_line(rtr, "can0") == "  can0  400   [2]  remote request"
    empty = can.Message(arbitration_id=0x1ABCDEF0, data=b"", is_extended_id=True)
    assert format_candump_line(empty, "can0") == "  can0  1ABCDEF0   [0] "
    fd = can.Message(arbitration_id=0x1F, data=bytes(range(12)), is_fd=True, is_extended_id=True)
    assert format_candump_line(fd, "can0") == "  can0  0000001F  [12]  00 01 02 03 04 05 06 07 08 09 0A 0B"


def test_timestamp_column_matches_candump_ta() -> None:
    msg = can.Message(timestamp=1700000000.173456, arbitration_id=0x400, data=b"\xaa", is_extended_id=False)
    assert format_candump_line(msg, "can0", show_timestamp=True) == " (1700000000.173456)  can0  400   [1]  AA"
    early = can.Message(timestamp=2.5, arbitration_id=0x400, data=b"", is_extended_id=False)
    assert format_candump_line(early, "can0", show_timestamp=True).startswith(" (0000000002.500000)  can0")


# ---- the tool --------------------------------------------------------------------------------


def test_run_prints_every_frame_and_decodes_completed_transfers(port: int) -> None:
    frames = vehicle_traffic()
    rc, lines, err = send_and_sniff(port, frames, ["--decode"])
    assert rc == 0
    assert len(lines) == len(frames)
    assert lines[0].startswith(f"  {port}  1404060A   [5]  E8 0C C3 80 C7")
    assert lines[0].endswith("uavcan.equipment.esc.RawCommand src=10 cmd=[1000, -2000]")
    decoded = [line for line in lines if "uavcan." in line]
    assert len(decoded) == 4
    # A multi-frame Status is decoded beside its last frame only.
    assert "uavcan." not in lines[1] and "uavcan." not in lines[2]
    assert "uavcan.equipment.esc.Status src=21" in lines[3] and "rpm=1500" in lines[3]
    # Decoded text starts in one column whatever the frame length.
    columns = {line.index("uavcan.") for line in decoded}
    assert len(columns) == 1
    assert f"{len(frames)} frames, 4 transfers" in err and "rejected: none" in err


def test_run_without_decode_prints_bare_frames(port: int) -> None:
    frames = vehicle_traffic()
    rc, lines, err = send_and_sniff(port, frames, [])
    assert rc == 0
    assert lines == [format_candump_line(f, str(port), indent_sff=True) for f in frames]
    assert "transfers" not in err


def test_log_reads_back_with_python_can_and_every_transfer_decodes(port: int, tmp_path) -> None:
    frames = vehicle_traffic()
    log = tmp_path / "bus.log"
    rc, _, _ = send_and_sniff(port, frames, [], tmp_log=str(log))
    assert rc == 0
    first_line = log.read_text().splitlines()[0]
    assert first_line.startswith("(1.500000) ") and first_line.split()[2].startswith("1404060A#E80CC380C7")
    back = list(can.LogReader(str(log)))
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in back] == [
        (f.arbitration_id, f.is_extended_id, bytes(f.data)) for f in frames]
    assert [m.timestamp for m in back] == [f.timestamp for f in frames]
    decoder = dc.TransferDecoder()
    decoded = [d for d in (decoder.feed(m) for m in back) if d is not None]
    assert [d.data_type_name for d in decoded] == [
        "uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status",
        "uavcan.equipment.esc.Status", "uavcan.protocol.NodeStatus"]
    assert not decoder.rejected


def test_garbage_is_summarised_as_rejects(port: int) -> None:
    frames = [can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False, timestamp=1.0),
              can.Message(arbitration_id=0x18FFFF15, data=b"\x01\xc0", is_extended_id=True, timestamp=1.0)]
    rc, lines, err = send_and_sniff(port, frames, ["--decode"])
    assert rc == 0 and len(lines) == 2
    assert "not_extended=1" in err and "unknown_data_type=1" in err


PAN_NODE = 30


def actuator_traffic() -> list[can.Message]:
    """A pan axis' bus: a position ArrayCommand, then the actuator's Status with unknowns (NaN)."""
    frames = dc.encode_broadcast(dc.actuator_array_command([(0, dc.COMMAND_TYPE_POSITION, 0.5)]),
                                 dc.AUTOPILOT_NODE_ID, 2, dc.PRIORITY_ACTUATOR_COMMAND, 3.0)
    status = dc.actuator_status(0, 0.25, math.nan, math.nan, dc.POWER_RATING_PCT_UNKNOWN)
    return frames + dc.encode_broadcast(status, PAN_NODE, 6, dc.PRIORITY_ACTUATOR_STATUS, 3.05)


def test_run_decodes_actuator_messages(port: int) -> None:
    frames = actuator_traffic()
    rc, lines, err = send_and_sniff(port, frames, ["--decode"])
    assert rc == 0 and len(lines) == len(frames) == 3
    assert lines[0].endswith("uavcan.equipment.actuator.ArrayCommand src=10 "
                             "commands=[{actuator_id=0, command_type=1, command_value=0.5}]")
    assert "uavcan." not in lines[1]
    assert lines[2].endswith("uavcan.equipment.actuator.Status src=30 actuator_id=0 position=0.25 "
                             "force=nan speed=nan power_rating_pct=127")
    assert "3 frames, 2 transfers" in err and "rejected: none" in err


def test_actuator_garbage_is_summarised_as_rejects(port: int) -> None:
    command, status_start, status_end = actuator_traffic()
    # An ArrayCommand cut to 3 bytes (no whole command), and a Status with a corrupted byte.
    command.data = bytes(command.data[:3]) + bytes(command.data[-1:])
    status_end.data = bytes((status_end.data[0] ^ 0xFF,)) + bytes(status_end.data[1:])
    rc, lines, err = send_and_sniff(port, [command, status_start, status_end], ["--decode"])
    assert rc == 0 and len(lines) == 3 and not any("uavcan." in line for line in lines)
    assert "0 transfers" in err and "bad_crc=1" in err and "wrong_length=1" in err


def test_timeout_ends_a_quiet_run(port: int) -> None:
    out, err = io.StringIO(), io.StringIO()
    with LoopbackUdpBus(port) as rx:
        rc = run([str(port), "--timeout", "0.05"], out=out, err=err, bus=rx)
    assert rc == 0 and out.getvalue() == "" and "0 frames" in err.getvalue()


class _InterruptedBus:
    """Stands in for a bus while the user presses Ctrl-C."""

    rx_rejected = 0

    def recv(self, timeout=None):
        raise KeyboardInterrupt

    def shutdown(self) -> None:
        pass


def test_ctrl_c_exits_cleanly_with_summary() -> None:
    out, err = io.StringIO(), io.StringIO()
    rc = run(["42001", "--decode"], out=out, err=err, bus=_InterruptedBus())  # type: ignore[arg-type]
    assert rc == 0 and "candump: 0 frames, 0 transfers" in err.getvalue()


def test_run_opens_the_bus_itself_from_interface_and_channel(port: int) -> None:
    out, err = io.StringIO(), io.StringIO()
    result: list[int] = []
    sniffer = threading.Thread(
        target=lambda: result.append(run([str(port), "-i", "udp_loopback", "-n", "1", "--timeout", str(THREAD_WAIT_S)],
                                         out=out, err=err)))
    msg = can.Message(arbitration_id=0x1404060A, data=bytes.fromhex("E80CC380C7"), is_extended_id=True, timestamp=1.0)
    with LoopbackUdpBus(port) as tx:
        sniffer.start()
        # The sniffer binds at some point after start; resend until it has caught one frame.
        while sniffer.is_alive():
            tx.send(msg)
            sniffer.join(RETRY_PERIOD_S)
    assert result == [0]
    assert out.getvalue() == f"  {port}  1404060A   [5]  E8 0C C3 80 C7\n"


def test_bad_arguments_give_an_error_status() -> None:
    err = io.StringIO()
    assert run(["42001", "-n", "-1"], out=io.StringIO(), err=err) == 2
    assert run(["not-a-port"], out=io.StringIO(), err=err) == 1
    assert "cannot open" in err.getvalue()


def test_module_runs_as_a_program() -> None:
    done = subprocess.run([sys.executable, "-m", "gcs_tools.candump", "--help"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and "--decode" in done.stdout


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_candump_stops_cleanly_on_sigterm_and_sigint_keeping_what_it_received(tmp_path, signum):
    """A background sniffer ignores SIGINT from a non-interactive shell, so SIGTERM must
    stop it as Ctrl-C does: every frame already sent is logged and the summary printed."""
    port = pick_port(f"candump-signal-{signum}")
    log_path = tmp_path / "sniffed.log"
    proc = subprocess.Popen([sys.executable, "-m", "gcs_tools.candump", str(port), "--log", str(log_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline().startswith("candump: listening on")
        frames_sent = 50
        with can.Bus(interface="udp_loopback", channel=port) as bus:
            for k in range(frames_sent):
                bus.send(can.Message(arbitration_id=0x100 + k, data=bytes([k]), timestamp=float(k)))
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    assert f"candump: {frames_sent} frames" in stderr
    assert len(list(can.LogReader(str(log_path)))) == frames_sent
