"""Helpers for the multi-process fleet tests: unique CAN ports and small scenarios."""

from __future__ import annotations

import csv
import itertools
import os
from dataclasses import replace
from pathlib import Path

from messages.ports import mavlink_port
from sitl.scenario import load_scenario

# Each fleet run in the test session gets its own CAN port range, so that runs (and
# concurrently running test sessions) never hear each other's buses.
_port_bases = itertools.count(44000 + (os.getpid() % 50) * 300, 20)
#: a fleet's MAVLink ports sit this far below its CAN ports, clear of the demo's 14600 + i
MAVLINK_BELOW_CAN_PORTS = 20000


def scenario(**overrides):
    """The demo scenario on ports of its own, with no telemetry copy to the shared port 14550.

    ``vehicles`` goes to load_scenario, so that a large fleet gets the formation the launcher
    fits to it (sitl.formation_fit), as on the command line."""
    sc = load_scenario(None, vehicles=overrides.pop("vehicles", None))
    base = next(_port_bases)
    ports = dict(can_port_base=base, mavlink_port_base=base - MAVLINK_BELOW_CAN_PORTS, gcs_port=0)
    ports.update(overrides)
    return replace(sc, **ports).validate()


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


class BackgroundFleet:
    """A fleet running in a thread while a test talks to it as a ground station.

    The world is paced at ``speedup`` so that wall-clock ground tools keep up; the test
    ends the run with ``stop()`` (or leaving the ``with`` block), which leaves nothing
    running. ``report`` holds the run's report afterwards.
    """

    def __init__(self, sc, out_dir: Path) -> None:
        from sitl.fleet import Fleet

        self.fleet = Fleet(sc, out_dir, quiet=True)
        self.scenario = sc
        self.out_dir = out_dir
        self.report: dict | None = None
        self.error: BaseException | None = None
        self._thread = None

    def __enter__(self) -> BackgroundFleet:
        import threading

        self.fleet.start()
        self._thread = threading.Thread(target=self._run, name="fleet", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.fleet.run()
        except BaseException as exc:  # reported by stop()
            self.error = exc

    def stop(self) -> dict:
        if self._thread is not None:
            self.fleet.world.stop_requested = True
            self._thread.join()
            self._thread = None
            try:
                self.report = self.fleet.report()
            finally:
                self.fleet.close()
        if self.error is not None:
            raise self.error
        return self.report

    def __exit__(self, *exc) -> None:
        self.stop()

    def port(self, vehicle_id: int) -> int:
        return mavlink_port(vehicle_id, self.scenario.mavlink_port_base)
