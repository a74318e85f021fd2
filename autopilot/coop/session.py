"""One cooperative mission on one vehicle: the coordinator built from parameters and the start command.

Glue between the pure laws (`coordination`, `triggers`), the vehicle's parameters, the
MAV_CMD_MEDUSA_COOP_START it was given, and its acoustic link. Each control step
`speed_reference` samples gamma and returns the surge speed the formation asks for; the
ETC check task (`check_trigger`, its own row in the task table) sends MEDUSA_COORD_STATE
when the trigger says so. Every step is logged
(time, gamma, trigger value h, sent or not), so a test can check that each frame left when
its trigger function was non-negative.

The neighbours (COOP_NBR_MODE): the line (COOP_NBR_MASK, the paper's three-vehicle reading),
every vehicle heard within COOP_NBR_TOUT_S (the heard graph: with it each event-triggered
vehicle also broadcasts at least every ETC_MAX_GAP_S, so that silence means gone), or the
explicit graph the ground uploaded (``upload/coord_graph.txt``, messages.coord_graph).

Reads: parameters COOP_* and ETC_*, the start command, received coordination samples, the
graph file in explicit mode.
Writes: frames to the acoustic link, rows to an optional CSV log.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from autopilot import law_config
from autopilot.coop.coordination import CommGraph, Coordinator, NeighbourEstimator
from autopilot.coop.triggers import trigger_for_mode
from autopilot.links.acoustic_link import AcousticLink, CoordSample
from autopilot.params import ParamStore
from messages.coord_graph import CoordGraphError, neighbours_of, read_coord_graph
from messages.dialect import load

mav = load()

US_PER_S = 1_000_000
MAX_MASK_VEHICLES = 24
#: COOP_NBR_MODE values.
NBR_MODE_LINE = 0
NBR_MODE_HEARD = 1
NBR_MODE_EXPLICIT = 2
LOG_COLUMNS = ("t_s", "gamma", "trigger_h", "sent", "speed_ref_m_s", "own_error", "neighbours_heard")


def neighbours_from_mask(vehicle_id: int, mask: int, fleet_size_hint: int | None = None) -> list[int]:
    """Neighbour ids from COOP_NBR_MASK; mask 0 = the paper's Fig. 6 line (i - 1 and i + 1).

    Without a fleet size the line graph assumes neighbours i - 1 (if >= 1) and i + 1; with
    the paper's three vehicles that is 1-2-3.
    """
    if mask:
        return [k for k in range(1, MAX_MASK_VEHICLES + 1) if mask >> (k - 1) & 1 and k != vehicle_id]
    out = [vehicle_id - 1] if vehicle_id > 1 else []
    if fleet_size_hint is None or vehicle_id < fleet_size_hint:
        out.append(vehicle_id + 1)
    return out


def explicit_neighbours(vehicle_id: int, graph_file: Path | None) -> list[int]:
    """This vehicle's neighbours in the uploaded graph file (COOP_NBR_MODE 2); ValueError
    naming the file when it is missing, malformed or leaves this vehicle alone."""
    if graph_file is None:
        raise ValueError("COOP_NBR_MODE 2 (explicit) needs a file system for the graph file")
    try:
        edges = read_coord_graph(graph_file)
    except OSError as exc:
        raise ValueError(f"COOP_NBR_MODE 2 (explicit): no graph file {graph_file} ({exc.strerror})") from None
    except CoordGraphError as exc:
        raise ValueError(f"COOP_NBR_MODE 2 (explicit): {graph_file}: {exc}") from None
    neighbours = neighbours_of(vehicle_id, edges)
    if not neighbours:
        raise ValueError(f"COOP_NBR_MODE 2 (explicit): {graph_file} gives vehicle {vehicle_id} no neighbour")
    return neighbours


@dataclass(frozen=True)
class CoopCommand:
    start_time_s: float
    formation_speed_per_s: float   # u_L
    comms_mode: int
    periodic_rate_hz: float


class CoopSession:
    def __init__(self, vehicle_id: int, params: ParamStore, command: CoopCommand, path_length_m: float,
                 cruise_speed_m_s: float, link: AcousticLink, log: TextIO | None = None,
                 fleet_size_hint: int | None = None, graph_file: Path | None = None) -> None:
        u_L = command.formation_speed_per_s
        if u_L == 0.0:
            # The command's "derive it" value: this vehicle's own cruise over its own path.
            # A fleet should send one common u_L (vehicles' paths differ in length).
            u_L = cruise_speed_m_s / path_length_m
        mode = params.get_int("COOP_NBR_MODE")
        coord_params = law_config.coordination_params(params, u_L, path_length_m, mode)
        graph: CommGraph | None = None
        heard_timeout_s: float | None = None
        if mode == NBR_MODE_HEARD:
            neighbours: list[int] = []   # whoever is heard (the graph follows the acoustic reality)
            heard_timeout_s = params["COOP_NBR_TOUT_S"]
            if params["ETC_MAX_GAP_S"] >= heard_timeout_s:
                raise ValueError(f"ETC_MAX_GAP_S ({params['ETC_MAX_GAP_S']:g} s) must be below COOP_NBR_TOUT_S "
                                 f"({heard_timeout_s:g} s), or neighbours would drop a silent vehicle")
        else:
            if mode == NBR_MODE_EXPLICIT:
                neighbours = explicit_neighbours(vehicle_id, graph_file)
            else:
                neighbours = neighbours_from_mask(vehicle_id, params.get_int("COOP_NBR_MASK"), fleet_size_hint)
            # This vehicle knows only its own links: a star around it is the graph it can check.
            graph = CommGraph.from_edges([(vehicle_id, j) for j in neighbours], ids=[vehicle_id, *neighbours])
        # The minimum gap guards the event triggers against bursts the modem cannot carry;
        # the periodic and continuous baselines send at their own rate by definition.
        event_triggered = command.comms_mode in (mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED,
                                                 mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED)
        trigger = trigger_for_mode(
            command.comms_mode, command.start_time_s, periodic_rate_hz=command.periodic_rate_hz,
            n_neighbours=None if graph is None else len(neighbours),
            min_inter_event_s=params["ETC_MIN_GAP_S"] if event_triggered else 0.0,
            max_inter_event_s=params["ETC_MAX_GAP_S"] if graph is None else math.inf,
            time_template=law_config.time_trigger_template(params, path_length_m),
            state_template=law_config.state_trigger_template(params, path_length_m))
        self.command = command
        self.u_L_per_s = u_L
        self.path_length_m = path_length_m
        self.neighbours = neighbours    # of a fixed graph; the heard graph's are the coordinator's
        self.coordinator = Coordinator(vehicle_id, graph, coord_params, trigger, heard_timeout_s)
        self.link = link
        self.received = 0
        self.ignored = 0
        # Vehicles outside the graph are heard too (the modem broadcasts): their last gamma,
        # propagated at u_L as a neighbour's, is an estimate for whoever needs one (the optical
        # head's partner), never an input to the speed law.
        self._others: dict[int, NeighbourEstimator] = {}
        self._speed_m_s = 0.0
        self._log = csv.writer(log, lineterminator="\n") if log is not None else None
        self._log_file = log
        if self._log is not None and log is not None and log.tell() == 0:
            # one header per file: a later session (a new start, a reboot) appends its rows
            self._log.writerow(LOG_COLUMNS)

    def on_sample(self, sample: CoordSample) -> None:
        if self.coordinator.on_receive(sample.sender_id, sample.gamma, sample.sampled_s, sample.received_s):
            self.received += 1
            return
        self.ignored += 1
        if sample.sender_id not in self.coordinator.neighbours and sample.sender_id != self.coordinator.vehicle_id:
            other = self._others.setdefault(
                sample.sender_id, NeighbourEstimator(self.u_L_per_s, self.coordinator.params.delay_compensation))
            other.receive(sample.gamma, sample.sampled_s, sample.received_s)

    def gamma_hat(self, vehicle_id: int, t_s: float) -> float | None:
        """The estimate of vehicle ``vehicle_id``'s gamma at ``t_s``: a neighbour's ETC estimate
        (eq. 12), else the last gamma heard from that vehicle propagated at u_L; None if it was
        never heard."""
        est = self.coordinator.neighbours.get(vehicle_id) or self._others.get(vehicle_id)
        return est.estimate(t_s) if est is not None else None

    def speed_reference(self, t_s: float, s_m: float) -> float:
        """Control step: sample gamma and return the speed the formation asks for (m/s)."""
        self._speed_m_s = self.coordinator.update(t_s, s_m, self.path_length_m)
        return self._speed_m_s

    def check_trigger(self, t_s: float) -> bool:
        """ETC check: broadcast the last gamma sample if the trigger fires now; log the step."""
        c = self.coordinator
        if c.gamma is None:
            return False  # the mission has not started
        h = c.trigger_value(t_s)
        sent = c.wants_to_send(t_s)
        if sent:
            gamma, sampled_s = c.broadcast_state()
            self.link.send_coord_state(gamma, round(sampled_s * US_PER_S))
            c.mark_sent(t_s)
        if self._log is not None:
            self._log.writerow((f"{t_s:.2f}", f"{c.gamma:.9f}", f"{h:.6e}" if math.isfinite(h) else str(h),
                                int(sent), f"{self._speed_m_s:.4f}", f"{c.own_error():.6e}",
                                len(c.neighbour_estimates(t_s))))
        return sent

    def step(self, t_s: float, s_m: float) -> float:
        """Both at once (control step then ETC check), for callers without a task table."""
        speed_m_s = self.speed_reference(t_s, s_m)
        self.check_trigger(t_s)
        return speed_m_s

    def close(self) -> None:
        if self._log_file is not None:
            self._log_file.flush()
