"""The fleet's acoustic network in the world: one medium, one modem per vehicle, and their log.

Each physics step the world calls `step` with the vehicles' true positions: every modem's
MAC runs, the medium decides the receptions that have ended, and each vehicle's modem
collects what it decoded. Frames a vehicle hands its modem arrive through the lockstep
(`submit`). With `ideal=True` (the "continuous" baseline of the comparison) the medium is
bypassed: every frame reaches every other vehicle at once, never lost, taking no airtime.

Attackers (sitl/acoustic/spoofer.py, the scenario's ``[[spoof]]``) are extra nodes of the
medium after the vehicles, each a modem at a fixed position that the world never hears from
through the lockstep: their forged frames enter their modems' queues on their schedule and
then meet the same channel as every vehicle's frames (with the ideal link, they reach every
vehicle at once). What reaches an attacker's modem is discarded.

Every transmission, reception and modem refusal is written to `acoustic.csv` in the run
folder (time, event, vehicle, peer, frame hex; an attacker is named ``spoof<k>``), so a run
can be audited frame by frame; the losses by reason are counted by the medium (report.json).

Reads: frames from the vehicles, their true positions. Writes: receptions for the vehicles
(messages.lockstep.ModemRx), acoustic.csv, the per-vehicle counters of report.json.
Parameters: AcousticParams (the water and the modem's physical layer), ModemParams (queue, MAC).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from messages import lockstep as ls
from messages.units import US_PER_S
from sitl.acoustic.medium import AcousticMedium, AcousticParams
from sitl.acoustic.spoofer import Spoofer
from sitl.devices.acoustic_modem import AcousticModem, ModemParams, route_deliveries

ACOUSTIC_LOG_COLUMNS = ("t_s", "event", "vehicle", "peer", "frame_hex")


class AcousticNetwork:
    def __init__(self, n_vehicles: int, params: AcousticParams, modem_params: ModemParams,
                 rng: np.random.Generator, ideal: bool = False, log_path: Path | None = None,
                 spoofers: Sequence[tuple[Spoofer, tuple[float, float]]] = ()) -> None:
        medium_rng, *modem_rngs = rng.spawn(n_vehicles + 1)
        # The attackers' back-off streams come after the vehicles', so a run without an
        # attacker draws exactly what it always drew.
        modem_rngs += rng.spawn(len(spoofers))
        self.n = n_vehicles
        self.ideal = ideal
        self.spoofers = [sp for sp, _ in spoofers]
        self._spoofer_positions_ne_m = np.array([pos for _, pos in spoofers], dtype=float).reshape(-1, 2)
        self.medium = AcousticMedium(n_vehicles + len(spoofers), params, medium_rng)
        self.modems = [AcousticModem(i, self.medium, modem_params, modem_rngs[i])
                       for i in range(n_vehicles + len(spoofers))]
        self._inbox: list[list[ls.ModemRx]] = [[] for _ in range(n_vehicles)]
        # counters for the ideal link (the medium's own are used otherwise)
        self.ideal_sent = [0] * n_vehicles
        self.ideal_received = [0] * n_vehicles
        self.submitted = [0] * n_vehicles
        self.refused = [0] * n_vehicles
        self._log_file = open(log_path, "w", newline="") if log_path is not None else None
        self._log = csv.writer(self._log_file, lineterminator="\n") if self._log_file else None
        if self._log is not None:
            self._log.writerow(ACOUSTIC_LOG_COLUMNS)
        self.medium.on_transmit = self._logged_transmission

    # ---------------------------------------------------------------- input
    def submit(self, vehicle: int, frames: tuple[bytes, ...], t_us: int) -> None:
        """Frames vehicle ``vehicle`` handed its modem; they enter the modem's queue at t_us."""
        for frame in frames:
            self.submitted[vehicle] += 1
            if self.ideal:
                self.ideal_sent[vehicle] += 1
                self._write(t_us, "tx", vehicle, "", frame)
                for other in range(self.n):
                    if other != vehicle:
                        self._inbox[other].append(ls.ModemRx(t_us, frame))
                        self.ideal_received[other] += 1
                        self._write(t_us, "rx", other, vehicle, frame)
            elif not self.modems[vehicle].submit(frame, t_us):
                self.refused[vehicle] += 1
                self._write(t_us, "refused", vehicle, "", frame)

    def _forge(self, t_us: int) -> None:
        """Hand each attacker's modem the forged frames due by ``t_us``."""
        for k, spoofer in enumerate(self.spoofers):
            node = self.n + k
            for frame in spoofer.due(t_us):
                if self.ideal:
                    self._write(t_us, "tx", node, "", frame)
                    for other in range(self.n):
                        self._inbox[other].append(ls.ModemRx(t_us, frame))
                        self._write(t_us, "rx", other, node, frame)
                elif not self.modems[node].submit(frame, t_us):
                    self._write(t_us, "refused", node, "", frame)

    # ----------------------------------------------------------------- step
    def step(self, t_us: int, positions_ne_m: np.ndarray) -> None:
        self._forge(t_us)
        if self.ideal:
            return
        if self.spoofers:
            positions_ne_m = np.vstack((positions_ne_m, self._spoofer_positions_ne_m))
        for modem in self.modems:
            modem.step(t_us, positions_ne_m)
        # Geometry is frozen when a frame starts (the modems hand the medium their positions
        # then), so deciding receptions needs only the time.
        deliveries = self.medium.advance(t_us)
        if not deliveries:
            return
        route_deliveries(deliveries, self.modems)
        for d in deliveries:
            self._write(d.rx_end_us, "rx", d.receiver, d.sender, d.payload)
        for i, modem in enumerate(self.modems):
            received = modem.take_received()
            if i < self.n:  # an attacker's modem hears too; nobody reads it
                self._inbox[i].extend(ls.ModemRx(rx_us, payload) for payload, rx_us in received)

    def take_received(self, vehicle: int) -> tuple[ls.ModemRx, ...]:
        inbox = self._inbox[vehicle]
        if not inbox:
            return ()  # most physics steps: nothing arrived (no new list each step)
        self._inbox[vehicle] = []
        return tuple(inbox)

    def status(self, vehicle: int) -> ls.ModemStatus:
        if self.ideal:
            return ls.ModemStatus(0, self.ideal_sent[vehicle], 0)
        st = self.modems[vehicle].status
        return ls.ModemStatus(st.queue_len, st.sent, st.drops_queue_full + st.drops_too_long + st.drops_invalid)

    # -------------------------------------------------------------- metrics
    def vehicle_metrics(self, vehicle: int, sim_time_s: float) -> dict:
        """Counters of report.json: what the vehicle's modem sent, heard and lost, and why."""
        if self.ideal:
            return {"broadcasts": self.ideal_sent[vehicle], "frames_received": self.ideal_received[vehicle],
                    "lost_collision": 0, "lost_range": 0, "lost_other": 0, "airtime_percent": 0.0,
                    "handed_to_modem": self.submitted[vehicle], "refused_by_modem": 0, "link": "ideal"}
        st = self.medium.stats[vehicle]
        return {
            "broadcasts": st.sent,
            "frames_received": st.received,
            "lost_collision": st.lost_collision,
            "lost_range": st.lost_range,
            "lost_other": st.lost_half_duplex + st.lost_extra + st.lost_outage,
            "lost_half_duplex": st.lost_half_duplex,
            "lost_extra": st.lost_extra,
            "lost_outage": st.lost_outage,
            "airtime_percent": 100.0 * st.airtime_us / (sim_time_s * US_PER_S) if sim_time_s > 0 else 0.0,
            "handed_to_modem": self.submitted[vehicle],
            "refused_by_modem": self.refused[vehicle],
            "link": "acoustic",
        }

    def spoof_metrics(self) -> list[dict]:
        """Per attacker, for report.json: whom it forged, how many frames, how many went out."""
        out = []
        for k, spoofer in enumerate(self.spoofers):
            sent = spoofer.forged if self.ideal else self.medium.stats[self.n + k].sent
            out.append({"as_vehicle": spoofer.spec.as_vehicle, "forged": spoofer.forged, "transmitted": sent})
        return out

    def close(self) -> None:
        if self._log_file is not None:
            self._log_file.close()

    # ---------------------------------------------------------------- log
    def _logged_transmission(self, t_us: int, node: int, payload: bytes) -> None:
        self._write(t_us, "tx", node, "", payload)

    def _name(self, node) -> str | int:
        if not isinstance(node, int):
            return ""
        return node + 1 if node < self.n else f"spoof{node - self.n + 1}"

    def _write(self, t_us: int, event: str, vehicle: int, peer, frame: bytes) -> None:
        if self._log is not None:
            self._log.writerow((f"{t_us / US_PER_S:.6f}", event, self._name(vehicle), self._name(peer),
                                frame.hex()))
