"""Separation between the fleet's vehicles, from the truth: hull contacts and the closest approach.

Reads:  the world's true state of every vehicle (N, 6) [north, east, psi, u, v, r] of
        sitl.dynamics.medusa, at every physics step (``SeparationMonitor.update``).
Writes: contact events (a pair whose footprints start to overlap: time, pair, closing speed,
        centre distance), the minimum centre-to-centre distance over the run with its time
        and pair, and per-vehicle contact counts, for report.json; each event as a row of
        contacts.csv (CONTACT_CSV_COLUMNS, written by sitl.run_log).
Rate:   every physics step (100 Hz by default). At that rate a contact cannot be missed:
        two vehicles close at most at twice their top speed, about 2 x 1 m/s, so between two
        checks they move 2 cm towards each other, far less than the 1 m footprint, and no
        pair can pass through each other between two checks.
Params: messages.hull.HullParams (footprint length and beam; the margin is for plans, not
        for contacts: a contact is a true overlap of the footprints).

Cost.  Centre distances for every pair (the minimum is taken there), then the broad phase:
a pair whose centres are farther apart than twice the half diagonal cannot touch, and only
the pairs closer than that get the oriented-rectangle test (messages.hull). Up to
FLOAT_PATH_MAX_VEHICLES vehicles a loop over the pairs on Python floats; above that all pairs
at once in numpy, where numpy's fixed cost per call (about 1 us) is spread over many pairs.
Measured per check (10^5 calls, on the development machine shared with other work, so the
spread of two sessions is given): 3 vehicles 2.3-3.5 us with the pairs apart and 4.6-5.3 us
with all pairs within the broad phase (as in the paper's 1.2 m formation); 30 vehicles 14-15
us and 43-66 us. The numpy path at 3 vehicles took 17 and 49 us, the float path at 30
vehicles 130 and 170 us; the two cross near 10 vehicles. Against the world's whole step
(about 340 us in the demo, 730 us in the paper run with its optical link) that is about 1 %.

An event is the start of a contact; a contact that continues over many steps is one event,
and the same pair parting and touching again is a second one. The world has no contact
forces: overlapping hulls pass through each other, so the events are a verdict on the run,
not a change to it (unless the scenario's stop_on_contact ends the run).

Closing speed: the rate at which the centre distance shrinks, -(dv . dp) / |dp|, from the
world-frame velocities (u cos psi - v sin psi, u sin psi + v cos psi); the ocean current is
one velocity for the whole fleet, so it cancels in the difference and is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from messages.hull import HullParams, footprint_overlaps, footprints_overlap
from messages.units import US_PER_S
from sitl.dynamics import medusa

#: Up to this many vehicles a loop over the pairs on Python floats beats numpy's fixed cost
#: per call (measured: see the module docstring); above it, all pairs at once in numpy.
FLOAT_PATH_MAX_VEHICLES = 8
#: state columns north, east, psi: what the pair test reads
PSI_COLUMNS = medusa.PSI_RAD + 1

CONTACT_CSV_COLUMNS = ("t_s", "pair", "vehicle_i", "vehicle_j", "closing_speed_m_s", "separation_m")


def pair_label(vehicle_i: int, vehicle_j: int) -> str:
    """The report's name of a pair of vehicle ids, lower id first: "1-2"."""
    return f"{min(vehicle_i, vehicle_j)}-{max(vehicle_i, vehicle_j)}"


@dataclass(frozen=True)
class ContactEvent:
    """Two hulls start to overlap: at t_us, vehicles (ids, i < j) closing at closing_speed_m_s."""

    t_us: int
    vehicle_i: int
    vehicle_j: int
    closing_speed_m_s: float   # positive when closing
    separation_m: float        # centre-to-centre distance at t_us

    @property
    def t_s(self) -> float:
        return self.t_us / US_PER_S

    @property
    def pair(self) -> str:
        return pair_label(self.vehicle_i, self.vehicle_j)

    def csv_row(self) -> tuple[str, ...]:
        # Fixed precision, so that the same run gives the same file byte for byte.
        return (f"{self.t_s:.2f}", self.pair, str(self.vehicle_i), str(self.vehicle_j),
                f"{self.closing_speed_m_s:.4f}", f"{self.separation_m:.4f}")


class SeparationMonitor:
    """Hull contacts and the closest approach of a fleet of ``n`` vehicles of one hull."""

    def __init__(self, n: int, hull: HullParams) -> None:
        self.n = n
        self.hull = hull
        self._i, self._j = np.triu_indices(n, k=1)
        self._pairs = list(zip(self._i.tolist(), self._j.tolist(), strict=True))
        self._float_path = n <= FLOAT_PATH_MAX_VEHICLES
        self._half_length_m = 0.5 * hull.length_m
        self._half_beam_m = 0.5 * hull.beam_m
        self._broad_m2 = (2.0 * hull.half_diagonal_m) ** 2
        self._contact_pairs: set[int] = set()   # pairs (by index) in contact at the last check
        self._min_m2 = math.inf
        self.min_separation_m: float | None = None
        self.min_separation_t_us: int | None = None
        self.min_separation_pair: tuple[int, int] | None = None   # vehicle ids, i < j
        self.events: list[ContactEvent] = []
        self.contacts_per_vehicle = [0] * n

    def update(self, t_us: int, state: np.ndarray) -> list[ContactEvent]:
        """Check the fleet's true state at t_us; the contacts that start now (in pair order)."""
        if not self._pairs:
            return []
        if self._float_path:
            closest, d2_min, touching = self._pairs_float(state)
        else:
            closest, d2_min, touching = self._pairs_numpy(state)
        if d2_min < self._min_m2:
            self._min_m2 = d2_min
            self.min_separation_m = math.sqrt(d2_min)
            self.min_separation_t_us = t_us
            i, j = self._pairs[closest]
            self.min_separation_pair = (i + 1, j + 1)
        if not touching and not self._contact_pairs:
            return []
        started = sorted(touching - self._contact_pairs)
        self._contact_pairs = touching
        events = [self._event(t_us, state, p) for p in started]
        for ev in events:
            self.events.append(ev)
            self.contacts_per_vehicle[ev.vehicle_i - 1] += 1
            self.contacts_per_vehicle[ev.vehicle_j - 1] += 1
        return events

    def _pairs_float(self, state: np.ndarray) -> tuple[int, float, set[int]]:
        """(closest pair, its squared distance, pairs whose footprints overlap), on floats."""
        rows = state[:, :PSI_COLUMNS].tolist()
        broad_m2, hl, hb = self._broad_m2, self._half_length_m, self._half_beam_m
        closest, d2_min = 0, math.inf
        touching: set[int] = set()
        trig: dict[int, tuple[float, float]] = {}
        for p, (i, j) in enumerate(self._pairs):
            ri, rj = rows[i], rows[j]
            dn = rj[medusa.X_M] - ri[medusa.X_M]
            de = rj[medusa.Y_M] - ri[medusa.Y_M]
            d2 = dn * dn + de * de
            if d2 < d2_min:
                closest, d2_min = p, d2
            if d2 < broad_m2:
                for k, r in ((i, ri), (j, rj)):
                    if k not in trig:
                        trig[k] = (math.cos(r[medusa.PSI_RAD]), math.sin(r[medusa.PSI_RAD]))
                (ca, sa), (cb, sb) = trig[i], trig[j]
                if footprint_overlaps(dn, de, ca, sa, cb, sb, hl, hb):
                    touching.add(p)
        return closest, d2_min, touching

    def _pairs_numpy(self, state: np.ndarray) -> tuple[int, float, set[int]]:
        """``_pairs_float`` over all pairs at once, in numpy."""
        north, east = state[:, medusa.X_M], state[:, medusa.Y_M]
        dn = north[self._j] - north[self._i]
        de = east[self._j] - east[self._i]
        d2 = dn * dn + de * de
        closest = int(d2.argmin())
        near = np.flatnonzero(d2 < self._broad_m2)
        if not len(near):
            return closest, float(d2[closest]), set()
        psi = state[:, medusa.PSI_RAD]
        cos_psi, sin_psi = np.cos(psi), np.sin(psi)
        ii, jj = self._i[near], self._j[near]
        hit = footprints_overlap(dn[near], de[near], cos_psi[ii], sin_psi[ii], cos_psi[jj], sin_psi[jj],
                                 self._half_length_m, self._half_beam_m)
        return closest, float(d2[closest]), set(near[hit].tolist())

    def _event(self, t_us: int, state: np.ndarray, p: int) -> ContactEvent:
        i, j = self._pairs[p]
        xi, xj = state[i].tolist(), state[j].tolist()
        vi, vj = _world_velocity(xi), _world_velocity(xj)
        dn, de = xj[medusa.X_M] - xi[medusa.X_M], xj[medusa.Y_M] - xi[medusa.Y_M]
        dist_m = math.hypot(dn, de)
        closing = -((vj[0] - vi[0]) * dn + (vj[1] - vi[1]) * de) / dist_m if dist_m > 0.0 else 0.0
        return ContactEvent(t_us, i + 1, j + 1, closing, dist_m)

    def summary(self) -> dict:
        """The fleet's keys of report.json: min_separation_m, its time and pair, contacts."""
        first = self.events[0] if self.events else None
        return {
            "min_separation_m": self.min_separation_m,
            "min_separation_t_s": (self.min_separation_t_us / US_PER_S
                                   if self.min_separation_t_us is not None else None),
            "min_separation_pair": (pair_label(*self.min_separation_pair)
                                    if self.min_separation_pair is not None else None),
            "contacts": len(self.events),
            "first_contact": ({"t_s": first.t_s, "pair": first.pair,
                               "closing_speed_m_s": first.closing_speed_m_s} if first is not None else None),
        }


def _world_velocity(x: list[float]) -> tuple[float, float]:
    """(north, east) velocity relative to the water, m/s, from a state row's u, v and psi."""
    psi, u, v = x[medusa.PSI_RAD], x[medusa.U_M_S], x[medusa.V_M_S]
    c, s = math.cos(psi), math.sin(psi)
    return u * c - v * s, u * s + v * c
