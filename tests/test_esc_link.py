"""The ESC link and the CAN bus port, over python-can's `virtual` bus and over `udp_loopback`.

One set of tests, every backend (as python-can's back2back tests run): the autopilot's
RawCommand reaches the world's ESC nodes with its values and simulated time, their status
comes back per ESC, the monitor finds an ESC that falls silent, and the bus port hands
every frame to every node attached to it.
"""

from __future__ import annotations

import pytest

from autopilot.links.esc_link import EscLink
from autopilot.params import ParamStore
from autopilot.subsystems.can_bus import CanBusPort
from autopilot.subsystems.esc import ESC_COUNT, EscOutput
from messages import dronecan as codec
from sitl.devices.esc import EscParams

from .can_world import BACKENDS, DELIVERY_GUARD_S, US_PER_S, CanWorld, bus_pair

NODE_ID = 10
STATUS_PERIOD_US = round(US_PER_S / EscParams().status_rate_hz)


@pytest.fixture(params=BACKENDS)
def buses(request: pytest.FixtureRequest):
    autopilot_bus, world_bus = bus_pair(request.param, request.node.nodeid)
    yield autopilot_bus, world_bus
    autopilot_bus.shutdown()
    world_bus.shutdown()


@pytest.fixture
def world(buses) -> CanWorld:
    return CanWorld(buses[1])


@pytest.fixture
def port(buses) -> CanBusPort:
    return CanBusPort(buses[0], DELIVERY_GUARD_S)


@pytest.fixture
def link(port: CanBusPort) -> EscLink:
    esc = EscLink(port.bus, NODE_ID)
    port.attach(esc)
    return esc


class Thrust:
    def __init__(self, raw: tuple[int, int]) -> None:
        self.raw = raw

    def raw_command(self) -> tuple[int, int]:
        return self.raw


def test_raw_command_reaches_both_escs_with_its_values_and_time(buses, world, link):
    link.send_raw_command([1200, -800], 1.25)
    world.step(1_250_000, buses[0])
    assert world.raw_commands == [(1.25, [1200, -800])]
    assert [esc.commands_applied for esc in world.escs] == [1, 1]


def test_consecutive_commands_arrive_in_order(buses, world, link):
    for k in range(5):
        link.send_raw_command([100 * k, -100 * k], k / 10)
    world.step(500_000, buses[0])
    assert [cmd for _, cmd in world.raw_commands] == [[100 * k, -100 * k] for k in range(5)]


def test_esc_status_is_kept_per_esc_with_simulated_time(buses, world, port, link):
    world.step(500_000, buses[0])
    port.on_tick(world.tick(1, 500_000))
    assert sorted(link.esc) == list(range(ESC_COUNT))
    for state in link.esc.values():
        assert state.t_s == 0.5
        assert state.voltage_V == pytest.approx(EscParams().bus_voltage_V)


def test_monitor_finds_a_silent_esc_after_its_timeout(buses, world, port, link):
    params = ParamStore(None, {})
    timeout_s = params["ESC_STATUS_TMO_S"]
    output = EscOutput(params, link, Thrust((0, 0)))
    output.monitor_task(0.0, 0.0)
    assert output.status().lost == (0, 1)  # nothing heard yet
    world.silent = {1}
    seq, t_us = 0, 0
    end_us = round(3 * timeout_s * US_PER_S)
    while t_us <= end_us:  # ESC 0 reports on time, ESC 1 never
        world.step(t_us, buses[0])
        seq += 1
        port.on_tick(world.tick(seq, t_us))
        output.monitor_task(t_us / US_PER_S, 0.0)
        assert output.status().lost == (1,)
        t_us += STATUS_PERIOD_US
    world.silent = {0, 1}
    last_heard_s = link.esc[0].t_s
    while t_us <= end_us + round(3 * timeout_s * US_PER_S):
        world.step(t_us, buses[0])
        seq += 1
        port.on_tick(world.tick(seq, t_us))
        output.monitor_task(t_us / US_PER_S, 0.0)
        overdue = t_us / US_PER_S - last_heard_s > timeout_s
        assert output.status().lost == ((0, 1) if overdue else (1,))
        t_us += STATUS_PERIOD_US
    assert output.status().lost == (0, 1)


def test_battery_from_the_status_of_the_escs(buses, world, port, link):
    output = EscOutput(ParamStore(None, {}), link, Thrust((0, 0)))
    assert output.status().battery_voltage_V is None
    world.step(0, buses[0])
    port.on_tick(world.tick(1, 0))
    status = output.status()
    assert status.battery_voltage_V == pytest.approx(EscParams().bus_voltage_V)
    assert status.battery_current_A == pytest.approx(sum(s.current_A for s in link.esc.values()))


def test_command_task_sends_the_thrust_source_command(buses, world, link):
    output = EscOutput(ParamStore(None, {}), link, Thrust((-3000, 4000)))
    output.command_task(2.0, 0.05)
    world.step(2_000_000, buses[0])
    assert world.raw_commands == [(2.0, [-3000, 4000])]


class Recorder:
    """A second CAN node of the autopilot (e.g. a pan actuator's link): sees every transfer."""

    def __init__(self, log: list, name: str) -> None:
        self.log = log
        self.name = name
        self.frames_sent = 0
        self.decoder = None

    def on_transfer(self, transfer) -> None:
        self.log.append((self.name, transfer.source_node_id, transfer.data_type_name))


def test_port_hands_every_transfer_to_every_node_in_attach_order(buses, world, port):
    log: list = []
    first, second = Recorder(log, "first"), Recorder(log, "second")
    port.attach(first)
    port.attach(second)
    assert first.decoder is second.decoder is port.decoder  # one decoder for the bus
    world.step(0, buses[0])
    port.on_tick(world.tick(1, 0))
    seen = [t for name, *t in log if name == "first"]
    assert seen and seen == [t for name, *t in log if name == "second"]
    assert [name for name, *_ in log] == ["first", "second"] * len(seen)
    assert set(codec.ESC_NODE_IDS) <= {node for node, _ in seen}


def test_tx_count_is_what_the_autopilot_put_on_the_bus(buses, port, link):
    for k in range(3):
        link.send_raw_command([k, k], k / 10)
    assert port.tx_count == link.frames_sent == 3
