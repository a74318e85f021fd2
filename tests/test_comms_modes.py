"""messages.comms_modes: one short name per dialect mode, and the 'NAME[:HZ]' parser."""

from __future__ import annotations

import pytest

from messages.comms_modes import COMMS_MODE_IDS, COMMS_MODE_NAMES, CommsSetting, parse_comms
from messages.dialect import load

mav = load()


def test_every_dialect_mode_has_exactly_one_name() -> None:
    dialect_modes = {k for k in mav.enums["MEDUSA_COMMS_MODE"] if k != mav.MEDUSA_COMMS_MODE_ENUM_END}
    assert sorted(COMMS_MODE_IDS.values()) == sorted(dialect_modes)
    assert COMMS_MODE_NAMES == tuple(COMMS_MODE_IDS)


@pytest.mark.parametrize("text, mode, rate_hz, mode_id", [
    ("state", "state", 0.0, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED),
    ("time", "time", 0.0, mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED),
    ("continuous", "continuous", 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS),
    ("periodic:2", "periodic", 2.0, mav.MEDUSA_COMMS_MODE_PERIODIC),
    ("periodic:0.25", "periodic", 0.25, mav.MEDUSA_COMMS_MODE_PERIODIC),
])
def test_each_form_parses_to_its_mode_rate_and_dialect_id(text: str, mode: str, rate_hz: float,
                                                          mode_id: int) -> None:
    setting = parse_comms(text)
    assert setting == CommsSetting(mode, rate_hz)
    assert setting.mode_id == mode_id
    name, rate = setting  # callers unpack (mode, rate_hz)
    assert (name, rate) == (mode, rate_hz)


@pytest.mark.parametrize("text, message", [
    ("", "comms must be one of"), ("STATE", "comms must be one of"), ("radio", "comms must be one of"),
    ("periodic", "needs a rate"), ("periodic:", "needs a rate"), ("periodic:fast", "needs a rate"),
    ("periodic:0", "positive number of Hz"), ("periodic:-1", "positive number of Hz"),
    ("periodic:nan", "positive number of Hz"), ("periodic:inf", "positive number of Hz"),
    ("state:2", "only periodic"), ("time:", "only periodic"),
])
def test_a_bad_text_is_a_value_error_that_says_why(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_comms(text)


def test_a_non_text_value_from_a_scenario_file_is_refused_not_crashed() -> None:
    with pytest.raises(ValueError, match="comms must be one of"):
        parse_comms(3)  # type: ignore[arg-type]


def test_a_scenario_checks_its_comms_with_the_same_parser() -> None:
    from sitl.scenario import Scenario

    assert Scenario(comms="periodic:0.5").validate().comms == "periodic:0.5"
    with pytest.raises(ValueError, match="comms must be one of"):
        Scenario(comms="radio").validate()
