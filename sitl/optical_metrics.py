"""How well the optical pairs align and how much bulk data they move: report.json's ``optical``.

Reads:   the rows of ``optical.csv`` (``OpticalRow``: one per pair i < j and log instant,
         truth beside what the two autopilots report), the optical range, and each
         vehicle's last belief record (its bulk-transfer counters).
Writes:  nothing; ``optical_report`` returns the dict that report.json holds under
         ``optical``.
Params:  ``range_m``: the pair is "within the optical range" at or below it (the world passes
         the link's boresight closing range, ``sitl.optical.link_budget.closing_range_m``).

Definitions, per pair "i-j" (vehicle ids, i < j), over the pair's rows in time order, each
row standing for the time until the pair's next row (the last row for none):

- scheduled: each end reports the other as its optical partner;
- in range: scheduled and the true range between the heads at or below ``range_m``;
- ``in_range_s``: time in range;
- ``link_up_s``: time in range with the link up (each end decoded a frame from the other
  within the world's window), so that ``uptime_percent`` = 100 link_up_s / in_range_s is
  at most 100 (None when the pair was never in range); ``link_up_total_s`` is the time up
  whatever the schedule and range;
- ``misalignment_rms_deg``: over the in-range time, the RMS of both heads' true pointing
  errors against the true bearing to each other, sqrt(mean((d_i^2 + d_j^2) / 2)) (None
  when never in range);
- ``locks``: how many times the pair became locked, both ends scheduled with each other
  and reporting MEDUSA_ALIGN_STATE_LOCKED (a rising edge of that), and ``first_lock_s`` the
  simulated time of the first (None if never).

``bulk`` sums each vehicle's counters of what it pulled from its partners (files completed,
bytes delivered, corrupted and lost, resumes), and ``goodput_bit_s`` is 8 bytes_delivered
over the pairs' summed ``link_up_total_s`` (None if no link was ever up).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from messages import lockstep as ls
from messages.medusa_dialect import MEDUSA_ALIGN_STATE_LOCKED
from messages.units import BITS_PER_BYTE

PERCENT = 100.0
BULK_COUNTERS = ("files_completed", "bytes_delivered", "bytes_corrupted", "bytes_lost", "resumes")


@dataclass(frozen=True, slots=True)
class OpticalRow:
    """One pair at one instant. Vehicle ids (1-based), i < j; angles in degrees."""

    t_s: float
    vehicle_i: int
    vehicle_j: int
    range_m: float                 # true range between the two heads
    misalign_i_deg: float          # head i's beam axis minus the true bearing from i to j
    misalign_j_deg: float
    power_i_dbm: float | None      # true power on i's detector from j's LED (None: no light)
    power_j_dbm: float | None
    align_state_i: int | None      # as vehicle i's autopilot reports it (None: no autopilot)
    partner_i: int | None
    align_state_j: int | None
    partner_j: int | None
    rx_i_from_j: bool              # i decoded a frame from j within the link-up window
    rx_j_from_i: bool

    @property
    def pair(self) -> str:
        return pair_key(self.vehicle_i, self.vehicle_j)

    @property
    def link_up(self) -> bool:
        return self.rx_i_from_j and self.rx_j_from_i

    @property
    def scheduled(self) -> bool:
        return self.partner_i == self.vehicle_j and self.partner_j == self.vehicle_i

    @property
    def locked(self) -> bool:
        return (self.scheduled and self.align_state_i == MEDUSA_ALIGN_STATE_LOCKED
                and self.align_state_j == MEDUSA_ALIGN_STATE_LOCKED)


def pair_key(vehicle_i: int, vehicle_j: int) -> str:
    low, high = sorted((vehicle_i, vehicle_j))
    return f"{low}-{high}"


def pair_metrics(rows: Sequence[OpticalRow], range_m: float) -> dict:
    """The metrics of one pair from its rows in time order (see the module docstring)."""
    in_range_s = 0.0
    link_up_s = 0.0
    link_up_total_s = 0.0
    sum_sq_deg2_s = 0.0
    locks = 0
    first_lock_s: float | None = None
    was_locked = False
    for k, row in enumerate(rows):
        dt_s = rows[k + 1].t_s - row.t_s if k + 1 < len(rows) else 0.0
        if row.link_up:
            link_up_total_s += dt_s
        if row.scheduled and row.range_m <= range_m:
            in_range_s += dt_s
            sum_sq_deg2_s += 0.5 * (row.misalign_i_deg ** 2 + row.misalign_j_deg ** 2) * dt_s
            if row.link_up:
                link_up_s += dt_s
        locked = row.locked
        if locked and not was_locked:
            locks += 1
            if first_lock_s is None:
                first_lock_s = row.t_s
        was_locked = locked
    return {
        "in_range_s": in_range_s,
        "link_up_s": link_up_s,
        "link_up_total_s": link_up_total_s,
        "uptime_percent": PERCENT * link_up_s / in_range_s if in_range_s > 0.0 else None,
        "misalignment_rms_deg": math.sqrt(sum_sq_deg2_s / in_range_s) if in_range_s > 0.0 else None,
        "locks": locks,
        "first_lock_s": first_lock_s,
    }


def pairs_metrics(rows: Iterable[OpticalRow], range_m: float) -> dict[str, dict]:
    """``optical.pairs``: every pair present in ``rows``, keyed "i-j"."""
    by_pair: dict[str, list[OpticalRow]] = defaultdict(list)
    for row in rows:
        by_pair[row.pair].append(row)
    return {key: pair_metrics(sorted(pair_rows, key=lambda r: r.t_s), range_m)
            for key, pair_rows in sorted(by_pair.items())}


def bulk_metrics(beliefs: Iterable[ls.Belief], link_up_s: float) -> dict:
    """``optical.bulk``: the vehicles' counters summed, and the goodput while up."""
    totals = dict.fromkeys(BULK_COUNTERS, 0)
    for belief in beliefs:
        for name in BULK_COUNTERS:
            totals[name] += getattr(belief, name)
    goodput = (BITS_PER_BYTE * totals["bytes_delivered"] / link_up_s) if link_up_s > 0.0 else None
    return {**totals, "goodput_bit_s": goodput}


def optical_report(rows: Sequence[OpticalRow], range_m: float, beliefs: Iterable[ls.Belief]) -> dict:
    """report.json's ``optical``: the range used, ``pairs`` and ``bulk``."""
    pairs = pairs_metrics(rows, range_m)
    total_up_s = sum(p["link_up_total_s"] for p in pairs.values())
    return {"range_m": range_m, "pairs": pairs, "bulk": bulk_metrics(beliefs, total_up_s)}
