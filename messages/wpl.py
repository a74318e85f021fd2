"""QGC WPL 110 mission files, as the vehicle, the ground tool and the launcher read and write them.

Reads: QGC WPL 110 text (the format of MAVProxy ``wp load``/``wp save`` and QGroundControl's
legacy export): a header line ``QGC WPL 110``, then one tab-separated line per item,
``index current frame command param1 param2 param3 param4 x y z autocontinue``.  Blank lines
and lines starting with ``#`` (MAVProxy's comments) are skipped.
Writes: the same text, floats in shortest round-trip form so that nothing is lost.

A :class:`MissionItem` is one line of the file and one MISSION_ITEM of the MAVLink mission
protocol: x and y are latitude and longitude in degrees for the global frames (the file
carries degrees for the _INT frames too; degE7 is only the wire encoding).  This module says
nothing of what the items mean to a vehicle: the autopilot's reading of them is
autopilot.mission.waypoints, the ground planner's writing gcs_tools.survey.  Both follow
MAV_CMD_DO_CHANGE_SPEED's reserved speeds, declared here (SPEED_NO_CHANGE, SPEED_DEFAULT).

Parameters: none besides the function arguments.  Pure apart from read_wpl/write_wpl file IO.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from messages.atomic_file import write_atomic

WPL_HEADER = "QGC WPL 110"
_FIELDS_PER_LINE = 12

#: MAV_CMD_DO_CHANGE_SPEED: a speed (param2) or throttle (param3) of -1 means "no change",
#: a speed of -2 "back to the default speed", as MAVLink defines.
SPEED_NO_CHANGE = -1.0
SPEED_DEFAULT = -2.0


@dataclass(frozen=True)
class MissionItem:
    """One mission item, as in MAVLink MISSION_ITEM (x, y in degrees for global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def __post_init__(self) -> None:
        for name in ("seq", "frame", "command", "current", "autocontinue"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"MissionItem.{name} must be a non-negative int, got {value!r}")
        if self.current not in (0, 1) or self.autocontinue not in (0, 1):
            raise ValueError(f"item {self.seq}: current and autocontinue must be 0 or 1")


def _parse_int(text: str, line_no: int, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value.is_integer():
            raise ValueError(f"line {line_no}: {name} {text!r} is not an integer") from None
        return int(value)


def _parse_float(text: str, line_no: int, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"line {line_no}: {name} {text!r} is not a number") from None


def parse_wpl(text: str) -> list[MissionItem]:
    """Parse QGC WPL 110 text; ValueError with the line number on any malformed line."""
    items: list[MissionItem] = []
    header_seen = False
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not header_seen:
            if line != WPL_HEADER:
                raise ValueError(f"line {line_no}: expected header {WPL_HEADER!r}, got {line!r}")
            header_seen = True
            continue
        if not line or line.startswith("#"):
            continue
        f = line.split()
        if len(f) != _FIELDS_PER_LINE:
            raise ValueError(f"line {line_no}: expected {_FIELDS_PER_LINE} fields, "
                             f"got {len(f)}")
        seq = _parse_int(f[0], line_no, "index")
        if seq != len(items):
            raise ValueError(f"line {line_no}: index {seq} out of sequence, "
                             f"expected {len(items)}")
        ints = [_parse_int(f[i], line_no, name)
                for i, name in ((1, "current"), (2, "frame"), (3, "command"), (11, "autocontinue"))]
        floats = [_parse_float(f[i], line_no, f"field {i + 1}") for i in range(4, 11)]
        try:
            items.append(MissionItem(seq, ints[1], ints[2], ints[0], ints[3], *floats))
        except ValueError as exc:
            raise ValueError(f"line {line_no}: {exc}") from None
    if not header_seen:
        raise ValueError(f"line 1: empty file, expected header {WPL_HEADER!r}")
    return items


def read_wpl(path_or_text: str | os.PathLike[str]) -> list[MissionItem]:
    """Read a QGC WPL 110 file.

    A ``str`` that is blank, holds a newline or starts with ``QGC WPL`` is parsed as the
    file's content; any other ``str`` or ``PathLike`` is a file name.
    """
    if isinstance(path_or_text, str) and (
            not path_or_text.strip() or "\n" in path_or_text
            or path_or_text.lstrip().startswith("QGC WPL")):
        return parse_wpl(path_or_text)
    with open(path_or_text, encoding="utf-8") as fh:
        return parse_wpl(fh.read())


def _fmt_float(value: float) -> str:
    return repr(float(value))


def format_wpl(items: Sequence[MissionItem]) -> str:
    """QGC WPL 110 text for items (which must be numbered 0, 1, 2, ...)."""
    lines = [WPL_HEADER]
    for k, it in enumerate(items):
        if it.seq != k:
            raise ValueError(f"item at position {k} has seq {it.seq}: items must be sequential")
        lines.append("\t".join([
            str(it.seq), str(it.current), str(it.frame), str(it.command),
            *(_fmt_float(v) for v in (it.param1, it.param2, it.param3, it.param4,
                                      it.x, it.y, it.z)),
            str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def write_wpl(items: Sequence[MissionItem], path: str | os.PathLike[str]) -> None:
    """Write items to ``path`` as a QGC WPL 110 file, atomically (the old file or the new one)."""
    write_atomic(path, format_wpl(items))
