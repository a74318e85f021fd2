"""The world serves its autopilots in vehicle order, whatever order they said HELLO in.

The fleet attaches each autopilot when it connects, and which of them connects first is a
race of the host's scheduler. The acoustic log is written in the order the world collects
the vehicles' DONEs, so two runs of one seed gave the same frames at the same times in a
different order when their HELLOs raced differently.
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import can

from messages import lockstep as ls
from sitl.scenario import Scenario
from sitl.world import AutopilotEndpoint, World
from tests.test_optical_network import side_by_side

N_VEHICLES = 3
#: the autopilots' tick period, us (20 Hz, the firmware's loop rate)
TICK_PERIOD_US = 50_000
#: physics steps run: several ticks of every vehicle
STEPS = 200


class QuietBus:
    """A vehicle's CAN bus on which the autopilot sends nothing."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def drain(self) -> list[can.Message]:
        return []

    def recv_until(self, sender_id: int, count: int, timeout_s: float) -> list[can.Message]:
        return []


class ChattyLink:
    """An autopilot's lockstep socket whose DONE hands its modem one frame naming the vehicle."""

    def __init__(self, vehicle_index: int) -> None:
        self.vehicle_index = vehicle_index
        self.endpoint: AutopilotEndpoint | None = None

    def send(self, frame: bytes) -> None:
        pass

    def recv(self) -> ls.Done:
        assert self.endpoint is not None
        return ls.Done(self.endpoint.seq, 0, ls.Belief(), modem_tx=(bytes([self.vehicle_index]) * 8,))


def _run(tmp_path: Path, hello_order: list[int]) -> list[tuple[str, str]]:
    scenario = replace(Scenario(vehicles=N_VEHICLES, seed=4), no_mission=True).validate()
    log_path = tmp_path / f"acoustic_{'_'.join(map(str, hello_order))}.csv"
    world = World(scenario, side_by_side(N_VEHICLES), [QuietBus() for _ in range(N_VEHICLES)],
                  acoustic_log_path=log_path)
    for index in hello_order:
        link = ChattyLink(index)
        link.endpoint = AutopilotEndpoint(index, index + 1, link, 0, TICK_PERIOD_US)
        world.attach(link.endpoint)
    for _ in range(STEPS):
        world.step()
    world.finish()
    world.acoustic.close()
    with open(log_path) as fh:
        return [(row["t_s"], row["vehicle"]) for row in csv.DictReader(fh) if row["event"] in ("tx", "refused")]


def test_the_acoustic_log_is_the_same_whichever_autopilot_said_hello_first(tmp_path: Path) -> None:
    in_order = _run(tmp_path, [0, 1, 2])
    assert len({vehicle for _, vehicle in in_order}) == N_VEHICLES   # every vehicle handed frames over
    assert _run(tmp_path, [2, 0, 1]) == in_order
    assert _run(tmp_path, [1, 2, 0]) == in_order


def test_frames_handed_over_at_one_instant_are_logged_in_vehicle_order(tmp_path: Path) -> None:
    by_instant: dict[str, list[str]] = {}
    for t_s, vehicle in _run(tmp_path, [2, 1, 0]):
        by_instant.setdefault(t_s, []).append(vehicle)
    shared = [vehicles for vehicles in by_instant.values() if len(vehicles) > 1]
    assert shared, "no two vehicles handed frames over at one instant"
    assert all(vehicles == sorted(vehicles, key=int) for vehicles in shared)
