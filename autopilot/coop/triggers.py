"""When a vehicle broadcasts its coordination state: triggering functions, paper eqs. 14-15.

Reads: the time ``t_s`` (simulated) and a :class:`TriggerState` (own estimation error e_i,
own estimate gammahat_i, the neighbour estimates gammahat_ij and the time of the last
broadcast), both passed in.
Writes: ``value(t_s, state)``, the triggering function h (for logging), and
``should_send(t_s, state)``, True when the vehicle should broadcast.  Called at the ETC check
rate.  Triggers are frozen dataclasses and keep no state: the caller records its broadcasts
in ``TriggerState.last_sent_s``.
Parameters: every trigger has ``start_time_s`` (the cooperative start, simulated s) and
``min_inter_event_s`` (for example the acoustic modem's airtime, so that the network is not
flooded and no Zeno behaviour can occur); the rest are per trigger, below.  None has a
default here: the values come from the parameter registry (`autopilot.params`, ETC_*)
through `autopilot.law_config`, which also converts them from the metres (m, m^2) they
are declared in to the normalised gamma the triggers compare (divided by the vehicle's
path length L, or by L^2), so that one threshold means the same distance on any path.

Common rule (the paper's "vehicle i sends whenever h >= 0"): ``should_send`` is True exactly
when t_s >= start_time_s, at least min_inter_event_s has passed since the last broadcast
(and never twice at one instant), and h >= 0.  Before the vehicle's first broadcast e_i is
+inf, so the event-triggered modes fire at the first check after the start.

* :class:`ContinuousTrigger` (ideal baseline): h = 0, a broadcast at every check.
* :class:`PeriodicTrigger` (rate_hz): h = t - next slot, slots at start + k / rate_hz; a check
  that passes a slot not yet served sends once (late checks do not send a burst).
* :class:`TimeTrigger` (eq. 14): h = |e_i| - eta(t), eta(t) = c1 + c2 exp(-alpha (t - start)),
  c1 and c2 in gamma.  The registry's defaults are Hung et al. 2020's eta = 0.1 exp(-0.2 t)
  + 5e-3 (facts.md) read on the demo's 494 m paths, i.e. 50 m and 2.5 m.  c1 > 0 is
  required: a threshold decaying to zero ends in continuous sending.
* :class:`StateTrigger` (eq. 15): h = e_i^2 - (theta_i sigma / sigma_i sum_j a_ij
  (gammahat_i - gammahat_ij)^2 + eps0), the sum over the neighbours heard from (a_ij = 1 for
  them, 0 for the others); eps0 in gamma^2, theta_i, sigma and sigma_i dimensionless (a
  ratio of two squared disagreements).  The paper leaves sigma, sigma_i and theta_i to Hung
  et al. 2019, which we do not have; the registry's values follow the decentralised
  consensus rule of Dimarogonas, Frazzoli and Johansson (2012), |e_i|^2 <= s_i a (1 - a
  |N_i|) / |N_i| sum_j (xhat_i - xhat_j)^2 with 0 < a < 1/|N_i| and s_i in (0, 1): its
  largest threshold, at a = 1/(2 |N_i|), is s_i / (4 |N_i|).  Hence sigma = 1/4, sigma_i =
  |N_i| (the number of neighbours, set by :func:`trigger_for_mode`) and theta_i = s_i = 0.5.
  eps0 > 0 is the floor that keeps events apart near consensus (declared in m^2: 0.25 m^2
  is 0.5 m of along-path error).  `python -m sitl.compare_comms --sensitivity` measures how
  much the choice of theta_i and eps0 matters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from messages.dialect import load

mav = load()

#: A check this close before a periodic slot (as a fraction of the period) counts as on the
#: slot: slot times and tick times are sums of floats and may differ by rounding.
PERIODIC_SLOT_TOLERANCE_FRACTION = 1e-6
#: Times closer than this count as equal in the inter-event guard, so that a check grid that
#: divides min_inter_event_s is not pushed a tick late by float rounding.
TIME_TOLERANCE_S = 1e-9
#: sigma_i of a vehicle with no neighbour: its sum in eq. 15 is empty, any positive value will do.
LONE_VEHICLE_SIGMA_I = 1.0


def _check(owner: str, name: str, value: object, *, low: float = 0.0, low_open: bool = False,
           high: float = math.inf, high_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and (value < high if high_open else value <= high)
    if not ok:
        lo, hi = ("(" if low_open else "[") + f"{low:g}", f"{high:g}" + (")" if high_open else "]")
        raise ValueError(f"{owner}.{name} must be a finite number in {lo}, {hi}, got {value!r}")


@dataclass(frozen=True)
class TriggerState:
    """What a trigger looks at, built by the vehicle's coordinator at each check.

    own_error: e_i = gammahat_i - gamma_i (+inf before the first broadcast).
    own_estimate: gammahat_i(t), None before the first broadcast.
    neighbour_estimates: gammahat_ij(t) for the neighbours heard from.
    last_sent_s: time of the last broadcast, None if none yet.
    """

    own_error: float = math.inf
    own_estimate: float | None = None
    neighbour_estimates: tuple[float, ...] = ()
    last_sent_s: float | None = None


@dataclass(frozen=True, kw_only=True)
class Trigger:
    """Common interface: ``value`` (h) and ``should_send`` (h >= 0 and the guards)."""

    start_time_s: float
    min_inter_event_s: float
    #: Longest silence: at least one broadcast this often however small h is (inf: none).
    #: The heard graph needs it, since a neighbour not heard for a while leaves it.
    max_inter_event_s: float = math.inf

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check(owner, "start_time_s", self.start_time_s)
        _check(owner, "min_inter_event_s", self.min_inter_event_s)
        if not (self.max_inter_event_s > 0.0 and self.max_inter_event_s >= self.min_inter_event_s):
            raise ValueError(f"{owner}.max_inter_event_s must be > 0 and >= min_inter_event_s, "
                             f"got {self.max_inter_event_s!r}")

    def value(self, t_s: float, state: TriggerState) -> float:
        """The triggering function h(t); the vehicle sends when h >= 0."""
        raise NotImplementedError

    def should_send(self, t_s: float, state: TriggerState) -> bool:
        if not t_s >= self.start_time_s:
            return False
        last = state.last_sent_s
        if last is not None and (t_s <= last or t_s - last < self.min_inter_event_s - TIME_TOLERANCE_S):
            return False
        if last is not None and t_s - last >= self.max_inter_event_s - TIME_TOLERANCE_S:
            return True  # the keep-alive
        return self.value(t_s, state) >= 0.0  # False for a nan h: never send on garbage


@dataclass(frozen=True, kw_only=True)
class ContinuousTrigger(Trigger):
    """Ideal network baseline: send at every check (every control step)."""

    def value(self, t_s: float, state: TriggerState) -> float:
        return 0.0


@dataclass(frozen=True, kw_only=True)
class PeriodicTrigger(Trigger):
    """Send once per period 1/rate_hz, on slots start_time_s + k / rate_hz."""

    rate_hz: float

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(type(self).__name__, "rate_hz", self.rate_hz, low_open=True)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def next_slot_s(self, last_sent_s: float | None) -> float:
        """The first slot after the one the last broadcast served (the start if none)."""
        if last_sent_s is None or last_sent_s < self.start_time_s:
            return self.start_time_s
        served = math.floor((last_sent_s - self.start_time_s) / self.period_s
                            + PERIODIC_SLOT_TOLERANCE_FRACTION)
        return self.start_time_s + (served + 1) * self.period_s

    def value(self, t_s: float, state: TriggerState) -> float:
        # h is the time past the due slot (>= 0: due), shifted by the rounding tolerance.
        return t_s - self.next_slot_s(state.last_sent_s) + PERIODIC_SLOT_TOLERANCE_FRACTION * self.period_s


@dataclass(frozen=True, kw_only=True)
class TimeTriggerParams:
    """Eq. 14's constants: eta(t) = c1 + c2 exp(-alpha (t - start)); c1 (> 0) and c2 in gamma."""

    c1: float
    c2: float
    alpha_per_s: float

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check(owner, "c1", self.c1, low_open=True)
        _check(owner, "c2", self.c2)
        _check(owner, "alpha_per_s", self.alpha_per_s)


@dataclass(frozen=True, kw_only=True)
class StateTriggerParams:
    """Eq. 15's constants shared by the fleet: theta_i in (0, 1), sigma > 0, eps0 > 0 (gamma^2)."""

    theta_i: float
    sigma: float
    eps0: float

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check(owner, "theta_i", self.theta_i, low_open=True, high=1.0, high_open=True)
        _check(owner, "sigma", self.sigma, low_open=True)
        _check(owner, "eps0", self.eps0, low_open=True)


@dataclass(frozen=True, kw_only=True)
class TimeTrigger(Trigger):
    """Eq. 14: h = |e_i| - eta(t), eta(t) = c1 + c2 exp(-alpha (t - start))."""

    params: TimeTriggerParams

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.params, TimeTriggerParams):
            raise ValueError(f"TimeTrigger.params must be TimeTriggerParams, got {self.params!r}")

    def eta(self, t_s: float) -> float:
        """The threshold at t_s (t measured from the cooperative start), gamma."""
        p = self.params
        return p.c1 + p.c2 * math.exp(-p.alpha_per_s * (t_s - self.start_time_s))

    def value(self, t_s: float, state: TriggerState) -> float:
        if t_s < self.start_time_s:
            return -math.inf  # not armed before the start (and eta would grow without bound)
        return abs(state.own_error) - self.eta(t_s)


@dataclass(frozen=True, kw_only=True)
class StateTrigger(Trigger):
    """Eq. 15: h = e_i^2 - (theta_i sigma / sigma_i sum_j (gammahat_i - gammahat_ij)^2 + eps0)."""

    params: StateTriggerParams
    #: sigma_i: a fixed graph's degree; None: the neighbours heard now (the heard graph, whose
    #: degree changes as vehicles join and leave), so the threshold scales with the sum.
    sigma_i: float | None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.params, StateTriggerParams):
            raise ValueError(f"StateTrigger.params must be StateTriggerParams, got {self.params!r}")
        if self.sigma_i is not None:
            _check(type(self).__name__, "sigma_i", self.sigma_i, low_open=True)

    def threshold(self, state: TriggerState) -> float:
        """theta_i sigma / sigma_i sum_j (gammahat_i - gammahat_ij)^2 + eps0 (gamma^2)."""
        p = self.params
        if state.own_estimate is None:
            return p.eps0  # never sent: gammahat_i does not exist yet (and e_i = inf)
        spread = sum((state.own_estimate - g) ** 2 for g in state.neighbour_estimates)
        sigma_i = self.sigma_i if self.sigma_i is not None else \
            float(len(state.neighbour_estimates) or LONE_VEHICLE_SIGMA_I)
        return p.theta_i * p.sigma / sigma_i * spread + p.eps0

    def value(self, t_s: float, state: TriggerState) -> float:
        return state.own_error ** 2 - self.threshold(state)


def trigger_for_mode(mode: int, start_time_s: float, *, periodic_rate_hz: float, n_neighbours: int | None,
                     min_inter_event_s: float, time_template: TimeTriggerParams,
                     state_template: StateTriggerParams, max_inter_event_s: float = math.inf) -> Trigger:
    """The trigger of a MEDUSA_COMMS_MODE (param3 of MAV_CMD_MEDUSA_COOP_START).

    The templates give the time- and state-dependent parameters (built from the registry
    by `autopilot.law_config`); the start time and minimum inter-event time are set here,
    and the state trigger's sigma_i is set to the number of neighbours (LONE_VEHICLE_SIGMA_I
    for a vehicle without neighbours, whose sum is empty anyway), or, for n_neighbours None
    (the heard graph), to the number heard at each check. max_inter_event_s (the heard
    graph's keep-alive) applies to the two event triggers.  periodic_rate_hz is read
    by the periodic mode only.  ValueError for an unknown mode or a bad parameter (e.g.
    rate 0 Hz).
    """
    common = {"start_time_s": start_time_s, "min_inter_event_s": min_inter_event_s}
    # the keep-alive is for the event triggers: the baselines send at their own rate anyway
    event = {**common, "max_inter_event_s": max_inter_event_s}
    if mode == mav.MEDUSA_COMMS_MODE_CONTINUOUS:
        return ContinuousTrigger(**common)
    if mode == mav.MEDUSA_COMMS_MODE_PERIODIC:
        return PeriodicTrigger(rate_hz=periodic_rate_hz, **common)
    if mode == mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED:
        return TimeTrigger(params=time_template, **event)
    if mode == mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED:
        if n_neighbours is None:
            return StateTrigger(params=state_template, sigma_i=None, **event)
        if isinstance(n_neighbours, bool) or not isinstance(n_neighbours, int) or n_neighbours < 0:
            raise ValueError(f"n_neighbours must be an integer >= 0, got {n_neighbours!r}")
        sigma_i = float(n_neighbours) if n_neighbours else LONE_VEHICLE_SIGMA_I
        return StateTrigger(params=state_template, sigma_i=sigma_i, **event)
    raise ValueError(f"unknown MEDUSA_COMMS_MODE {mode!r}")


__all__ = [
    "PERIODIC_SLOT_TOLERANCE_FRACTION", "TIME_TOLERANCE_S", "LONE_VEHICLE_SIGMA_I", "TriggerState", "Trigger",
    "ContinuousTrigger", "PeriodicTrigger", "TimeTriggerParams", "StateTriggerParams", "TimeTrigger", "StateTrigger",
    "trigger_for_mode",
]
