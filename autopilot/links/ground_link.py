"""The vehicle's ground link: MAVLink 2 to ground stations, tying the protocol servers to the vehicle.

Each lockstep tick `service` drains the UDP endpoint, hands every message to the server of
its protocol (mission, parameter, command, and any further `MavlinkService` such as a file
server), sends the replies and whatever the servers' own timers say is due, loads an
accepted mission into the vehicle, and reports mission progress (MISSION_ITEM_REACHED,
MISSION_CURRENT) and vehicle events (STATUSTEXT) from the vehicle's outbox. Telemetry
streams are tasks of the autopilot's scheduler table (`stream_tasks`), one per message, so
their rates live in that one table; MAV_CMD_SET_MESSAGE_INTERVAL changes a task's rate.

The vehicle is seen only through `autopilot.vehicle.VehicleInterface`: its frozen status
snapshot, its commands and its outbox. Telemetry is built from one snapshot per tick.

This class is also the `CommandTarget` of the command server: it turns each command into a
vehicle command and answers with the MAV_RESULT a ground station expects: DENIED, with a
WARNING STATUSTEXT giving the vehicle's reason, when the vehicle cannot do it now;
UNSUPPORTED for what it cannot do at all.

With a storage (`autopilot.storage.VehicleStorage`) every accepted mission upload and every
accepted cooperative start is persisted, so that a reboot resumes them. MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
(param1 = 1) is acknowledged first and only then acted on: `reboot_requested` tells the
autopilot's main loop to end the process after the tick, with messages.lockstep.REBOOT_EXIT_STATUS
(the launcher starts it again). While a mission runs it is refused with TEMPORARILY_REJECTED
and a STATUSTEXT, unless forced with ArduPilot's magic value in param6.

Reads: MAVLink frames from the endpoint, the vehicle's status. Writes: MAVLink frames (via the
endpoint, which also keeps the .tlog), vehicle commands, the mission and the parameters.
Parameters: the autopilot's SCHED_LOOP_HZ caps stream rates; MIS_SPEED_M_S (a mission's
default cruise speed); the origin is the vehicle's geodetic origin.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from autopilot.coop.session import CoopCommand
from autopilot.mavlink import telemetry
from autopilot.mavlink.command_server import REBOOT_FORCE_MAGIC, CommandServer
from autopilot.mavlink.endpoint import MavlinkEndpoint
from autopilot.mavlink.frame_encoder import FrameEncoder
from autopilot.mavlink.mission_server import MissionServer
from autopilot.mavlink.param_server import PARAM_PROTOCOL_CAPABILITIES, ParamServer
from autopilot.params import ParamStore
from autopilot.scheduler import US_PER_S, Task
from autopilot.storage import VehicleStorage
from autopilot.subsystems.base import CommandResult, ItemReached, StatusText
from autopilot.subsystems.mission_manager import FIRST_ITEM, MissionStatus, vehicle_mission
from autopilot.vehicle import VehicleInterface
from messages import lockstep as ls
from messages.dialect import load
from messages.geodesy import GeodeticOrigin
from messages.wpl import MissionItem

mav = load()
log = logging.getLogger("autopilot.ground_link")

MS_PER_S = 1000
#: MESSAGE_INTERVAL / SET_MESSAGE_INTERVAL special values (common.xml)
INTERVAL_DISABLED_US = -1
INTERVAL_DEFAULT_US = 0
#: MAV_CMD_MEDUSA_COOP_START param1 0: start now
START_NOW_S = 0.0


class MavlinkService(Protocol):
    """One more protocol server on the ground link (a file server, say): takes the messages
    of its protocol and returns replies, does no IO and takes the simulated time."""

    def accepts(self, msg_type: str) -> bool: ...
    def handle(self, msg: Any, now_s: float) -> list[Any]: ...
    def poll(self, now_s: float) -> list[Any]:
        """Re-sends and time-outs due at ``now_s``."""
        ...


class GroundLink:
    def __init__(self, vehicle: VehicleInterface, params: ParamStore, endpoint: MavlinkEndpoint,
                 origin: GeodeticOrigin, services: Sequence[MavlinkService] = (),
                 storage: VehicleStorage | None = None) -> None:
        self.vehicle = vehicle
        self.storage = storage
        #: set by an accepted MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the process ends after this tick
        self.reboot_requested = False
        self.params = params
        self.endpoint = endpoint
        self.origin = origin
        self.services = tuple(services)
        sysid = endpoint.system_id
        compid = endpoint.component_id
        self.mission = MissionServer(sysid, compid, origin, self._validate_mission)
        self.param_server = ParamServer(params, sysid, compid)
        self.param_server.on_change = self._param_changed
        self.commands = CommandServer(sysid, compid, self)
        self._mission_generation = self.mission.generation
        self._requested: list[int] = []
        self._statustext_id = 0
        self.t_us = 0
        self._snapshot: telemetry.VehicleSnapshot | None = None
        self._snapshot_t_us = -1
        self.loop_rate_hz = float(params["SCHED_LOOP_HZ"])
        # message id -> (scheduler task, default rate Hz)
        self.streams: dict[int, tuple[Task, float]] = {}
        # Messages sent from their field values (the endpoint packs them without a message
        # object): message id -> (encoder, values or None when there is nothing to send).
        self._field_builders: dict[int, tuple[FrameEncoder, Callable[[], tuple | None]]] = {
            cls.id: (FrameEncoder(cls), build) for cls, build in (
                (mav.MAVLink_heartbeat_message, lambda: telemetry.heartbeat_fields(self.snapshot(), mav)),
                (mav.MAVLink_sys_status_message, lambda: telemetry.sys_status_fields(self.snapshot(), mav)),
                (mav.MAVLink_attitude_message, lambda: telemetry.attitude_fields(self.snapshot())),
                (mav.MAVLink_local_position_ned_message,
                 lambda: telemetry.local_position_ned_fields(self.snapshot())),
                (mav.MAVLink_global_position_int_message,
                 lambda: telemetry.global_position_int_fields(self.snapshot(), self.origin)),
                (mav.MAVLink_mission_current_message, self._mission_current),
                (mav.MAVLink_system_time_message, self._system_time),
                (mav.MAVLink_medusa_coord_state_message, self._coord_state),
                (mav.MAVLink_medusa_modem_status_message, self._modem_status),
                (mav.MAVLink_medusa_optical_status_message,
                 lambda: telemetry.medusa_optical_status_fields(self.snapshot())),
            )}
        # The rest are built as message objects (they have array fields, and are rare).
        self._builders: dict[int, Callable[[], Any]] = {
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda: telemetry.autopilot_version(
                sysid, PARAM_PROTOCOL_CAPABILITIES),
            mav.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
        }

    # ------------------------------------------------------------ scheduler
    def stream_tasks(self) -> list[Task]:
        """One scheduler task per telemetry stream, at its default rate (for the task table)."""
        tasks = []
        for name, rate_hz in telemetry.DEFAULT_STREAM_RATES_HZ.items():
            msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
            task = Task(f"tlm_{name.lower()}", rate_hz, self._stream_fn(msg_id))
            self.streams[msg_id] = (task, rate_hz)
            tasks.append(task)
        return tasks

    def _stream_fn(self, msg_id: int) -> Callable[[float, float], None]:
        def run(t_s: float, dt_s: float) -> None:
            self._send_built(msg_id)
        return run

    # -------------------------------------------------------------- service
    def service(self, t_us: int) -> None:
        """Run once per tick, before the vehicle's tasks: receive, answer, report."""
        self.t_us = t_us
        self._snapshot = None  # the tick's tasks have not run yet
        now_s = t_us / US_PER_S
        for msg in self.endpoint.receive(t_us):
            kind = msg.get_type()
            if kind.startswith("MISSION_"):
                replies = self.mission.handle(msg, now_s)
            elif kind.startswith("PARAM_"):
                replies = self.param_server.handle(msg, now_s)
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                replies = self.commands.handle(msg, now_s)
            else:
                service = next((s for s in self.services if s.accepts(kind)), None)
                if service is None:
                    continue  # a GCS's HEARTBEAT and the like need no answer
                replies = service.handle(msg, now_s)
            self._send_all(replies)
        self._send_all(self.mission.poll(now_s))
        self._send_all(self.param_server.poll(now_s))
        for service in self.services:
            self._send_all(service.poll(now_s))
        if self.mission.generation != self._mission_generation:
            self._mission_generation = self.mission.generation
            self._apply_mission(self.mission.items)
        # Not report(): its refresh of the mission server's mission_state would be a dead store
        # here. Every reader of that state before report() runs after the tasks refreshes it
        # first (MISSION_CURRENT streamed or requested: _mission_current; reached() sets its
        # own), and skipping it saves building a vehicle status that the tick's first vehicle
        # task makes stale (a twentieth of an autopilot's CPU).
        self._report_events()

    def report(self) -> None:
        """Mission progress and vehicle events since the last call, then requested messages."""
        # The mission part alone: a full status build is left to the readers that need it.
        self.mission.mission_state = self._mission_state(self.vehicle.mission_status())
        self._report_events()

    def _report_events(self) -> None:
        self._snapshot = None  # after the tick's tasks: requested messages see their result
        events = self.vehicle.drain_outbox()
        # Progress first, then texts: a ground station shows the item reached before the words.
        for event in events:
            if isinstance(event, ItemReached):
                self._send_all(self.mission.reached(event.seq))
        for event in events:
            if isinstance(event, StatusText):
                self.statustext(event.severity, event.text)
        requested, self._requested = self._requested, []
        for msg_id in requested:
            self._send_built(msg_id)

    def statustext(self, severity: int, text: str) -> None:
        self._statustext_id = telemetry.next_statustext_id(self._statustext_id)
        self._send_all(telemetry.statustext(severity, text, text_id=self._statustext_id))

    def close(self) -> None:
        self.endpoint.close()

    # ------------------------------------------------------------- building
    def snapshot(self) -> telemetry.VehicleSnapshot:
        """The vehicle's state for telemetry, built once per tick (the streams share it)."""
        if self._snapshot is None or self._snapshot_t_us != self.t_us:
            self._snapshot = self._build_snapshot()
            self._snapshot_t_us = self.t_us
        return self._snapshot

    def _build_snapshot(self) -> telemetry.VehicleSnapshot:
        status = self.vehicle.status()
        e = status.navigation.estimate
        armed = status.mission.armed
        active = status.mission.state == ls.MISSION_ACTIVE and not status.mission.paused
        escs_lost = bool(status.escs.lost)
        return telemetry.VehicleSnapshot(
            time_boot_ms=self.t_us // (US_PER_S // MS_PER_S),
            armed=armed,
            system_status=telemetry.derive_system_status(armed, active, critical=armed and escs_lost, mav=mav),
            mission_active=active,
            coop_active=active and status.coordination.cooperative,
            nav_valid=bool(e is not None and e.valid),
            north_m=e.north_m if e else 0.0,
            east_m=e.east_m if e else 0.0,
            psi_rad=e.psi_rad if e else 0.0,
            u_m_s=e.u_m_s if e else 0.0,
            r_rad_s=e.r_rad_s if e else 0.0,
            course_rad=e.course_rad if e else 0.0,
            ground_speed_m_s=e.ground_speed_m_s if e else 0.0,
            mission_seq=self.mission.current_seq,
            mission_count=len(self.mission.items),
            mission_state=self._mission_state(status.mission),
            battery_voltage_V=status.escs.battery_voltage_V,
            battery_current_A=status.escs.battery_current_A,
            escs_healthy=not escs_lost,
            comm_errors=self.endpoint.counters.rx_malformed,
            optical_partner=status.optical.partner_id,
            pan_angle_rad=status.optical.pan_angle_rad,
            optical_rx_power_dbm=status.optical.rx_power_dbm,
            align_state=status.optical.align_state,
            optical_link_up=status.bulk.link_up,
            bulk_bytes_rx=status.bulk.bytes_delivered,
            bulk_bytes_tx=status.bulk.bytes_tx,
        )

    def _mission_state(self, m: MissionStatus) -> int:
        if not self.mission.items:
            return mav.MISSION_STATE_NO_MISSION
        if m.state == ls.MISSION_COMPLETE:
            return mav.MISSION_STATE_COMPLETE
        if m.state == ls.MISSION_ACTIVE:
            return mav.MISSION_STATE_PAUSED if m.paused else mav.MISSION_STATE_ACTIVE
        return mav.MISSION_STATE_NOT_STARTED

    def _mission_current(self) -> tuple:
        self.mission.mission_state = self._mission_state(self.vehicle.mission_status())
        return self.mission.current_fields()

    def _coord_state(self) -> tuple:
        """gamma = s / L now (the value a coordination broadcast would carry)."""
        m = self.vehicle.status().mission
        gamma = m.s_m / m.path_length_m if m.loaded else 0.0
        return (self.t_us // (US_PER_S // MS_PER_S), gamma)

    def _modem_status(self) -> tuple:
        c = self.vehicle.status().coordination
        return (self.t_us // (US_PER_S // MS_PER_S), c.modem.sent, c.modem.dropped, c.rx_frames,
                c.rx_rejected, c.modem.queue_len)

    def _system_time(self) -> tuple:
        # No wall clock on the vehicle: time_unix_usec 0 means "unknown" (common.xml).
        return (0, self.t_us // (US_PER_S // MS_PER_S))

    def _home_position(self) -> Any:
        items = self.mission.items
        lat_deg, lon_deg = (items[0].x, items[0].y) if items else (self.origin.lat_deg, self.origin.lon_deg)
        return mav.MAVLink_home_position_message(
            round(lat_deg * 1e7), round(lon_deg * 1e7), 0, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            self.t_us)

    def _can_build(self, msg_id: int) -> bool:
        return msg_id in self._field_builders or msg_id in self._builders

    def _send_built(self, msg_id: int) -> None:
        fields = self._field_builders.get(msg_id)
        if fields is not None:
            encoder, build = fields
            values = build()
            if values is not None:  # e.g. no position until navigation is valid
                self.endpoint.send_fields(encoder, values, self.t_us)
            return
        msg = self._builders[msg_id]()
        if msg is not None:  # e.g. no position until navigation is valid
            self.endpoint.send(msg, self.t_us)

    def _send_all(self, msgs: list[Any]) -> None:
        for m in msgs:
            self.endpoint.send(m, self.t_us)

    # -------------------------------------------------------------- mission
    def serve_boot_mission(self, items: list[MissionItem]) -> None:
        """The mission the vehicle was given at boot, served to ground stations as if uploaded
        (the vehicle already has it; ValueError if it could not be flown)."""
        self.mission.load(items)
        self._mission_generation = self.mission.generation

    def _validate_mission(self, items: list[MissionItem]) -> str | None:
        """The vehicle accepts a mission only if it can fly it."""
        try:
            vehicle_mission(items, self.origin, self.params["MIS_SPEED_M_S"])
        except ValueError as exc:
            return str(exc)
        return None

    def _apply_mission(self, items: list[MissionItem]) -> None:
        if self.storage is not None:
            self._persist(lambda: self.storage.save_mission(items))
        if not items:
            self.vehicle.clear_mission()
            return
        self.vehicle.load_mission(vehicle_mission(items, self.origin, self.params["MIS_SPEED_M_S"]))

    def _persist(self, write: Callable[[], None]) -> None:
        """A storage write; a failing one is told to the ground, never stops the vehicle."""
        try:
            write()
        except OSError as exc:
            log.warning("storage write failed: %s", exc)
            self.statustext(mav.MAV_SEVERITY_ERROR, f"storage write failed: {exc.strerror or exc}")

    def _param_changed(self, name: str, value: float) -> None:
        self.vehicle.parameter_changed(name)

    def _answer(self, what: str, result: CommandResult) -> int:
        """MAV_RESULT for a vehicle command's result; a refusal is also told in a STATUSTEXT."""
        if result.accepted:
            return mav.MAV_RESULT_ACCEPTED
        self.statustext(mav.MAV_SEVERITY_WARNING, f"{what} denied: {result.refusal}")
        return mav.MAV_RESULT_DENIED

    # ------------------------------------------------- CommandTarget methods
    def arm(self, force: bool) -> int:
        return self._answer("arming", self.vehicle.arm())

    def disarm(self, force: bool) -> int:
        result = self._answer("disarming", self.vehicle.disarm())
        if result == mav.MAV_RESULT_ACCEPTED and self.storage is not None:
            self._persist(self.storage.clear_coop)  # a disarmed vehicle does not resume its mission
        return result

    def reboot(self, force: bool) -> int:
        if self.vehicle.status().mission.state == ls.MISSION_ACTIVE and not force:
            self.statustext(mav.MAV_SEVERITY_WARNING,
                            f"reboot refused: mission running (force: param6 = {REBOOT_FORCE_MAGIC})")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.reboot_requested = True
        self.statustext(mav.MAV_SEVERITY_NOTICE, "rebooting")
        return mav.MAV_RESULT_ACCEPTED

    def start_mission(self, first: int, last: int) -> int:
        result = self._answer("mission start", self.vehicle.start_mission(first, last))
        if result == mav.MAV_RESULT_ACCEPTED:
            self.mission.set_current(max(first, FIRST_ITEM))
        return result

    def pause(self) -> int:
        return self._answer("pause", self.vehicle.pause())

    def resume(self) -> int:
        return self._answer("resume", self.vehicle.resume())

    def set_mission_current(self, seq: int) -> int:
        return mav.MAV_RESULT_ACCEPTED if self.mission.set_current(seq) else mav.MAV_RESULT_DENIED

    def coop_start(self, start_time_s: float, formation_speed_per_s: float, comms_mode: int,
                   periodic_rate_hz: float) -> int:
        start_s = self.t_us / US_PER_S if start_time_s == START_NOW_S else start_time_s
        command = CoopCommand(start_s, formation_speed_per_s, comms_mode, periodic_rate_hz)
        result = self._answer("cooperative start", self.vehicle.start_cooperative(command))
        if result == mav.MAV_RESULT_ACCEPTED:
            self.mission.set_current(FIRST_ITEM)
            if self.storage is not None:
                self._persist(lambda: self.storage.save_coop(command))
        return result

    def set_message_interval(self, msg_id: int, interval_us: int) -> int:
        if msg_id not in self.streams:
            return mav.MAV_RESULT_UNSUPPORTED if not self._can_build(msg_id) else mav.MAV_RESULT_DENIED
        task, default_hz = self.streams[msg_id]
        if interval_us == INTERVAL_DISABLED_US:
            task.enabled = False
            return mav.MAV_RESULT_ACCEPTED
        rate_hz = default_hz if interval_us == INTERVAL_DEFAULT_US else US_PER_S / interval_us
        if interval_us < INTERVAL_DISABLED_US or not math.isfinite(rate_hz) or rate_hz > self.loop_rate_hz:
            self.statustext(mav.MAV_SEVERITY_WARNING,
                            f"message {msg_id}: interval {interval_us} us is faster than the "
                            f"{self.loop_rate_hz:g} Hz loop")
            return mav.MAV_RESULT_DENIED
        task.set_rate(rate_hz)
        task.enabled = True
        task.next_due_us = self.t_us  # the new rate starts now, not after the old period
        return mav.MAV_RESULT_ACCEPTED

    def get_message_interval(self, msg_id: int) -> tuple[int, int]:
        if msg_id not in self.streams:
            return (mav.MAV_RESULT_ACCEPTED, INTERVAL_DEFAULT_US) if self._can_build(msg_id) \
                else (mav.MAV_RESULT_UNSUPPORTED, INTERVAL_DEFAULT_US)
        task, _ = self.streams[msg_id]
        return mav.MAV_RESULT_ACCEPTED, (task.period_us if task.enabled else INTERVAL_DISABLED_US)

    def request_message(self, msg_id: int, params: tuple[float, ...]) -> int:
        if not self._can_build(msg_id):
            return mav.MAV_RESULT_UNSUPPORTED
        self._requested.append(msg_id)
        return mav.MAV_RESULT_ACCEPTED
