"""Tests of gcs_tools.mission (CLI) and gcs_tools.client against a scripted vehicle.

The vehicle is a MAVLink peer written here from the protocol specs (mission, parameter,
command), on a 127.0.0.1 UDP socket in a thread, with switches for the awkward cases: a
re-request, a legacy MISSION_REQUEST, a frame it refuses, a parameter it refuses, a command it
denies or ignores, silence, a corrupted download, signing.

No test depends on how fast the machine is: a step the vehicle answers has a generous budget
(it ends at the reply), only steps meant to expire get short ones, and the resend timing is
checked on a clock of the test's own.
"""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gcs_tools import mission as cli
from gcs_tools.client import command, core
from gcs_tools.client import mission as client
from messages import dialect
from messages.signing_key import SIGNING_KEY_BYTES, SigningKeyError, parse_signing_key
from messages.wpl import MissionItem, read_wpl

mav = dialect.load()

#: Budget of a step the vehicle answers: the step ends at the reply, so only a stalled
#: machine ever waits this long, s.
REPLY_TIMEOUT_S = 6.0
#: Budget of a step meant to expire because nothing answers, s.
SILENT_TIMEOUT_S = 0.5
#: Budget of a step meant to expire while the vehicle still talks (a STATUSTEXT, another
#: vehicle's telemetry), long enough that the talk arrives first on a loaded machine, s.
EXPIRING_TIMEOUT_S = 2.0
POLL_S = 0.02
TELEMETRY_PERIOD_S = 0.05
AUTOPILOT = mav.MAV_COMP_ID_AUTOPILOT1
SIGNING_KEY_HEX = "42" * 32
SIGNING_EPOCH_S = 1420070400  # MAVLink signing timestamps count from 2015-01-01 ...
SIGNING_TICKS_PER_S = 100_000  # ... in 10 us ticks


class ScriptedVehicle:
    """A vehicle's MAVLink side, following the specs, replying to whoever sent to it."""

    def __init__(self, system_id: int = 1, signing_key: bytes | None = None, port: int = 0) -> None:
        self.system_id = system_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", port))
        except OSError:
            self.sock.close()
            raise
        self.sock.settimeout(POLL_S)
        self.port = self.sock.getsockname()[1]
        self.mav = dialect.mav_parser(system_id, AUTOPILOT)
        self.mav.robust_parsing = True  # a bad signature becomes BAD_DATA, as in mavutil
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_S) * SIGNING_TICKS_PER_S)
        self.mission: list = []
        self.params = {  # name -> [value, MAV_PARAM_TYPE]; integers C-cast, as ArduPilot
            "SPD_KP": [6.034, mav.MAV_PARAM_TYPE_REAL32],
            "PF_K2": [0.3, mav.MAV_PARAM_TYPE_REAL32],
            "MIS_AUTOSTART": [0.0, mav.MAV_PARAM_TYPE_INT32],
            "CAN_NODE_ID": [10.0, mav.MAV_PARAM_TYPE_INT32],
        }
        self.reject_params: set[str] = set()
        self.reject_frames: set[int] = set()
        self.rerequest_once: set[int] = set()
        self.legacy_request: set[int] = set()
        self.corrupt_download_x = 0
        self.command_results: dict[int, int] = {}
        self.ignore_commands: dict[int, int] = {}
        self.silent = False
        self.time_boot_ms = 0
        self.received: list = []
        self._upload: dict | None = None
        self._peer = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def args(self, *more: str, timeout_s: float = REPLY_TIMEOUT_S) -> list[str]:
        return ["--vehicle", str(self.system_id), *self.common(timeout_s), *more]

    def common(self, timeout_s: float = REPLY_TIMEOUT_S) -> list[str]:
        return ["--port-base", str(self.port - self.system_id), "--timeout", str(timeout_s)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()

    def got(self, kind: str) -> list:
        return [m for m in list(self.received) if m.get_type() == kind]

    # -- wire
    def _send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self._peer)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            self._peer = addr
            for msg in self.mav.parse_buffer(data) or []:
                self.received.append(msg)
                if not self.silent and msg.get_type() != "BAD_DATA":
                    self._handle(msg)

    # -- protocol
    def _ack(self, result: int) -> None:
        self._send(mav.MAVLink_mission_ack_message(self._src, 0, result, mav.MAV_MISSION_TYPE_MISSION))

    def _request(self, seq: int) -> None:
        kind = (mav.MAVLink_mission_request_message if seq in self.legacy_request
                else mav.MAVLink_mission_request_int_message)
        self._send(kind(self._src, 0, seq, mav.MAV_MISSION_TYPE_MISSION))

    def _param_value(self, name: str) -> None:
        value, ptype = self.params[name]
        names = list(self.params)
        self._send(mav.MAVLink_param_value_message(name.encode(), value, ptype, len(names),
                                                   names.index(name)))

    def _handle(self, m) -> None:
        self._src = m.get_srcSystem()
        kind = m.get_type()
        if kind == "MISSION_COUNT":
            if m.count == 0:
                self.mission = []
                self._ack(mav.MAV_MISSION_ACCEPTED)
            else:
                self._upload = {"count": m.count, "items": []}
                self._request(0)
        elif kind == "MISSION_ITEM_INT" and self._upload is not None:
            items = self._upload["items"]
            if m.seq != len(items):
                self._request(len(items))  # out of sequence: drop it, ask for the expected one
            elif m.frame in self.reject_frames:
                self._upload = None
                self._ack(mav.MAV_MISSION_UNSUPPORTED_FRAME)
            elif m.seq in self.rerequest_once:
                self.rerequest_once.discard(m.seq)  # pretend it was lost
                self._request(m.seq)
            else:
                items.append(m)
                if len(items) == self._upload["count"]:
                    self.mission, self._upload = items, None
                    self._ack(mav.MAV_MISSION_ACCEPTED)
                else:
                    self._request(len(items))
        elif kind == "MISSION_REQUEST_LIST":
            self._send(mav.MAVLink_mission_count_message(self._src, 0, len(self.mission),
                                                         mav.MAV_MISSION_TYPE_MISSION))
        elif kind == "MISSION_REQUEST_INT" and m.seq < len(self.mission):
            it = self.mission[m.seq]
            self._send(mav.MAVLink_mission_item_int_message(
                self._src, 0, it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x + self.corrupt_download_x,
                it.y, it.z, mav.MAV_MISSION_TYPE_MISSION))
        elif kind == "MISSION_CLEAR_ALL":
            self.mission = []
            self._ack(mav.MAV_MISSION_ACCEPTED)
        elif kind == "PARAM_REQUEST_READ":
            names = list(self.params)
            name = names[m.param_index] if 0 <= m.param_index < len(names) else m.param_id
            if name in self.params:
                self._param_value(name)
            else:
                self._send(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING,
                                                          f"unknown parameter {name}".encode()))
        elif kind == "PARAM_REQUEST_LIST":
            for name in self.params:
                self._param_value(name)
        elif kind == "PARAM_SET" and m.param_id in self.params:
            entry = self.params[m.param_id]
            integral = entry[1] == mav.MAV_PARAM_TYPE_INT32
            if m.param_id not in self.reject_params and (not integral or m.param_value.is_integer()):
                entry[0] = m.param_value
            self._param_value(m.param_id)  # echo the value it holds now, set or not
        elif kind == "COMMAND_LONG":
            if self.ignore_commands.get(m.command, 0) > 0:
                self.ignore_commands[m.command] -= 1
                return
            self._send(mav.MAVLink_command_ack_message(
                m.command, self.command_results.get(m.command, mav.MAV_RESULT_ACCEPTED), 0, 0,
                self._src, m.get_srcComponent()))
            if m.command == mav.MAV_CMD_REQUEST_MESSAGE:
                if int(m.param1) == mav.MAVLINK_MSG_ID_SYSTEM_TIME:
                    self._send(mav.MAVLink_system_time_message(0, self.time_boot_ms))
                elif int(m.param1) == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                    self._send(mav.MAVLink_autopilot_version_message(
                        mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                        0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18))


@pytest.fixture
def vehicle():
    v = ScriptedVehicle(1)
    yield v
    v.close()


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


@pytest.fixture
def plan_file(tmp_path, capsys) -> Path:
    rc, out, _ = run(capsys, "plan", "--out", str(tmp_path / "plan"), "--vehicles", "1",
                     "--legs", "2", "--leg-length", "40")
    assert rc == 0
    return Path(out.split()[0])


# --------------------------------------------------------------------------- plan


def test_plan_writes_one_wpl_per_vehicle_that_read_wpl_parses(tmp_path, capsys):
    rc, out, _ = run(capsys, "plan", "--out", str(tmp_path), "--vehicles", "3",
                     "--offsets", "-3,0,3", "--legs", "4", "--leg-length", "100",
                     "--lane-spacing", "20", "--turn-radius", "10", "--speed", "0.5",
                     "--origin", "38.69,-9.22")
    assert rc == 0
    paths = [Path(p) for p in out.split()]
    assert [p.name for p in paths] == [f"vehicle_{i}.waypoints" for i in (1, 2, 3)]
    missions = [read_wpl(p) for p in paths]
    assert all(len(m) == len(missions[0]) > 2 for m in missions)
    assert missions[0][0].x == pytest.approx(38.69, abs=1e-3)
    assert missions[0][2].y != missions[2][2].y  # the offsets place the vehicles apart


def test_plan_bad_geometry_is_a_clean_error(tmp_path, capsys):
    rc, _, err = run(capsys, "plan", "--out", str(tmp_path), "--vehicles", "2",
                     "--offsets", "0", "--lane-spacing", "5")
    assert rc == 2 and "--offsets gives 1" in err


# --------------------------------------------------------------------------- mission upload


def test_upload_answers_rerequest_and_legacy_request_then_verifies(vehicle, plan_file, capsys):
    vehicle.rerequest_once = {3}
    vehicle.legacy_request = {1}
    rc, out, err = run(capsys, "upload", str(plan_file), *vehicle.args())
    assert rc == 0, err
    assert "download matches" in out
    items = read_wpl(plan_file)
    assert [client.decode_mission_item(m) for m in vehicle.mission] == [
        client.decode_mission_item(mav.MAVLink_mission_item_int_message(
            1, 1, **client.encode_mission_item(it), mission_type=0)) for it in items]
    sent = [m.seq for m in vehicle.got("MISSION_ITEM_INT")]
    assert sent.count(3) >= 2  # item 3 sent again for the re-request
    assert 1 in sent  # the legacy MISSION_REQUEST got a MISSION_ITEM_INT
    assert not vehicle.got("MISSION_ITEM")


def test_upload_rejection_names_result_and_item(vehicle, plan_file, capsys):
    vehicle.reject_frames = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT}
    rc, _, err = run(capsys, "upload", str(plan_file), *vehicle.args())
    assert rc == 1
    assert "MAV_MISSION_UNSUPPORTED_FRAME" in err and "item 2" in err
    assert vehicle.mission == []


def test_upload_verify_catches_a_download_that_differs(vehicle, plan_file, capsys):
    vehicle.corrupt_download_x = 2
    rc, _, err = run(capsys, "upload", str(plan_file), *vehicle.args())
    assert rc == 1 and "differs" in err and "x " in err
    rc, _, _ = run(capsys, "upload", str(plan_file), *vehicle.args("--no-verify"))
    assert rc == 0


def test_upload_to_silent_vehicle_times_out_nonzero(vehicle, plan_file, capsys):
    vehicle.silent = True
    rc, _, err = run(capsys, "upload", str(plan_file), *vehicle.args(timeout_s=SILENT_TIMEOUT_S))
    assert rc == 1 and "vehicle 1 did not answer" in err and "MISSION_COUNT" in err
    assert f"within {SILENT_TIMEOUT_S:g} s" in err


class SilentLink:
    """A connection to a vehicle that never answers, on a clock of the test's own: every wait
    for a reply moves the clock on by the whole wait.  Records (time, type) of what is sent."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self.sent: list[tuple[float, str]] = []
        self.mav = mav.MAVLink(self, srcSystem=255, srcComponent=mav.MAV_COMP_ID_MISSIONPLANNER)
        self._decoder = dialect.mav_parser(255, mav.MAV_COMP_ID_MISSIONPLANNER)

    def write(self, data: bytes) -> None:
        for msg in self._decoder.parse_buffer(data) or []:
            self.sent.append((self.now_s, msg.get_type()))

    def recv_msg(self):
        return None

    def recv_match(self, type=None, blocking=True, timeout=None):
        self.now_s += timeout
        return None


@pytest.mark.parametrize("call, kind", [
    (lambda conn, t: client.upload_mission(conn, 1, [MissionItem(0, mav.MAV_FRAME_MISSION,
                                                                 mav.MAV_CMD_NAV_WAYPOINT)], t),
     "MISSION_COUNT"),
    (lambda conn, t: command.send_command(conn, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], t),
     "COMMAND_LONG"),
    (lambda conn, t: client.clear_mission(conn, 1, t), "MISSION_CLEAR_ALL"),
])
def test_unanswered_step_is_resent_evenly_within_its_budget_then_fails(monkeypatch, call, kind):
    conn = SilentLink()
    monkeypatch.setattr(core, "monotonic_s", lambda: conn.now_s)
    budget_s = 3.0
    with pytest.raises(core.GcsError, match=f"did not answer .* within {budget_s:g} s"):
        call(conn, budget_s)
    times = [t for t, k in conn.sent if k == kind]
    assert len(times) == 1 + core.RESEND_RETRIES  # resent, not flooded
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert gaps == pytest.approx([budget_s / (1 + core.RESEND_RETRIES)] * core.RESEND_RETRIES)
    assert conn.now_s == pytest.approx(budget_s)


def test_upload_bad_input_is_a_clean_error(tmp_path, capsys):
    rc, _, err = run(capsys, "upload", str(tmp_path / "missing.waypoints"), "--vehicle", "1")
    assert rc == 2 and "no such mission file" in err
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\tnot-a-number\n")
    rc, _, err = run(capsys, "upload", str(bad), "--vehicle", "1")
    assert rc == 2 and "not a valid QGC WPL" in err
    rc, _, err = run(capsys, "upload", str(bad), "--vehicle", "0")
    assert rc == 2 and "unknown vehicle" in err


def test_signed_link_works_and_unsigned_client_is_ignored(plan_file, capsys):
    v = ScriptedVehicle(2, signing_key=bytes.fromhex(SIGNING_KEY_HEX))
    try:
        rc, _, err = run(capsys, "upload", str(plan_file), *v.args("--signing-key", SIGNING_KEY_HEX))
        assert rc == 0, err
        assert len(v.mission) == len(read_wpl(plan_file))
        rc, _, err = run(capsys, "clear", *v.args(timeout_s=SILENT_TIMEOUT_S))
        assert rc == 1 and "did not answer" in err
        assert v.got("BAD_DATA") and v.mission
    finally:
        v.close()


#: A key whose bytes all differ, so that a form read wrongly cannot pass as the right key.
DISTINCT_KEY = bytes(range(1, SIGNING_KEY_BYTES + 1))
REPO_ROOT = Path(__file__).resolve().parents[1]


def _key_argument(form: str, tmp_path: Path) -> str:
    if form == "hex digits":
        return DISTINCT_KEY.hex()
    path = tmp_path / "signing.key"
    if form == "file of hex digits":
        path.write_text(DISTINCT_KEY.hex().upper() + "\n")
    else:
        path.write_bytes(DISTINCT_KEY)
    return str(path)


@pytest.mark.parametrize("form", ["hex digits", "file of hex digits", "file of raw bytes"])
def test_signing_key_is_accepted_in_every_form_of_the_shared_parser(plan_file, tmp_path, capsys, form):
    text = _key_argument(form, tmp_path)
    assert parse_signing_key(text) == DISTINCT_KEY  # the vehicle's parser reads it so too
    v = ScriptedVehicle(2, signing_key=DISTINCT_KEY)
    try:
        rc, _, err = run(capsys, "upload", str(plan_file), *v.args("--signing-key", text))
        assert rc == 0, err
        assert len(v.mission) == len(read_wpl(plan_file)) and not v.got("BAD_DATA")
    finally:
        v.close()


def _ground_tool(*argv: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "gcs_tools.mission", *argv], capture_output=True, text=True,
                          env=env, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("command", [("upload", "mission.waypoints", "--vehicle", "1"),
                                     ("status", "--vehicles", "1", "--once")])
@pytest.mark.parametrize("bad", ["63 hex digits", "file of 31 bytes", "no such file"])
def test_bad_signing_key_is_refused_with_the_parsers_message(tmp_path, command, bad):
    if bad == "63 hex digits":
        text = DISTINCT_KEY.hex()[:-1]
    elif bad == "file of 31 bytes":
        text = str(tmp_path / "short.key")
        Path(text).write_bytes(DISTINCT_KEY[:-1])
    else:
        text = str(tmp_path / "missing.key")
    with pytest.raises(SigningKeyError) as refused:
        parse_signing_key(text)
    done = _ground_tool(*command, "--signing-key", text)
    assert done.returncode == cli.EXIT_BAD_INPUT, done.stderr
    assert "Traceback" not in done.stderr and done.stdout == ""
    assert "--signing-key" in done.stderr and str(refused.value) in done.stderr
    if bad == "63 hex digits":
        assert text not in done.stderr  # a mistyped key is never echoed


# --------------------------------------------------------------------------- download, clear


def test_download_library_and_cli_file(vehicle, plan_file, tmp_path, capsys):
    items = read_wpl(plan_file)
    assert run(capsys, "upload", str(plan_file), *vehicle.args("--no-verify"))[0] == 0
    conn = dialect.connection(f"udpout:127.0.0.1:{vehicle.port}", 255, 190)
    try:
        got = client.download_mission(conn, 1, REPLY_TIMEOUT_S)
    finally:
        conn.close()
    assert len(got) == len(items)
    for a, b in zip(got, items, strict=True):
        assert (a.command, a.frame, a.param3) == (b.command, b.frame, pytest.approx(b.param3))
        assert a.x == pytest.approx(b.x, abs=1e-7) and a.y == pytest.approx(b.y, abs=1e-7)
    out_file = tmp_path / "back.waypoints"
    rc, _, _ = run(capsys, "download", *vehicle.args("--out", str(out_file)))
    assert rc == 0 and read_wpl(out_file) == got
    assert vehicle.got("MISSION_ACK")[-1].type == mav.MAV_MISSION_ACCEPTED  # GCS ends download


def test_clear_empties_the_mission(vehicle, plan_file, capsys):
    run(capsys, "upload", str(plan_file), *vehicle.args("--no-verify"))
    assert vehicle.mission
    rc, out, _ = run(capsys, "clear", *vehicle.args())
    assert rc == 0 and "cleared" in out and vehicle.mission == []


def test_items_encode_with_dege7_and_refuse_what_cannot_be_sent():
    item = MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, x=38.69361234567, y=-9.2232)
    wire = client.encode_mission_item(item)
    assert (wire["x"], wire["y"]) == (386936123, -92232000)
    back = client.decode_mission_item(mav.MAVLink_mission_item_int_message(1, 1, **wire, mission_type=0))
    assert back.x == pytest.approx(38.6936123, abs=1e-12)
    with pytest.raises(core.GcsError, match="must be an integer"):
        client.encode_mission_item(MissionItem(0, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, x=0.5))
    with pytest.raises(core.GcsError, match="float32"):
        client.encode_mission_item(MissionItem(0, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, param2=1e39))


# --------------------------------------------------------------------------- parameters


def test_param_set_accepted_and_get(vehicle, capsys):
    rc, out, err = run(capsys, "param", "set", "SPD_KP", "7.5", *vehicle.args())
    assert rc == 0, err
    assert vehicle.params["SPD_KP"][0] == 7.5 and "7.5" in out
    rc, out, _ = run(capsys, "param", "get", "PF_K2", *vehicle.args())
    assert rc == 0 and out.split()[0] == "PF_K2" and float(out.split()[1]) == pytest.approx(0.3)


def test_param_set_rejected_when_echo_shows_old_value(vehicle, capsys):
    vehicle.reject_params = {"SPD_KP"}
    rc, _, err = run(capsys, "param", "set", "SPD_KP", "9", *vehicle.args())
    assert rc == 1 and "rejected SPD_KP = 9" in err and "kept 6.034" in err
    assert vehicle.params["SPD_KP"][0] == 6.034


def test_param_integer_zero_uses_vehicle_encoding_capability(vehicle, capsys):
    # 0 reads the same C-cast or bytewise: the client asks AUTOPILOT_VERSION, which says C cast.
    rc, _, err = run(capsys, "param", "set", "MIS_AUTOSTART", "1", *vehicle.args())
    assert rc == 0, err
    assert vehicle.params["MIS_AUTOSTART"][0] == 1.0
    assert vehicle.got("PARAM_SET")[-1].param_type == mav.MAV_PARAM_TYPE_INT32


def test_param_get_unknown_name_times_out_with_statustext(vehicle, capsys):
    rc, _, err = run(capsys, "param", "get", "NO_SUCH", *vehicle.args(timeout_s=EXPIRING_TIMEOUT_S))
    assert rc == 1 and "unknown parameter NO_SUCH" in err


def test_param_save_and_load_round_trip(vehicle, tmp_path, capsys):
    saved = tmp_path / "v1.param"
    rc, _, _ = run(capsys, "param", "save", str(saved), *vehicle.args())
    assert rc == 0
    lines = dict(line.split() for line in saved.read_text().splitlines())
    assert set(lines) == set(vehicle.params) and float(lines["CAN_NODE_ID"]) == 10
    saved.write_text(saved.read_text().replace(lines["PF_K2"], "0.45") + "CAN_NODE_ID 12\n")
    rc, out, _ = run(capsys, "param", "load", str(saved), *vehicle.args())
    assert rc == 0 and "2 set" in out
    assert vehicle.params["PF_K2"][0] == pytest.approx(0.45) and vehicle.params["CAN_NODE_ID"][0] == 12
    saved.write_text("NOT_THERE 1\n")
    rc, _, err = run(capsys, "param", "load", str(saved), *vehicle.args())
    assert rc == 1 and "NOT_THERE: the vehicle has no such parameter" in err


# --------------------------------------------------------------------------- commands


def test_command_denied_is_nonzero_and_named(vehicle, capsys):
    vehicle.command_results[mav.MAV_CMD_COMPONENT_ARM_DISARM] = mav.MAV_RESULT_DENIED
    rc, _, err = run(capsys, "arm", *vehicle.args())
    assert rc == 1 and "MAV_RESULT_DENIED" in err
    assert vehicle.got("COMMAND_LONG")[-1].param1 == 1.0


def test_command_retransmits_with_confirmation_plus_one(vehicle, capsys):
    vehicle.ignore_commands[mav.MAV_CMD_MISSION_START] = 2
    rc, out, _ = run(capsys, "mission-start", *vehicle.args())
    assert rc == 0 and "accepted" in out
    assert [m.confirmation for m in vehicle.got("COMMAND_LONG")] == [0, 1, 2]


@pytest.mark.parametrize("cmd, param1", [("pause", 0.0), ("resume", 1.0), ("disarm", 0.0)])
def test_pause_resume_disarm_send_their_standard_command(vehicle, capsys, cmd, param1):
    assert run(capsys, cmd, *vehicle.args())[0] == 0
    sent = vehicle.got("COMMAND_LONG")[-1]
    expected = mav.MAV_CMD_COMPONENT_ARM_DISARM if cmd == "disarm" else mav.MAV_CMD_DO_PAUSE_CONTINUE
    assert (sent.command, sent.param1) == (expected, param1)


def _two_vehicles() -> tuple[ScriptedVehicle, ScriptedVehicle]:
    """Vehicles 1 and 2 on adjacent ports, so one --port-base reaches both."""
    for _ in range(50):
        a = ScriptedVehicle(1)
        try:
            return a, ScriptedVehicle(2, port=a.port + 1)
        except OSError:
            a.close()
    raise RuntimeError("no two adjacent free UDP ports on 127.0.0.1")


def test_start_sends_common_time_from_latest_clock_to_every_vehicle(capsys):
    a, b = _two_vehicles()
    try:
        a.time_boot_ms, b.time_boot_ms = 10_000, 12_500
        rc, out, err = run(capsys, "start", "--vehicles", "1,2", "--port-base", str(a.port - 1),
                           "--timeout", str(REPLY_TIMEOUT_S), "--in", "3", "--formation-speed", "0.002",
                           "--comms", "periodic:0.5")
        assert rc == 0, err
        for v in (a, b):
            cmd = [m for m in v.got("COMMAND_LONG") if m.command == mav.MAV_CMD_MEDUSA_COOP_START][-1]
            assert cmd.param1 == pytest.approx(15.5)
            assert cmd.param2 == pytest.approx(0.002)
            assert cmd.param3 == mav.MEDUSA_COMMS_MODE_PERIODIC and cmd.param4 == pytest.approx(0.5)
        b.command_results[mav.MAV_CMD_MEDUSA_COOP_START] = mav.MAV_RESULT_DENIED
        rc, out, err = run(capsys, "start", "--vehicles", "1,2", "--port-base", str(a.port - 1),
                           "--timeout", str(REPLY_TIMEOUT_S), "--at", "100")
        assert rc == 1 and "vehicle 2" in err and "MAV_RESULT_DENIED" in err
        assert "vehicle 1: MAV_CMD_MEDUSA_COOP_START accepted" in out
        last = [m for m in a.got("COMMAND_LONG") if m.command == mav.MAV_CMD_MEDUSA_COOP_START][-1]
        assert last.param1 == 100.0 and last.param3 == mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED
    finally:
        a.close()
        b.close()


def test_coop_start_library_raises_naming_silent_vehicle(vehicle):
    vehicle.silent = True
    conn = dialect.connection(f"udpout:127.0.0.1:{vehicle.port}", 255, 190)
    try:
        with pytest.raises(core.GcsError, match="vehicle 1"):
            command.coop_start({1: conn}, 0.0, timeout_s=SILENT_TIMEOUT_S)
    finally:
        conn.close()
