"""The shared underwater acoustic medium: propagation, half duplex, collisions, losses.

Reads:   transmissions started by the modems (``start_transmission``: node, payload bytes,
         start time, the vehicles' true positions), and the simulated time of each physics
         step (``advance``). Times are integer microseconds of simulated time.
Writes:  ``Delivery`` records for the frames each receiver decoded, once each reception is
         over; per-node counters (``stats``) of frames sent, airtime used and every reason
         a reception was lost.
Params:  ``AcousticParams``: sound speed, bit rate, preamble and guard times, largest frame,
         the link budget of ``sitl.acoustic.link_budget`` (carrier, band, source level,
         spreading, noise, error model), detection and interference thresholds, capture
         margin, extra random loss and burst outages.

Model, in the order a reception is judged:

- Broadcast. A transmission from node s at t0 reaches every other node r during
  [t0 + d/c, t0 + d/c + airtime), half open, with d the horizontal distance between s and
  r at t0 and c the sound speed. Using the distance at the start is exact to well under a
  millisecond here: vehicles move ~0.5 m/s, so d changes by ~0.3 m (0.2 ms) during a
  0.5 s frame. The SNR of the arrival comes from the link budget at that distance.
  Airtime = preamble + guard + 8 * bytes / bit rate; the guard is the multipath tail, part
  of the time the frame occupies the channel.
- Half duplex: if r transmits at any instant of the arrival interval, the frame is lost.
- Collision: an arrival A at r is lost if another arrival B at r overlaps it and B is
  strong enough to interfere there (B's SNR >= interference_threshold_db, UnetStack's
  "interference range"); weaker arrivals are just part of the noise. With a capture margin
  set, A survives every overlapping B it exceeds by at least that margin (power capture,
  whatever the order of arrival). Two frames of the same sender never collide with each
  other: its own guard time separates them (the Doppler shift of back-to-back frames is a
  fraction of a millisecond). So two audible frames overlapping at r are both lost.
- Range loss: a draw against the frame error rate FER(SNR, 8 * bytes) of the link budget.
- Extra loss: a draw against ``extra_loss_rate`` (anything the model leaves out).
- Outage: the whole medium has burst outages (a passing ship, a bubble plume): every
  reception that overlaps an outage, at every receiver, is lost. Outage onsets are a
  Poisson process of rate ``outage_rate_per_s`` over the time between outages, durations
  are exponential with mean ``outage_mean_s``. Outages do not silence carrier sense or
  collisions: the energy still arrives, the decoders just cannot use it. Scheduled outages
  (``outage_windows_s``, each [start, end) in simulated seconds) silence the whole channel
  the same way at known times, for tests of recovery.

Each loss is counted once, under the first reason in that list. A reception is decided
only when ``advance`` reaches its end time (a later transmission may still hit its tail
until then), exactly once, in the order (end time, receiver, transmission number).

Carrier sense (``channel_busy``): a node's channel is busy while it transmits or while any
arrival at it has SNR >= detection_threshold_db (UnetStack's "detection range"). Setting
the detection threshold to +inf turns sensing of others off (pure ALOHA).

Determinism: two child generators are spawned from the constructor's Generator, one for
the loss draws (exactly two uniforms per reception, whatever the outcome) and one for the
outage timeline (so outages do not depend on traffic). Same seed and same calls, same
deliveries. Times passed to ``start_transmission`` and ``advance`` must never decrease.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from messages.units import BITS_PER_BYTE, US_PER_S
from sitl.acoustic import link_budget as lb
from sitl.acoustic.link_budget import ErrorModel

DEFAULT_SOUND_SPEED_M_S = 1500.0
DEFAULT_PREAMBLE_S = 0.1             # synchronisation preamble before the data bits
DEFAULT_GUARD_S = 0.05               # silence for the multipath tail after the data
DEFAULT_MAX_FRAME_BYTES = 64         # EvoLogics S2C instant message / nanomodem limit
# Thresholds on in-band SNR, calibrated with the default link budget to UnetStack's
# protocol channel: detection ~2.5 km, interference ~3.0 km.
DEFAULT_DETECTION_THRESHOLD_DB = 5.0
DEFAULT_INTERFERENCE_THRESHOLD_DB = 1.0
DEFAULT_OUTAGE_MEAN_S = 10.0
POSITION_DIMS = 2                    # (north_m, east_m)
_RNG_STREAMS = 2                     # loss draws, outage timeline
_DRAWS_PER_RECEPTION = 2             # range-loss uniform, extra-loss uniform


@dataclass(frozen=True)
class AcousticParams:
    """Everything about the medium and the modems' physical layer (SI units in names)."""

    sound_speed_m_s: float = DEFAULT_SOUND_SPEED_M_S
    bit_rate_bps: float = lb.DEFAULT_BIT_RATE_BPS
    preamble_s: float = DEFAULT_PREAMBLE_S
    guard_s: float = DEFAULT_GUARD_S
    max_frame_bytes: int = DEFAULT_MAX_FRAME_BYTES
    freq_khz: float = lb.DEFAULT_FREQ_KHZ
    bandwidth_khz: float = lb.DEFAULT_BANDWIDTH_KHZ
    source_level_db: float = lb.DEFAULT_SOURCE_LEVEL_DB
    spreading_k: float = lb.DEFAULT_SPREADING_K
    shipping_activity: float = lb.DEFAULT_SHIPPING_ACTIVITY
    wind_speed_m_s: float = lb.DEFAULT_WIND_M_S
    error_model: ErrorModel = ErrorModel.BFSK_NONCOHERENT
    per_threshold_db: float = lb.NS3_PER_THRESHOLD_DB
    detection_threshold_db: float = DEFAULT_DETECTION_THRESHOLD_DB
    interference_threshold_db: float = DEFAULT_INTERFERENCE_THRESHOLD_DB
    capture_margin_db: float | None = None      # None: no capture, overlaps lose both
    extra_loss_rate: float = 0.0                # probability in [0, 1]
    outage_rate_per_s: float = 0.0              # 0: no outages
    outage_mean_s: float = DEFAULT_OUTAGE_MEAN_S
    # Outages of the whole channel at set times: ((start_s, end_s), ...), half open
    outage_windows_s: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        # Scenario files give the model by name; the dataclass is frozen, hence setattr.
        object.__setattr__(self, "error_model", ErrorModel(self.error_model))
        object.__setattr__(self, "outage_windows_s", _outage_windows(self.outage_windows_s))
        lb.validate_link_budget(self)
        if not (math.isfinite(self.sound_speed_m_s) and self.sound_speed_m_s > 0.0):
            raise ValueError(f"AcousticParams.sound_speed_m_s must be finite and > 0, "
                             f"got {self.sound_speed_m_s!r}")
        for name in ("preamble_s", "guard_s", "outage_rate_per_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"AcousticParams.{name} must be finite and >= 0, "
                                 f"got {value!r}")
        if not (math.isfinite(self.outage_mean_s) and self.outage_mean_s > 0.0):
            raise ValueError(f"AcousticParams.outage_mean_s must be finite and > 0, "
                             f"got {self.outage_mean_s!r}")
        if not (isinstance(self.max_frame_bytes, int) and self.max_frame_bytes >= 1):
            raise ValueError(f"AcousticParams.max_frame_bytes must be an int >= 1, "
                             f"got {self.max_frame_bytes!r}")
        if not (0.0 <= self.extra_loss_rate <= 1.0):
            raise ValueError(f"AcousticParams.extra_loss_rate must be in [0, 1], "
                             f"got {self.extra_loss_rate!r}")
        # +inf is allowed for both thresholds: "never sensed" / "never interferes".
        for name in ("detection_threshold_db", "interference_threshold_db"):
            value = getattr(self, name)
            if math.isnan(value) or value == -math.inf:
                raise ValueError(f"AcousticParams.{name} must be a number or +inf, "
                                 f"got {value!r}")
        if self.interference_threshold_db > self.detection_threshold_db:
            # A frame loud enough to be sensed is loud enough to spoil another one.
            raise ValueError("interference_threshold_db must be <= detection_threshold_db")
        if self.capture_margin_db is not None and not (
                math.isfinite(self.capture_margin_db) and self.capture_margin_db >= 0.0):
            raise ValueError(f"AcousticParams.capture_margin_db must be None or finite "
                             f"and >= 0, got {self.capture_margin_db!r}")


def _outage_windows(windows: object) -> tuple[tuple[float, float], ...]:
    """``outage_windows_s`` as a tuple of (start_s, end_s) pairs, or a ValueError saying why not."""
    usage = "AcousticParams.outage_windows_s must be a list of [start_s, end_s] pairs with 0 <= start_s < end_s"
    if not isinstance(windows, (list, tuple)):
        raise ValueError(f"{usage}, got {windows!r}")
    out = []
    for window in windows:
        if not (isinstance(window, (list, tuple)) and len(window) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                        for v in window)
                and 0 <= window[0] < window[1]):
            raise ValueError(f"{usage}, got {window!r}")
        out.append((float(window[0]), float(window[1])))
    return tuple(sorted(out))


@dataclass(frozen=True, slots=True)
class Delivery:
    """A frame decoded by ``receiver``; ``rx_end_us`` is the timestamp it gets."""

    receiver: int
    sender: int
    payload: bytes
    rx_start_us: int
    rx_end_us: int
    snr_db: float


@dataclass(frozen=True, slots=True)
class NodeStats:
    """Counters of one node: as a sender (sent, airtime_us) and as a receiver (the rest)."""

    sent: int = 0
    airtime_us: int = 0
    received: int = 0
    lost_half_duplex: int = 0
    lost_collision: int = 0
    lost_range: int = 0
    lost_extra: int = 0
    lost_outage: int = 0

    @property
    def lost_total(self) -> int:
        return (self.lost_half_duplex + self.lost_collision + self.lost_range
                + self.lost_extra + self.lost_outage)


@dataclass(slots=True)
class _Arrival:
    seq: int                 # number of the transmission, in start order
    sender: int
    receiver: int
    payload: bytes
    rx_start_us: int
    rx_end_us: int
    snr_db: float
    fer: float
    decided: bool = False


def _overlap(a_start: int, a_end: int, b_start: int, b_end: int) -> bool:
    # Half-open intervals: a frame that ends exactly when another starts does not overlap.
    return a_start < b_end and b_start < a_end


def _check_time(t_us: object) -> int:
    if isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer)) or t_us < 0:
        raise ValueError(f"t_us must be an int >= 0 (simulated microseconds), got {t_us!r}")
    return int(t_us)


class AcousticMedium:
    """The water between ``n_nodes`` acoustic modems (nodes 0 .. n_nodes - 1)."""

    def __init__(self, n_nodes: int, params: AcousticParams,
                 rng: np.random.Generator) -> None:
        if isinstance(n_nodes, bool) or not isinstance(n_nodes, int) or n_nodes < 1:
            raise ValueError(f"n_nodes must be an int >= 1, got {n_nodes!r}")
        if not isinstance(params, AcousticParams):
            raise ValueError("params must be an AcousticParams")
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a seeded numpy.random.Generator")
        self._n = n_nodes
        self._params = params
        self._loss_rng, self._outage_rng = rng.spawn(_RNG_STREAMS)
        self._now_us = 0
        self._seq = 0
        self._tx: list[list[tuple[int, int]]] = [[] for _ in range(n_nodes)]
        self._arrivals: list[list[_Arrival]] = [[] for _ in range(n_nodes)]
        # One dict per node with the fields of NodeStats.
        self._counters = [dict.fromkeys(NodeStats.__dataclass_fields__, 0)
                          for _ in range(n_nodes)]
        # Outage timeline: generated lazily up to _outage_horizon_us.
        self._outages: list[tuple[int, int]] = []
        self._outage_horizon_us = 0
        self._scheduled_outages_us = [(round(a * US_PER_S), round(b * US_PER_S))
                                      for a, b in params.outage_windows_s]
        #: called as on_transmit(t_us, node, payload) for every transmission (logging, tests)
        self.on_transmit: Callable[[int, int, bytes], None] | None = None

    # --- read-only views -------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        return self._n

    @property
    def params(self) -> AcousticParams:
        return self._params

    @property
    def stats(self) -> tuple[NodeStats, ...]:
        """A snapshot of every node's counters, indexed by node."""
        return tuple(NodeStats(**c) for c in self._counters)

    def airtime_us(self, n_bytes: int) -> int:
        """Channel time of a frame of ``n_bytes``: preamble + guard + bits / bit rate."""
        if isinstance(n_bytes, bool) or not isinstance(n_bytes, int) or n_bytes < 0:
            raise ValueError(f"n_bytes must be an int >= 0, got {n_bytes!r}")
        p = self._params
        seconds = p.preamble_s + p.guard_s + n_bytes * BITS_PER_BYTE / p.bit_rate_bps
        return round(seconds * US_PER_S)

    def propagation_delay_us(self, range_m: float) -> int:
        """Travel time of sound over ``range_m``, rounded to the microsecond."""
        return round(range_m / self._params.sound_speed_m_s * US_PER_S)

    def is_transmitting(self, node: int, t_us: int) -> bool:
        self._check_node(node)
        t_us = _check_time(t_us)
        return any(start <= t_us < end for start, end in self._tx[node])

    def channel_busy(self, node: int, t_us: int) -> bool:
        """Carrier sense at ``node``: its own transmission, or a detectable arrival now."""
        if self.is_transmitting(node, t_us):
            return True
        threshold_db = self._params.detection_threshold_db
        return any(a.rx_start_us <= t_us < a.rx_end_us and a.snr_db >= threshold_db
                   for a in self._arrivals[node])

    # --- transmissions ---------------------------------------------------------------

    def start_transmission(self, node: int, payload: bytes, t_us: int,
                           positions_ne_m) -> int:
        """Broadcast ``payload`` from ``node`` starting at ``t_us``; returns the end time.

        ValueError if the payload is empty or longer than ``max_frame_bytes``, the node is
        already transmitting, time went backwards, or the positions are not (n_nodes, 2).
        """
        self._check_node(node)
        t_us = _check_time(t_us)
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise ValueError(f"payload must be bytes, got {type(payload).__name__}")
        payload = bytes(payload)
        if not payload:
            raise ValueError("payload must not be empty")
        if len(payload) > self._params.max_frame_bytes:
            raise ValueError(f"frame of {len(payload)} bytes is longer than "
                             f"max_frame_bytes = {self._params.max_frame_bytes}")
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        if self.is_transmitting(node, t_us):
            raise ValueError(f"node {node} is already transmitting at {t_us} us")
        pos = self._check_positions(positions_ne_m)
        self._now_us = t_us
        airtime_us = self.airtime_us(len(payload))
        end_us = t_us + airtime_us
        self._tx[node].append((t_us, end_us))
        n_bits = len(payload) * BITS_PER_BYTE
        seq = self._seq
        self._seq += 1
        for receiver in range(self._n):
            if receiver == node:
                continue
            range_m = math.hypot(*(pos[receiver] - pos[node]))
            delay_us = self.propagation_delay_us(range_m)
            snr = lb.snr_db(range_m, self._params)
            self._arrivals[receiver].append(_Arrival(
                seq=seq, sender=node, receiver=receiver, payload=payload,
                rx_start_us=t_us + delay_us, rx_end_us=end_us + delay_us, snr_db=snr,
                fer=lb.frame_error_rate(snr, n_bits, self._params)))
        counters = self._counters[node]
        counters["sent"] += 1
        counters["airtime_us"] += airtime_us
        if self.on_transmit is not None:
            self.on_transmit(t_us, node, payload)
        return end_us

    def advance(self, t_us: int, positions_ne_m=None) -> list[Delivery]:
        """Decide every reception that ended by ``t_us``; return the decoded ones.

        ``positions_ne_m`` is accepted so the world can hand every device the same step
        arguments; it is validated but not used, since geometry is frozen at the start of
        each transmission.
        """
        t_us = _check_time(t_us)
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        if positions_ne_m is not None:
            self._check_positions(positions_ne_m)
        self._now_us = t_us
        finished = [a for per_node in self._arrivals for a in per_node
                    if not a.decided and a.rx_end_us <= t_us]
        if not finished:
            return []
        finished.sort(key=lambda a: (a.rx_end_us, a.receiver, a.seq))
        deliveries: list[Delivery] = []
        for arrival in finished:
            reason = self._judge(arrival)
            arrival.decided = True
            counters = self._counters[arrival.receiver]
            if reason is None:
                counters["received"] += 1
                deliveries.append(Delivery(
                    receiver=arrival.receiver, sender=arrival.sender,
                    payload=arrival.payload, rx_start_us=arrival.rx_start_us,
                    rx_end_us=arrival.rx_end_us, snr_db=arrival.snr_db))
            else:
                counters[reason] += 1
        self._prune()
        return deliveries

    # --- internals -------------------------------------------------------------------

    def _judge(self, a: _Arrival) -> str | None:
        """The loss counter name for this reception, or None if it is decoded."""
        # Always two draws, so the stream does not depend on the outcome.
        u_range, u_extra = self._loss_rng.random(_DRAWS_PER_RECEPTION)
        if any(_overlap(a.rx_start_us, a.rx_end_us, start, end)
               for start, end in self._tx[a.receiver]):
            return "lost_half_duplex"
        if self._collided(a):
            return "lost_collision"
        if u_range < a.fer:
            return "lost_range"
        if u_extra < self._params.extra_loss_rate:
            return "lost_extra"
        if self._in_outage(a.rx_start_us, a.rx_end_us):
            return "lost_outage"
        return None

    def _collided(self, a: _Arrival) -> bool:
        p = self._params
        for b in self._arrivals[a.receiver]:
            if (b is a or b.sender == a.sender or b.snr_db < p.interference_threshold_db
                    or not _overlap(a.rx_start_us, a.rx_end_us, b.rx_start_us, b.rx_end_us)):
                continue
            if p.capture_margin_db is None or a.snr_db < b.snr_db + p.capture_margin_db:
                return True
        return False

    def _in_outage(self, start_us: int, end_us: int) -> bool:
        if any(_overlap(start_us, end_us, o_start, o_end) for o_start, o_end in self._scheduled_outages_us):
            return True
        if self._params.outage_rate_per_s == 0.0:
            return False
        self._extend_outages(end_us)
        return any(_overlap(start_us, end_us, o_start, o_end)
                   for o_start, o_end in self._outages)

    def _extend_outages(self, until_us: int) -> None:
        p = self._params
        mean_gap_us = US_PER_S / p.outage_rate_per_s
        mean_len_us = p.outage_mean_s * US_PER_S
        while self._outage_horizon_us < until_us:
            gap_us, len_us = self._outage_rng.exponential((mean_gap_us, mean_len_us))
            start_us = self._outage_horizon_us + round(gap_us)
            end_us = start_us + round(len_us)
            self._outages.append((start_us, end_us))
            self._outage_horizon_us = end_us

    def _prune(self) -> None:
        # Nothing that ended before every undecided reception began (and before now, since
        # new receptions start at or after now) can matter again.
        horizon_us = min((a.rx_start_us for per_node in self._arrivals for a in per_node
                          if not a.decided), default=self._now_us)
        horizon_us = min(horizon_us, self._now_us)
        for node in range(self._n):
            self._arrivals[node] = [a for a in self._arrivals[node]
                                    if not (a.decided and a.rx_end_us <= horizon_us)]
            self._tx[node] = [iv for iv in self._tx[node] if iv[1] > horizon_us]
        self._outages = [iv for iv in self._outages if iv[1] > horizon_us]

    def _check_node(self, node: int) -> None:
        if isinstance(node, bool) or not isinstance(node, (int, np.integer)) \
                or not 0 <= node < self._n:
            raise ValueError(f"node must be an int in [0, {self._n}), got {node!r}")

    def _check_positions(self, positions_ne_m) -> np.ndarray:
        pos = np.asarray(positions_ne_m, dtype=float)
        if pos.shape != (self._n, POSITION_DIMS) or not np.all(np.isfinite(pos)):
            raise ValueError(f"positions_ne_m must be a finite ({self._n}, {POSITION_DIMS}) "
                             f"array of (north_m, east_m), got shape {pos.shape}")
        return pos
