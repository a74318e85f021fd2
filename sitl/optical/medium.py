"""The water between the optical modem heads: queues, airtime, line-of-sight losses, light.

Reads:   frames handed to a head for transmission (``send``: node, payload bytes, time), and
         once per physics step the heads' true positions (north_m, east_m) and the world-frame
         angle of each head's beam axis (rad, clockwise from north: hull heading + pan
         angle), with the simulated time (``advance``). Times are integer microseconds.
Writes:  ``Delivery`` records for the frames each head decoded, with their receive time;
         the optical power each photodiode sees (``received_power_W``: what a photodiode
         front end reports) and from which head (``power_from_W``); per-node counters
         (``stats``).
Params:  ``OpticalParams``: the link budget ``sitl.optical.link_budget.OpticalLinkParams``
         (LED, water, receiver, bit rate, largest frame, range limit), the per-frame
         overhead in bits and the depth of each head's transmit queue.

Model:

- Geometry (horizontal plane, heads at the same depth): the pointing error of head i
  toward head j is its beam axis minus the bearing from i to j, wrapped to (-pi, pi]. The
  power at receiver r from transmitter s is the link budget with phi = error of s toward
  r and psi = error of r toward s (``power_matrix_W``). Light crosses 2 m in 9 ns, so
  there is no propagation delay at microsecond resolution.
- Every head emits all the time (data frames, or an idle pattern between them), so the
  photodiodes always have light to align on, and the light of every other head that
  reaches a receiver is interference for the frame it is decoding (its shot noise and its
  OOK variance, see ``link_budget.noise_variance_A2``).
- Full duplex: each head's LED and photodiode sit behind separate optics (different
  colours, one up and one down the blue-green window), so a head hears its partner while it
  sends. Hence no MAC and no carrier sense: each head's queue drains back to back.
- Frames: a frame sent at t starts at max(t, end of that head's previous frame) and lasts
  airtime = (overhead bits + 8 * bytes) / bit rate; it is broadcast (whoever is in the
  beam can decode it). Each head holds at most ``tx_queue_frames`` frames not yet finished;
  ``send`` returns None (counted as ``dropped_queue_full``) when its queue is full, so the
  modem firmware above sees back-pressure.
- Reception: decided once, by the first ``advance`` whose time reaches the frame's end,
  with the geometry of that call (at most one physics step after the end; heads move a
  fraction of a degree per step). No light from the sender (beyond ``max_range_m``,
  outside the receiver's field of view, behind the LED) loses it as ``lost_no_light``.
  Otherwise it is lost as ``lost_errors`` with the probability FER(SINR, overhead +
  8 * bytes) of the link budget. Receptions are decided in the order (end time, receiver,
  frame number).

Determinism: one child generator is spawned from the constructor's Generator, and each
(frame, receiver) pair draws exactly one uniform, whatever the outcome. Same seed and
same calls, same deliveries. Times passed to ``send`` and ``advance`` must never decrease.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sitl.optical import link_budget as lb
from sitl.optical.link_budget import OpticalLinkParams
from sitl.optical.pair_geometry import PairGeometry, pair_geometry

US_PER_S = 1_000_000
#: Per frame: 32-bit preamble, 16-bit sync word, 16-bit length and a CRC-32 trailer.
DEFAULT_FRAME_OVERHEAD_BITS = 96
#: Frames a head may hold (in the air or waiting): about 0.15 s of back-to-back 280-byte
#: frames at 1 Mbit/s, a burst read's worth.
DEFAULT_TX_QUEUE_FRAMES = 64
POSITION_DIMS = 2                    # (north_m, east_m)
_RNG_STREAMS = 1                     # loss draws
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class OpticalParams:
    """The optical medium: the link budget of every head pair plus framing and queues."""

    link: OpticalLinkParams = field(default_factory=OpticalLinkParams)
    frame_overhead_bits: int = DEFAULT_FRAME_OVERHEAD_BITS
    tx_queue_frames: int = DEFAULT_TX_QUEUE_FRAMES

    def __post_init__(self) -> None:
        if not isinstance(self.link, OpticalLinkParams):
            raise ValueError("OpticalParams.link must be an OpticalLinkParams")
        for name in ("frame_overhead_bits", "tx_queue_frames"):
            value = getattr(self, name)
            minimum = 0 if name == "frame_overhead_bits" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"OpticalParams.{name} must be an int >= {minimum}, "
                                 f"got {value!r}")


@dataclass(frozen=True, slots=True)
class Delivery:
    """A frame decoded by ``receiver``; ``rx_end_us`` is the time it is received."""

    receiver: int
    sender: int
    payload: bytes
    tx_start_us: int
    rx_end_us: int
    power_W: float          # optical power from the sender when the frame was decided
    snr_db: float           # its SINR


@dataclass(frozen=True, slots=True)
class NodeStats:
    """Counters of one head: as a sender (sent, airtime_us, dropped_queue_full), as a
    receiver (the rest)."""

    sent: int = 0
    airtime_us: int = 0
    dropped_queue_full: int = 0
    received: int = 0
    lost_no_light: int = 0
    lost_errors: int = 0

    @property
    def lost_total(self) -> int:
        return self.lost_no_light + self.lost_errors


@dataclass(slots=True)
class _Frame:
    seq: int
    sender: int
    payload: bytes
    start_us: int
    end_us: int


def wrap_pi(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, _TWO_PI)
    return math.pi if wrapped == -math.pi else wrapped


def pointing_errors_rad(positions_ne_m: np.ndarray, beam_axes_rad: np.ndarray) -> np.ndarray:
    """(n, n) array: [i, j] is head i's beam axis minus the bearing from i to j, in
    (-pi, pi]; the diagonal is 0. This is the truth the run logs call delta phi.

    Array arithmetic over all pairs at once: the medium calls this every physics step, and
    a Python loop over n^2 pairs was a fifth of the world's time for three vehicles."""
    pos = np.asarray(positions_ne_m, dtype=float)
    axes = np.asarray(beam_axes_rad, dtype=float)
    north, east = pos[:, 0], pos[:, 1]
    bearing = np.arctan2(east[np.newaxis, :] - east[:, np.newaxis], north[np.newaxis, :] - north[:, np.newaxis])
    err = np.pi - np.remainder(np.pi - (axes[:, np.newaxis] - bearing), _TWO_PI)   # (-pi, pi]
    err[np.diag_indices(len(axes))] = 0.0
    return err


class PowerModel:
    """The link equation of ``sitl.optical.link_budget.received_power_W`` over every pair at
    once, its constants worked out once (the scalar function stays the reference, and
    tests/test_optical_medium.py holds the two equal)."""

    def __init__(self, link: OpticalLinkParams, n_nodes: int | None = None) -> None:
        self._diagonal = np.diag_indices(n_nodes) if n_nodes is not None else None
        self.m = link.lambertian_order
        self.led_power_W = float(link.led_power_W)
        self.scale_m2 = (link.tx_optics_efficiency * link.rx_optics_efficiency * (self.m + 1.0)
                         / (2.0 * math.pi) * link.rx_aperture_m2)
        self.extinction_1_m = link.extinction_1_m
        self.max_range_m = link.max_range_m
        self.fov_rad = link.rx_fov_half_angle_rad

    def matrix_W(self, positions_ne_m: np.ndarray, errors_rad: np.ndarray) -> np.ndarray:
        """(n, n): [r, s] the power at head r's detector from head s's LED, W, given the
        pointing errors of :func:`pointing_errors_rad` (a few small array operations: at
        three heads numpy's per-call cost is what counts, so no masks beyond need)."""
        pos = np.asarray(positions_ne_m, dtype=float)
        north, east = pos[:, 0], pos[:, 1]
        range_m = np.hypot(north[np.newaxis, :] - north[:, np.newaxis], east[np.newaxis, :] - east[:, np.newaxis])
        psi = np.abs(errors_rad)            # [r, s]: receiver r's error toward s
        phi = psi.T                         # [r, s]: sender s's error toward r
        lit = (range_m <= self.max_range_m) & (psi <= self.fov_rad) & (phi < 0.5 * math.pi)
        lit[self._diagonal if self._diagonal is not None else np.diag_indices(len(pos))] = False
        d_m = np.maximum(range_m, lb.FAR_FIELD_MIN_RANGE_M)
        cos_phi = np.maximum(np.cos(phi), 0.0)   # behind the LED: 0 (and masked) rather than NaN
        gain = cos_phi ** self.m * np.cos(psi) * np.exp(-self.extinction_1_m * d_m) / (d_m * d_m)
        return (self.led_power_W * self.scale_m2) * gain * lit


def power_matrix_W(positions_ne_m: np.ndarray, beam_axes_rad: np.ndarray,
                   link: OpticalLinkParams) -> np.ndarray:
    """(n, n) array: [r, s] is the optical power at head r's detector from head s, W."""
    pos = np.asarray(positions_ne_m, dtype=float)
    return PowerModel(link).matrix_W(pos, pointing_errors_rad(pos, beam_axes_rad))


def _check_time(t_us: object) -> int:
    if isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer)) or t_us < 0:
        raise ValueError(f"t_us must be an int >= 0 (simulated microseconds), got {t_us!r}")
    return int(t_us)


class OpticalMedium:
    """The line-of-sight water between ``n_nodes`` optical heads (nodes 0 .. n_nodes - 1)."""

    def __init__(self, n_nodes: int, params: OpticalParams, rng: np.random.Generator) -> None:
        if isinstance(n_nodes, bool) or not isinstance(n_nodes, int) or n_nodes < 1:
            raise ValueError(f"n_nodes must be an int >= 1, got {n_nodes!r}")
        if not isinstance(params, OpticalParams):
            raise ValueError("params must be an OpticalParams")
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a seeded numpy.random.Generator")
        self._n = n_nodes
        self._params = params
        (self._loss_rng,) = rng.spawn(_RNG_STREAMS)
        self._now_us = 0
        self._seq = 0
        self._busy_until_us = [0] * n_nodes
        self._backlog: list[deque[int]] = [deque() for _ in range(n_nodes)]  # end times
        self._pending: list[_Frame] = []
        #: the earliest end of a pending frame (None: none pending); kept by send and advance
        self._next_end_us: int | None = None
        self._power_model = PowerModel(params.link, n_nodes)
        #: ranges, pointing errors and powers at the last advance
        self._geometry = PairGeometry.zeros(n_nodes)
        #: (receiver, sender, frame bits) -> (SINR, FER) at that geometry: emptied with every
        #: new geometry (the two are pure functions of it and the frame's length)
        self._link_cache: dict[tuple[int, int, int], tuple[float, float]] = {}
        self._counters = [dict.fromkeys(NodeStats.__dataclass_fields__, 0)
                          for _ in range(n_nodes)]
        #: called as on_transmit(start_us, node, payload) for every frame sent (logs, tests)
        self.on_transmit: Callable[[int, int, bytes], None] | None = None

    # --- read-only views -------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        return self._n

    @property
    def params(self) -> OpticalParams:
        return self._params

    @property
    def stats(self) -> tuple[NodeStats, ...]:
        """A snapshot of every node's counters, indexed by node."""
        return tuple(NodeStats(**c) for c in self._counters)

    def sent(self, node: int) -> int:
        """Frames ``node`` has put in the air (``stats[node].sent`` without the snapshot)."""
        self._check_node(node)
        return self._counters[node]["sent"]

    @property
    def geometry(self) -> PairGeometry:
        """Ranges, pointing errors and powers at the last ``advance`` (truth; not to modify)."""
        return self._geometry

    def airtime_us(self, n_bytes: int) -> int:
        """Channel time of a frame of ``n_bytes``: (overhead + 8 * bytes) / bit rate."""
        if isinstance(n_bytes, bool) or not isinstance(n_bytes, int) or n_bytes < 0:
            raise ValueError(f"n_bytes must be an int >= 0, got {n_bytes!r}")
        return round(self._frame_bits(n_bytes) / self._params.link.bit_rate_bps * US_PER_S)

    def received_power_W(self, receiver: int) -> float:
        """Total optical power on ``receiver``'s detector at the last ``advance``, W."""
        self._check_node(receiver)
        return self._geometry.row_power_W[receiver]

    def power_from_W(self, receiver: int, sender: int) -> float:
        """Optical power on ``receiver``'s detector from ``sender``'s LED, W (truth)."""
        self._check_node(receiver)
        self._check_node(sender)
        return self._geometry.power_W[receiver][sender]

    def pointing_error_rad(self, node: int, toward: int) -> float:
        """Head ``node``'s beam axis minus its true bearing to ``toward`` (truth)."""
        self._check_node(node)
        self._check_node(toward)
        return self._geometry.errors_rad[node][toward]

    def range_m(self, node: int, other: int) -> float:
        """Range between heads ``node`` and ``other`` at the last ``advance``, m (truth)."""
        self._check_node(node)
        self._check_node(other)
        return self._geometry.range_m[node][other]

    def backlog(self, node: int) -> int:
        """Frames of ``node`` in the air or waiting at the medium's current time."""
        self._check_node(node)
        # End times only grow (frames go back to back), and the medium's time never goes
        # back: the frames that have ended are the front of the deque, and send would drop
        # them before looking at it anyway.
        backlog = self._backlog[node]
        while backlog and backlog[0] <= self._now_us:
            backlog.popleft()
        return len(backlog)

    def busy_until_us(self, node: int) -> int:
        """When ``node``'s last queued frame ends (its next frame can start then)."""
        self._check_node(node)
        return self._busy_until_us[node]

    # --- transmissions and steps -----------------------------------------------------

    def send(self, node: int, payload: bytes, t_us: int) -> int | None:
        """Queue ``payload`` on ``node``'s head at ``t_us``; returns its end time, or None
        if the head's queue is full (the frame is dropped and counted).

        ValueError if the payload is empty or longer than the link's ``max_frame_bytes``,
        or time went backwards.
        """
        self._check_node(node)
        t_us = _check_time(t_us)
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise ValueError(f"payload must be bytes, got {type(payload).__name__}")
        payload = bytes(payload)
        if not payload:
            raise ValueError("payload must not be empty")
        if len(payload) > self._params.link.max_frame_bytes:
            raise ValueError(f"frame of {len(payload)} bytes is longer than "
                             f"max_frame_bytes = {self._params.link.max_frame_bytes}")
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        self._now_us = t_us
        backlog = self._backlog[node]
        while backlog and backlog[0] <= t_us:
            backlog.popleft()
        counters = self._counters[node]
        if len(backlog) >= self._params.tx_queue_frames:
            counters["dropped_queue_full"] += 1
            return None
        airtime_us = self.airtime_us(len(payload))
        start_us = max(t_us, self._busy_until_us[node])
        end_us = start_us + airtime_us
        self._busy_until_us[node] = end_us
        backlog.append(end_us)
        self._pending.append(_Frame(seq=self._seq, sender=node, payload=payload,
                                    start_us=start_us, end_us=end_us))
        if self._next_end_us is None or end_us < self._next_end_us:
            self._next_end_us = end_us
        self._seq += 1
        counters["sent"] += 1
        counters["airtime_us"] += airtime_us
        if self.on_transmit is not None:
            self.on_transmit(start_us, node, payload)
        return end_us

    def frames_due(self, t_us: int) -> bool:
        """Whether a frame in the air ends by ``t_us`` (so ``advance`` has one to judge)."""
        return self._next_end_us is not None and self._next_end_us <= t_us

    def advance_clock(self, t_us: int) -> None:
        """Move the medium's time to ``t_us`` without new geometry: for steps where no frame
        ends (``frames_due`` is False) and nobody reads the power, so the geometry of the last
        ``advance`` is not looked at. ValueError if time went backwards or a frame is due."""
        t_us = _check_time(t_us)
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        if self.frames_due(t_us):
            raise ValueError(f"a frame ends by t_us = {t_us}: advance() must judge it")
        self._now_us = t_us

    def advance(self, t_us: int, positions_ne_m, beam_axes_rad) -> list[Delivery]:
        """Take the heads' geometry at ``t_us`` and decide every frame that ended by then;
        returns the decoded ones, in (end time, receiver, frame number) order.

        ValueError if time went backwards, positions are not a finite (n_nodes, 2) array
        or beam axes not a finite (n_nodes,) array.
        """
        t_us = _check_time(t_us)
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        pos = self._check_positions(positions_ne_m)
        axes = self._check_axes(beam_axes_rad)
        return self.advance_heads(t_us, pos[:, 0].tolist(), pos[:, 1].tolist(), axes.tolist())

    def advance_heads(self, t_us: int, north_m: list[float], east_m: list[float],
                      beam_axes_rad: list[float]) -> list[Delivery]:
        """``advance`` with the geometry as lists of n floats (no arrays to build)."""
        t_us = _check_time(t_us)
        if t_us < self._now_us:
            raise ValueError(f"t_us = {t_us} is before the medium's time {self._now_us}")
        if not (len(north_m) == len(east_m) == len(beam_axes_rad) == self._n) \
                or not all(map(math.isfinite, north_m)) or not all(map(math.isfinite, east_m)) \
                or not all(map(math.isfinite, beam_axes_rad)):
            raise ValueError(f"the heads' geometry must be {self._n} finite north_m, east_m "
                             f"and beam axis values")
        self._now_us = t_us
        self._geometry = pair_geometry(north_m, east_m, beam_axes_rad, self._power_model)
        self._link_cache.clear()
        if not self.frames_due(t_us):
            return []
        finished = [f for f in self._pending if f.end_us <= t_us]
        self._pending = [f for f in self._pending if f.end_us > t_us]
        self._next_end_us = min((f.end_us for f in self._pending), default=None)
        judged = sorted(((f.end_us, receiver, f.seq, f) for f in finished
                         for receiver in range(self._n) if receiver != f.sender),
                        key=lambda item: item[:3])
        deliveries: list[Delivery] = []
        for _, receiver, _, frame in judged:
            delivery = self._judge(receiver, frame)
            if delivery is not None:
                deliveries.append(delivery)
        return deliveries

    # --- internals -------------------------------------------------------------------

    def _frame_bits(self, n_bytes: int) -> int:
        return self._params.frame_overhead_bits + n_bytes * lb.BITS_PER_BYTE

    def _judge(self, receiver: int, frame: _Frame) -> Delivery | None:
        # Always one draw, so the stream does not depend on the outcome.
        u = self._loss_rng.random()
        counters = self._counters[receiver]
        power_W = self._geometry.power_W[receiver][frame.sender]
        if power_W <= 0.0:
            counters["lost_no_light"] += 1
            return None
        key = (receiver, frame.sender, self._frame_bits(len(frame.payload)))
        cached = self._link_cache.get(key)
        if cached is None:
            interference_W = self._geometry.row_power_W[receiver] - power_W
            sinr = lb.snr(power_W, self._params.link, max(interference_W, 0.0))
            cached = self._link_cache[key] = (sinr, lb.frame_error_rate(lb.bit_error_rate(sinr), key[2]))
        sinr, fer = cached
        if u < fer:
            counters["lost_errors"] += 1
            return None
        counters["received"] += 1
        return Delivery(receiver=receiver, sender=frame.sender, payload=frame.payload,
                        tx_start_us=frame.start_us, rx_end_us=frame.end_us, power_W=power_W,
                        snr_db=lb.DB_PER_DECADE_POWER * math.log10(sinr))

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

    def _check_axes(self, beam_axes_rad) -> np.ndarray:
        axes = np.asarray(beam_axes_rad, dtype=float)
        if axes.shape != (self._n,) or not np.all(np.isfinite(axes)):
            raise ValueError(f"beam_axes_rad must be a finite ({self._n},) array of angles "
                             f"in rad, got shape {axes.shape}")
        return axes
