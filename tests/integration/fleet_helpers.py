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


def scenario(**overrides):
    sc = load_scenario(None)
    sc = replace(sc, can_port_base=next(_port_bases), **overrides)
    return sc.validate()


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
