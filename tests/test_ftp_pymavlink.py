"""pymavlink's own MAVLink FTP client (pymavlink.mavftp.MAVFTP) against FtpServer, over a
loopback UDP pair, as a ground station would use it against a vehicle.

The vehicle side is a small pump thread: it feeds received datagrams to the server and
sends the server's replies and burst packets back to whoever asked.  The server's clock
is the pump's tick count (its timers are not what is under test); socket timeouts only
keep a broken run from hanging.
"""

from __future__ import annotations

import logging
import re
import socket
import threading

import numpy as np
import pytest

from autopilot.mavlink.ftp_server import BURST_MAX_PACKETS, GROUND_BURST_MAX_PACKETS, FtpServer
from autopilot.mavlink.ftp_wire import ERR_EOF, OP_BURST_READ_FILE, FtpFrame, file_crc32, frame_of
from messages import dialect

mavftp = pytest.importorskip("pymavlink.mavftp")

mav = dialect.load()
VEHICLE = (7, mav.MAV_COMP_ID_AUTOPILOT1)
GCS = (255, 190)
#: Pseudo time per pump turn given to the server (its session timers never fire here).
TICK_S = 0.001
#: Socket wait per pump turn when nothing is streaming (keeps the thread from spinning).
IDLE_WAIT_S = 0.005
#: Bound on one pymavlink operation, only so that a broken server fails instead of hanging.
OPERATION_TIMEOUT_S = 60.0
#: pymavlink's default burst chunk (MAVFTPSettings burst_read_size).
PYMAVLINK_BURST_BYTES = 80
SEED = 20240611
#: pymavlink ends an operation that has no completion signal of its own (mkdir, rm, crc, a
#: refused get) after this much link silence (its default is 3.7 s); it must stay above
#: read_retry_time (default 1.0 s).
IDLE_DETECTION_S = 1.5


class UdpVehicle:
    """The vehicle's end of the UDP pair: an FtpServer and a pump thread."""

    def __init__(self, server: FtpServer) -> None:
        self.server = server
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.parser = dialect.mav_parser(*VEHICLE)
        self.packer = dialect.mav_parser(*VEHICLE)
        self.requests: list = []
        self.replies: list[FtpFrame] = []
        self._peer = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()
        self.server.close()

    def _send(self, msgs: list) -> None:
        for m in msgs:
            self.replies.append(frame_of(m))
            self.sock.sendto(m.pack(self.packer), self._peer)

    def _run(self) -> None:
        tick = 0
        while not self._stop.is_set():
            tick += 1
            now_s = tick * TICK_S
            self.sock.settimeout(0.0 if self.server.bursting else IDLE_WAIT_S)
            try:
                data, self._peer = self.sock.recvfrom(4096)
            except (TimeoutError, BlockingIOError):
                data = b""
            for msg in self.parser.parse_buffer(data) or []:
                self.requests.append(msg)
                self._send(self.server.handle(msg, now_s))
            if self._peer is not None:
                self._send(self.server.poll(now_s))


@pytest.fixture
def root(tmp_path):
    rng = np.random.default_rng(SEED)
    fs = tmp_path / "vehicle_7_fs"
    (fs / "survey").mkdir(parents=True)
    (fs / "survey" / "sss_0001.bin").write_bytes(rng.bytes(50_000))
    (fs / "survey" / "sss_0002.bin").write_bytes(rng.bytes(1_234))
    # A whole number of pymavlink's chunks: the last burst ends on a full packet, and needs
    # the EOF NAK.  More than one burst, so the NAK comes on a burst that did not start at 0.
    (fs / "survey" / "exact.bin").write_bytes(
        rng.bytes((BURST_MAX_PACKETS + BURST_MAX_PACKETS // 4) * PYMAVLINK_BURST_BYTES))
    # Exactly one whole burst: it ends with burst_complete at the end of the file, and the
    # client's next burst, requested at the end, gets the EOF NAK.
    (fs / "survey" / "exact_burst.bin").write_bytes(
        rng.bytes(BURST_MAX_PACKETS * PYMAVLINK_BURST_BYTES))
    (fs / "notes.txt").write_text("survey of the harbour\n")
    return fs


#: Both burst lengths the vehicle uses: the optical link's, and the ground link's short one.
BURST_LENGTHS = pytest.mark.parametrize("gcs", [BURST_MAX_PACKETS, GROUND_BURST_MAX_PACKETS],
                                        ids=["optical_bursts", "ground_bursts"], indirect=True)


@pytest.fixture
def gcs(root, request):
    burst_max_packets = getattr(request, "param", BURST_MAX_PACKETS)
    vehicle = UdpVehicle(FtpServer(*VEHICLE, root, burst_max_packets=burst_max_packets))
    conn = dialect.connection(f"udpout:127.0.0.1:{vehicle.port}", *GCS)
    try:
        settings = mavftp.MAVFTPSettings([
            ("debug", int, 0), ("pkt_loss_tx", int, 0), ("pkt_loss_rx", int, 0),
            ("max_backlog", int, 5), ("burst_read_size", int, PYMAVLINK_BURST_BYTES),
            ("write_size", int, 80), ("write_qsize", int, 5),
            ("idle_detection_time", float, IDLE_DETECTION_S), ("read_retry_time", float, 1.0),
            ("retry_time", float, 0.5)])
        ftp = mavftp.MAVFTP(conn, *VEHICLE, settings=settings)
        yield ftp, vehicle
    finally:
        conn.close()
        vehicle.close()


def get(ftp, remote: str, local) -> object:
    ret = ftp.cmd_get([remote, str(local)])
    assert ret.error_code == mavftp.FtpError.Success
    return ftp.process_ftp_reply("get", timeout=OPERATION_TIMEOUT_S)


def test_list_root_and_subdirectory(gcs, root):
    ftp, _ = gcs
    ret = ftp.cmd_list(["/"])
    assert ret.error_code == mavftp.FtpError.Success
    listing = {(e.name, e.is_dir, e.size_b) for e in ret.directory_listing}
    assert listing == {("survey", True, 0), ("notes.txt", False, len("survey of the harbour\n")),
                       ("upload", True, 0)}
    ret = ftp.cmd_list(["/survey"])
    got = {e.name: e.size_b for e in ret.directory_listing}
    assert got == {p.name: p.stat().st_size for p in (root / "survey").iterdir()}


@BURST_LENGTHS
def test_get_largest_file_bytes_and_crc_match(gcs, root, tmp_path, caplog):
    ftp, vehicle = gcs
    listing = ftp.cmd_list(["/survey"]).directory_listing
    largest = max((e for e in listing if not e.is_dir), key=lambda e: e.size_b)
    local = tmp_path / "got.bin"
    ret = get(ftp, f"/survey/{largest.name}", local)
    assert ret.error_code == mavftp.FtpError.Success
    on_disk = (root / "survey" / largest.name).read_bytes()
    assert local.read_bytes() == on_disk
    # every burst stopped at the server's length, and the client asked for each next one
    bursts = "".join("|" if f.burst_complete else "." for f in vehicle.replies if f.req_opcode == OP_BURST_READ_FILE)
    longest_burst = max(len(b) + 1 for b in bursts.split("|")[:-1])
    assert longest_burst == min(vehicle.server.burst_max_packets, -(-len(on_disk) // PYMAVLINK_BURST_BYTES))
    with caplog.at_level(logging.INFO):
        ret = ftp.cmd_crc([f"/survey/{largest.name}"])
    assert ret.error_code == mavftp.FtpError.Success
    (reported,) = re.findall(r"crc: \S+ 0x([0-9a-f]{8})", caplog.text)
    assert int(reported, 16) == file_crc32(root / "survey" / largest.name)


@BURST_LENGTHS
@pytest.mark.parametrize("name", ["exact.bin", "exact_burst.bin"])
def test_exact_multiple_of_the_burst_chunk_ends_cleanly(gcs, root, tmp_path, name):
    ftp, vehicle = gcs
    local = tmp_path / name
    ret = get(ftp, f"/survey/{name}", local)
    assert ret.error_code == mavftp.FtpError.Success
    assert local.read_bytes() == (root / "survey" / name).read_bytes()
    eof = [f for f in list(vehicle.replies) if f.nak_code == ERR_EOF]
    assert [f.offset for f in eof] == [local.stat().st_size]  # ended by one EOF NAK, at the end
    # and the server is still serving: a second file right after
    ret = get(ftp, "survey/sss_0002.bin", tmp_path / "small.bin")
    assert ret.error_code == mavftp.FtpError.Success
    assert (tmp_path / "small.bin").read_bytes() == (root / "survey" / "sss_0002.bin").read_bytes()


def test_traversal_refused_and_the_server_keeps_working(gcs, root, tmp_path):
    ftp, _ = gcs
    (tmp_path / "secret.txt").write_text("not for the GCS")
    ret = get(ftp, "/../secret.txt", tmp_path / "stolen.txt")
    assert ret.error_code in (mavftp.FtpError.FileProtected, mavftp.FtpError.FileNotFound)
    assert not (tmp_path / "stolen.txt").exists()
    ret = ftp.cmd_list(["/../"])
    assert ret.error_code == mavftp.FtpError.FileProtected
    ret = ftp.cmd_rm(["notes.txt"])  # outside the upload area
    assert ret.error_code == mavftp.FtpError.FileProtected
    assert (root / "notes.txt").exists()
    ret = get(ftp, "notes.txt", tmp_path / "notes.txt")
    assert ret.error_code == mavftp.FtpError.Success
    assert (tmp_path / "notes.txt").read_text() == "survey of the harbour\n"


def test_put_mkdir_rename_rm_in_the_upload_area(gcs, root, tmp_path):
    ftp, _ = gcs
    rng = np.random.default_rng(SEED + 1)
    src = tmp_path / "plan.wpl"
    src.write_bytes(rng.bytes(1_000))
    assert ftp.cmd_mkdir(["/upload/paths"]).error_code == mavftp.FtpError.Success
    ret = ftp.cmd_put([str(src), "/upload/paths/plan.wpl"])
    assert ret.error_code == mavftp.FtpError.Success
    ret = ftp.process_ftp_reply("put", timeout=OPERATION_TIMEOUT_S)
    assert ret.error_code == mavftp.FtpError.Success
    assert (root / "upload" / "paths" / "plan.wpl").read_bytes() == src.read_bytes()
    ret = ftp.cmd_rename(["/upload/paths/plan.wpl", "/upload/paths/vehicle_2.wpl"])
    assert ret.error_code == mavftp.FtpError.Success
    assert (root / "upload" / "paths" / "vehicle_2.wpl").exists()
    assert ftp.cmd_rm(["/upload/paths/vehicle_2.wpl"]).error_code == mavftp.FtpError.Success
    assert ftp.cmd_rmdir(["/upload/paths"]).error_code == mavftp.FtpError.Success
    assert not (root / "upload" / "paths").exists()
