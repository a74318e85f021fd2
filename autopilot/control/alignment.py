"""Optical beam alignment on the modem's pan axis, paper section 4 (eqs. 16-21).

Reads: the vehicle's own believed position and heading (navigation filter), the
neighbour's ESTIMATED position p_hat_j = p_d_j(L_j gamma_hat_j) (eq. 20, built by
:func:`neighbour_estimate_ne_m` from the neighbour's path and the coordination subsystem's
estimate gamma_hat_j, never from the neighbour's true position), the received optical power
the modem's photodiode front end reports, and the simulated time ``t_s``; all passed in.
Writes: the desired world-frame beam angle (rough, eqs. 16-19), the pan command relative
to the hull (:func:`pan_command_rad`, :func:`clamp_pan_rad`) and, from
:class:`BeamAligner`, the refined beam angle (eq. 21) with the alignment state. Called at
the pan command rate (parameter OPT_PAN_RATE_HZ). Parameters: :class:`AlignmentGains`
(built from OPT_* by ``autopilot.optical_config``). Pure: no IO, no parameter store, no
clock.

Frames: local NED, positions (north_m, east_m), angles from north, clockwise positive,
like :mod:`autopilot.mission.path`. With x = north and y = east the paper's eqs. 16-18,

    alpha = pi/2 - arcsin(k)   if y_r >= y_t,   -pi/2 + arcsin(k)   otherwise,
    k = (x_r - x_t) / |p_r - p_t|,

are exactly atan2(y_r - y_t, x_r - x_t), the bearing from the transmitter to the receiver,
and eq. 19's sigma (3pi/2 - arcsin(k), pi/2 + arcsin(k)) is alpha + pi, the bearing back:
each head simply points at the other's position, so one function serves both ends. The
atan2 form is used (no case split, no arcsin near +-1 where it loses precision);
tests/test_alignment.py holds it against the arcsin forms.

Refinement (eq. 21): beam = rough + c + A sin(2 pi f (t - t0)), t0 the start of the sweep
and c its centre (0, or the offset of the lock just lost), so the command starts on the
sweep's centre without a jump. The two ends of a pair sweep at
f_alpha = 2 f_sigma, so their pair of pointing errors traces a figure of eight
(Lissajous) over the square of side 2A; the end with the lower system id takes f_alpha
(:func:`sweep_frequency_hz`). A starts at A0 and is multiplied by the growth factor after
every two periods of the SLOWER sweep (1 / f_sigma each) without lock, up to A_max (A is
min(A0 growth^k, A_max)); the growth falls on whole periods, where the sine is zero, so A
changes without a jump.

States of :class:`BeamAligner`:

- ROUGH: beam = rough. With refinement off it stays there for good (``--align rough``).
  With refinement on, power at or above the threshold locks at once (offset 0), and power
  below it for ``unlock_s`` starts a sweep.
- SWEEPING: beam = rough + the sweep. When the power reaches the threshold the sweep
  goes on, CENTRING. The power reported at an update was measured under the previous
  command, so what counts is the previous command's sweep value, not the current one.
- CENTRING: beam = rough + the sweep, which goes on until the power falls below the
  threshold again or half a period of this head's sweep has passed; then it locks on the
  middle of the offsets whose power was above the threshold. Why not lock at the first
  crossing, as eq. 21 could be read: the receiver's response is nearly flat inside its
  field of view and zero outside, so the power first passes the threshold at the edge of
  the field of view, and a lock there is lost to the first few tenths of a degree of drift of
  the rough angle. The middle of the lit arc is the middle of the field of view.
- LOCKED: beam = rough + the held offset (it tracks the rough angle as the vehicles move).
  Power below the threshold for ``unlock_s`` without a break starts a new sweep from A0
  around the rough angle plus the held offset. Why around the held offset: a lock is lost
  when the rough angle's error drifts (the neighbour's estimate drifts between its
  event-triggered broadcasts), so the beam is found again next to where it was; eq. 21's
  sweep around the rough angle alone would have to grow back to the whole error first.

A non-finite power (no report yet) counts as below the threshold. :meth:`BeamAligner.reset`
returns to ROUGH, for when the partner changes or the link is not scheduled.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

_TWO_PI = 2.0 * math.pi
#: Two positions closer than this have no bearing between them.
COINCIDENT_M = 1e-9
#: Amplitude growth happens after this many periods of the slower sweep without lock.
PERIODS_PER_GROWTH = 2
#: f_alpha / f_sigma of eq. 21's two sweeps.
FAST_TO_SLOW_RATIO = 2.0


def wrap_pi(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, _TWO_PI)
    return math.pi if wrapped == -math.pi else wrapped


def beam_angle_rad(own_ne_m: tuple[float, float], target_ne_m: tuple[float, float]) -> float | None:
    """Rough alignment (eqs. 16-19): the world-frame angle from ``own`` to ``target``, in
    (-pi, pi]; None if the two coincide (no bearing)."""
    d_north = target_ne_m[0] - own_ne_m[0]
    d_east = target_ne_m[1] - own_ne_m[1]
    if math.hypot(d_north, d_east) < COINCIDENT_M:
        return None
    return wrap_pi(math.atan2(d_east, d_north))


def neighbour_estimate_ne_m(path_point: Callable[[float], tuple[float, float]],
                            path_length_m: float, gamma_hat: float) -> tuple[float, float]:
    """Eq. 20: p_hat = p_d(L gamma_hat), the point of the neighbour's path at its estimated
    progress. ``path_point`` maps arc length (m) to (north_m, east_m), e.g. ``Path.point``
    (which clamps s to [0, L])."""
    if not (math.isfinite(path_length_m) and path_length_m > 0.0):
        raise ValueError(f"path_length_m must be finite and > 0, got {path_length_m!r}")
    if not math.isfinite(gamma_hat):
        raise ValueError(f"gamma_hat must be finite, got {gamma_hat!r}")
    north_m, east_m = path_point(path_length_m * gamma_hat)
    return float(north_m), float(east_m)


def pan_command_rad(beam_angle_world_rad: float, heading_rad: float) -> float:
    """The pan angle that puts the beam on ``beam_angle_world_rad`` from a hull on
    ``heading_rad`` (both clockwise from north), wrapped to (-pi, pi]; positive is to
    starboard."""
    return wrap_pi(beam_angle_world_rad - heading_rad)


def clamp_pan_rad(pan_rad: float, travel_rad: float) -> float:
    """Limit a pan command to the axis travel [-travel_rad, travel_rad]."""
    if not (math.isfinite(travel_rad) and travel_rad >= 0.0):
        raise ValueError(f"travel_rad must be finite and >= 0, got {travel_rad!r}")
    return min(max(pan_rad, -travel_rad), travel_rad)


def sweep_frequency_hz(own_id: int, partner_id: int, slow_hz: float) -> float:
    """The fixed rule of eq. 21's pair: the lower system id sweeps at f_alpha = 2 f_sigma,
    the higher at f_sigma = ``slow_hz``."""
    if own_id == partner_id:
        raise ValueError(f"a head cannot pair with itself (id {own_id})")
    if not (math.isfinite(slow_hz) and slow_hz > 0.0):
        raise ValueError(f"slow_hz must be finite and > 0, got {slow_hz!r}")
    return FAST_TO_SLOW_RATIO * slow_hz if own_id < partner_id else slow_hz


@dataclass(frozen=True)
class AlignmentGains:
    """Constants of the refined alignment; no defaults here (they live in autopilot.params).

    sweep_slow_hz: f_sigma, the slower of the pair's two sweep frequencies, Hz.
    sweep_a0_rad / sweep_amax_rad: first and largest sweep amplitude A, rad.
    sweep_growth: factor A is multiplied by after two slow periods without lock (> 1).
    lock_power_W: received optical power at or above which the beams count as aligned, W.
    unlock_s: time the power must stay below the threshold before a new sweep, s.
    """

    sweep_slow_hz: float
    sweep_a0_rad: float
    sweep_amax_rad: float
    sweep_growth: float
    lock_power_W: float
    unlock_s: float

    def __post_init__(self) -> None:
        for name in ("sweep_slow_hz", "sweep_a0_rad", "lock_power_W"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"AlignmentGains.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.unlock_s) and self.unlock_s >= 0.0):
            raise ValueError(f"AlignmentGains.unlock_s must be finite and >= 0, got {self.unlock_s!r}")
        if not (math.isfinite(self.sweep_growth) and self.sweep_growth >= 1.0):
            raise ValueError(f"AlignmentGains.sweep_growth must be >= 1, got {self.sweep_growth!r}")
        # A_max below A0 is allowed (the sweep then stays at A_max): each is a parameter
        # of its own, and a ground station may set them in either order.
        if not (math.isfinite(self.sweep_amax_rad) and 0.0 < self.sweep_amax_rad < math.pi):
            raise ValueError(f"AlignmentGains.sweep_amax_rad must be in (0, pi), "
                             f"got {self.sweep_amax_rad!r}")


class AlignState(enum.Enum):
    ROUGH = "rough"
    SWEEPING = "sweeping"
    CENTRING = "centring"   # the sweep has found light and is measuring the lit arc
    LOCKED = "locked"


class BeamAligner:
    """One head's refined alignment (eq. 21) as a deterministic state machine."""

    def __init__(self, gains: AlignmentGains, sweep_f_hz: float, refine: bool) -> None:
        if not isinstance(gains, AlignmentGains):
            raise ValueError("gains must be an AlignmentGains")
        if not (math.isfinite(sweep_f_hz) and sweep_f_hz > 0.0):
            raise ValueError(f"sweep_f_hz must be finite and > 0, got {sweep_f_hz!r}")
        self._g = gains
        self._f_hz = float(sweep_f_hz)
        self._refine = bool(refine)
        self._growth_period_s = PERIODS_PER_GROWTH / gains.sweep_slow_hz
        self._half_period_s = 0.5 / self._f_hz
        self._centring_since_s = 0.0
        self._lit_min_rad = self._lit_max_rad = 0.0
        self._centre_rad = 0.0
        self._t_last_s: float | None = None
        self._locks = 0
        self._first_lock_s: float | None = None
        self._enter(AlignState.ROUGH)

    # --- views ---------------------------------------------------------------------

    @property
    def state(self) -> AlignState:
        return self._state

    @property
    def locks(self) -> int:
        """How many times the head has locked since it was built (reset keeps the count)."""
        return self._locks

    @property
    def first_lock_s(self) -> float | None:
        """Time of the first lock, s; None until then."""
        return self._first_lock_s

    @property
    def sweep_f_hz(self) -> float:
        return self._f_hz

    @property
    def offset_rad(self) -> float:
        """Offset of the last command from the rough angle (the held one when LOCKED)."""
        return self._offset_rad

    @property
    def amplitude_rad(self) -> float:
        """Sweep amplitude A of the last command (0 unless SWEEPING)."""
        return self._amplitude_rad

    # --- steps ---------------------------------------------------------------------

    def reset(self) -> None:
        """Back to ROUGH with no history (new partner, link not scheduled)."""
        self._enter(AlignState.ROUGH)

    def update(self, t_s: float, rough_angle_rad: float, received_power_W: float) -> float:
        """The commanded world-frame beam angle at ``t_s`` (wrapped to (-pi, pi]).

        ``received_power_W`` is the power measured under the previous command. ValueError
        if time goes backwards or the rough angle is not finite.
        """
        if not math.isfinite(t_s) or (self._t_last_s is not None and t_s < self._t_last_s):
            raise ValueError(f"t_s must be finite and must not decrease, got {t_s!r}")
        if not math.isfinite(rough_angle_rad):
            raise ValueError(f"rough_angle_rad must be finite, got {rough_angle_rad!r}")
        self._t_last_s = t_s
        if self._refine:
            self._step(t_s, math.isfinite(received_power_W)
                       and received_power_W >= self._g.lock_power_W)
        return wrap_pi(rough_angle_rad + self._offset_rad)

    # --- internals -----------------------------------------------------------------

    def _enter(self, state: AlignState, t_s: float = 0.0, centre_rad: float = 0.0) -> None:
        self._state = state
        self._t0_s = t_s
        self._below_since_s: float | None = None
        self._amplitude_rad = 0.0
        self._centre_rad = centre_rad
        if state is not AlignState.LOCKED:
            self._offset_rad = centre_rad

    def _lock(self, t_s: float, offset_rad: float) -> None:
        self._enter(AlignState.LOCKED, t_s)
        self._offset_rad = offset_rad
        self._locks += 1
        if self._first_lock_s is None:
            self._first_lock_s = t_s

    def _step(self, t_s: float, above: bool) -> None:
        state = self._state
        # The measurement reflects the previous command, so its offset is the one judged.
        measured_rad = self._offset_rad
        if state is AlignState.CENTRING:
            if above:
                self._lit_min_rad = min(self._lit_min_rad, measured_rad)
                self._lit_max_rad = max(self._lit_max_rad, measured_rad)
            if not above or t_s - self._centring_since_s >= self._half_period_s:
                self._lock(t_s, 0.5 * (self._lit_min_rad + self._lit_max_rad))
                return
            self._sweep(t_s)
            return
        if above and state is AlignState.SWEEPING:
            self._state = AlignState.CENTRING   # the sweep's time base and amplitude go on
            self._centring_since_s = t_s
            self._lit_min_rad = self._lit_max_rad = measured_rad
            self._sweep(t_s)
            return
        if above and state is AlignState.ROUGH:
            self._lock(t_s, 0.0)   # light on the rough angle itself: nothing to search for
            return
        if state is AlignState.SWEEPING:
            self._sweep(t_s)
            return
        if above:
            self._below_since_s = None
            return
        if self._below_since_s is None:
            self._below_since_s = t_s
        if t_s - self._below_since_s >= self._g.unlock_s:
            centre_rad = self._offset_rad if state is AlignState.LOCKED else 0.0
            self._enter(AlignState.SWEEPING, t_s, centre_rad)
            self._sweep(t_s)

    def _sweep(self, t_s: float) -> None:
        g = self._g
        elapsed_s = t_s - self._t0_s
        growths = math.floor(elapsed_s / self._growth_period_s)
        # Capped before the power so a long sweep cannot overflow the float.
        growths = min(growths, self._growths_to_max())
        self._amplitude_rad = min(g.sweep_a0_rad * g.sweep_growth ** growths, g.sweep_amax_rad)
        self._offset_rad = self._centre_rad + self._amplitude_rad * math.sin(_TWO_PI * self._f_hz * elapsed_s)

    def _growths_to_max(self) -> int:
        g = self._g
        if g.sweep_growth == 1.0 or g.sweep_amax_rad <= g.sweep_a0_rad:
            return 0
        return math.ceil(math.log(g.sweep_amax_rad / g.sweep_a0_rad) / math.log(g.sweep_growth))
