"""Parameter registry: one declaration per parameter, validation, persistence."""

import pytest

from autopilot.params import PARAMETERS, ParamError, ParamStore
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
    assert store["PF_K2"] == 0.3
    assert store["PF_K1"] == 2.0
