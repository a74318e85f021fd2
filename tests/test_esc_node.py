"""The simulated DroneCAN ESC node: command application, timeout, broadcast schedule."""

from __future__ import annotations

import pytest

from messages import dronecan as codec
from sitl.devices.esc import US_PER_S, EscNode, EscParams
from sitl.dynamics.thrusters import ThrusterBank, ThrusterParams

PHYSICS_DT_US = 10_000
ESC_NODE = 21


def make_node():
    bank = ThrusterBank(1, ThrusterParams(), PHYSICS_DT_US / US_PER_S)
    return EscNode(ESC_NODE, 0, 0, bank, EscParams()), bank


def raw_command_transfer(cmd, t_s):
    (frame,) = codec.encode_broadcast(codec.raw_command(cmd), codec.AUTOPILOT_NODE_ID, 0,
                                      codec.PRIORITY_RAW_COMMAND, t_s)
    return codec.TransferDecoder().feed(frame)


def run(node, bank, start_us, end_us):
    """Step node and bank like the world does; returns decoded broadcasts."""
    decoder = codec.TransferDecoder()
    out = []
    for t_us in range(start_us, end_us, PHYSICS_DT_US):
        for f in node.step(t_us, 0.0):
            d = decoder.feed(f)
            if d is not None:
                out.append(d)
        bank.step(t_us)
    return out


def test_raw_command_element_is_applied_as_percent():
    node, bank = make_node()
    node.on_transfer(0, raw_command_transfer([codec.RAW_COMMAND_MAX // 2, 0], 0.0))
    assert node.running and node.commands_applied == 1
    # after the thruster's pure delay, before the ESC's command timeout
    run(node, bank, 0, round((ThrusterParams().delay_s + EscParams().command_timeout_s) / 2 * US_PER_S))
    assert bank.commanded_percent[0, 0] == pytest.approx(50.0, abs=0.01)
    assert bank.rpm[0, 0] > 0.0


def test_other_transfers_and_short_commands_change_nothing():
    node, bank = make_node()
    (frame,) = codec.encode_broadcast(codec.node_status(uptime_sec=1, health=0, mode=0), 10, 0,
                                      codec.PRIORITY_NODE_STATUS, 0.0)
    node.on_transfer(0, codec.TransferDecoder().feed(frame))
    node2 = EscNode(22, 1, 0, bank, EscParams())
    node2.on_transfer(0, raw_command_transfer([100], 0.0))  # no element 1 for ESC index 1
    assert not node.running and not node2.running
    assert node.commands_applied == node2.commands_applied == 0


def test_no_command_for_the_timeout_stops_the_thruster():
    node, bank = make_node()
    node.on_transfer(0, raw_command_transfer([codec.RAW_COMMAND_MAX, 0], 0.0))
    timeout_us = round(EscParams().command_timeout_s * US_PER_S)
    run(node, bank, 0, timeout_us)
    assert node.running and bank.commanded_percent[0, 0] == pytest.approx(100.0)
    run(node, bank, timeout_us, timeout_us + PHYSICS_DT_US)
    assert not node.running and node.timeouts == 1
    assert node.stopped_at_us == timeout_us
    assert bank.commanded_percent[0, 0] == 0.0


def test_status_and_node_status_rates_and_next_event():
    node, bank = make_node()
    seconds = 5
    out = run(node, bank, 0, seconds * US_PER_S)
    names = [d.data_type_name for d in out]
    assert names.count("uavcan.equipment.esc.Status") == seconds * EscParams().status_rate_hz
    assert names.count("uavcan.protocol.NodeStatus") == seconds * EscParams().node_status_rate_hz
    assert all(d.source_node_id == ESC_NODE for d in out)
    # step() does nothing before next_event_us(): the world relies on this to skip it.
    t = node.next_event_us()
    assert t == seconds * US_PER_S
    assert node.step(t - PHYSICS_DT_US, 0.0) == []


def test_the_kept_due_time_is_always_the_next_event():
    node, bank = make_node()
    assert node.due_us == node.next_event_us()
    for t_us in range(0, 3 * US_PER_S, 10_000):
        if t_us % 50_000 == 0 and t_us < US_PER_S:   # commands for a second, then the timeout
            node.on_transfer(t_us, raw_command_transfer([4000, 4000], t_us / US_PER_S))
            assert node.due_us == node.next_event_us()
        if t_us >= node.due_us:
            node.step(t_us, 1.0)
        assert node.due_us == node.next_event_us()
    assert node.timeouts == 1
