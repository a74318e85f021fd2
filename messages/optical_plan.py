"""The optical schedule file, ``upload/optical_plan.txt``: whom a vehicle's optical head serves when.

Reads: the plan's text (:func:`parse_optical_plan`, :func:`read_optical_plan`). Writes: the
same text (:func:`format_optical_plan`, :func:`write_optical_plan`). The ground tool and the
launcher write it, the vehicle reads it; this module depends on no part of the stack.

Format: one entry per line, ``partner <j> legs <a>-<b>``, meaning: while this vehicle is on
legs a..b of its own mission (leg k runs from waypoint k to waypoint k+1, 0-based, as its
mission manager counts progress), its optical partner is vehicle j (a MAVLink system id,
1..255). ``#`` starts a comment, to the end of the line; blank lines are skipped. A leg no
line names has no partner (the head is parked). Two lines that name the same leg, a range
that runs backwards, a partner that is the vehicle itself (when the reader says which
vehicle it is) or anything else are refused with :class:`OpticalPlanError`, naming the line.

Default rule (:func:`default_plan`): a lawnmower's legs alternate lane, crossing, lane, ...;
leg k belongs to lane k // 2 (a crossing goes with the lane before it). On lane l the
optical pairs are (m, m + 1) for odd m when l is even, and for even m when l is odd. For
three vehicles, vehicle 2 serves vehicle 1 on lanes 0, 2, 4, ... and vehicle 3 on lanes
1, 3, 5, ..., and each outer vehicle has its partner on every other lane.

Parameters: none besides the function arguments. Pure apart from the two file functions.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

from messages.atomic_file import write_atomic

COMMENT = "#"
PARTNER_KEYWORD = "partner"
LEGS_KEYWORD = "legs"
RANGE_SEPARATOR = "-"
#: MAVLink system ids of vehicles (0 is the broadcast address, not a vehicle).
MIN_VEHICLE_ID = 1
MAX_VEHICLE_ID = 255
#: Legs of one lawnmower lane: the lane itself and the crossing after it.
LEGS_PER_LANE = 2
_WORDS_PER_LINE = 4


class OpticalPlanError(ValueError):
    """An optical plan that cannot be used; the message names the line and says why."""


class PlanEntry(NamedTuple):
    """While on legs first_leg..last_leg (inclusive, 0-based) the optical partner is ``partner``."""

    partner: int
    first_leg: int
    last_leg: int


def _integer(word: str, what: str, line_no: int, line: str) -> int:
    if not (word.isascii() and word.isdigit()):   # ASCII digits only: no sign, no float
        raise OpticalPlanError(f"line {line_no}: {what} {word!r} is not a whole number: {line!r}")
    return int(word)


def _parse_line(line_no: int, raw: str) -> PlanEntry | None:
    text = raw.split(COMMENT, 1)[0].strip()
    if not text:
        return None
    words = text.split()
    expected = f"'{PARTNER_KEYWORD} <j> {LEGS_KEYWORD} <a>{RANGE_SEPARATOR}<b>'"
    if len(words) != _WORDS_PER_LINE or words[0] != PARTNER_KEYWORD or words[2] != LEGS_KEYWORD:
        raise OpticalPlanError(f"line {line_no}: expected {expected}, got {raw.strip()!r}")
    partner = _integer(words[1], "partner", line_no, raw.strip())
    if not MIN_VEHICLE_ID <= partner <= MAX_VEHICLE_ID:
        raise OpticalPlanError(f"line {line_no}: partner {partner} is not a vehicle id "
                               f"{MIN_VEHICLE_ID}..{MAX_VEHICLE_ID}: {raw.strip()!r}")
    first, sep, last = words[3].partition(RANGE_SEPARATOR)
    if not sep:
        raise OpticalPlanError(f"line {line_no}: legs {words[3]!r} is not a range "
                               f"<a>{RANGE_SEPARATOR}<b>: {raw.strip()!r}")
    first_leg = _integer(first, "first leg", line_no, raw.strip())
    last_leg = _integer(last, "last leg", line_no, raw.strip())
    if last_leg < first_leg:
        raise OpticalPlanError(f"line {line_no}: legs {first_leg}-{last_leg} run backwards: {raw.strip()!r}")
    return PlanEntry(partner, first_leg, last_leg)


def parse_optical_plan(text: str, vehicle_id: int | None = None) -> list[PlanEntry]:
    """The entries of a plan, in file order. ``vehicle_id``: the reader, who cannot be its own
    partner. OpticalPlanError (naming the line) for anything that is not a valid plan."""
    lines: list[tuple[int, PlanEntry]] = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        entry = _parse_line(line_no, raw)
        if entry is None:
            continue
        if vehicle_id is not None and entry.partner == vehicle_id:
            raise OpticalPlanError(f"line {line_no}: vehicle {vehicle_id} cannot be its own optical partner")
        for other_line, other in lines:
            if entry.first_leg <= other.last_leg and other.first_leg <= entry.last_leg:
                raise OpticalPlanError(f"line {line_no}: legs {entry.first_leg}-{entry.last_leg} overlap "
                                       f"legs {other.first_leg}-{other.last_leg} of line {other_line}")
        lines.append((line_no, entry))
    entries = [entry for _, entry in lines]
    return entries


def partner_on_leg(entries: Iterable[PlanEntry], leg: int) -> int | None:
    """The partner scheduled for ``leg``, or None."""
    for entry in entries:
        if entry.first_leg <= leg <= entry.last_leg:
            return entry.partner
    return None


def format_optical_plan(entries: Iterable[Sequence[int]], comment: str = "") -> str:
    """The text of a plan (each entry (partner, first_leg, last_leg)); ``comment`` lines go
    first as ``#`` lines. The text parses back to the same entries (else OpticalPlanError)."""
    lines = [f"{COMMENT} {c}".rstrip() for c in comment.splitlines()] if comment else []
    for partner, first_leg, last_leg in entries:
        lines.append(f"{PARTNER_KEYWORD} {int(partner)} {LEGS_KEYWORD} {int(first_leg)}{RANGE_SEPARATOR}"
                     f"{int(last_leg)}")
    text = "\n".join(lines) + "\n"
    parse_optical_plan(text)   # never write a file the reader would refuse
    return text


def write_optical_plan(path: str | os.PathLike[str], entries: Iterable[Sequence[int]], comment: str = "") -> None:
    """Write a plan file (see format_optical_plan); the file is replaced in one step."""
    write_atomic(path, format_optical_plan(entries, comment))


def read_optical_plan(path: str | os.PathLike[str], vehicle_id: int | None = None) -> list[PlanEntry]:
    """The entries of a plan file; OpticalPlanError names the file and the line."""
    try:
        return parse_optical_plan(Path(path).read_text(), vehicle_id)
    except OpticalPlanError as exc:
        raise OpticalPlanError(f"{path}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise OpticalPlanError(f"{path}: not a text file ({exc.reason})") from None


def _partner_on_lane(vehicle_id: int, n_vehicles: int, lane: int) -> int | None:
    # Pairs (m, m + 1) start at odd m on even lanes and at even m on odd lanes.
    starts_pair = (vehicle_id % 2 == 1) == (lane % 2 == 0)
    partner = vehicle_id + 1 if starts_pair else vehicle_id - 1
    return partner if MIN_VEHICLE_ID <= partner <= n_vehicles else None


def default_plan(vehicle_id: int, n_vehicles: int, n_legs: int) -> list[PlanEntry]:
    """The default rule (module docstring) for vehicle ``vehicle_id`` of ``n_vehicles`` on a
    mission of ``n_legs`` legs, consecutive legs with one partner merged into one entry."""
    for name, value in (("vehicle_id", vehicle_id), ("n_vehicles", n_vehicles), ("n_legs", n_legs)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} must be an int, got {value!r}")
    if not MIN_VEHICLE_ID <= n_vehicles <= MAX_VEHICLE_ID:
        raise ValueError(f"n_vehicles must be {MIN_VEHICLE_ID}..{MAX_VEHICLE_ID}, got {n_vehicles}")
    if not MIN_VEHICLE_ID <= vehicle_id <= n_vehicles:
        raise ValueError(f"vehicle_id must be {MIN_VEHICLE_ID}..{n_vehicles}, got {vehicle_id}")
    if n_legs < 0:
        raise ValueError(f"n_legs must be >= 0, got {n_legs}")
    entries: list[PlanEntry] = []
    for leg in range(n_legs):
        partner = _partner_on_lane(vehicle_id, n_vehicles, leg // LEGS_PER_LANE)
        if partner is None:
            continue
        if entries and entries[-1].partner == partner and entries[-1].last_leg == leg - 1:
            entries[-1] = entries[-1]._replace(last_leg=leg)
        else:
            entries.append(PlanEntry(partner, leg, leg))
    return entries
