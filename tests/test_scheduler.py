"""Scheduler: each task at its declared rate on the simulated clock."""

import pytest

from autopilot.scheduler import Scheduler, Task


def run_for(sched, tick_us, duration_us):
    for t in range(0, duration_us, tick_us):
        sched.run(t)


@pytest.mark.parametrize("rate_hz", [1.0, 3.0, 10.0, 20.0, 7.0])
def test_task_runs_at_its_rate_on_a_20hz_tick(rate_hz):
    calls = []
    sched = Scheduler([Task("t", rate_hz, lambda t, dt: calls.append(t))])
    run_for(sched, 50_000, 100_000_000)  # 100 s of 20 Hz ticks
    assert len(calls) == pytest.approx(100 * rate_hz, abs=1)


def test_dt_is_time_since_last_run():
    dts = []
    sched = Scheduler([Task("t", 10.0, lambda t, dt: dts.append(dt))])
    run_for(sched, 50_000, 1_000_000)
    assert dts[1:] == pytest.approx([0.1] * (len(dts) - 1))


def test_tasks_run_in_table_order():
    order = []
    sched = Scheduler([Task("a", 10, lambda t, dt: order.append("a")), Task("b", 10, lambda t, dt: order.append("b"))])
    sched.run(0)
    assert order == ["a", "b"]


def test_rate_change_takes_effect():
    calls = []
    sched = Scheduler([Task("t", 10.0, lambda t, dt: calls.append(t))])
    run_for(sched, 10_000, 10_000_000)
    sched.task("t").set_rate(2.0)
    calls.clear()
    for t in range(10_000_000, 20_000_000, 10_000):
        sched.run(t)
    assert len(calls) == pytest.approx(20, abs=1)


def test_bad_table_rejected():
    with pytest.raises(ValueError):
        Task("t", 0.0, lambda t, dt: None)
    with pytest.raises(ValueError):
        Scheduler([Task("a", 1, lambda t, dt: None), Task("a", 2, lambda t, dt: None)])
