"""A fleet run folder, read once: report.json and the CSV logs as columns of numbers.

Reads:   a run folder written by ``python -m sitl.fleet`` (report.json, fleet.csv,
         vehicle_<i>.csv, vehicle_<i>_coord.csv, vehicle_<i>_transfers.csv, acoustic.csv,
         optical.csv, missions/vehicle_<i>.waypoints) and its baseline twins under
         ``twins/<name>/`` (each a complete run folder of its own).
Writes:  nothing.
Params:  none.

A CSV is loaded as a dict of column name -> numpy array: numeric columns as float (an
empty cell is NaN), the named text columns (``TEXT_COLUMNS``) as arrays of str. A missing
file reads as an empty table, so a run without the optical link (or without acoustic
traffic) still makes a report; the tables say "no data" instead.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPORT_JSON = "report.json"
TWINS_DIR = "twins"
#: The baselines the main run is compared with: rough alignment, and periodic acoustics.
TWIN_NAMES = ("rough", "periodic")
#: Columns kept as text: pair keys ("1-2"), event names, file names, frame bytes.
TEXT_COLUMNS = frozenset(("pair", "event", "file", "frame_hex"))
_VEHICLE_CSV = re.compile(r"^vehicle_(\d+)\.csv$")

Table = dict[str, np.ndarray]


class RunFolderError(Exception):
    """The folder is not a run folder (missing, or no readable report.json)."""


def read_table(path: Path) -> Table:
    """The CSV at ``path`` as columns; {} when the file does not exist or has no header."""
    if not path.is_file():
        return {}
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return {}
        rows = [r for r in reader if len(r) == len(header)]
    columns = list(zip(*rows, strict=True)) if rows else [() for _ in header]
    table: Table = {}
    for name, cells in zip(header, columns, strict=True):
        if name in TEXT_COLUMNS:
            table[name] = np.array(cells, dtype=str)
        else:
            table[name] = _numbers(cells)
    return table


def _numbers(cells: tuple[str, ...]) -> np.ndarray:
    try:
        # numpy parses a column of plain numbers (and "inf", "nan") in one pass ...
        return np.array(cells, dtype=float)
    except ValueError:
        # ... and a column with an empty or unparsable cell goes cell by cell.
        return np.array([_number(c) for c in cells], dtype=float)


def _number(cell: str) -> float:
    # Empty cells (no light, no autopilot yet) and the trigger's "inf" both parse.
    if not cell:
        return float("nan")
    try:
        return float(cell)
    except ValueError:
        return float("nan")


def n_rows(table: Table) -> int:
    return len(next(iter(table.values()))) if table else 0


@dataclass
class RunFolder:
    """One run folder; CSVs load on first use and stay cached."""

    path: Path
    report: dict
    _cache: dict[str, Table] = field(default_factory=dict, repr=False)

    @property
    def vehicle_ids(self) -> list[int]:
        ids = {int(k) for k in self.report.get("vehicles", {})}
        if not ids:
            ids = {int(m.group(1)) for p in self.path.iterdir() if (m := _VEHICLE_CSV.match(p.name))}
        return sorted(ids)

    def table(self, name: str) -> Table:
        if name not in self._cache:
            self._cache[name] = read_table(self.path / name)
        return self._cache[name]

    def vehicle(self, vid: int) -> Table:
        return self.table(f"vehicle_{vid}.csv")

    def coord(self, vid: int) -> Table:
        return self.table(f"vehicle_{vid}_coord.csv")

    def transfers(self, vid: int) -> Table:
        return self.table(f"vehicle_{vid}_transfers.csv")

    def acoustic(self) -> Table:
        return self.table("acoustic.csv")

    def optical(self) -> Table:
        return self.table("optical.csv")

    def fleet(self) -> Table:
        return self.table("fleet.csv")

    def mission_file(self, vid: int) -> Path:
        return self.path / "missions" / f"vehicle_{vid}.waypoints"


def load_run(path: str | Path) -> RunFolder:
    """The run folder at ``path``; RunFolderError if it is none."""
    folder = Path(path)
    if not folder.is_dir():
        raise RunFolderError(f"no such run folder: {folder}")
    report_path = folder / REPORT_JSON
    if not report_path.is_file():
        raise RunFolderError(f"{folder} has no {REPORT_JSON} (is the run finished?)")
    try:
        report = json.loads(report_path.read_text())
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"cannot read {report_path}: {exc}") from None
    if not isinstance(report, dict):
        raise RunFolderError(f"{report_path} does not hold a JSON object")
    return RunFolder(folder, report)


def load_twins(run: RunFolder) -> dict[str, RunFolder | None]:
    """Each baseline twin under ``twins/``; None for one that is absent or unfinished."""
    twins: dict[str, RunFolder | None] = {}
    for name in TWIN_NAMES:
        try:
            twins[name] = load_run(run.path / TWINS_DIR / name)
        except RunFolderError:
            twins[name] = None
    return twins
