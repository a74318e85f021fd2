"""Parameter files, as the vehicle and the ground tool read and write them: two text formats.

* The MAVProxy ``.param`` file: one ``NAME VALUE`` (or ``NAME,VALUE``) per line, ``#``
  comments.  The autopilot persists its parameters in it, the ground tool's ``param save`` and
  ``param get`` write it and its ``param load`` reads it, and MAVProxy's ``param load`` reads
  what either wrote.  Values are written with 9 significant digits, enough for any float32.
* QGroundControl's "Save to file" format: ``#`` comment lines, then one tab-separated row per
  parameter, ``vehicle-id component-id name value MAV_PARAM_TYPE``.  Integer types are written
  as integers (as QGC does), the others in shortest round-trip form.

Reads: the files named by the caller. Writes: text returned to the caller, who writes it.
Parameters: none. A malformed line is a ValueError naming the file and the line.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from messages.dialect import load

_mav = load()

#: Width of the name column of a `.param` file, characters: as wide as the longest MAVLink
#: parameter name (param_id is char[16]), so that the values line up.
PARAM_NAME_COLUMN_CHARS = 16

QGC_HEADER = "# Vehicle-Id\tComponent-Id\tName\tValue\tType\n"
QGC_FIELDS = 5
#: MAV_PARAM_TYPE values that QGC writes as integers.
QGC_INTEGER_TYPES = frozenset((
    _mav.MAV_PARAM_TYPE_UINT8, _mav.MAV_PARAM_TYPE_INT8,
    _mav.MAV_PARAM_TYPE_UINT16, _mav.MAV_PARAM_TYPE_INT16,
    _mav.MAV_PARAM_TYPE_UINT32, _mav.MAV_PARAM_TYPE_INT32,
    _mav.MAV_PARAM_TYPE_UINT64, _mav.MAV_PARAM_TYPE_INT64,
))


# --------------------------------------------------------------------------- MAVProxy .param


def read_param_file(path: Path) -> list[tuple[str, float]]:
    """Parse a MAVProxy/QGC-style `.param` file: "NAME VALUE" or "NAME,VALUE" lines, '#' comments."""
    out: list[tuple[str, float]] = []
    for lineno, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.replace(",", " ").split()
        if len(fields) < 2:
            raise ValueError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw!r}")
        try:
            out.append((fields[0], float(fields[1])))
        except ValueError:
            raise ValueError(f"{path}:{lineno}: {fields[1]!r} is not a number") from None
    return out


def format_param_file(values: Iterable[tuple[str, float]]) -> str:
    """The text of a `.param` file holding ``values``, one "NAME VALUE" line each."""
    return "".join(f"{name:<{PARAM_NAME_COLUMN_CHARS}} {value:.9g}\n" for name, value in values)


# --------------------------------------------------------------------------- QGC parameter files


@dataclass(frozen=True)
class QgcParamRow:
    system_id: int
    component_id: int
    name: str
    value: float
    param_type: int


def format_qgc_param_rows(rows: Iterable[QgcParamRow], system_id: int) -> str:
    """The text of a QGC parameter file of vehicle ``system_id`` holding ``rows``."""
    lines = [f"# Onboard parameters for Vehicle {system_id}\n", "#\n", "# Stack: MEDUSA\n", "#\n", QGC_HEADER]
    for row in rows:
        # repr round-trips a float exactly; integers are written as integers, as QGC does.
        text = str(int(row.value)) if row.param_type in QGC_INTEGER_TYPES else repr(float(row.value))
        lines.append(f"{row.system_id}\t{row.component_id}\t{row.name}\t{text}\t{row.param_type}\n")
    return "".join(lines)


def read_qgc_param_file(path: Path) -> list[QgcParamRow]:
    """Parse a QGC parameter file; raises ValueError naming the line of a malformed row."""
    path = Path(path)
    rows: list[QgcParamRow] = []
    for lineno, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        fields = [f.strip() for f in fields]
        if len(fields) != QGC_FIELDS:
            raise ValueError(f"{path}:{lineno}: expected {QGC_FIELDS} tab-separated fields, got {raw!r}")
        sysid, compid, name, value, ptype = fields
        try:
            row = QgcParamRow(int(sysid), int(compid), name, float(value), int(ptype))
        except ValueError:
            raise ValueError(f"{path}:{lineno}: bad number in {raw!r}") from None
        rows.append(row)
    return rows
