"""The autopilot's own storage: the accepted mission and the cooperative start, kept across reboots.

ArduPilot keeps the last accepted mission in its storage (AP_Mission on the board's
EEPROM/FRAM, `eeprom.bin` in its SITL), so that a vehicle rebooted by its watchdog has its
mission again. This vehicle does the same with two files next to its parameter file
(``--params DIR/vehicle_<i>.param``):

    DIR/vehicle_<i>_mission.waypoints   the mission as last accepted (QGC WPL 110), written on
                                        every accepted upload; removed when the ground clears it
    DIR/vehicle_<i>_coop.txt            the accepted cooperative start (start time, u_L, comms
                                        mode, periodic rate), written when a start is accepted;
                                        removed when the mission is replaced, cleared or disarmed

Every write is atomic (messages.atomic_file: a temporary file, flushed and fsynced, then os.replace), so a SIGKILL at
any instant leaves the old file or the new one, never a part. A file that cannot be read back
(hand-edited, from another version) is ignored with a warning: a bad file never stops a boot.

Reads: the two files at boot (`load`). Writes: them, on the ground link's accepted commands.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

from autopilot.coop.session import CoopCommand
from messages.atomic_file import write_atomic
from messages.wpl import MissionItem, format_wpl, parse_wpl

log = logging.getLogger("autopilot.storage")

MISSION_SUFFIX = "_mission.waypoints"
COOP_SUFFIX = "_coop.txt"
#: The cooperative start file's keys, in CoopCommand's order.
COOP_KEYS = ("start_time_s", "formation_speed_per_s", "comms_mode", "periodic_rate_hz")


def format_coop(command: CoopCommand) -> str:
    values = (command.start_time_s, command.formation_speed_per_s, command.comms_mode, command.periodic_rate_hz)
    return "".join(f"{key} = {value!r}\n" for key, value in zip(COOP_KEYS, values, strict=True))


def parse_coop(text: str) -> CoopCommand:
    """The cooperative start of a file written by `format_coop`; ValueError says what is wrong."""
    found: dict[str, float] = {}
    for line_no, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, value = (part.strip() for part in line.partition("="))
        if not sep or key not in COOP_KEYS:
            raise ValueError(f"line {line_no}: expected one of {COOP_KEYS} = VALUE")
        found[key] = float(value)
        if not math.isfinite(found[key]):
            raise ValueError(f"line {line_no}: {key} is not finite")
    missing = [k for k in COOP_KEYS if k not in found]
    if missing:
        raise ValueError(f"missing {missing}")
    return CoopCommand(found["start_time_s"], found["formation_speed_per_s"], int(found["comms_mode"]),
                       found["periodic_rate_hz"])


@dataclass(frozen=True)
class Stored:
    """What the storage held at boot."""

    mission: list[MissionItem] | None
    coop: CoopCommand | None


class VehicleStorage:
    """The mission and cooperative start files of one vehicle (see the module docstring)."""

    def __init__(self, params_path: Path) -> None:
        stem = params_path.with_suffix("")
        self.mission_path = stem.with_name(stem.name + MISSION_SUFFIX)
        self.coop_path = stem.with_name(stem.name + COOP_SUFFIX)

    def save_mission(self, items: list[MissionItem]) -> None:
        """A newly accepted mission; the old cooperative start no longer applies to it."""
        self.clear_coop()
        if items:
            self.mission_path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(self.mission_path, format_wpl(items))
        else:
            self.mission_path.unlink(missing_ok=True)

    def save_coop(self, command: CoopCommand) -> None:
        self.coop_path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(self.coop_path, format_coop(command))

    def clear_coop(self) -> None:
        self.coop_path.unlink(missing_ok=True)

    def clear(self) -> None:
        """A fresh vehicle: nothing stored."""
        self.mission_path.unlink(missing_ok=True)
        self.clear_coop()

    def load(self) -> Stored:
        mission = self._read(self.mission_path, parse_wpl)
        coop = self._read(self.coop_path, parse_coop) if mission else None
        return Stored(mission or None, coop)

    @staticmethod
    def _read(path: Path, parse):
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except OSError as exc:
            log.warning("storage %s unreadable (%s): ignored", path, exc)
            return None
        try:
            return parse(text)
        except ValueError as exc:
            log.warning("storage %s malformed (%s): ignored", path, exc)
            return None
