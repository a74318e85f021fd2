"""The vehicle: its subsystems, the one status snapshot they publish, and the commands it takes.

Subsystems, in the order their hooks run (each tick's input, then their task rows):

    can           the CAN bus port: the world's frames to every CAN node (the ESC link)
    navigation    the navigation filter, fed with the sensor readings
    mission       arming, mission, progress s, the mission state machine
    guidance      control task: path following, inner loops, thrust allocation
    coordination  the cooperative session and the acoustic modem; ETC check task
    esc           ESC command and monitor tasks
    alignment     the optical head's partner and beam angle (rough, refined); alignment task
    pan           the optical head's pan servo on the CAN bus; pan command task
                  (these two only with OPT_ENABLE = 1: a vehicle with the optical head)

and then any further subsystems given (a modem, an actuator on the CAN bus attached to the
same `can` port, ...), in the order given: their rows follow the others in the task table;
last, with an FTP root, the bulk transfers over the optical modem (`bulk`).
Nothing outside reaches into a subsystem. The ground link (and anything else) reads
`status()`, a frozen `VehicleStatus` of the vehicle as it is now, acts only through the
`VehicleInterface` commands, each of which returns a `CommandResult` (accepted, or the
reason it was refused), and takes the vehicle's events (items reached, status texts) with
`drain_outbox`.

Reads: each lockstep tick (`on_tick`). Writes: CAN frames and modem frames (through its
subsystems), events into its outbox.
Parameters: those of each subsystem; the task rates CTRL_RATE_HZ, ETC_CHECK_HZ,
ESC_CMD_RATE_HZ, ESC_MON_RATE_HZ, OPT_PAN_RATE_HZ; CAN_NODE_ID.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, TextIO

from autopilot.coop.session import CoopCommand
from autopilot.links.acoustic_link import AcousticLink
from autopilot.links.esc_link import EscLink
from autopilot.links.pan_link import PanLink
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from autopilot.subsystems.alignment import BeamAlignment, OpticalHeadStatus
from autopilot.subsystems.base import ACCEPTED, CommandResult, Outbox, Subsystem, VehicleEvent, refused
from autopilot.subsystems.bulk_transfer import BulkStatus, BulkTransfer
from autopilot.subsystems.can_bus import CanBusPort
from autopilot.subsystems.coordination import Coordination, CoordinationStatus
from autopilot.subsystems.esc import EscOutput, EscStatus
from autopilot.subsystems.guidance import GuidanceControl, GuidanceStatus
from autopilot.subsystems.mission_manager import WHOLE_MISSION, MissionManager, MissionStatus, VehicleMission
from autopilot.subsystems.navigation import Navigation, NavigationStatus
from autopilot.subsystems.pan_axis import PanAxis
from messages import lockstep as ls
from messages.coord_graph import REMOTE_COORD_GRAPH
from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin


@dataclass(frozen=True)
class VehicleStatus:
    """The vehicle as it is at one instant, one part per subsystem. Values only: holding one
    changes nothing in the vehicle, and the vehicle's next change leaves it as it was."""

    mission: MissionStatus
    navigation: NavigationStatus
    guidance: GuidanceStatus
    coordination: CoordinationStatus
    escs: EscStatus
    optical: OpticalHeadStatus = field(default_factory=OpticalHeadStatus)
    bulk: BulkStatus = BulkStatus()            # bulk data over the optical link (none without it)


@dataclass(frozen=True)
class MissionNavigationView:
    """The mission and navigation parts of a `VehicleStatus`, for readers that need no more
    (the survey recorder): the same values, without building the other parts."""

    mission: MissionStatus
    navigation: NavigationStatus


class VehicleInterface(Protocol):
    """All that a ground link (or a test) may do with a vehicle."""

    def status(self) -> VehicleStatus: ...
    def mission_status(self) -> MissionStatus:
        """``status().mission``, possibly cheaper."""
        ...
    def drain_outbox(self) -> tuple[VehicleEvent, ...]:
        """Events since the last call, in the order they happened."""
        ...
    def load_mission(self, mission: VehicleMission) -> CommandResult: ...
    def clear_mission(self) -> CommandResult: ...
    def arm(self) -> CommandResult: ...
    def disarm(self) -> CommandResult: ...
    def start_mission(self, first_seq: int = 0, last_seq: int = WHOLE_MISSION) -> CommandResult: ...
    def start_cooperative(self, command: CoopCommand) -> CommandResult: ...
    def resume_cooperative(self, command: CoopCommand) -> CommandResult: ...
    def pause(self) -> CommandResult: ...
    def resume(self) -> CommandResult: ...
    def parameter_changed(self, name: str) -> CommandResult: ...


def _changes_status(command):
    """A command of Vehicle: the status snapshot is stale once it has run (see status())."""
    @functools.wraps(command)
    def run(self, *args, **kwargs):
        try:
            return command(self, *args, **kwargs)
        finally:
            self._status = None
    return run


class Vehicle:
    def __init__(self, params: ParamStore, can: CanBusPort, acoustic: AcousticLink,
                 coop_log: TextIO | None = None, extra_subsystems: Sequence[Subsystem] = (),
                 bulk: BulkTransfer | None = None,
                 fs_root: Path | None = None, origin: GeodeticOrigin = DEFAULT_ORIGIN) -> None:
        self._outbox = Outbox()
        self._status: VehicleStatus | None = None   # see status()
        self.can = can
        self.esc_link = EscLink(can.bus, params.get_int("CAN_NODE_ID"))
        can.attach(self.esc_link)
        self.navigation = Navigation()
        self.mission = MissionManager(params, self._outbox)
        graph_file = None if fs_root is None else fs_root / REMOTE_COORD_GRAPH.lstrip("/")
        self.coordination = Coordination(params, acoustic, self.mission, coop_log, graph_file=graph_file)
        self.guidance = GuidanceControl(params, self.navigation, self.mission, self.coordination)
        self.esc = EscOutput(params, self.esc_link, self.guidance)
        # The optical head's subsystems exist only on a vehicle that carries one (OPT_ENABLE).
        self.pan_link: PanLink | None = None
        self.alignment: BeamAlignment | None = None
        self.pan: PanAxis | None = None
        optical: tuple[Subsystem, ...] = ()
        if params.get_int("OPT_ENABLE"):
            self.pan_link = PanLink(can.bus, params.get_int("CAN_NODE_ID"))
            can.attach(self.pan_link)
            self.alignment = BeamAlignment(params, self.navigation, self.mission, self.coordination,
                                           self._outbox, fs_root, origin)
            self.pan = PanAxis(params, self.pan_link, self.alignment)
            self.alignment.pan = self.pan
            optical = (self.alignment, self.pan)
        elif bulk is not None:
            raise ValueError("bulk transfers need the optical modem (OPT_ENABLE = 1)")
        self.subsystems: tuple[Subsystem, ...] = (
            self.can, self.navigation, self.mission, self.guidance, self.coordination, self.esc,
            *optical, *extra_subsystems, *((bulk,) if bulk is not None else ()))
        self.bulk = bulk

    # ------------------------------------------------------------ each tick
    def on_tick(self, tick: ls.Tick) -> None:
        self._status = None
        for subsystem in self.subsystems:
            subsystem.on_tick(tick)

    def tasks(self) -> list[Task]:
        """Every subsystem's rows of the task table, in subsystem order (each run of one
        marks the status snapshot stale)."""
        return [Task(task.name, task.rate_hz, self._marks_stale(task.fn), enabled=task.enabled)
                for subsystem in self.subsystems for task in subsystem.tasks()]

    def _marks_stale(self, fn):
        def run(t_s: float, dt_s: float) -> None:
            try:
                fn(t_s, dt_s)
            finally:
                self._status = None
        return run

    def status(self) -> VehicleStatus:
        """The vehicle as it is now. Built once and kept until the next tick's input, task
        run or command (telemetry, the ground link, the survey recorder and the lockstep belief
        all read it several times a tick, and building it was a tenth of an autopilot's time)."""
        if self._status is None:
            self._status = VehicleStatus(
                self.mission.status(), self.navigation.status(), self.guidance.status(),
                self.coordination.status(), self.esc.status(),
                self.alignment.status() if self.alignment is not None else OpticalHeadStatus(),
                bulk=self.bulk.status() if self.bulk is not None else BulkStatus())
        return self._status

    def mission_status(self) -> MissionStatus:
        """``status().mission``, without building the other parts when the snapshot is stale
        (each part is a pure read of its subsystem, so the value is the same either way)."""
        return self._status.mission if self._status is not None else self.mission.status()

    def mission_and_navigation(self) -> MissionNavigationView:
        """``status()``'s mission and navigation parts, built alone when the snapshot is stale."""
        if self._status is not None:
            return MissionNavigationView(self._status.mission, self._status.navigation)
        return MissionNavigationView(self.mission.status(), self.navigation.status())

    def drain_outbox(self) -> tuple[VehicleEvent, ...]:
        return self._outbox.drain()

    # ------------------------------------------------------------- commands
    @_changes_status
    def load_mission(self, mission: VehicleMission) -> CommandResult:
        """Replace the mission; a running mission stops and waits for a new start."""
        self.coordination.end()
        return self.mission.load(mission)

    @_changes_status
    def clear_mission(self) -> CommandResult:
        self.coordination.end()
        return self.mission.clear()

    @_changes_status
    def arm(self) -> CommandResult:
        return self.mission.arm()

    @_changes_status
    def disarm(self) -> CommandResult:
        """Thrusters off at once; a running mission stops (a new start begins it again)."""
        result = self.mission.disarm()
        self.coordination.end()
        self.guidance.idle()
        return result

    @_changes_status
    def start_mission(self, first_seq: int = 0, last_seq: int = WHOLE_MISSION) -> CommandResult:
        return self.mission.start(first_seq, last_seq)

    @_changes_status
    def start_cooperative(self, command: CoopCommand) -> CommandResult:
        """The mission runs from the start at ``command.start_time_s``, its speed set by the
        coordination law; refused if it cannot start then or the session refuses its parameters."""
        verdict = self.mission.start_refusal(command.start_time_s)
        if not verdict.accepted:
            return verdict
        try:
            self.coordination.begin(command, self.mission.path_length_m, self.mission.cruise_speed_m_s)
        except ValueError as exc:
            return refused(str(exc))
        return self.mission.start_cooperative(command.start_time_s)

    @_changes_status
    def resume_cooperative(self, command: CoopCommand) -> CommandResult:
        """After a reboot: arm and carry on the cooperative mission ``command`` started, with a
        new coordination session of the same start time and u_L (its estimator is fresh, so
        its first ETC check broadcasts)."""
        if not self.mission.status().loaded:
            return refused("no mission")
        try:
            self.coordination.begin(command, self.mission.path_length_m, self.mission.cruise_speed_m_s)
        except ValueError as exc:
            return refused(str(exc))
        return self.mission.resume_cooperative(command.start_time_s)

    @_changes_status
    def pause(self) -> CommandResult:
        return self.mission.pause()

    @_changes_status
    def resume(self) -> CommandResult:
        return self.mission.resume()

    @_changes_status
    def parameter_changed(self, name: str) -> CommandResult:
        for subsystem in self.subsystems:
            subsystem.on_param_changed(name)
        return ACCEPTED


def belief(status: VehicleStatus) -> ls.Belief:
    """The lockstep DONE's belief record (SITL instrumentation for the run log)."""
    record, coord_rejected = belief_record(status)
    return ls.Belief(*record, coord_rejected=coord_rejected)


def belief_record(status: VehicleStatus) -> tuple[tuple[float | int, ...], tuple[int, ...]]:
    """The fields of ``belief(status)`` as ls.encode_done_values takes them: those before
    coord_rejected in the Belief's order, then coord_rejected (so each tick's DONE is packed
    without building a Belief)."""
    e = status.navigation.estimate
    m = status.mission
    bulk = status.bulk
    optical = status.optical
    record = (
        e.north_m if e else 0.0,
        e.east_m if e else 0.0,
        e.psi_rad if e else 0.0,
        e.u_m_s if e else 0.0,
        m.s_m,
        m.path_length_m,
        status.guidance.cross_track_m,
        m.state,
        optical.partner_id,
        optical.align_state,
        bulk.files_completed,
        bulk.bytes_delivered,
        bulk.bytes_corrupted,
        bulk.bytes_lost,
        bulk.resumes,
    )
    return record, status.coordination.rx_rejected_by_reason
