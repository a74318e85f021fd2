"""Scenario fault tables: a restart comes after its kill, in simulated time."""

from __future__ import annotations

from dataclasses import replace

import pytest

from sitl.scenario import FaultSpec, load_scenario


def test_restart_after_the_kill_is_accepted_and_optional():
    sc = load_scenario(None)
    assert replace(sc, faults=(FaultSpec(2, 150.0, 170.0),)).validate().faults[0].restart_at_s == 170.0
    assert replace(sc, faults=(FaultSpec(2, 150.0),)).validate().faults[0].restart_at_s is None


@pytest.mark.parametrize("restart_at_s", [150.0, 100.0])
def test_restart_not_after_the_kill_is_refused_with_the_reason(restart_at_s):
    with pytest.raises(ValueError, match="restart_at_s = .* must be after kill_at_s = 150"):
        replace(load_scenario(None), faults=(FaultSpec(2, 150.0, restart_at_s),)).validate()


def test_the_toml_key_reaches_the_fault(tmp_path):
    path = tmp_path / "restart.toml"
    path.write_text("[[faults]]\nvehicle = 2\nkill_at_s = 150\nrestart_at_s = 170\n")
    assert load_scenario(path).faults == (FaultSpec(2, 150, 170),)
