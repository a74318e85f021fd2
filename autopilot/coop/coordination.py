"""Multiple-vehicle coordination of cooperative path following, paper section 3 (eqs. 6-13).

Reads: the vehicle's own path progress (arc length s_m, path length L_m), the coordination
states its neighbours broadcast (gamma_j with the time it was sampled) and the time, all
passed in as arguments (simulated time ``t_s``; no clock, no IO).
Writes: the speed reference u_i in m/s (:meth:`Coordinator.update`), whether the vehicle
should broadcast its own state now (:meth:`Coordinator.wants_to_send`) and the values to put
in that broadcast (:meth:`Coordinator.broadcast_state`, i.e. MEDUSA_COORD_STATE's gamma and
time_boot_ms).  Called at the control-loop rate (update) and at the ETC check rate (send).
Parameters: :class:`CoordinationParams` (u_L_per_s, k_xi_per_s, k_gamma, use_mean,
delay_compensation, allow_nonpositive_speed), the :class:`CommGraph` and a trigger from
:mod:`autopilot.coop.triggers`.  None has a default here: `autopilot.law_config` builds them
from the registry (COOP_*), where the defaults live.

Laws (superscripts [i] of the paper written as suffixes):

    gamma_i = s_i / L_i                                                   (eq. 6)
    u_i = L_i (u_L + u_c_i)                                               (eq. 9)
    u_c_i = -k_xi tanh(k_gamma * D_i),  D_i = sum_{j in N_i} (gamma_i - gammahat_ij)  (eq. 11)
    d/dt gammahat_ij = u_L,  gammahat_ij(t_k) = gamma_j(t_k)              (eq. 12)
    d/dt gammahat_i  = u_L,  gammahat_i(t_k)  = gamma_i(t_k)              (eq. 13)
    e_i = gammahat_i - gamma_i

Decisions and extensions (each a parameter; the registry says which is on by default):

* ``k_gamma``: slope of the tanh on the normalised disagreement.  Eq. 11 as printed has none
  (:data:`PAPER_K_GAMMA` = 1).  gamma is normalised, so a fleet's disagreement is a small
  fraction (5 m on a 500 m path is 0.01), the paper's tanh then sits deep in its linear
  range, and its effective gain in m/s per metre of disagreement, k_xi / L, shrinks as the
  path grows: the same formation converges four times more slowly on a path four times as
  long.  The arc-length form instead fixes the slope on the disagreement in metres,
  L_i D_i: tanh(k_s L_i D_i), i.e. k_gamma = k_s L_i (:func:`k_gamma_from_arc_length`), so
  that one k_s (1/m) gives the same correction for the same distance on any path.  k_xi is
  already a fraction of u_L, so L_i k_xi is a fraction of the cruise speed on any path.
* ``use_mean``: D_i is the mean over neighbours instead of the sum (as DSOR's stack does);
  the consensus still converges, the tanh's argument divided by the number of neighbours.
* Positivity bound: |tanh| <= 1, so u_i >= L_i (u_L - k_xi) > 0 whenever k_xi < u_L, for any
  disagreement (even when tanh rounds to exactly 1.0).  :class:`CoordinationParams` therefore
  rejects k_xi >= u_L with ValueError unless ``allow_nonpositive_speed=True`` is given
  explicitly (for experiments); nothing is clamped.  Note: with normalised gamma both are in
  1/s, so DSOR's k_xi = 1 does not carry over (0.5 m/s on a 100 m path is u_L = 0.005 1/s);
  set k_xi as a fraction of u_L.
* ``delay_compensation`` (off is the paper's law, which assumes no delay): on reception the
  neighbour estimate is reset to gamma_j + u_L (t_now - t_sampled), t_sampled being the time
  carried in the message, instead of gamma_j.  With it, gammahat_ij(t) = gammahat_j(t) for
  any delivery delay, which is the property (e_ij = e_j) the paper derives for no delay.
* A message whose sample time is not newer than the last one applied from that sender
  (out of order, or a duplicate) is ignored, and so is one sampled more than
  FUTURE_SAMPLE_TOLERANCE_S after the reception time.  Bad input is answered with False
  from :meth:`Coordinator.on_receive`; it never raises.
* A neighbour never heard from has no estimate and is left out of D_i (and of the
  state-dependent trigger) until its first message; with no neighbour heard u_c = 0.
  Before the vehicle's own first broadcast e_i is +inf, so every trigger fires at once.

Graph: undirected and connected (Hung et al. 2019), validated on construction, or the heard
graph (:class:`Coordinator` with ``graph=None``), which follows who is in acoustic range.  The default
:func:`paper_fig6_graph` is the line 1-2-3 (vehicle 2 talks to 1 and 3): the paper's Fig. 6
is not in its text, so this topology is an assumption of ours.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from autopilot.coop.triggers import Trigger, TriggerState

#: MEDUSA_COORD_STATE carries time_boot_ms, so a sample time rounded to the millisecond may
#: lie up to this much after the reception time of the same step without being bogus.
FUTURE_SAMPLE_TOLERANCE_S = 1e-3
#: The paper's Fig. 6 network (our reading of it: a line, vehicle 2 in the middle).
PAPER_FIG6_IDS: tuple[int, ...] = (1, 2, 3)
PAPER_FIG6_EDGES: tuple[tuple[int, int], ...] = ((1, 2), (2, 3))
#: Eq. 11 as printed: the tanh of the normalised disagreement itself.
PAPER_K_GAMMA = 1.0


def normalised_progress(s_m: float, L_m: float) -> float:
    """gamma = s / L (eq. 6), dimensionless.  ValueError for L_m <= 0 or a non-finite input."""
    if not (math.isfinite(L_m) and L_m > 0.0):
        raise ValueError(f"path length must be a finite length > 0 m, got {L_m}")
    if not math.isfinite(s_m):
        raise ValueError(f"arc length must be finite, got {s_m}")
    return s_m / L_m


def k_gamma_from_arc_length(k_s_per_m: float, L_m: float) -> float:
    """The tanh slope on normalised gamma equal to the slope k_s_per_m (1/m) on the
    disagreement in metres: k_gamma D = k_s (L D).  ValueError for a bad input."""
    if not (math.isfinite(L_m) and L_m > 0.0):
        raise ValueError(f"path length must be a finite length > 0 m, got {L_m}")
    if not (math.isfinite(k_s_per_m) and k_s_per_m > 0.0):
        raise ValueError(f"arc-length gain must be a finite number > 0 1/m, got {k_s_per_m}")
    return k_s_per_m * L_m


# --- communication graph -----------------------------------------------------------------


class CommGraph:
    """Undirected, connected communication graph of the fleet, a_ij in {0, 1}.

    Vertices are vehicle ids (the MAVLink system ids).  Build it with :meth:`from_edges` or
    :meth:`from_matrix`; an asymmetric matrix, a self-loop, an unknown id or a disconnected
    graph is rejected with ValueError.
    """

    def __init__(self, ids: Iterable[int], edges: Iterable[tuple[int, int]]) -> None:
        self._ids: tuple[int, ...] = tuple(ids)
        if not self._ids:
            raise ValueError("a graph needs at least one vehicle")
        if any(not isinstance(i, int) or isinstance(i, bool) for i in self._ids):
            raise ValueError(f"vehicle ids must be integers, got {self._ids}")
        if len(set(self._ids)) != len(self._ids):
            raise ValueError(f"duplicate vehicle ids in {self._ids}")
        adj: dict[int, set[int]] = {i: set() for i in self._ids}
        for edge in edges:
            i, j = edge
            if i not in adj or j not in adj:
                raise ValueError(f"edge {edge} names a vehicle not in {self._ids}")
            if i == j:
                raise ValueError(f"self-loop on vehicle {i}: a vehicle is not its own neighbour")
            adj[i].add(j)
            adj[j].add(i)
        self._neighbours = {i: tuple(sorted(n)) for i, n in adj.items()}
        if not self.is_connected():
            raise ValueError(f"graph {self.edges()} is not connected: coordination needs a "
                             "connected graph")

    @classmethod
    def from_edges(cls, edges: Iterable[tuple[int, int]], ids: Iterable[int] | None = None) -> CommGraph:
        """Graph from undirected pairs (i, j); ids default to the vehicles the edges name."""
        edges = [tuple(e) for e in edges]
        if ids is None:
            ids = sorted({v for e in edges for v in e})
        return cls(ids, edges)  # type: ignore[arg-type]

    @classmethod
    def from_matrix(cls, matrix: Sequence[Sequence[float]], ids: Sequence[int] | None = None) -> CommGraph:
        """Graph from a square 0/1 adjacency matrix; row k is vehicle ids[k] (default 1..n,
        the paper's numbering, since MAVLink system id 0 is the broadcast address)."""
        rows = [list(r) for r in matrix]
        n = len(rows)
        if any(len(r) != n for r in rows):
            raise ValueError("adjacency matrix must be square")
        ids = list(range(1, n + 1)) if ids is None else list(ids)
        if len(ids) != n:
            raise ValueError(f"{len(ids)} ids for a {n} x {n} matrix")
        edges = []
        for k in range(n):
            for m in range(n):
                a = rows[k][m]
                if a not in (0, 1):
                    raise ValueError(f"a[{k}][{m}] = {a}: entries must be 0 or 1")
                if a != rows[m][k]:
                    raise ValueError(f"adjacency matrix is not symmetric at ({k}, {m}): the "
                                     "graph must be undirected")
                if a and k == m:
                    raise ValueError(f"a[{k}][{k}] = 1: self-loops are not allowed")
                if a and k < m:
                    edges.append((ids[k], ids[m]))
        return cls(ids, edges)

    @property
    def ids(self) -> tuple[int, ...]:
        return self._ids

    def neighbours(self, i: int) -> tuple[int, ...]:
        """N_i, sorted; KeyError for an unknown vehicle."""
        return self._neighbours[i]

    def degree(self, i: int) -> int:
        return len(self._neighbours[i])

    def a(self, i: int, j: int) -> int:
        """Adjacency entry a_ij (1 if i and j talk, else 0)."""
        return int(j in self._neighbours.get(i, ()))

    def edges(self) -> tuple[tuple[int, int], ...]:
        return tuple((i, j) for i in self._ids for j in self._neighbours[i] if i < j)

    def matrix(self) -> list[list[int]]:
        return [[self.a(i, j) for j in self._ids] for i in self._ids]

    def is_connected(self) -> bool:
        seen = {self._ids[0]}
        frontier = [self._ids[0]]
        while frontier:
            for j in self._neighbours[frontier.pop()]:
                if j not in seen:
                    seen.add(j)
                    frontier.append(j)
        return len(seen) == len(self._ids)


def paper_fig6_graph() -> CommGraph:
    """The three-vehicle network assumed for the paper's Fig. 6: the line 1-2-3."""
    return CommGraph(PAPER_FIG6_IDS, PAPER_FIG6_EDGES)


# --- parameters and the speed law -------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class CoordinationParams:
    """Parameters of the coordination law (see the module docstring for each decision).

    u_L_per_s: formation speed, the desired rate of gamma, 1/s (> 0).
    k_xi_per_s: coordination gain, 1/s (> 0, and < u_L_per_s unless allow_nonpositive_speed).
    k_gamma: slope of the tanh on normalised gamma, dimensionless (> 0; PAPER_K_GAMMA is
      eq. 11 as printed, k_gamma_from_arc_length gives the arc-length form).
    use_mean, delay_compensation: the extensions of the module docstring.
    allow_nonpositive_speed: lifts the k_xi < u_L guard, for experiments only (off unless
      asked for: it is a safety opt-out, not a tuning parameter).
    """

    u_L_per_s: float
    k_xi_per_s: float
    k_gamma: float
    use_mean: bool
    delay_compensation: bool
    allow_nonpositive_speed: bool = False

    def __post_init__(self) -> None:
        for name in ("u_L_per_s", "k_xi_per_s", "k_gamma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"CoordinationParams.{name} must be a finite number > 0, got {value!r}")
        if self.k_xi_per_s >= self.u_L_per_s and not self.allow_nonpositive_speed:
            raise ValueError(f"k_xi_per_s ({self.k_xi_per_s}) >= u_L_per_s ({self.u_L_per_s}): the "
                             "speed reference could reach zero or go negative; lower k_xi or pass "
                             "allow_nonpositive_speed=True")

    @classmethod
    def from_ratio(cls, u_L_per_s: float, k_xi_ratio: float, **kwargs: object) -> CoordinationParams:
        """k_xi = k_xi_ratio * u_L (a ratio in (0, 1) keeps the speed positive)."""
        return cls(u_L_per_s=u_L_per_s, k_xi_per_s=k_xi_ratio * u_L_per_s, **kwargs)  # type: ignore[arg-type]


def disagreement(gamma_i: float, neighbour_estimates: Sequence[float], use_mean: bool) -> float:
    """D_i = sum (or mean) over neighbours of gamma_i - gammahat_ij; 0 with no neighbours."""
    if not neighbour_estimates:
        return 0.0
    total = sum(gamma_i - g for g in neighbour_estimates)
    return total / len(neighbour_estimates) if use_mean else total


def coordination_correction_per_s(gamma_i: float, neighbour_estimates: Sequence[float],
                                  params: CoordinationParams) -> float:
    """u_c_i = -k_xi tanh(k_gamma D_i) (eqs. 10-11), in 1/s; |u_c_i| <= k_xi."""
    d = disagreement(gamma_i, neighbour_estimates, params.use_mean)
    return -params.k_xi_per_s * math.tanh(params.k_gamma * d)


def speed_reference_m_s(gamma_i: float, neighbour_estimates: Sequence[float], L_m: float,
                        params: CoordinationParams) -> float:
    """u_i = L_i (u_L + u_c_i) (eq. 9), in m/s."""
    if not (math.isfinite(L_m) and L_m > 0.0):
        raise ValueError(f"path length must be a finite length > 0 m, got {L_m}")
    return L_m * (params.u_L_per_s + coordination_correction_per_s(gamma_i, neighbour_estimates, params))


def speed_reference_bounds_m_s(L_m: float, params: CoordinationParams) -> tuple[float, float]:
    """(min, max) the speed reference can take on a path of length L_m: L (u_L -/+ k_xi).
    The minimum is > 0 exactly when k_xi < u_L."""
    return L_m * (params.u_L_per_s - params.k_xi_per_s), L_m * (params.u_L_per_s + params.k_xi_per_s)


# --- estimators (eqs. 12, 13) ------------------------------------------------------------


class OwnEstimator:
    """gammahat_i of eq. 13: integrates at u_L, reset to gamma_i when vehicle i broadcasts."""

    def __init__(self, u_L_per_s: float) -> None:
        self.u_L_per_s = u_L_per_s
        self._gamma_ref: float | None = None
        self._t_ref_s = 0.0

    def reset(self, gamma: float, t_s: float) -> None:
        """gammahat_i(t_s) = gamma (a broadcast of gamma sampled at t_s)."""
        self._gamma_ref, self._t_ref_s = gamma, t_s

    def estimate(self, t_s: float) -> float | None:
        """gammahat_i(t_s), or None before the first broadcast."""
        if self._gamma_ref is None:
            return None
        return self._gamma_ref + self.u_L_per_s * (t_s - self._t_ref_s)

    def error(self, gamma: float, t_s: float) -> float:
        """e_i = gammahat_i(t_s) - gamma_i(t_s); +inf before the first broadcast."""
        est = self.estimate(t_s)
        return math.inf if est is None else est - gamma


class NeighbourEstimator:
    """gammahat_ij of eq. 12: integrates at u_L, reset on each reception of gamma_j."""

    def __init__(self, u_L_per_s: float, delay_compensation: bool) -> None:
        self.u_L_per_s = u_L_per_s
        self.delay_compensation = delay_compensation
        self._gamma_ref: float | None = None
        self._t_ref_s = 0.0
        self.last_sample_s: float | None = None
        self.last_received_s: float | None = None
        self.receptions = 0

    def receive(self, gamma: float, t_sampled_s: float, t_now_s: float) -> bool:
        """Apply a received gamma_j sampled at t_sampled_s; False (ignored) if it is not
        finite, not newer than the last applied sample, or sampled in the future."""
        try:
            gamma, t_sampled_s, t_now_s = float(gamma), float(t_sampled_s), float(t_now_s)
        except (TypeError, ValueError):
            return False
        if not (math.isfinite(gamma) and math.isfinite(t_sampled_s) and math.isfinite(t_now_s)):
            return False
        if self.last_sample_s is not None and t_sampled_s <= self.last_sample_s:
            return False  # out of order or duplicate: an older state must not overwrite a newer one
        if t_sampled_s > t_now_s + FUTURE_SAMPLE_TOLERANCE_S:
            return False
        # With compensation the estimate's line passes through gamma_j at its sample time, so at
        # t_now it is gamma_j + u_L (t_now - t_sampled); without, it restarts from gamma_j now.
        self._gamma_ref = gamma
        self._t_ref_s = t_sampled_s if self.delay_compensation else t_now_s
        self.last_sample_s = t_sampled_s
        self.last_received_s = t_now_s
        self.receptions += 1
        return True

    def estimate(self, t_s: float) -> float | None:
        """gammahat_ij(t_s), or None before the first reception."""
        if self._gamma_ref is None:
            return None
        return self._gamma_ref + self.u_L_per_s * (t_s - self._t_ref_s)


# --- one vehicle's coordinator -------------------------------------------------------------


class Coordinator:
    """Coordination of one vehicle: own gamma, neighbour estimates, own estimator, trigger.

    Use: ``on_receive`` for each MEDUSA_COORD_STATE from another vehicle; ``update`` at the
    control rate for the speed reference; ``wants_to_send`` at the ETC check rate, and when
    it is True broadcast :meth:`broadcast_state` and call ``mark_sent``.

    The neighbours N_i are those of ``graph`` (a fixed graph: the line, or an explicit one),
    or, with ``graph=None``, every vehicle heard within ``heard_timeout_s`` (the *heard*
    graph: the acoustic link is a broadcast medium, so whoever is in range is a neighbour).
    A heard neighbour silent for longer than the timeout leaves N_i at the next look, so no
    estimate older than that is ever used; it joins again with its next frame.
    """

    def __init__(self, vehicle_id: int, graph: CommGraph | None, params: CoordinationParams,
                 trigger: Trigger, heard_timeout_s: float | None = None) -> None:
        if graph is None:
            if heard_timeout_s is None or not (math.isfinite(heard_timeout_s) and heard_timeout_s > 0.0):
                raise ValueError(f"the heard graph needs a finite timeout > 0 s, got {heard_timeout_s!r}")
        elif vehicle_id not in graph.ids:
            raise ValueError(f"vehicle {vehicle_id} is not in the graph {graph.ids}")
        self.vehicle_id = vehicle_id
        self.graph = graph
        self.heard_timeout_s = heard_timeout_s if graph is None else None
        self.params = params
        self.trigger = trigger
        self.own = OwnEstimator(params.u_L_per_s)
        self.neighbours: dict[int, NeighbourEstimator] = {} if graph is None else {
            j: NeighbourEstimator(params.u_L_per_s, params.delay_compensation)
            for j in graph.neighbours(vehicle_id)}
        self.gamma: float | None = None
        self.gamma_time_s = 0.0
        self.last_sent_s: float | None = None
        self.sends = 0
        self.joins = 0    # heard graph: neighbours that joined (again), and that left
        self.leaves = 0

    def on_receive(self, sender_id: int, gamma: float, t_sampled_s: float, t_now_s: float) -> bool:
        """Apply a neighbour's coordination state; False if ignored (not a neighbour, bad,
        out-of-order or duplicate).  Never raises."""
        if type(sender_id) is not int:  # not bool either
            return False
        est = self.neighbours.get(sender_id)
        if est is None and self.graph is None and sender_id != self.vehicle_id:
            candidate = NeighbourEstimator(self.params.u_L_per_s, self.params.delay_compensation)
            if not candidate.receive(gamma, t_sampled_s, t_now_s):
                return False
            self.neighbours[sender_id] = candidate
            self.joins += 1
            return True
        if est is None:
            return False  # not a neighbour in the graph: eq. 11 sums over N_i only
        return est.receive(gamma, t_sampled_s, t_now_s)

    def _drop_stale(self, t_s: float) -> None:
        if self.heard_timeout_s is None:
            return
        for j in [j for j, est in self.neighbours.items()
                  if est.last_received_s is not None and t_s - est.last_received_s > self.heard_timeout_s]:
            del self.neighbours[j]
            self.leaves += 1

    def neighbour_estimates(self, t_s: float) -> dict[int, float]:
        """gammahat_ij(t_s) for the neighbours heard from so far (heard graph: within the
        timeout)."""
        self._drop_stale(t_s)
        out = {}
        for j, est in self.neighbours.items():
            value = est.estimate(t_s)
            if value is not None:
                out[j] = value
        return out

    def update(self, t_s: float, s_m: float, L_m: float) -> float:
        """Sample gamma_i = s/L at t_s and return the speed reference u_i in m/s (eq. 9).
        ValueError for a non-finite s_m or a path length <= 0 (a caller's bug)."""
        gamma = normalised_progress(s_m, L_m)
        self.gamma, self.gamma_time_s = gamma, t_s
        return speed_reference_m_s(gamma, list(self.neighbour_estimates(t_s).values()), L_m, self.params)

    def own_error(self) -> float:
        """e_i at the last gamma sample (+inf before the first broadcast, nan before any update)."""
        if self.gamma is None:
            return math.nan
        return self.own.error(self.gamma, self.gamma_time_s)

    def trigger_state(self, t_s: float) -> TriggerState:
        """What the trigger sees at t_s.  e_i is taken at the last gamma sample, the value a
        broadcast would carry; the estimates at t_s (their differences do not depend on the
        time, all of them growing at u_L)."""
        return TriggerState(own_error=self.own_error(),
                            own_estimate=self.own.estimate(t_s),
                            neighbour_estimates=tuple(self.neighbour_estimates(t_s).values()),
                            last_sent_s=self.last_sent_s)

    def trigger_value(self, t_s: float) -> float:
        """h_i(t_s) of the trigger (the vehicle sends when h >= 0), for logging."""
        return self.trigger.value(t_s, self.trigger_state(t_s))

    def wants_to_send(self, t_s: float) -> bool:
        """Whether the trigger asks for a broadcast at t_s (False before the first update)."""
        if self.gamma is None:
            return False
        return self.trigger.should_send(t_s, self.trigger_state(t_s))

    def broadcast_state(self) -> tuple[float, float]:
        """(gamma_i, t_sampled_s) to broadcast: the last gamma sample and its time."""
        if self.gamma is None:
            raise RuntimeError("no gamma sampled yet: call update() before broadcasting")
        return self.gamma, self.gamma_time_s

    def mark_sent(self, t_s: float) -> None:
        """Record a broadcast at t_s: the own estimator restarts from the broadcast gamma at
        its sample time (eq. 13), which is also where compensated neighbours restart."""
        gamma, t_sampled_s = self.broadcast_state()
        self.own.reset(gamma, t_sampled_s)
        self.last_sent_s = t_s
        self.sends += 1


__all__ = [
    "FUTURE_SAMPLE_TOLERANCE_S", "PAPER_FIG6_IDS", "PAPER_FIG6_EDGES", "PAPER_K_GAMMA",
    "normalised_progress", "k_gamma_from_arc_length",
    "CommGraph", "paper_fig6_graph", "CoordinationParams", "disagreement",
    "coordination_correction_per_s", "speed_reference_m_s", "speed_reference_bounds_m_s",
    "OwnEstimator", "NeighbourEstimator", "Coordinator",
]
