"""messages.units and messages.ports: the conversion factors and the loopback port plan."""

from __future__ import annotations

import random

import pytest

from messages import ports, units
from sitl.scenario import Scenario

MAX_VEHICLES = 255
SAMPLES = 1000


def test_time_factors_are_exact_integers_that_compose() -> None:
    for factor in (units.US_PER_S, units.US_PER_MS, units.MS_PER_S):
        assert isinstance(factor, int)
    assert units.US_PER_MS * units.MS_PER_S == units.US_PER_S


def test_integer_deg_e7_gives_the_same_wire_integers_as_the_float_scale() -> None:
    # The ground tool and the mission server scaled by the float 1e7; the shared integer
    # factor must give the same MISSION_ITEM_INT integers and the same degrees back.
    rng = random.Random(3)
    for _ in range(SAMPLES):
        lat_deg = rng.uniform(-90.0, 90.0)
        assert round(lat_deg * units.DEG_E7_PER_DEG) == round(lat_deg * 1e7)
        lat_e7 = rng.randint(-900_000_000, 900_000_000)
        assert lat_e7 / units.DEG_E7_PER_DEG == lat_e7 / 1e7


def test_vehicle_ports_are_base_plus_id() -> None:
    assert ports.mavlink_port(1) == ports.MAVLINK_PORT_BASE + 1
    assert ports.can_port(3) == ports.CAN_PORT_BASE + 3
    assert ports.mavlink_port(2, base=15000) == 15002


@pytest.mark.parametrize("call", [lambda: ports.mavlink_port(1, base=ports.PORT_MAX),
                                  lambda: ports.can_port(-1, base=0)])
def test_a_port_off_the_udp_range_is_refused(call) -> None:
    with pytest.raises(ValueError, match="not a UDP port"):
        call()


def test_the_default_plan_fits_a_full_fleet_without_overlaps() -> None:
    mavlink = {ports.mavlink_port(i) for i in range(1, MAX_VEHICLES + 1)}
    can = {ports.can_port(i) for i in range(1, MAX_VEHICLES + 1)}
    assert not mavlink & can and ports.GCS_PORT not in mavlink | can
    assert min(mavlink | can | {ports.GCS_PORT}) >= ports.UNPRIVILEGED_PORT_MIN
    assert ports.LOOPBACK_HOST == "127.0.0.1"
    # The ground stations' own default (QGroundControl, MAVProxy), and the documented base.
    assert (ports.GCS_PORT, ports.MAVLINK_PORT_BASE) == (14550, 14600)


def test_the_scenario_defaults_are_the_port_plan() -> None:
    sc = Scenario()
    assert (sc.mavlink_port_base, sc.can_port_base, sc.gcs_port) == (
        ports.MAVLINK_PORT_BASE, ports.CAN_PORT_BASE, ports.GCS_PORT)
