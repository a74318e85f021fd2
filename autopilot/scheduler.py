"""Fixed-rate task scheduler on the simulated clock (ArduPilot's AP_Scheduler, in small).

The autopilot's main module declares one table of `Task`s; this runs each task when its
period has elapsed on the clock it is given, in table order. Periods are integer
microseconds and deadlines accumulate (next = previous deadline + period), so a task
keeps its exact average rate even when the base tick does not divide its period.

Reads: nothing but the time passed to `run`. Writes: nothing; tasks do the work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from messages.units import US_PER_S

# A task that falls this many periods behind (e.g. after a long pause) skips ahead
# instead of running a burst of catch-up calls.
MAX_CATCH_UP_PERIODS = 2

TaskFn = Callable[[float, float], None]  # (t_s, dt_s since this task last ran)


@dataclass
class Task:
    name: str
    rate_hz: float
    fn: TaskFn
    period_us: int = field(init=False)
    next_due_us: int = field(init=False, default=0)
    last_run_us: int | None = field(init=False, default=None)
    runs: int = field(init=False, default=0)
    enabled: bool = True  # e.g. a telemetry stream switched off by SET_MESSAGE_INTERVAL -1

    def __post_init__(self) -> None:
        self.set_rate(self.rate_hz)

    def set_rate(self, rate_hz: float) -> None:
        if not rate_hz > 0:
            raise ValueError(f"task {self.name}: rate must be positive, got {rate_hz}")
        self.rate_hz = rate_hz
        self.period_us = max(1, round(US_PER_S / rate_hz))


class Scheduler:
    def __init__(self, tasks: list[Task]) -> None:
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate task names in {names}")
        self.tasks = tasks
        self._by_name = {t.name: t for t in tasks}

    def task(self, name: str) -> Task:
        return self._by_name[name]

    def run(self, t_us: int) -> None:
        t_s = t_us / US_PER_S
        for task in self.tasks:
            if t_us < task.next_due_us or not task.enabled:
                continue
            dt_s = (t_us - task.last_run_us) / US_PER_S if task.last_run_us is not None else task.period_us / US_PER_S
            task.fn(t_s, dt_s)
            task.last_run_us = t_us
            task.runs += 1
            task.next_due_us += task.period_us
            if task.next_due_us <= t_us - MAX_CATCH_UP_PERIODS * task.period_us:
                task.next_due_us = t_us + task.period_us

    def describe(self) -> str:
        return "\n".join(f"{t.name:<16} {t.rate_hz:8.2f} Hz" for t in self.tasks)
