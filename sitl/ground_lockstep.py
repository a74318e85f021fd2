"""Ground-station jobs in lockstep with the world: simulated time passes only while they wait.

Reads: nothing of its own; runs the jobs it is given (ground-station code, one thread each,
e.g. one per vehicle) and steps the world. Writes: nothing.

Why: the launcher's ground station is ordinary MAVLink client code (gcs_tools.client) that
waits for replies. Run on the wall clock beside a free-running world, how much simulated time
the setup took depended on how fast the machine was. Here the world (in the caller's thread)
steps only when every job is blocked waiting for a reply, and each job's clock is simulated
time, so the setup takes the same simulated time in every run:

    generation g: each job polls its connection (non-blocking); a job that got a message
        works on (sends its next request) until it waits again
    all jobs wait -> the world steps to its next lockstep tick, every autopilot's answer
        collected (World.pipelined off), so each vehicle has read what was sent to it and
        sent its replies -> generation g + 1: the jobs poll again

A job's waits, resend timers and timeouts are in simulated seconds (core.thread_clock, and
mavftp's timers through gcs_tools.client.ftp). What a poll sees is fixed by the lockstep: a
request is sent before the tick that carries the vehicle's next turn, a reply before the
vehicle's DONE. (Both are loopback UDP datagrams, which Linux queues in the receiving socket
before the sending call returns.)

A job must not spin without waiting: a job that neither waits nor ends within
``wall_timeout_s`` of wall time stops the setup with an error.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from gcs_tools.client.core import thread_clock
from sitl.world import World

T = TypeVar("T")


class GroundLockstepError(RuntimeError):
    """The world reached its deadline with jobs still running, or a job hung."""


class GroundLockstep:
    """Steps ``world`` while the jobs of :meth:`run` wait (see the module docstring)."""

    def __init__(self, world: World, wall_timeout_s: float) -> None:
        self.world = world
        self.wall_timeout_s = wall_timeout_s
        self._cond = threading.Condition()
        self._generation = 0
        self._waiting = 0
        self._running = 0
        self._aborted = False
        # simulated time as the jobs see it: changes only while all of them wait
        self._t_s = world.t_s

    def now_s(self) -> float:
        """Simulated time, s (the clock of every job)."""
        return self._t_s

    def wait_step(self) -> None:
        """Called by a job with nothing to do: returns once the world has stepped."""
        with self._cond:
            generation = self._generation
            self._waiting += 1
            self._cond.notify_all()
            while self._generation == generation:
                self._cond.wait()
            if self._aborted:
                raise GroundLockstepError("the ground setup was stopped")

    def connection(self, conn: Any) -> LockstepConnection:
        """``conn`` (a pymavlink connection) whose blocking receives wait in simulated time."""
        return LockstepConnection(conn, self)

    def run(self, jobs: Mapping[int, Callable[[], T]], deadline_us: int | None,
            deadline_error: str) -> dict[int, JobResult[T]]:
        """Run every job in a thread of its own until all have ended; key -> its result.

        GroundLockstepError(deadline_error) when the world reaches ``deadline_us`` first."""
        results: dict[int, JobResult[T]] = {key: JobResult() for key in jobs}
        threads = [threading.Thread(target=self._job, args=(job, results[key]), name=f"ground-{key}", daemon=True)
                   for key, job in sorted(jobs.items())]
        with self._cond:
            self._running = len(threads)
        for t in threads:
            t.start()
        try:
            while True:
                with self._cond:
                    if not self._cond.wait_for(lambda: self._waiting >= self._running, timeout=self.wall_timeout_s):
                        raise GroundLockstepError(f"a ground-station job neither waited nor ended within "
                                                  f"{self.wall_timeout_s:g} s (wall)")
                    if self._running == 0:
                        break
                if deadline_us is not None and self.world.t_us >= deadline_us:
                    raise GroundLockstepError(deadline_error)
                self._step_to_next_tick()
                with self._cond:
                    self._t_s = self.world.t_s
                    self._waiting = 0
                    self._generation += 1
                    self._cond.notify_all()
        finally:
            with self._cond:  # jobs still waiting (after an error here) end now
                self._aborted = self._running > 0
                self._generation += 1
                self._cond.notify_all()
            for t in threads:
                t.join(timeout=self.wall_timeout_s)
        return results

    def _job(self, job: Callable[[], T], result: JobResult[T]) -> None:
        try:
            with thread_clock(self.now_s):
                result.value = job()
        except Exception as exc:  # reported by the caller, with the vehicle it concerns
            result.error = exc
        finally:
            with self._cond:
                self._running -= 1
                self._cond.notify_all()

    def _step_to_next_tick(self) -> None:
        """Step until a lockstep tick went out and was answered (the world strict meanwhile)."""
        world = self.world
        if not world.live_autopilots():
            raise GroundLockstepError("no autopilot is running: nobody answers the ground station")
        pipelined, world.pipelined = world.pipelined, False
        try:
            sent = world.ticks_sent
            while world.ticks_sent == sent and world.live_autopilots():
                world.step()
        finally:
            world.pipelined = pipelined


class JobResult(Generic[T]):
    """What one job returned, or the exception it raised."""

    def __init__(self) -> None:
        self.value: T | None = None
        self.error: Exception | None = None


class LockstepConnection:
    """A pymavlink connection whose ``recv_match`` waits by letting the world step.

    Every other attribute is the connection's own. A receive that finds nothing waits for the
    next world step; a blocking one until its timeout in simulated seconds, a non-blocking one
    for one step (so that a polling loop lets simulated time pass)."""

    def __init__(self, conn: Any, lockstep: GroundLockstep) -> None:
        self._conn = conn
        self._lockstep = lockstep

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)

    def recv_match(self, condition: Any = None, type: Any = None, blocking: bool = False,  # noqa: A002
                   timeout: float | None = None) -> Any:
        clock = self._lockstep
        deadline_s = None if timeout is None else clock.now_s() + timeout
        waited = False
        while True:
            msg = self._conn.recv_match(condition=condition, type=type, blocking=False)
            if msg is not None:
                return msg
            if (not blocking and waited) or (deadline_s is not None and clock.now_s() >= deadline_s):
                return None
            clock.wait_step()
            waited = True
