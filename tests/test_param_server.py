"""MAVLink parameter protocol server (autopilot/mavlink/param_server.py), over packed wire bytes."""

import math

import pytest

from autopilot.mavlink.param_server import (
    PARAM_PROTOCOL_CAPABILITIES,
    ParamServer,
    load_qgc_param_file,
    reboot_notice,
    write_qgc_param_file,
)
from autopilot.params import PARAMETERS, ParamStore
from messages.dialect import load
from messages.param_file import QgcParamRow, read_param_file, read_qgc_param_file

from .mavlink_wire import GCS_COMP, GCS_SYS, Wire

mav = load()
SYS, COMP = 3, 1
N = len(PARAMETERS)
PF_K2_DEFAULT = ParamStore.definition("PF_K2").default




@pytest.fixture
def wire():
    return Wire(SYS, COMP)


@pytest.fixture
def store(tmp_path):
    return ParamStore(tmp_path / "v3.param")


@pytest.fixture
def server(store):
    return ParamServer(store, SYS, COMP, stream_batch=4)


def ask(server, wire, msg, now_s=0.0):
    return wire.to_gcs(server.handle(wire.to_vehicle(msg), now_s))


def types(msgs):
    return [m.get_type() for m in msgs]


def param_set(name, value, target=(SYS, COMP), ptype=mav.MAV_PARAM_TYPE_REAL32):
    return mav.MAVLink_param_set_message(target[0], target[1], name.encode(), value, ptype)


def test_request_list_streams_every_parameter_a_batch_per_poll(server, wire):
    assert ask(server, wire, mav.MAVLink_param_request_list_message(SYS, COMP)) == []
    got, polls = [], 0
    while server.streaming:
        batch = wire.to_gcs(server.poll(polls * 0.1))
        assert 1 <= len(batch) <= 4
        got += batch
        polls += 1
    assert polls == math.ceil(N / 4)
    assert [m.param_index for m in got] == list(range(N))
    assert {m.param_count for m in got} == {N}
    assert [m.param_id for m in got] == [p.name for p in PARAMETERS]
    assert server.poll(99.0) == []


def test_second_request_list_restarts_the_stream(server, wire):
    ask(server, wire, mav.MAVLink_param_request_list_message(SYS, COMP))
    server.poll(0.0)
    ask(server, wire, mav.MAVLink_param_request_list_message(SYS, COMP))
    assert wire.to_gcs(server.poll(0.1))[0].param_index == 0


def test_integers_are_int32_c_cast_and_others_real32(server, wire):
    ask(server, wire, mav.MAVLink_param_request_list_message(SYS, COMP))
    values = {}
    while server.streaming:
        values.update({m.param_id: m for m in wire.to_gcs(server.poll(0.0))})
    sysid = values["SYSID_THISMAV"]
    assert sysid.param_type == mav.MAV_PARAM_TYPE_INT32 and sysid.param_value == 1.0
    assert values["SCHED_LOOP_HZ"].param_value == 20.0
    kp = values["SPD_KP"]
    assert kp.param_type == mav.MAV_PARAM_TYPE_REAL32 and kp.param_value == pytest.approx(6.034)
    assert PARAM_PROTOCOL_CAPABILITIES & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not PARAM_PROTOCOL_CAPABILITIES & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


def test_request_read_by_name_and_by_index(server, wire):
    (by_name,) = ask(server, wire, mav.MAVLink_param_request_read_message(SYS, COMP, b"PF_K2", -1))
    assert (by_name.param_id, by_name.param_index) == ("PF_K2", [p.name for p in PARAMETERS].index("PF_K2"))
    assert by_name.param_value == pytest.approx(PF_K2_DEFAULT)
    (by_index,) = ask(server, wire, mav.MAVLink_param_request_read_message(SYS, COMP, b"ignored", 0))
    assert (by_index.param_id, by_index.param_index, by_index.param_count) == ("SYSID_THISMAV", 0, N)


@pytest.mark.parametrize("name,index", [(b"NO_SUCH", -1), (b"", N), (b"", 32000), (b"", -5)])
def test_request_read_of_missing_parameter_gets_param_error(server, wire, name, index):
    replies = ask(server, wire, mav.MAVLink_param_request_read_message(SYS, COMP, name, index))
    assert sorted(types(replies)) == ["PARAM_ERROR", "STATUSTEXT"]
    err = next(m for m in replies if m.get_type() == "PARAM_ERROR")
    assert err.error == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert (err.target_system, err.target_component) == (GCS_SYS, GCS_COMP)


def test_accepted_set_echoes_stores_persists_and_notifies(server, store, wire):
    changes = []
    server.on_change = lambda name, value: changes.append((name, value))
    (echo,) = ask(server, wire, param_set("PF_K2", 0.45))
    assert (echo.get_type(), echo.param_id, echo.param_count) == ("PARAM_VALUE", "PF_K2", N)
    assert echo.param_value == pytest.approx(0.45)
    # The float32 wire value is stored as the decimal the user typed.
    assert store["PF_K2"] == 0.45
    assert dict(read_param_file(store.path))["PF_K2"] == 0.45
    assert changes == [("PF_K2", 0.45)]


def test_set_at_declared_maximum_survives_float32_rounding(server, store, wire):
    # 1.61 as float32 is 1.61000001 > 1.61: without tidying it would be refused.
    top_m_s = ParamStore.definition("MIS_SPEED_M_S").maximum
    assert top_m_s == 1.61
    (echo,) = ask(server, wire, param_set("MIS_SPEED_M_S", top_m_s))
    assert echo.get_type() == "PARAM_VALUE"
    assert store["MIS_SPEED_M_S"] == top_m_s


def test_integer_set_accepts_c_cast_value_with_any_declared_type(server, store, wire):
    echo, _reboot = ask(server, wire, param_set("SYSID_THISMAV", 7.0, ptype=mav.MAV_PARAM_TYPE_INT32))
    assert (echo.param_type, echo.param_value) == (mav.MAV_PARAM_TYPE_INT32, 7.0)
    ask(server, wire, param_set("CAN_NODE_ID", 12.0, ptype=mav.MAV_PARAM_TYPE_REAL32))
    assert store.get_int("SYSID_THISMAV") == 7 and store.get_int("CAN_NODE_ID") == 12


@pytest.mark.parametrize("name", [p.name for p in PARAMETERS if p.reboot_required])
def test_set_of_a_parameter_read_at_start_says_a_reboot_is_needed(server, store, wire, name):
    changes = []
    server.on_change = lambda *a: changes.append(a)
    p = ParamStore.definition(name)
    new = p.minimum if p.default != p.minimum else p.maximum
    echo, text = ask(server, wire, param_set(name, new))
    assert (echo.get_type(), echo.param_id, echo.param_value) == ("PARAM_VALUE", name, pytest.approx(new))
    assert text.get_type() == "STATUSTEXT" and text.severity == mav.MAV_SEVERITY_WARNING
    assert text.text == reboot_notice(name) and "reboot" in text.text
    assert store[name] == new and dict(read_param_file(store.path))[name] == new
    assert changes == [(name, new)]
    # Set back to the value it started with: nothing left to reboot for.
    assert types(ask(server, wire, param_set(name, p.default))) == ["PARAM_VALUE"]


def test_set_of_a_live_parameter_has_no_reboot_notice(server, wire):
    assert not ParamStore.definition("PF_K2").reboot_required
    assert types(ask(server, wire, param_set("PF_K2", 0.45))) == ["PARAM_VALUE"]


def test_refused_set_of_a_reboot_parameter_has_no_reboot_notice(server, wire):
    replies = ask(server, wire, param_set("CTRL_RATE_HZ", 1e6))
    assert types(replies) == ["PARAM_VALUE", "STATUSTEXT", "PARAM_ERROR"]
    assert all("reboot" not in m.text for m in replies if m.get_type() == "STATUSTEXT")


@pytest.mark.parametrize("name,value", [
    ("PF_K2", -1.0),                   # below the declared minimum
    ("SPD_FMAX_N", 1000.0),            # above the declared maximum
    ("SYSID_THISMAV", 2.5),            # not an integer
    ("SYSID_THISMAV", 7.0e-45),        # a bytewise-encoded INT32 7 is a tiny non-integer float
    ("PF_K2", float("nan")),
    ("PF_K2", float("inf")),
])
def test_refused_set_replies_current_value_statustext_and_param_error(server, store, wire, name, value):
    changes = []
    server.on_change = lambda *a: changes.append(a)
    before = dict((p.name, v) for p, v in store)
    replies = ask(server, wire, param_set(name, value))
    assert types(replies) == ["PARAM_VALUE", "STATUSTEXT", "PARAM_ERROR"]
    value_msg, text, err = replies
    assert value_msg.param_id == name and value_msg.param_value == pytest.approx(before[name])
    assert text.severity == mav.MAV_SEVERITY_ERROR and name in text.text
    assert err.error == mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE and err.param_id == name
    assert dict((p.name, v) for p, v in store) == before
    assert changes == [] and not store.path.exists()


def test_set_of_unknown_name_changes_nothing_and_says_why(server, store, wire):
    before = dict((p.name, v) for p, v in store)
    replies = ask(server, wire, param_set("NO_SUCH_PARAM", 1.0))
    assert types(replies) == ["STATUSTEXT", "PARAM_ERROR"]
    assert replies[0].severity == mav.MAV_SEVERITY_ERROR and "NO_SUCH_PARAM" in replies[0].text
    assert replies[1].error == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert (replies[1].target_system, replies[1].target_component) == (GCS_SYS, GCS_COMP)
    assert dict((p.name, v) for p, v in store) == before


class RawParamSet:
    """A PARAM_SET as another pymavlink version may deliver it: param_id as NUL-padded bytes."""

    def __init__(self, param_id, value):
        self.target_system, self.target_component = SYS, COMP
        self.param_id, self.param_value, self.param_type = param_id, value, mav.MAV_PARAM_TYPE_REAL32

    def get_type(self):
        return "PARAM_SET"

    def get_srcSystem(self):
        return GCS_SYS

    def get_srcComponent(self):
        return GCS_COMP


@pytest.mark.parametrize("param_id", [b"PF_K1\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00", b"PF_K1", "PF_K1\x00\x00"])
def test_param_id_as_bytes_or_str_with_nul_padding(server, store, param_id):
    (echo,) = server.handle(RawParamSet(param_id, 2.0), 0.0)
    assert echo.param_id == "PF_K1" and store["PF_K1"] == 2.0


@pytest.mark.parametrize("param_id", [b"\xff\xfeBAD", b"X" * 17, 42, None])
def test_undecodable_param_id_is_an_unknown_name(server, param_id):
    replies = server.handle(RawParamSet(param_id, 2.0), 0.0)
    assert types(replies) == ["STATUSTEXT", "PARAM_ERROR"]


def test_sixteen_character_name_without_nul_reaches_the_lookup(server, wire):
    replies = ask(server, wire, param_set("ABCDEFGHIJKLMNOP", 1.0))
    assert replies[1].param_id == "ABCDEFGHIJKLMNOP"


@pytest.mark.parametrize("target", [(SYS + 1, COMP), (SYS, COMP + 5), (SYS + 1, 0)])
def test_messages_for_another_system_or_component_are_ignored(server, store, wire, target):
    assert ask(server, wire, param_set("PF_K2", 0.45, target=target)) == []
    assert ask(server, wire, mav.MAVLink_param_request_list_message(*target)) == []
    assert not server.streaming and store["PF_K2"] == PF_K2_DEFAULT


def test_component_zero_and_broadcast_system_are_accepted(server, store, wire):
    assert types(ask(server, wire, param_set("PF_K2", 0.4, target=(SYS, 0)))) == ["PARAM_VALUE"]
    assert types(ask(server, wire, param_set("PF_K2", 0.5, target=(0, 0)))) == ["PARAM_VALUE"]
    assert store["PF_K2"] == 0.5


def test_other_messages_are_not_answered(server, wire):
    assert ask(server, wire, mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)) == []


@pytest.mark.parametrize("kwargs", [dict(system_id=0, component_id=1), dict(system_id=1, component_id=256),
                                    dict(system_id=1, component_id=1, stream_batch=0)])
def test_bad_construction_is_refused(store, kwargs):
    with pytest.raises(ValueError):
        ParamServer(store, **kwargs)


# --- QGC parameter files ----------------------------------------------------------------

def test_qgc_file_round_trip(tmp_path):
    store = ParamStore()
    store.set("PF_K2", 0.45)
    store.set("SCHED_LOOP_HZ", 40)
    store.set("YAW_R_N", 1.0 / 3.0)
    path = tmp_path / "v3.params"
    write_qgc_param_file(store, path, SYS, COMP)
    text = path.read_text()
    assert text.startswith("#") and f"{SYS}\t{COMP}\tSCHED_LOOP_HZ\t40\t{mav.MAV_PARAM_TYPE_INT32}\n" in text
    rows = read_qgc_param_file(path)
    assert [r.name for r in rows] == [p.name for p in PARAMETERS]
    assert {r.name: r.value for r in rows} == {p.name: v for p, v in store}
    assert {(r.system_id, r.component_id) for r in rows} == {(SYS, COMP)}
    assert rows[0] == QgcParamRow(SYS, COMP, "SYSID_THISMAV", 1.0, mav.MAV_PARAM_TYPE_INT32)
    again = ParamStore(tmp_path / "again.param")
    assert load_qgc_param_file(again, path, SYS, COMP) == []
    assert {p.name: v for p, v in again} == {p.name: v for p, v in store}
    assert dict(read_param_file(again.path))["PF_K2"] == 0.45


def test_qgc_reader_takes_comments_and_qgc_written_rows(tmp_path):
    path = tmp_path / "qgc.params"
    path.write_text("# Onboard parameters for Vehicle 3\n#\n# Vehicle-Id Component-Id Name Value Type\n\n"
                    "3\t1\tPF_K2\t0.449999988079071045\t9\n3\t1\tCAN_NODE_ID\t11\t6\n")
    assert read_qgc_param_file(path) == [QgcParamRow(3, 1, "PF_K2", 0.449999988079071045, 9),
                                         QgcParamRow(3, 1, "CAN_NODE_ID", 11.0, 6)]


@pytest.mark.parametrize("row", ["3\t1\tPF_K2\t0.4", "3\t1\tPF_K2\tabc\t9", "x\t1\tPF_K2\t0.4\t9"])
def test_qgc_reader_names_the_malformed_line(tmp_path, row):
    path = tmp_path / "bad.params"
    path.write_text(f"# header\n{row}\n")
    with pytest.raises(ValueError, match=":2:"):
        read_qgc_param_file(path)


def test_qgc_load_skips_other_vehicles_and_reports_refusals(tmp_path):
    path = tmp_path / "fleet.params"
    path.write_text("3\t1\tPF_K2\t0.6\t9\n4\t1\tPF_K1\t2.5\t9\n3\t1\tPF_GAMMA\t-4\t9\n3\t1\tNOPE\t1\t9\n")
    store = ParamStore()
    refused = load_qgc_param_file(store, path, SYS, COMP)
    assert store["PF_K2"] == 0.6
    assert store["PF_K1"] == ParamStore.definition("PF_K1").default
    assert store["PF_GAMMA"] == ParamStore.definition("PF_GAMMA").default
    assert len(refused) == 2 and any("PF_GAMMA" in r for r in refused) and any("NOPE" in r for r in refused)
