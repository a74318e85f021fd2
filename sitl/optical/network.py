"""The fleet's optical network in the world: one medium, one modem per vehicle, and its log.

Each physics step the world calls ``step`` with the vehicles' true states and the true
angles of their pan servos: each head sits at the vehicle's position plus its mounting
offset on the hull (``head_forward_m``, ``head_starboard_m``, body axes), and its beam axis
is the true heading psi plus the pan angle. The medium takes that geometry, decides the
frames that have ended, and each vehicle's modem collects what it decoded and samples its
photodiode. Frames a vehicle hands its modem arrive through the lockstep (``submit``).

Rate: the physics rate (100 Hz by default) is enough for 1 Mbit/s frames although a
280-byte frame lasts only 2.3 ms, because the medium keeps each head's frames back to back
in simulated microseconds whatever the step (its queue of 64 frames holds 0.15 s of them):
the step only sets when each reception is decided, with the geometry of at most one step
after the frame's end, when a head has turned at most max_rate x dt (0.9 degree at 90 deg/s
and 100 Hz). Reception times keep their microseconds.

The run log ``optical.csv`` has one row per pair i < j (vehicle ids) and log instant: the
truth (range between the heads, each head's pointing error against the true bearing to the
other, the power each detector gets from the other's LED) beside what the two autopilots
report (alignment state and partner, from their belief records), and whether each end
decoded a frame from the other within ``link_up_window_s``. ``report`` turns those rows and
the vehicles' bulk counters into report.json's ``optical`` (``sitl.optical_metrics``).

Reads: frames from the vehicles, their true states, the pan servos' true angles, the
autopilots' belief records. Writes: receptions and photodiode readings for the vehicles
(messages.lockstep.ModemRx, OpticalPower), optical.csv, report.json's ``optical``.
Parameters: ``sitl.optical.spec.OpticalSpec`` (the scenario's ``[optical]`` table).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from messages import lockstep as ls
from messages.units import US_PER_S
from sitl.devices.optical_modem import OpticalModem, power_dbm
from sitl.dynamics import medusa
from sitl.optical import link_budget as lb
from sitl.optical.medium import OpticalMedium
from sitl.optical.spec import OpticalSpec
from sitl.optical_metrics import OpticalRow, optical_report

OPTICAL_LOG_COLUMNS = (
    "t_s", "pair", "range_m", "misalign_i_deg", "misalign_j_deg", "power_i_dbm", "power_j_dbm",
    "align_state_i", "partner_i", "align_state_j", "partner_j", "rx_i_from_j", "rx_j_from_i",
    "link_up",
)


def head_geometry(states: np.ndarray, pan_rad: np.ndarray, forward_m: float,
                  starboard_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Heads' true (north_m, east_m) positions, (n, 2), and beam axes psi + pan, (n,) rad
    (the array form: the reference of ``head_lists``, which the network uses)."""
    psi = states[:, medusa.PSI_RAD]
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    north = states[:, medusa.X_M] + forward_m * cos_psi - starboard_m * sin_psi
    east = states[:, medusa.Y_M] + forward_m * sin_psi + starboard_m * cos_psi
    return np.column_stack((north, east)), psi + np.asarray(pan_rad, dtype=float)


def head_lists(states: np.ndarray, pan_rad, forward_m: float,
               starboard_m: float) -> tuple[list[float], list[float], list[float]]:
    """``head_geometry`` as lists of n floats: north_m, east_m, beam axes (rad).

    The arithmetic is on Python floats (exactly rounded, so the same as numpy's on arrays,
    in the same order) and the cosines and sines are numpy's over the heading column, so
    the numbers are the array form's, without its per-call cost on a few heads."""
    psi = states[:, medusa.PSI_RAD]
    cos_psi, sin_psi = np.cos(psi).tolist(), np.sin(psi).tolist()
    x_m, y_m, psi_rad = states[:, medusa.X_M].tolist(), states[:, medusa.Y_M].tolist(), psi.tolist()
    north = [x + forward_m * c - starboard_m * s for x, c, s in zip(x_m, cos_psi, sin_psi, strict=True)]
    east = [y + forward_m * s + starboard_m * c for y, c, s in zip(y_m, cos_psi, sin_psi, strict=True)]
    axes = [heading + float(pan) for heading, pan in zip(psi_rad, pan_rad, strict=True)]
    return north, east, axes


@dataclass(frozen=True, slots=True)
class PairTruth:
    """One pair i < j (node indices) at one instant."""

    i: int
    j: int
    range_m: float
    misalign_i_rad: float
    misalign_j_rad: float
    power_i_W: float          # on i's detector from j's LED
    power_j_W: float
    rx_i_from_j: bool
    rx_j_from_i: bool


@dataclass(frozen=True, slots=True)
class OpticalSnapshot:
    t_us: int
    pairs: tuple[PairTruth, ...]


class OpticalNetwork:
    def __init__(self, n_vehicles: int, spec: OpticalSpec, rng: np.random.Generator,
                 log_path: Path | None = None) -> None:
        medium_rng, *modem_rngs = rng.spawn(n_vehicles + 1)
        self.n = n_vehicles
        self.spec = spec
        self.medium = OpticalMedium(n_vehicles, spec.medium_params(), medium_rng)
        modem_params = spec.modem_params()
        self.modems = [OpticalModem(i, self.medium, modem_params, modem_rngs[i])
                       for i in range(n_vehicles)]
        #: the range the metrics call "within optical range": the boresight closing range
        self.range_m = lb.closing_range_m(self.medium.params.link)
        self._window_us = round(spec.link_up_window_s * US_PER_S)
        self._last_rx_us: list[list[int | None]] = [[None] * n_vehicles for _ in range(n_vehicles)]
        self._rx_inbox: list[list[ls.ModemRx]] = [[] for _ in range(n_vehicles)]
        self._power_inbox: list[list[ls.OpticalPower]] = [[] for _ in range(n_vehicles)]
        #: the earliest photodiode reading due (the modems' schedules move only in step)
        self._next_reading_us = min(m.next_reading_us for m in self.modems)
        #: a snapshot's geometry decided a frame: its delivery waits in the modem for step
        self._held_deliveries = False
        #: (t_us, states, pan) of the last step, when its geometry was not worked out
        self._stale: tuple[int, np.ndarray, np.ndarray] | None = None
        self.submitted = [0] * n_vehicles
        self.refused = [0] * n_vehicles
        self.rows: list[OpticalRow] = []
        self._last_row_us: int | None = None
        self._log_file = open(log_path, "w", newline="") if log_path is not None else None
        self._log = csv.writer(self._log_file, lineterminator="\n") if self._log_file else None
        if self._log is not None:
            self._log.writerow(OPTICAL_LOG_COLUMNS)

    # ---------------------------------------------------------------- input
    def submit(self, vehicle: int, frames: tuple[bytes, ...], t_us: int) -> None:
        """Frames vehicle ``vehicle`` handed its modem; they enter the head's queue at t_us."""
        for frame in frames:
            self.submitted[vehicle] += 1
            if not self.modems[vehicle].submit(frame, t_us):
                self.refused[vehicle] += 1

    # ----------------------------------------------------------------- step
    def step(self, t_us: int, states: np.ndarray, pan_rad) -> None:
        """The heads' geometry at ``t_us``: decide receptions, sample the photodiodes.

        The geometry (pointing errors, the power matrix) is worked out only at steps where
        something reads it: a frame ends, a photodiode reading is due, or the log asks for a
        snapshot (then from the step's states, kept for it). Between, the medium's clock
        moves alone. Every value read is the one an every-step computation would give, at a
        fifth of the cost on an idle link (readings at 20 Hz, physics at 100 Hz)."""
        if not (self.medium.frames_due(t_us) or t_us >= self._next_reading_us
                or self._held_deliveries):
            # Nothing to decide, read or pass on
            self.medium.advance_clock(t_us)
            self._stale = (t_us, np.array(states, dtype=float), np.array(pan_rad, dtype=float))
            return
        self._stale = None
        self._held_deliveries = False
        self._update_geometry(t_us, states, pan_rad)
        for i, modem in enumerate(self.modems):
            modem.step(t_us)
            for payload, rx_us in modem.take_received():
                self._rx_inbox[i].append(ls.ModemRx(rx_us, payload))
            for reading_us, dbm in modem.take_power_readings():
                self._power_inbox[i].append(ls.OpticalPower(reading_us, dbm))
        self._next_reading_us = min(m.next_reading_us for m in self.modems)

    def has_output(self) -> bool:
        """Whether a vehicle has receptions or readings waiting (``take_received``/``take_power``)."""
        return any(self._rx_inbox) or any(self._power_inbox)

    def _update_geometry(self, t_us: int, states: np.ndarray, pan_rad) -> int:
        """The medium's geometry at t_us; returns the frames delivered to the modems."""
        north_m, east_m, axes_rad = head_lists(states, pan_rad, self.spec.head_forward_m,
                                               self.spec.head_starboard_m)
        deliveries = self.medium.advance_heads(t_us, north_m, east_m, axes_rad)
        for d in deliveries:
            self.modems[d.receiver].deliver(d)
            self._last_rx_us[d.receiver][d.sender] = d.rx_end_us
        return len(deliveries)

    def take_received(self, vehicle: int) -> tuple[ls.ModemRx, ...]:
        out, self._rx_inbox[vehicle] = tuple(self._rx_inbox[vehicle]), []
        return out

    def take_power(self, vehicle: int) -> tuple[ls.OpticalPower, ...]:
        out, self._power_inbox[vehicle] = tuple(self._power_inbox[vehicle]), []
        return out

    def status(self, vehicle: int) -> ls.ModemStatus:
        modem = self.modems[vehicle]
        return ls.ModemStatus(modem.queue_len, self.medium.sent(vehicle), modem.dropped)

    # ---------------------------------------------------------------- truth
    def snapshot(self, t_us: int) -> OpticalSnapshot:
        """Every pair's truth at the last ``step`` (the world logs it with the beliefs later)."""
        if self._stale is not None:
            stale_t_us, states, pan_rad = self._stale
            self._stale = None
            # No frame ended by then when step looked; one sent since with no airtime (a very
            # fast link) may have: its delivery then waits in the modem for the next step.
            if self._update_geometry(stale_t_us, states, pan_rad):
                self._held_deliveries = True
        geo = self.medium.geometry
        pairs = []
        for i, j in combinations(range(self.n), 2):
            pairs.append(PairTruth(
                i=i, j=j, range_m=geo.range_m[i][j],
                misalign_i_rad=geo.errors_rad[i][j], misalign_j_rad=geo.errors_rad[j][i],
                power_i_W=geo.power_W[i][j], power_j_W=geo.power_W[j][i],
                rx_i_from_j=self._recent(i, j, t_us), rx_j_from_i=self._recent(j, i, t_us)))
        return OpticalSnapshot(t_us, tuple(pairs))

    def links_up(self, t_us: int) -> int:
        """Pairs whose link is up at ``t_us``: each end decoded a frame from the other within
        the link-up window (the ``link_up`` of optical.csv)."""
        return sum(1 for i, j in combinations(range(self.n), 2)
                   if self._recent(i, j, t_us) and self._recent(j, i, t_us))

    @property
    def pair_count(self) -> int:
        return self.n * (self.n - 1) // 2

    def _recent(self, receiver: int, sender: int, t_us: int) -> bool:
        last_us = self._last_rx_us[receiver][sender]
        return last_us is not None and t_us - last_us < self._window_us

    # ------------------------------------------------------------------ log
    def log_row(self, snap: OpticalSnapshot, autopilots: dict[int, Any]) -> None:
        """One row per pair: ``snap``'s truth beside each autopilot's belief (by index)."""
        if snap.t_us == self._last_row_us:
            return
        self._last_row_us = snap.t_us
        t_s = snap.t_us / US_PER_S
        for p in snap.pairs:
            bi, bj = _belief(autopilots, p.i), _belief(autopilots, p.j)
            row = OpticalRow(
                t_s=t_s, vehicle_i=p.i + 1, vehicle_j=p.j + 1, range_m=p.range_m,
                misalign_i_deg=math.degrees(p.misalign_i_rad),
                misalign_j_deg=math.degrees(p.misalign_j_rad),
                power_i_dbm=power_dbm(p.power_i_W) if p.power_i_W > 0.0 else None,
                power_j_dbm=power_dbm(p.power_j_W) if p.power_j_W > 0.0 else None,
                align_state_i=bi.align_state if bi else None, partner_i=bi.optical_partner if bi else None,
                align_state_j=bj.align_state if bj else None, partner_j=bj.optical_partner if bj else None,
                rx_i_from_j=p.rx_i_from_j, rx_j_from_i=p.rx_j_from_i)
            self.rows.append(row)
            if self._log is not None:
                self._log.writerow(_csv_row(row))

    # -------------------------------------------------------------- metrics
    def report(self, autopilots: dict[int, Any]) -> dict:
        """report.json's ``optical``: pair metrics, bulk totals, per-vehicle modem counters."""
        beliefs = [b for b in (_belief(autopilots, i) for i in range(self.n)) if b is not None]
        out = optical_report(self.rows, self.range_m, beliefs)
        out["vehicles"] = {str(i + 1): self._vehicle_counters(i) for i in range(self.n)}
        return out

    def _vehicle_counters(self, i: int) -> dict:
        st = self.medium.stats[i]
        modem = self.modems[i].status
        return {"frames_sent": st.sent, "frames_received": modem.received,
                "lost_no_light": st.lost_no_light, "lost_errors": st.lost_errors,
                "handed_to_modem": self.submitted[i], "refused_by_modem": self.refused[i],
                "rx_overflow": modem.drops_rx_overflow}

    def close(self) -> None:
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
            self._log = None


def _belief(autopilots: dict[int, Any], index: int) -> ls.Belief | None:
    ap = autopilots.get(index)
    return ap.belief if ap is not None else None


def _opt(value: int | None) -> str:
    return "" if value is None else str(value)


def _csv_row(row: OpticalRow) -> tuple:
    # Fixed precision keeps the file identical across runs with the same seed.
    return (
        f"{row.t_s:.2f}", row.pair, f"{row.range_m:.4f}",
        f"{row.misalign_i_deg:.3f}", f"{row.misalign_j_deg:.3f}",
        "" if row.power_i_dbm is None else f"{row.power_i_dbm:.2f}",
        "" if row.power_j_dbm is None else f"{row.power_j_dbm:.2f}",
        _opt(row.align_state_i), _opt(row.partner_i), _opt(row.align_state_j), _opt(row.partner_j),
        int(row.rx_i_from_j), int(row.rx_j_from_i), int(row.link_up),
    )
