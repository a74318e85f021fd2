"""Parameter registry: one declaration per parameter, validation, persistence."""

import pytest

from autopilot.params import PARAMETERS, REBOOT_MARK, ParamError, ParamStore, markdown_table
from messages.param_file import read_param_file


def test_every_parameter_is_declared_once_with_unit_range_and_description():
    names = [p.name for p in PARAMETERS]
    assert len(names) == len(set(names))
    for p in PARAMETERS:
        assert p.description
        assert p.minimum <= p.default <= p.maximum
        assert len(p.name) <= 16


def test_defaults_match_declarations():
    store = ParamStore()
    for p in PARAMETERS:
        assert store[p.name] == p.default


def test_set_persists_and_survives_restart(tmp_path):
    path = tmp_path / "v1.param"
    store = ParamStore(path)
    store.set("PF_K2", 0.45)
    assert dict(read_param_file(path))["PF_K2"] == pytest.approx(0.45)
    again = ParamStore(path)
    assert again["PF_K2"] == pytest.approx(0.45)


@pytest.mark.parametrize("name,value", [("PF_K2", -1.0), ("PF_K2", float("nan")), ("NO_SUCH_PARAM", 1.0),
                                        ("SYSID_THISMAV", 1.5), ("SPD_KP", "abc")])
def test_bad_sets_are_refused_and_change_nothing(tmp_path, name, value):
    path = tmp_path / "v1.param"
    store = ParamStore(path)
    before = {p.name: v for p, v in store}
    with pytest.raises(ParamError):
        store.set(name, value)
    assert {p.name: v for p, v in store} == before
    assert not path.exists()


def test_corrupt_values_in_file_fall_back_to_defaults(tmp_path):
    path = tmp_path / "v1.param"
    path.write_text("PF_K2 -5\nUNKNOWN_THING 3\nPF_K1 2.0\n")
    store = ParamStore(path)
    assert store["PF_K2"] == ParamStore.definition("PF_K2").default
    assert store["PF_K1"] == 2.0


# Parameters read once at start: the task table's rates, the identities on MAVLink and CAN,
# and what the autopilot does at boot. Any parameter read only at start belongs here.
READ_ONLY_AT_START = {"SYSID_THISMAV", "SCHED_LOOP_HZ", "CTRL_RATE_HZ", "ESC_CMD_RATE_HZ", "ESC_MON_RATE_HZ",
                      "CAN_NODE_ID", "ETC_CHECK_HZ", "MIS_AUTOSTART", "OPT_ENABLE"}


def test_parameters_read_only_at_start_are_declared_reboot_required():
    assert {p.name for p in PARAMETERS if p.reboot_required} == READ_ONLY_AT_START


def test_markdown_table_marks_reboot_required_parameters():
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[1:-1]]
            for line in markdown_table().splitlines() if line.startswith("| ") and not line.startswith("| name")}
    header = [c.strip() for c in markdown_table().splitlines()[0].split("|")[1:-1]]
    column = header.index("reboot")
    assert {name for name, cells in rows.items() if cells[column] == REBOOT_MARK} == READ_ONLY_AT_START
    assert len(rows) == len(PARAMETERS)
