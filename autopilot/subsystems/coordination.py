"""Coordination: the cooperative session's lifecycle, over the vehicle's acoustic modem.

A session (`autopilot.coop.session.CoopSession`) begins with an accepted cooperative start
and ends when the mission it coordinates is replaced, cleared or disarmed; there is at
most one. While a session is on, the control task takes its speed reference from it, and
the ETC check task broadcasts gamma when its trigger fires (only while the mission runs).
Coordination frames from neighbours reach the session whether or not the mission runs,
so its estimates of them are current when the start comes; without a session they are
still parsed, so the modem's counters stay right.

Reads: the acoustic modem's receptions and status (each tick); at a cooperative start in
explicit neighbour mode, the graph file the ground uploaded (``graph_file``). Writes: frames for the
modem (`take_modem_frames`), the session's CSV log.
Rate: ETC_CHECK_HZ for the trigger check; the control rate for the speed reference.
Parameters: COOP_*, ETC_* (through the session and law_config), SYSID_THISMAV.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

from autopilot.coop.session import CoopCommand, CoopSession
from autopilot.links.acoustic_link import AcousticLink
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from messages import lockstep as ls


class MissionRunning(Protocol):
    def running(self) -> bool: ...


@dataclass(frozen=True)
class CoordinationStatus:
    cooperative: bool              # a session is on
    modem: ls.ModemStatus          # the modem's own report (queue, sent, dropped)
    rx_frames: int                 # coordination frames accepted from neighbours
    rx_rejected: int               # receptions refused (bad frames, own echoes, ...)
    rx_rejected_by_reason: tuple[int, ...] = ()  # the same per reason of messages.coord_reject


class Coordination:
    def __init__(self, params: ParamStore, link: AcousticLink, mission: MissionRunning,
                 log: TextIO | None = None, graph_file: Path | None = None) -> None:
        self._params = params
        self._graph_file = graph_file
        self._link = link
        self._mission = mission
        self._log = log
        self._session: CoopSession | None = None

    def begin(self, command: CoopCommand, path_length_m: float, cruise_speed_m_s: float) -> None:
        """A new session for ``command`` (ValueError for parameters it refuses: the old one stays)."""
        session = CoopSession(self._params.get_int("SYSID_THISMAV"), self._params, command, path_length_m,
                              cruise_speed_m_s, self._link, self._log, graph_file=self._graph_file)
        self.end()
        self._session = session

    def end(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def speed_reference(self, t_s: float, s_m: float) -> float | None:
        """The formation's speed at progress ``s_m`` (m/s), or None without a session."""
        if self._session is None:
            return None
        return self._session.speed_reference(t_s, s_m)

    def gamma_hat(self, vehicle_id: int, t_s: float) -> float | None:
        """The session's estimate of vehicle ``vehicle_id``'s gamma at ``t_s`` (see
        CoopSession.gamma_hat); None without a session or before that vehicle was heard."""
        if self._session is None:
            return None
        return self._session.gamma_hat(vehicle_id, t_s)

    def etc_check_task(self, t_s: float, dt_s: float) -> None:
        """Event-triggered communication: broadcast gamma when the trigger function is >= 0."""
        if self._session is not None and self._mission.running():
            self._session.check_trigger(t_s)

    def take_modem_frames(self) -> tuple[bytes, ...]:
        """Frames for the acoustic modem since the last call."""
        return self._link.take_outbox()

    def status(self) -> CoordinationStatus:
        link = self._link
        return CoordinationStatus(self._session is not None, link.modem_status, link.rx_frames,
                                  link.rejected_total(), link.rejected_counts())

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [Task("etc_check", self._params["ETC_CHECK_HZ"], self.etc_check_task)]

    def on_tick(self, tick: ls.Tick) -> None:
        self._link.modem_status = tick.modem_status
        for rx in tick.modem_rx:
            sample = self._link.receive(rx)
            if sample is not None and self._session is not None:
                self._session.on_sample(sample)

    def on_param_changed(self, name: str) -> None:
        pass  # a session reads its parameters when it begins
