"""Tests of the MEDUSA MAVLink dialect (messages/): XML policy, generation, wire behaviour, loader.

Reads messages/medusa.xml, the committed messages/medusa_dialect.py and pymavlink's shipped XML
and schema; writes only into pytest's tmp_path. One UDP test uses loopback (127.0.0.1) only.
"""

from __future__ import annotations

import os
import struct
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pymavlink
import pytest

from messages import dialect, generate

PYMAVLINK_DIR = Path(pymavlink.__file__).resolve().parent
PYMAVLINK_XML_DIR = PYMAVLINK_DIR / "dialects" / "v20"
SCHEMA_XSD = PYMAVLINK_DIR / "generator" / "mavschema.xsd"
XSD_NS = {"xs": "http://www.w3.org/2001/XMLSchema"}

CUSTOM_ID_MIN = 53000
CUSTOM_ID_MAX = 53099
COORD_STATE_MAX_FRAME_BYTES = 21
MAVLINK2_MAGIC = 0xFD
# (message, field) pairs allowed without units=: mavschema.xsd has no unit string for them.
# Each must say "dimensionless" in its XML description.
DIMENSIONLESS_FIELDS = {("MEDUSA_COORD_STATE", "gamma")} | {
    ("MEDUSA_MODEM_STATUS", name) for name in ("tx_sent", "tx_dropped", "rx_frames", "rx_rejected", "tx_queue_len")} | {
    ("MEDUSA_OPTICAL_STATUS", name) for name in ("partner", "align_state", "link_up")}
# (command, param index) pairs without units=; the description names the unit (1/s).
UNITLESS_COMMAND_PARAMS = {("MAV_CMD_MEDUSA_COOP_START", 2)}
# A udp recv that never arrives must fail the test, not hang it.
UDP_RECV_TIMEOUT_S = 5.0
TLOG_STEP_US = 1_000_000


def _parse_tree(name: str, base: Path) -> list[ET.Element]:
    """Root elements of ``name`` and, transitively, of every XML it includes."""
    roots, pending, seen = [], [base / name], set()
    while pending:
        path = pending.pop()
        if path in seen:
            continue
        seen.add(path)
        root = ET.parse(path).getroot()
        roots.append(root)
        pending.extend(PYMAVLINK_XML_DIR / inc.text.strip() for inc in root.findall("include"))
    return roots


def _message_ids(roots: list[ET.Element]) -> set[int]:
    return {int(m.get("id")) for r in roots for m in r.iter("message")}


def _mav_cmd_values(roots: list[ET.Element]) -> set[int]:
    return {
        int(e.get("value"))
        for r in roots
        for enum in r.iter("enum")
        if enum.get("name") == "MAV_CMD"
        for e in enum.findall("entry")
    }


@pytest.fixture(scope="module")
def medusa_root() -> ET.Element:
    return ET.parse(generate.DIALECT_XML).getroot()


@pytest.fixture(scope="module")
def si_units() -> set[str]:
    schema = ET.parse(SCHEMA_XSD).getroot()
    unit_type = schema.find("xs:simpleType[@name='SI_Unit']", XSD_NS)
    assert unit_type is not None, "mavschema.xsd has no SI_Unit type"
    return {e.get("value") for e in unit_type.iter(f"{{{XSD_NS['xs']}}}enumeration")}


@pytest.fixture(scope="module")
def mod():
    return dialect.load()


@pytest.fixture
def restore_mavutil():
    """install() changes process-wide state; put it back so other tests see what they expect."""
    from pymavlink import mavutil

    saved_env = os.environ.get("MAVLINK20")
    saved_dialect = mavutil.current_dialect
    names = (dialect.V20_MODULE_NAME, dialect.V10_MODULE_NAME)
    saved_modules = {n: sys.modules.pop(n, None) for n in names}
    yield
    for n, m in saved_modules.items():
        if m is None:
            sys.modules.pop(n, None)
        else:
            sys.modules[n] = m
    if saved_env is None:
        os.environ.pop("MAVLINK20", None)
    else:
        os.environ["MAVLINK20"] = saved_env
    mavutil.set_dialect(saved_dialect)


# --- generation -------------------------------------------------------------------------


def test_regenerating_gives_byte_identical_committed_module(tmp_path: Path) -> None:
    out = tmp_path / "elsewhere_named.py"
    generate.generate(out)
    assert out.read_bytes() == generate.GENERATED_MODULE.read_bytes(), (
        "messages/medusa_dialect.py is stale: run python -m messages.generate"
    )


def test_generated_module_is_marked_and_has_no_absolute_paths() -> None:
    text = generate.GENERATED_MODULE.read_text(encoding="utf-8")
    first_line = text.splitlines()[0]
    assert "GENERATED" in first_line and "DO NOT EDIT" in first_line
    for path in (str(Path.home()), str(generate.MESSAGES_DIR), str(PYMAVLINK_DIR), "/tmp/"):
        assert path not in text
    assert 'DIALECT = "medusa"' in text


def test_generate_rejects_a_non_python_output_path(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.py"):
        generate.generate(tmp_path / "medusa_dialect.txt")


def test_check_mode_reports_committed_module_up_to_date() -> None:
    assert generate.main(["--check"]) == 0


# --- XML policy -------------------------------------------------------------------------


def test_xml_includes_common(medusa_root: ET.Element) -> None:
    assert [inc.text.strip() for inc in medusa_root.findall("include")] == ["common.xml"]


def test_custom_message_ids_in_range_and_not_in_common(medusa_root: ET.Element) -> None:
    ids = _message_ids([medusa_root])
    assert ids, "the dialect defines no message"
    assert all(CUSTOM_ID_MIN <= i <= CUSTOM_ID_MAX for i in ids), ids
    assert not ids & _message_ids(_parse_tree("common.xml", PYMAVLINK_XML_DIR))


def test_custom_commands_collide_with_nothing_in_common_or_ardupilotmega(medusa_root: ET.Element) -> None:
    ours = _mav_cmd_values([medusa_root])
    assert ours, "the dialect defines no MAV_CMD"
    assert all(CUSTOM_ID_MIN <= v <= CUSTOM_ID_MAX for v in ours), ours
    for base in ("common.xml", "ardupilotmega.xml"):
        assert not ours & _mav_cmd_values(_parse_tree(base, PYMAVLINK_XML_DIR)), base


def test_every_custom_field_has_a_schema_unit_or_is_documented_dimensionless(
    medusa_root: ET.Element, si_units: set[str]
) -> None:
    unitless = set()
    for message in medusa_root.iter("message"):
        for field in message.findall("field"):
            key = (message.get("name"), field.get("name"))
            units = field.get("units")
            if units is None:
                unitless.add(key)
                assert "dimensionless" in (field.text or ""), key
            else:
                assert units in si_units, (key, units)
    assert unitless <= DIMENSIONLESS_FIELDS, unitless - DIMENSIONLESS_FIELDS


def test_every_used_command_param_has_a_schema_unit_or_is_documented(
    medusa_root: ET.Element, si_units: set[str]
) -> None:
    for enum in medusa_root.iter("enum"):
        for entry in enum.findall("entry"):
            for param in entry.findall("param"):
                key = (entry.get("name"), int(param.get("index")))
                units = param.get("units")
                if units is not None:
                    assert units in si_units, (key, units)
                elif param.get("reserved") != "true" and param.get("enum") is None:
                    assert key in UNITLESS_COMMAND_PARAMS, key


def test_generated_module_registers_custom_messages_and_command(mod, medusa_root: ET.Element) -> None:
    for message in medusa_root.iter("message"):
        assert mod.mavlink_map[int(message.get("id"))].msgname == message.get("name")
    assert CUSTOM_ID_MIN <= mod.MAV_CMD_MEDUSA_COOP_START <= CUSTOM_ID_MAX
    assert set(mod.enums["MEDUSA_COMMS_MODE"]) >= {
        mod.MEDUSA_COMMS_MODE_CONTINUOUS,
        mod.MEDUSA_COMMS_MODE_PERIODIC,
        mod.MEDUSA_COMMS_MODE_TIME_TRIGGERED,
        mod.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
    }


# --- wire -------------------------------------------------------------------------------


def _coord_frame(mod, sender: int, time_boot_ms: int, gamma: float) -> bytes:
    return mod.MAVLink_medusa_coord_state_message(time_boot_ms, gamma).pack(dialect.mav_parser(sender, 1))


def test_coord_state_frame_fits_21_bytes_with_a_full_payload(mod) -> None:
    # Non-zero last byte so that MAVLink 2 cannot truncate the payload.
    frame = _coord_frame(mod, 7, 0xFFFFFFFF, -1.0e-3)
    assert frame[0] == MAVLINK2_MAGIC
    assert len(frame) <= COORD_STATE_MAX_FRAME_BYTES


def test_coord_state_round_trips_through_a_parser(mod) -> None:
    time_boot_ms, gamma, sender = 123_456_789, 0.3141592653589793, 7
    frame = _coord_frame(mod, sender, time_boot_ms, gamma)
    decoded = dialect.mav_parser(200, 1).parse_buffer(frame)
    assert decoded is not None and len(decoded) == 1
    msg = decoded[0]
    assert msg.get_type() == "MEDUSA_COORD_STATE"
    assert msg.get_srcSystem() == sender
    assert msg.time_boot_ms == time_boot_ms
    assert msg.gamma == struct.unpack("<f", struct.pack("<f", gamma))[0]


@pytest.mark.parametrize("robust", [False, True])
def test_flipped_crc_byte_is_not_decoded_as_the_message(mod, robust: bool) -> None:
    frame = bytearray(_coord_frame(mod, 3, 42, 0.5))
    frame[-1] ^= 0xFF
    parser = dialect.mav_parser(200, 1)
    parser.robust_parsing = robust
    try:
        decoded = parser.parse_buffer(bytes(frame)) or []
    except mod.MAVError:
        decoded = []
    assert not any(m.get_type() == "MEDUSA_COORD_STATE" for m in decoded)
    if robust:
        assert [m.get_type() for m in decoded] == ["BAD_DATA"]


@pytest.mark.parametrize(("system", "component"), [(0, 1), (256, 1), (1, -1), (1, 256), (1.5, 1), (True, 1)])
def test_mav_parser_rejects_bad_ids(system, component) -> None:
    with pytest.raises(ValueError):
        dialect.mav_parser(system, component)


# --- loader and mavutil -----------------------------------------------------------------


def _pymavlink_files() -> set[str]:
    return {
        str(p.relative_to(PYMAVLINK_DIR))
        for p in PYMAVLINK_DIR.rglob("*")
        if "__pycache__" not in p.parts
    }


def test_install_writes_nothing_into_site_packages(restore_mavutil, tmp_path: Path) -> None:
    from pymavlink import mavutil

    before = _pymavlink_files()
    module = dialect.install()
    mavutil.set_dialect(dialect.DIALECT_NAME)
    log = tmp_path / "x.tlog"
    log.touch()  # mavutil opens an existing path as a log, anything else as a serial port
    conn = mavutil.mavlink_connection(str(log), write=True, dialect=dialect.DIALECT_NAME)
    conn.close()
    after = _pymavlink_files()
    assert after == before
    assert not any("medusa" in name for name in after)
    assert mavutil.mavlink is module
    assert os.environ["MAVLINK20"] == "1"


def test_mavlink_connection_with_dialect_encodes_coord_state(restore_mavutil, tmp_path: Path) -> None:
    log = tmp_path / "coord.tlog"
    log.touch()  # mavutil opens an existing path as a log, anything else as a serial port
    # mavutil writes raw frames (no tlog timestamps) when it writes a log itself.
    sender = dialect.connection(str(log), 4, 1, write=True, notimestamps=True)
    msg = sender.mav.medusa_coord_state_encode(2500, 0.75)
    frame = msg.pack(sender.mav)
    assert frame[0] == MAVLINK2_MAGIC and len(frame) <= COORD_STATE_MAX_FRAME_BYTES
    sender.mav.send(msg)
    sender.close()
    reader = dialect.connection(str(log), 255, 0, notimestamps=True)
    got = reader.recv_match(type="MEDUSA_COORD_STATE")
    reader.close()
    assert got is not None
    assert (got.get_srcSystem(), got.time_boot_ms, got.gamma) == (4, 2500, 0.75)


def test_connection_round_trip_over_loopback_udp(restore_mavutil) -> None:
    receiver = dialect.connection("udpin:127.0.0.1:0", 255, 0)
    try:
        port = receiver.port.getsockname()[1]
        sender = dialect.connection(f"udpout:127.0.0.1:{port}", 9, 1)
        try:
            sender.mav.medusa_coord_state_send(77, 0.125)
            got = receiver.recv_match(type="MEDUSA_COORD_STATE", blocking=True, timeout=UDP_RECV_TIMEOUT_S)
        finally:
            sender.close()
    finally:
        receiver.close()
    assert got is not None
    assert (got.get_srcSystem(), got.time_boot_ms, got.gamma) == (9, 77, 0.125)


def test_connection_rejects_dialect_override_and_bad_ids(restore_mavutil) -> None:
    with pytest.raises(ValueError, match="dialect"):
        dialect.connection("udpout:127.0.0.1:14550", 1, 1, dialect="common")
    with pytest.raises(ValueError, match="source system"):
        dialect.connection("udpout:127.0.0.1:14550", 0, 1)


# --- tool wrappers ----------------------------------------------------------------------


def test_dialect_option_is_defaulted_but_not_overridden() -> None:
    assert dialect.with_dialect_option(["a.tlog"]) == ["--dialect", "medusa", "a.tlog"]
    assert dialect.with_dialect_option(["--dialect", "common", "a.tlog"]) == ["--dialect", "common", "a.tlog"]
    assert dialect.with_dialect_option(["--dialect=common"]) == ["--dialect=common"]


def test_mavlogdump_wrapper_decodes_medusa_messages(restore_mavutil, mod, tmp_path: Path, capsys) -> None:
    from messages import mavlogdump

    log = tmp_path / "fleet.tlog"
    parser = dialect.mav_parser(5, 1)
    with open(log, "wb") as f:
        for i, gamma in enumerate((0.25, 0.5)):
            # tlog record: big-endian microsecond timestamp, then the frame.
            f.write(struct.pack(">Q", TLOG_STEP_US * (i + 1)))
            f.write(mod.MAVLink_medusa_coord_state_message(1000 * i, gamma).pack(parser))
    status = mavlogdump.main(["--show-source", str(log)])
    out = capsys.readouterr().out
    assert status == 0
    lines = [line for line in out.splitlines() if "MEDUSA_COORD_STATE" in line]
    assert len(lines) == 2
    assert "gamma : 0.5" in lines[1] and "srcSystem=5" in lines[1]


def test_mavproxy_wrapper_without_mavproxy_explains_and_exits_2(monkeypatch, capsys) -> None:
    from messages import mavproxy

    monkeypatch.setattr(mavproxy, "mavproxy_available", lambda: False)
    assert mavproxy.main(["--master", "udpin:127.0.0.1:14550"]) == mavproxy.EXIT_MISSING_TOOL
    assert "pip install --no-deps MAVProxy" in capsys.readouterr().err
