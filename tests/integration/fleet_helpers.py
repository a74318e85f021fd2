"""Helpers for the multi-process fleet tests: unique CAN ports and small scenarios."""

from __future__ import annotations

import csv
import itertools
import os
from dataclasses import replace
from pathlib import Path

from sitl.scenario import load_scenario

# Each fleet run in the test session gets its own CAN port range, so that runs (and
# concurrently running test sessions) never hear each other's buses.
_port_bases = itertools.count(44000 + (os.getpid() % 50) * 300, 20)
#: a fleet's MAVLink ports sit this far below its CAN ports, clear of the demo's 14600 + i
MAVLINK_BELOW_CAN_PORTS = 20000


def scenario(**overrides):
    """The demo scenario on ports of its own, with no telemetry copy to the shared port 14550."""
    sc = load_scenario(None)
    base = next(_port_bases)
    ports = dict(can_port_base=base, mavlink_port_base=base - MAVLINK_BELOW_CAN_PORTS, gcs_port=0)
    ports.update(overrides)
    return replace(sc, **ports).validate()


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
