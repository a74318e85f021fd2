"""One vehicle's acoustic modem firmware: a transmit queue, a CSMA/TDMA MAC, a receive buffer.

Reads:   frames (bytes, MAVLink 2 frames of ~20 bytes from the autopilot) through
         ``submit``; the simulated time and true positions each physics step (``step``);
         the medium's carrier sense; ``Delivery`` records routed to it (``deliver``).
Writes:  transmissions on the shared ``AcousticMedium``; received frames with their
         reception timestamp (end of reception, us) through ``take_received``; counters in
         ``status``.
Params:  ``ModemParams``: transmit queue length (frames), random back-off range (s), TDMA
         slot length (s, 0 = off) and number of slots, receive buffer length (frames).

MAC, evaluated at every ``step(t_us)`` (the physics rate, 10 ms):
  1. nothing queued, or the channel busy at this node (own transmission or a detectable
     arrival, ``AcousticMedium.channel_busy``): no back-off is running; wait.
  2. channel idle and no back-off running: draw one uniformly in
     [backoff_min_s, backoff_max_s] (whole microseconds) from the modem's own Generator.
     If the channel turns busy before it ends, it is dropped and a new one is drawn at the
     next idle step (non-persistent CSMA: "random back-off after the channel is sensed
     idle").
  3. back-off over, channel idle, and with TDMA on the frame fits in the rest of this
     node's slot: transmit the head of the queue (FIFO) now.
TDMA (tdma_slot_s > 0): time is cut into frames of tdma_slots slots of tdma_slot_s each,
counted from t = 0; node k owns slot k mod tdma_slots and starts only inside it, with the
whole airtime before the slot ends. Carrier sense and back-off still apply inside the slot.
Choose the slot at least airtime + the largest propagation delay, or neighbours' frames
will still overlap at receivers. A frame whose airtime is longer than a slot is refused at
``submit`` (counted as too long).

Routing (the world's job each physics step): every modem's ``step(t)``, then
``deliveries = medium.advance(t, positions)``, then ``route_deliveries(deliveries,
modems)``, which calls ``deliver`` on the receiving modem. The receive buffer keeps frames
until ``take_received``; when it is full new frames are dropped and counted.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from messages.units import US_PER_S
from sitl.acoustic.medium import AcousticMedium, Delivery

DEFAULT_QUEUE_LIMIT_FRAMES = 8
DEFAULT_BACKOFF_MIN_S = 0.1
DEFAULT_BACKOFF_MAX_S = 1.0
DEFAULT_TDMA_SLOTS = 3               # the paper's three-vehicle fleet
DEFAULT_RX_BUFFER_LIMIT_FRAMES = 32


@dataclass(frozen=True)
class ModemParams:
    """The modem firmware's queue and MAC settings."""

    queue_limit_frames: int = DEFAULT_QUEUE_LIMIT_FRAMES
    backoff_min_s: float = DEFAULT_BACKOFF_MIN_S
    backoff_max_s: float = DEFAULT_BACKOFF_MAX_S
    tdma_slot_s: float = 0.0                       # 0: TDMA off, CSMA only
    tdma_slots: int = DEFAULT_TDMA_SLOTS
    rx_buffer_limit_frames: int = DEFAULT_RX_BUFFER_LIMIT_FRAMES

    def __post_init__(self) -> None:
        for name in ("queue_limit_frames", "tdma_slots", "rx_buffer_limit_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ModemParams.{name} must be an int >= 1, got {value!r}")
        for name in ("backoff_min_s", "backoff_max_s", "tdma_slot_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"ModemParams.{name} must be finite and >= 0, "
                                 f"got {value!r}")
        if self.backoff_max_s < self.backoff_min_s:
            raise ValueError("ModemParams.backoff_max_s must be >= backoff_min_s")
        if self.tdma_slot_s > 0.0 and round(self.tdma_slot_s * US_PER_S) < 1:
            raise ValueError("ModemParams.tdma_slot_s is shorter than 1 us")


@dataclass(frozen=True, slots=True)
class ModemStatus:
    queue_len: int
    sent: int
    received: int
    drops_queue_full: int
    drops_too_long: int
    drops_invalid: int
    drops_rx_overflow: int
    tx_times_us: tuple[int, ...]


class AcousticModem:
    """The modem of node ``node`` on ``medium``, with its own seeded back-off stream."""

    def __init__(self, node: int, medium: AcousticMedium, params: ModemParams,
                 rng: np.random.Generator) -> None:
        if not isinstance(medium, AcousticMedium):
            raise ValueError("medium must be an AcousticMedium")
        if isinstance(node, bool) or not isinstance(node, int) \
                or not 0 <= node < medium.n_nodes:
            raise ValueError(f"node must be an int in [0, {medium.n_nodes}), got {node!r}")
        if not isinstance(params, ModemParams):
            raise ValueError("params must be a ModemParams")
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a seeded numpy.random.Generator")
        self._node = node
        self._medium = medium
        self._params = params
        self._rng = rng
        self._backoff_min_us = round(params.backoff_min_s * US_PER_S)
        self._backoff_max_us = round(params.backoff_max_s * US_PER_S)
        self._slot_us = round(params.tdma_slot_s * US_PER_S)
        self._my_slot = node % params.tdma_slots
        self._queue: deque[tuple[bytes, int]] = deque()   # (frame, submit time us)
        self._backoff_end_us: int | None = None
        self._inbox: list[tuple[bytes, int]] = []
        self._tx_times_us: list[int] = []
        self._sent = 0
        self._received = 0
        self._drops_queue_full = 0
        self._drops_too_long = 0
        self._drops_invalid = 0
        self._drops_rx_overflow = 0

    @property
    def node(self) -> int:
        return self._node

    @property
    def status(self) -> ModemStatus:
        return ModemStatus(
            queue_len=len(self._queue), sent=self._sent, received=self._received,
            drops_queue_full=self._drops_queue_full, drops_too_long=self._drops_too_long,
            drops_invalid=self._drops_invalid, drops_rx_overflow=self._drops_rx_overflow,
            tx_times_us=tuple(self._tx_times_us))

    def submit(self, payload: bytes, t_us: int) -> bool:
        """Queue a frame for broadcast; False (and counted) if the modem refuses it."""
        if (not isinstance(payload, (bytes, bytearray, memoryview)) or len(payload) == 0
                or isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer))):
            self._drops_invalid += 1
            return False
        payload = bytes(payload)
        if len(payload) > self._medium.params.max_frame_bytes or (
                self._slot_us > 0 and self._medium.airtime_us(len(payload)) > self._slot_us):
            self._drops_too_long += 1
            return False
        if len(self._queue) >= self._params.queue_limit_frames:
            self._drops_queue_full += 1
            return False
        self._queue.append((payload, int(t_us)))
        return True

    def step(self, t_us: int, positions_ne_m) -> None:
        """Run the MAC at ``t_us``; may start one transmission on the medium."""
        if not self._queue or self._medium.channel_busy(self._node, t_us):
            self._backoff_end_us = None
            return
        if self._backoff_end_us is None:
            self._backoff_end_us = t_us + int(self._rng.integers(
                self._backoff_min_us, self._backoff_max_us, endpoint=True))
        if t_us < self._backoff_end_us:
            return
        payload, _submitted_us = self._queue[0]
        if self._slot_us > 0 and not self._fits_in_my_slot(t_us, len(payload)):
            return
        self._medium.start_transmission(self._node, payload, t_us, positions_ne_m)
        self._queue.popleft()
        self._sent += 1
        self._tx_times_us.append(int(t_us))
        self._backoff_end_us = None

    def deliver(self, delivery: Delivery) -> None:
        """Hand the modem a frame the medium decoded at this node."""
        if delivery.receiver != self._node:
            raise ValueError(f"delivery for node {delivery.receiver} routed to modem "
                             f"{self._node}")
        if len(self._inbox) >= self._params.rx_buffer_limit_frames:
            self._drops_rx_overflow += 1
            return
        self._inbox.append((delivery.payload, delivery.rx_end_us))
        self._received += 1

    def take_received(self) -> list[tuple[bytes, int]]:
        """Frames received since the last call, as (payload, rx timestamp us), in order."""
        frames, self._inbox = self._inbox, []
        return frames

    def _fits_in_my_slot(self, t_us: int, n_bytes: int) -> bool:
        cycle_us = self._slot_us * self._params.tdma_slots
        slot_start_us = self._my_slot * self._slot_us
        into_cycle_us = t_us % cycle_us
        airtime_us = self._medium.airtime_us(n_bytes)
        return (slot_start_us <= into_cycle_us
                and into_cycle_us + airtime_us <= slot_start_us + self._slot_us)


def route_deliveries(deliveries: Sequence[Delivery],
                     modems: Sequence[AcousticModem]) -> None:
    """Give each delivery to its receiver's modem (``modems`` indexed by node)."""
    for delivery in deliveries:
        modems[delivery.receiver].deliver(delivery)
