"""Ground-station jobs in lockstep with the world: simulated time passes only while every job
waits, each job's clock is simulated time, and the start time follows the setup on a grid."""

from __future__ import annotations

import pytest

from gcs_tools.client.core import monotonic_s
from sitl.ground_lockstep import GroundLockstep, GroundLockstepError
from sitl.ground_setup import COOP_START_GRID_S, COOP_START_LEAD_S, cooperative_start_s

STEP_US = 10_000
TICK_STEPS = 5       # a lockstep tick every 5 physics steps, as 20 Hz ticks at 100 Hz physics
WALL_TIMEOUT_S = 10.0


class FakeWorld:
    """Steps of 10 ms, a tick every fifth; records whether each step ran unpipelined."""

    def __init__(self) -> None:
        self.t_us = 0
        self.ticks_sent = 0
        self.pipelined = True
        self.strict_steps = 0

    @property
    def t_s(self) -> float:
        return self.t_us / 1e6

    def live_autopilots(self) -> list[int]:
        return [1]

    def step(self) -> None:
        if self.t_us % (TICK_STEPS * STEP_US) == 0:
            self.ticks_sent += 1
        self.strict_steps += not self.pipelined
        self.t_us += STEP_US


class ReplyAt:
    """A connection that has one message ready from simulated time ``at_s`` on."""

    def __init__(self, world: FakeWorld, at_s: float) -> None:
        self.world, self.at_s, self.taken = world, at_s, False

    def recv_match(self, condition=None, type=None, blocking=False):  # noqa: A002
        assert blocking is False  # the lockstep never blocks the real socket
        if not self.taken and self.world.t_s >= self.at_s:
            self.taken = True
            return "reply"
        return None


def _job(lockstep, conn, burn_loops):
    def job():
        sum(range(burn_loops))       # wall time the job takes to work must not matter
        msg = lockstep.connection(conn).recv_match(type="X", blocking=True, timeout=5.0)
        return msg, monotonic_s()    # the job's clock is simulated time
    return job


@pytest.mark.parametrize("burn_loops", [0, 200_000])
def test_jobs_see_their_replies_at_the_same_simulated_time_however_slow_they_are(burn_loops):
    world = FakeWorld()
    lockstep = GroundLockstep(world, WALL_TIMEOUT_S)
    jobs = {1: _job(lockstep, ReplyAt(world, 0.12), burn_loops), 2: _job(lockstep, ReplyAt(world, 0.33), 0)}
    results = lockstep.run(jobs, None, "late")
    # a round is one step that sends a tick (the tick at t, the world then at t + 10 ms) and the
    # steps before it: a reply is seen just after the first tick after it
    assert results[1].value == ("reply", 0.16) and results[2].value == ("reply", 0.36)
    assert world.t_us == 360_000          # no further than the last job needed
    assert world.pipelined and world.strict_steps == 36


def test_a_receive_times_out_in_simulated_seconds():
    world = FakeWorld()
    lockstep = GroundLockstep(world, WALL_TIMEOUT_S)
    conn = ReplyAt(world, 99.0)
    results = lockstep.run({1: lambda: lockstep.connection(conn).recv_match(blocking=True, timeout=1.0)}, None, "")
    assert results[1].value is None and results[1].error is None
    assert world.t_s == pytest.approx(1.01)


def test_the_deadline_stops_the_setup_and_ends_the_waiting_jobs():
    world = FakeWorld()
    lockstep = GroundLockstep(world, WALL_TIMEOUT_S)
    conn = ReplyAt(world, 99.0)
    with pytest.raises(GroundLockstepError, match="not finished at t=2 s"):
        lockstep.run({1: lambda: lockstep.connection(conn).recv_match(blocking=True, timeout=50.0)}, 2_000_000,
                     "not finished at t=2 s")
    assert world.t_s == pytest.approx(2.01)


def test_a_failing_job_is_reported_with_its_exception():
    world = FakeWorld()
    lockstep = GroundLockstep(world, WALL_TIMEOUT_S)

    def boom():
        raise ValueError("refused")
    results = lockstep.run({3: boom}, None, "")
    assert isinstance(results[3].error, ValueError) and world.t_us == 0


def test_the_start_follows_the_setup_on_a_grid_and_never_before_the_earliest():
    assert cooperative_start_s(1.11, 20.0) == 20.0     # a small fleet starts when it always did
    ready_s = 20.0 - COOP_START_LEAD_S + 0.01
    assert cooperative_start_s(ready_s, 20.0) == 20.0 + COOP_START_GRID_S
    assert cooperative_start_s(31.0, 20.0) == 35.0
    assert cooperative_start_s(0.0, 0.0) == COOP_START_GRID_S
