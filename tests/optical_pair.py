"""Two vehicles' bulk-transfer subsystems joined by sitl's own optical medium, in one process.

The heads sit ``RANGE_M`` apart, each pointing at the other, as two aligned vehicles on
parallel lanes would; a "drop" turns vehicle ``DROPPING`` 's head ``DROP_TURN_DEG`` away
(far outside the receiver's field of view), as a lost beam would. Time is simulated: the
medium and the modems step at the world's physics rate, the autopilots at their tick rate,
in the world's order (physics and optics, TICK to each autopilot, its tasks, its DONE frames
into its modem at the tick's time).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from autopilot.links.optical_link import OpticalLink
from autopilot.params import ParamStore
from autopilot.scheduler import Scheduler
from autopilot.subsystems.bulk_transfer import BulkTransfer
from messages import lockstep as ls
from sitl.devices.optical_modem import OpticalModem, OpticalModemParams
from sitl.optical.medium import OpticalMedium, OpticalParams

US_PER_S = 1_000_000
PHYSICS_US = 10_000            # the world's 100 Hz physics step
TICK_US = 50_000               # the autopilot's 20 Hz tick (SCHED_LOOP_HZ default)
RANGE_M = 1.5                  # within the paper's 2 m optical range
DROP_TURN_DEG = 40.0
VEHICLE_IDS = (1, 2)
DROPPING = 2


@dataclass
class Drop:
    start_s: float
    end_s: float


@dataclass
class OpticalPair:
    root: Path
    seed: int = 1
    drops: list[Drop] = field(default_factory=list)
    overrides: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        medium_rng, *modem_rngs = rng.spawn(len(VEHICLE_IDS) + 1)
        self.medium = OpticalMedium(len(VEHICLE_IDS), OpticalParams(), medium_rng)
        self.modems = [OpticalModem(i, self.medium, OpticalModemParams(), modem_rngs[i])
                       for i in range(len(VEHICLE_IDS))]
        #: the scheduled partner of each vehicle, as the alignment subsystem would give it
        self.partner = {1: 2, 2: 1}
        self.logs = {vid: io.StringIO() for vid in VEHICLE_IDS}
        self.bulk: dict[int, BulkTransfer] = {}
        self.schedulers: dict[int, Scheduler] = {}
        for vid in VEHICLE_IDS:
            params = ParamStore(None, {"SYSID_THISMAV": vid, **self.overrides})
            bulk = BulkTransfer(params, OpticalLink(vid), self.fs_root(vid),
                                partner=lambda vid=vid: self.partner[vid], transfer_log=self.logs[vid])
            self.bulk[vid] = bulk
            self.schedulers[vid] = Scheduler(bulk.tasks())
        self.positions = np.array([[0.0, 0.0], [0.0, RANGE_M]])
        self.t_us = 0
        self.seq = 0
        self.frames_per_tick: dict[int, list[int]] = {vid: [] for vid in VEHICLE_IDS}
        self.bytes_per_tick: dict[int, list[int]] = {vid: [] for vid in VEHICLE_IDS}
        self._pending = {vid: ([], []) for vid in VEHICLE_IDS}
        self.drops = sorted(self.drops, key=lambda d: d.start_s)

    def fs_root(self, vehicle_id: int) -> Path:
        return self.root / f"vehicle_{vehicle_id}_fs"

    def dropped_at(self, t_s: float) -> bool:
        return any(d.start_s <= t_s < d.end_s for d in self.drops)

    def _axes(self, t_s: float) -> np.ndarray:
        bearing_01 = math.atan2(self.positions[1, 1] - self.positions[0, 1],
                                self.positions[1, 0] - self.positions[0, 0])
        axes = np.array([bearing_01, bearing_01 + math.pi])
        if self.dropped_at(t_s):
            axes[VEHICLE_IDS.index(DROPPING)] += math.radians(DROP_TURN_DEG)
        return axes

    def step(self) -> None:
        """One physics step; an autopilot tick when it is due."""
        self.t_us += PHYSICS_US
        for d in self.medium.advance(self.t_us, self.positions, self._axes(self.t_us / US_PER_S)):
            self.modems[d.receiver].deliver(d)
        for i, modem in enumerate(self.modems):
            modem.step(self.t_us)
            rx, power = self._pending[VEHICLE_IDS[i]]
            rx.extend(ls.ModemRx(t, payload) for payload, t in modem.take_received())
            power.extend(ls.OpticalPower(t, dbm) for t, dbm in modem.take_power_readings())
        if self.t_us % TICK_US == 0:
            self._tick()

    def _tick(self) -> None:
        self.seq += 1
        for i, vid in enumerate(VEHICLE_IDS):
            rx, power = self._pending[vid]
            st = self.modems[i].status
            tick = ls.Tick(self.seq, self.t_us, 0, 0, (), optical_rx=tuple(rx), optical_power=tuple(power),
                           optical_status=ls.ModemStatus(st.queue_len, st.sent, st.dropped))
            self._pending[vid] = ([], [])
            self.bulk[vid].on_tick(tick)
            self.schedulers[vid].run(self.t_us)
            frames = self.bulk[vid].take_optical_frames()
            self.frames_per_tick[vid].append(len(frames))
            self.bytes_per_tick[vid].append(sum(map(len, frames)))
            for f in frames:
                self.modems[i].submit(f, self.t_us)

    def run_until(self, t_s: float) -> None:
        while self.t_us < round(t_s * US_PER_S):
            self.step()

    @property
    def t_s(self) -> float:
        return self.t_us / US_PER_S

    def transfer_rows(self, vehicle_id: int) -> list[list[str]]:
        lines = self.logs[vehicle_id].getvalue().splitlines()
        return [line.split(",") for line in lines[1:]]
