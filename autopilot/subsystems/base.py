"""What every subsystem of the autopilot has in common, and how it reports and answers.

A subsystem owns its state; others see it only through its status (a frozen dataclass) and
its narrow methods. Each one says, through the `Subsystem` protocol, which rows it adds to
the task table, what it takes in from each lockstep tick, and what it rebuilds when a
parameter changes. A new capability (an optical modem, a pan axis on the CAN bus, a file
server) is one more class that satisfies the protocol; the others do not change.

Commands a subsystem cannot carry out now return a `CommandResult` with the reason, never
raise. Events for the ground (mission items reached, status texts) go into the vehicle's
`Outbox`, which the ground link drains once per report.

Reads: nothing. Writes: nothing; these are the contracts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from autopilot.scheduler import Task
from messages import lockstep as ls
from messages.dialect import load

mav = load()

SEVERITY_INFO = mav.MAV_SEVERITY_INFO


class Subsystem(Protocol):
    """One part of the firmware. Hooks are called in the vehicle's subsystem order."""

    def tasks(self) -> list[Task]:
        """Its rows of the task table, in the order they run within a tick ([] for none)."""
        ...

    def on_tick(self, tick: ls.Tick) -> None:
        """Take in what the hardware delivered with this tick, before any task runs."""
        ...

    def on_param_changed(self, name: str) -> None:
        """Parameter ``name`` was set: rebuild whatever was derived from it."""
        ...


@dataclass(frozen=True)
class CommandResult:
    """The answer to a command: accepted, or refused with the reason a ground station shows."""

    refusal: str | None = None

    @property
    def accepted(self) -> bool:
        return self.refusal is None


ACCEPTED = CommandResult()


def refused(reason: str) -> CommandResult:
    return CommandResult(reason)


@dataclass(frozen=True)
class ItemReached:
    """The vehicle passed mission item ``seq`` (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True)
class StatusText:
    """Something the operator should read (STATUSTEXT); severity is a MAV_SEVERITY."""

    severity: int
    text: str


VehicleEvent = ItemReached | StatusText


class Outbox:
    """Events in the order they happened, until the ground link drains them."""

    def __init__(self) -> None:
        self._events: list[VehicleEvent] = []

    def post(self, event: VehicleEvent) -> None:
        self._events.append(event)

    def info(self, text: str) -> None:
        self.post(StatusText(SEVERITY_INFO, text))

    def drain(self) -> tuple[VehicleEvent, ...]:
        events, self._events = tuple(self._events), []
        return events
