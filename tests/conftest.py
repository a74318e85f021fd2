"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

from tests.can_world import bus_pair


@pytest.fixture
def buses(request: pytest.FixtureRequest):
    """An autopilot-side and a world-side bus of one virtual CAN bus, private to the test."""
    autopilot_bus, world_bus = bus_pair("virtual", request.node.nodeid)
    yield autopilot_bus, world_bus
    autopilot_bus.shutdown()
    world_bus.shutdown()
