"""One vehicle's optical modem, as the vehicle sees it: a frame port and a photodiode reading.

Reads:   frames (bytes) the autopilot writes (``submit``), which go straight into the head's
         transmit queue on the shared ``OpticalMedium`` (full duplex, no MAC: see
         ``sitl.optical.medium``); ``Delivery`` records of the frames the medium decoded at
         this head (``deliver``); at every ``step`` the simulated time, and the optical power
         on the head's detector from the medium's last ``advance`` (all the light that reaches
         it, the partner's and any other head's).
Writes:  decoded frames with their reception time (end of reception, us), through
         ``take_received``; photodiode readings (time us, dBm) through
         ``take_power_readings``; counters in ``status``.
Params:  ``OpticalModemParams``: receive buffer (frames), and the photodiode front end:
         report rate (Hz), noise (dB, standard deviation), resolution (dB), floor and
         saturation (dBm).

Photodiode front end: a logarithmic (RSSI) detector sampled at ``power_report_rate_hz``,
counted from t = 0. A reading at t is

    dBm = clip(q(10 log10((P + P_floor) / 1 mW) + n), floor, saturation)

with P the optical power on the detector at t (W), P_floor the noise-equivalent power of
the front end (``power_floor_dbm``: the reading in the dark), n ~ N(0, power_noise_db^2)
from the modem's own Generator (one draw per reading, whatever the power) and q rounding to
``power_resolution_db`` (the converter's step). That reading is all the autopilot knows of
the optical channel besides the frames it decodes.

A frame the autopilot submits is refused and counted (``drops_invalid``: not bytes or
empty; ``drops_too_long``: longer than the link's largest frame; ``drops_queue_full``: the
head's queue is full) and never raises. Received frames beyond ``rx_buffer_frames`` waiting
for the autopilot are dropped and counted (``drops_rx_overflow``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from messages.units import US_PER_S
from sitl.optical.link_budget import DB_PER_DECADE_POWER, W_PER_MW
from sitl.optical.medium import Delivery, OpticalMedium

#: About ten 50 ms autopilot ticks of back-to-back 280-byte frames at 1 Mbit/s.
DEFAULT_RX_BUFFER_FRAMES = 256
DEFAULT_POWER_REPORT_RATE_HZ = 20.0
DEFAULT_POWER_NOISE_DB = 0.2
DEFAULT_POWER_RESOLUTION_DB = 0.1
#: Well below the receiver's sensitivity (-36.6 dBm at the defaults), so the reading still
#: rises before frames decode and an alignment sweep has a gradient to find.
DEFAULT_POWER_FLOOR_DBM = -60.0
DEFAULT_POWER_SATURATION_DBM = 0.0


@dataclass(frozen=True)
class OpticalModemParams:
    rx_buffer_frames: int = DEFAULT_RX_BUFFER_FRAMES
    power_report_rate_hz: float = DEFAULT_POWER_REPORT_RATE_HZ
    power_noise_db: float = DEFAULT_POWER_NOISE_DB
    power_resolution_db: float = DEFAULT_POWER_RESOLUTION_DB
    power_floor_dbm: float = DEFAULT_POWER_FLOOR_DBM
    power_saturation_dbm: float = DEFAULT_POWER_SATURATION_DBM

    def __post_init__(self) -> None:
        value = self.rx_buffer_frames
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"rx_buffer_frames must be an int >= 1, got {value!r}")
        for name in ("power_report_rate_hz", "power_noise_db", "power_resolution_db",
                     "power_floor_dbm", "power_saturation_dbm"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.power_report_rate_hz <= 0.0:
            raise ValueError(f"power_report_rate_hz must be > 0, got {self.power_report_rate_hz!r}")
        if self.power_noise_db < 0.0:
            raise ValueError(f"power_noise_db must be >= 0, got {self.power_noise_db!r}")
        if self.power_resolution_db <= 0.0:
            raise ValueError(f"power_resolution_db must be > 0, got {self.power_resolution_db!r}")
        if self.power_saturation_dbm <= self.power_floor_dbm:
            raise ValueError("power_saturation_dbm must be above power_floor_dbm")


@dataclass(frozen=True, slots=True)
class OpticalModemStatus:
    queue_len: int
    sent: int
    received: int
    drops_queue_full: int
    drops_too_long: int
    drops_invalid: int
    drops_rx_overflow: int

    @property
    def dropped(self) -> int:
        """Frames the modem refused or lost on the vehicle's side (not in the water)."""
        return (self.drops_queue_full + self.drops_too_long + self.drops_invalid
                + self.drops_rx_overflow)


def power_dbm(power_W: float) -> float:
    return DB_PER_DECADE_POWER * math.log10(power_W / W_PER_MW)


class OpticalModem:
    """The modem of head ``node`` on ``medium``, with its own seeded photodiode noise."""

    def __init__(self, node: int, medium: OpticalMedium, params: OpticalModemParams,
                 rng: np.random.Generator) -> None:
        if not isinstance(medium, OpticalMedium):
            raise ValueError("medium must be an OpticalMedium")
        if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node < medium.n_nodes:
            raise ValueError(f"node must be an int in [0, {medium.n_nodes}), got {node!r}")
        if not isinstance(params, OpticalModemParams):
            raise ValueError("params must be an OpticalModemParams")
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a seeded numpy.random.Generator")
        self._node = node
        self._medium = medium
        self._params = params
        self._rng = rng
        self._floor_W = W_PER_MW * 10.0 ** (params.power_floor_dbm / DB_PER_DECADE_POWER)
        self._report_period_us = round(US_PER_S / params.power_report_rate_hz)
        self._next_report_us = 0
        self._inbox: list[tuple[bytes, int]] = []
        self._readings: list[tuple[int, float]] = []
        self._received = 0
        self._drops_queue_full = 0
        self._drops_too_long = 0
        self._drops_invalid = 0
        self._drops_rx_overflow = 0

    @property
    def node(self) -> int:
        return self._node

    @property
    def status(self) -> OpticalModemStatus:
        return OpticalModemStatus(
            queue_len=self.queue_len, sent=self._medium.sent(self._node), received=self._received,
            drops_queue_full=self._drops_queue_full, drops_too_long=self._drops_too_long,
            drops_invalid=self._drops_invalid, drops_rx_overflow=self._drops_rx_overflow)

    @property
    def queue_len(self) -> int:
        """Frames of this head in the air or waiting (``status.queue_len``)."""
        return self._medium.backlog(self._node)

    @property
    def dropped(self) -> int:
        """``status.dropped`` without building the status."""
        return (self._drops_queue_full + self._drops_too_long + self._drops_invalid
                + self._drops_rx_overflow)

    def submit(self, payload: bytes, t_us: int) -> bool:
        """Queue a frame on the head at ``t_us``; False (and counted) if refused."""
        if (not isinstance(payload, (bytes, bytearray, memoryview)) or len(payload) == 0
                or isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer))):
            self._drops_invalid += 1
            return False
        if len(payload) > self._medium.params.link.max_frame_bytes:
            self._drops_too_long += 1
            return False
        if self._medium.send(self._node, bytes(payload), int(t_us)) is None:
            self._drops_queue_full += 1
            return False
        return True

    def deliver(self, delivery: Delivery) -> None:
        """Hand the modem a frame the medium decoded at this head."""
        if delivery.receiver != self._node:
            raise ValueError(f"delivery for node {delivery.receiver} routed to modem {self._node}")
        if len(self._inbox) >= self._params.rx_buffer_frames:
            self._drops_rx_overflow += 1
            return
        self._inbox.append((delivery.payload, delivery.rx_end_us))
        self._received += 1

    @property
    def next_reading_us(self) -> int:
        """When the next photodiode reading is due (``step`` moves it on)."""
        return self._next_report_us

    def reading_due(self, t_us: int) -> bool:
        """Whether ``step(t_us)`` takes a photodiode reading (it reads the medium's power)."""
        return t_us >= self._next_report_us

    def step(self, t_us: int) -> None:
        """Take the photodiode readings due by ``t_us`` (call after the medium's advance)."""
        if t_us < self._next_report_us:
            return
        # One reading per step at most: a step is shorter than the report period.
        self._next_report_us += self._report_period_us * (
            1 + (t_us - self._next_report_us) // self._report_period_us)
        self._readings.append((t_us, self._reading_dbm(self._medium.received_power_W(self._node))))

    def take_received(self) -> list[tuple[bytes, int]]:
        """Frames decoded since the last call, as (payload, rx timestamp us), in order."""
        frames, self._inbox = self._inbox, []
        return frames

    def take_power_readings(self) -> list[tuple[int, float]]:
        """Photodiode readings since the last call, as (time us, dBm), in order."""
        readings, self._readings = self._readings, []
        return readings

    def _reading_dbm(self, power_W: float) -> float:
        p = self._params
        noise_db = float(self._rng.normal(0.0, p.power_noise_db))   # always one draw
        raw_dbm = power_dbm(max(power_W, 0.0) + self._floor_W) + noise_db
        quantised_dbm = round(raw_dbm / p.power_resolution_db) * p.power_resolution_db
        return min(p.power_saturation_dbm, max(p.power_floor_dbm, quantised_dbm))
