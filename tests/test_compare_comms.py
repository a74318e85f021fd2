"""sitl.compare_comms without running fleets: the runs it plans, its tables over one seed and
over several, and the rejection of bad options."""

from __future__ import annotations

import itertools

import pytest

from autopilot.params import ParamStore
from sitl import compare_comms as cc
from sitl.sweep.grid import RunPoint
from sitl.sweep.metrics import METRIC_COLUMNS
from sitl.sweep.task import STATUS_OK, base_row


def test_sensitivity_grid_is_theta_times_eps0_on_the_state_trigger():
    points = cc.plan([1], ["periodic:2"], None, sensitivity=True)
    grid_values = [(float(dict(p.settings)["ETC_THETA"]), float(dict(p.settings)["ETC_EPS0_M2"])) for p in points]
    assert grid_values == list(itertools.product(cc.SENSITIVITY_THETAS, cc.SENSITIVITY_EPS0_M2))
    assert all(p.comms == "state" for p in points)
    assert len({p.run_name() for p in points}) == len(points)  # one run folder each
    # every grid value is a value the autopilot accepts (the fleet passes them as --set)
    for theta, eps0_m2 in grid_values:
        store = ParamStore(None, {"ETC_THETA": theta, "ETC_EPS0_M2": eps0_m2})
        assert (store["ETC_THETA"], store["ETC_EPS0_M2"]) == (theta, eps0_m2)


def test_schemes_times_seeds_and_the_legs_as_a_setting():
    points = cc.plan([1, 2, 3], ["periodic:0.5", "time"], 2, sensitivity=False)
    assert [(p.comms, p.seed) for p in points] == [(m, s) for m in ("periodic:0.5", "time") for s in (1, 2, 3)]
    assert all(dict(p.settings) == {"lawnmower.legs": "2"} for p in points)
    assert all(p.settings == () for p in cc.plan([1], ["state"], None, sensitivity=False))


def _row(seed: int, comms: str, rms: float | None, broadcasts: int = 20) -> dict:
    row = base_row(RunPoint(seed, comms))
    if rms is not None:
        row.update(dict.fromkeys(METRIC_COLUMNS, 1.0), coordination_error_rms_m=rms, broadcasts=broadcasts,
                   mission_time_s=None, status=STATUS_OK)
    return row


def test_one_seed_gives_each_runs_figures():
    entries = cc.comparison([_row(1, "state", 0.18), _row(1, "periodic:2", 0.226, 1248)])
    lines = cc.table(entries, [("comms", "comms")]).splitlines()
    assert len(lines) == 2 + 2
    assert lines[2].split()[:3] == ["state", "1", "20"]
    assert "0.180" in lines[2].split() and "-" in lines[2].split()  # no mission time
    assert "+-" not in lines[2]


def test_several_seeds_give_means_with_interval_half_widths_and_count_failures():
    rows = [_row(1, "state", 0.1), _row(2, "state", 0.2), _row(3, "state", 0.3), _row(4, "state", None)]
    (entry,) = cc.comparison(rows)
    assert entry["n"] == 4 and entry["failed"] == 1
    assert entry["coordination_error_rms_m"] == pytest.approx(0.2)
    # t(0.975, 2) * s / sqrt(3) with s = 0.1
    assert entry["coordination_error_rms_m_ci95"] == pytest.approx(4.302653 * 0.1 / 3 ** 0.5, rel=1e-5)
    line = cc.table([entry], [("comms", "comms")]).splitlines()[2]
    assert "0.200+-0.248" in line.split() and line.split()[1] == "3"


def test_sensitivity_table_names_the_grid_point():
    rows = [base_row(RunPoint(1, "state", (("ETC_THETA", "0.5"), ("ETC_EPS0_M2", "0.25"))))]
    rows[0].update(dict.fromkeys(METRIC_COLUMNS, 2.0), status=STATUS_OK)
    lines = cc.table(cc.comparison(rows), [("ETC_THETA", "theta_i"), ("ETC_EPS0_M2", "eps0 m2")],
                     cc.SENSITIVITY_COLUMNS).splitlines()
    assert lines[0].split()[:3] == ["theta_i", "eps0", "m2"]
    assert lines[2].split()[:3] == ["0.5", "0.25", "1"]


@pytest.mark.parametrize("argv", [["--jobs", "0"], ["--legs", "0"], ["--duration", "-5"],
                                  ["--modes", "bogus"], ["--seed", "1", "--modes", "periodic:0"],
                                  ["--seeds", "3-1"]])
def test_bad_options_rejected_before_any_run(argv, tmp_path, capsys):
    assert cc.main([*argv, "--out", str(tmp_path / "runs")]) == 2
    assert "compare_comms:" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
