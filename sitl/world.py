"""The SITL world: the only holder of truth, and the owner of simulated time.

Every physics step (default 100 Hz) it integrates the MEDUSA dynamics of all vehicles
together, runs each vehicle's ESC nodes and thrusters, samples the navigation sensors,
and writes the run log. Autopilots run in their own processes in lockstep:

    for each step at time t:
        every autopilot whose tick is due at t gets TICK(t, new sensor readings,
        count of CAN frames the world has sent it)  ->  it runs its tasks, sends its
        CAN frames, answers DONE(count of CAN frames it sent)
        the world drains each bus up to that count and hands the commands to the ESCs
        ESC timers, thrusters, dynamics and sensors advance to t + dt

so nothing in a run depends on how the OS schedules the processes: same seed, same run.

Pipelining: an autopilot's RawCommand of the tick at t acts on its thruster only after the
thruster's pure delay (0.345 s), which is longer than a tick (50 ms). So when the delay is
at least the tick period, the world sends TICK(t), steps the physics of [t, t + tick) while
the autopilot computes, and reads DONE(t) and the tick's CAN frames (applied at their time
t) just before TICK(t + tick). The result is the same run as the strict order, with the two
processes working at once. CSV rows and CAN log lines of that interval wait for the DONE,
so logs stay in simulated-time order with the belief of their own instant; a fault
injection that falls inside an outstanding tick takes effect at the tick's end.

An autopilot that exits (its socket closes) or does not answer within
`lockstep_timeout_s` of wall time is dropped from the lockstep; its vehicle keeps being
simulated with whatever its ESCs do (they stop the thrusters after their command
timeout).

Restarts: a scenario fault's `restart_at_s`, and an autopilot that exited with
messages.lockstep.REBOOT_EXIT_STATUS (it accepted MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) REBOOT_BOOT_S
of simulated time after its exit, are handed to `restart_autopilot` (the launcher's: it starts
the process again and returns its endpoint once its HELLO is in). The world waits for it, so
the restart lands at the same simulated time every run, and ticks the new process from then
on. Each vehicle's restarts and down windows (simulated time) are kept for the report.

With the scenario's optical link enabled, each vehicle's bus also has a pan servo
(sitl.devices.pan_servo) turning its optical modem head, and the world steps the optical
network (sitl.optical.network) after the physics, with each head's true position and beam
axis (true heading + the servo's true pan angle); TICK carries each optical modem's
receptions, photodiode readings and status, DONE the frames to send, and optical.csv logs
every pair. Disabled (the default), none of that exists and the run is what it was before.

After every physics step the world checks the separation of every pair of vehicles from the
truth (sitl.separation, with the scenario's [hull]): hull contacts go to contacts.csv through
the run log and, with the scenario's stop_on_contact, end the run at that step.

Reads: the scenario, the autopilots' DONE frames and CAN frames. Writes: TICK frames,
ESC and pan servo CAN frames, the run log through `RunLog`, and optical.csv.
"""

from __future__ import annotations

import bisect
import logging
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import can
import numpy as np

from messages import dronecan as codec
from messages import lockstep as ls
from sitl.acoustic.network import AcousticNetwork
from sitl.acoustic.spoofer import Spoofer
from sitl.devices.esc import EscNode
from sitl.devices.nav_sensors import NavSensorSuite, lockstep_sample
from sitl.devices.pan_servo import PanServoNode
from sitl.dynamics import medusa
from sitl.dynamics.current import OceanCurrent
from sitl.dynamics.thrusters import ThrusterBank, ThrusterParams, body_wrench
from sitl.optical.network import OpticalNetwork, OpticalSnapshot
from sitl.pacer import Pacer
from sitl.progress import PROGRESS_PERIOD_S
from sitl.run_log import TruthSnapshot
from sitl.scenario import Scenario, parse_comms
from sitl.separation import SeparationMonitor

log = logging.getLogger("sitl.world")

US_PER_S = 1_000_000
ESC_COUNT = 2
# Seed-stream purposes, so that adding a random source never shifts another's numbers.
RNG_SENSORS = 1
RNG_CURRENT = 2
RNG_ACOUSTIC = 3
RNG_OPTICAL = 4
# columns (north, east) of the state the acoustic medium needs
MEDIUM_XY_COLUMNS = [medusa.X_M, medusa.Y_M]


@dataclass
class AutopilotEndpoint:
    """The world's side of one autopilot: its lockstep socket and bookkeeping."""

    vehicle_index: int
    vehicle_id: int
    link: ls.FramedSocket
    can_sender_id: int
    tick_period_us: int
    process: subprocess.Popen | None = None
    next_tick_us: int = 0
    seq: int = 0
    alive: bool = True
    drop_reason: str = ""
    dropped_at_us: int | None = None
    pending: list[ls.SensorSample] = field(default_factory=list)
    pending_modem: list[ls.ModemRx] = field(default_factory=list)
    pending_optical: list[ls.ModemRx] = field(default_factory=list)
    pending_optical_power: list[ls.OpticalPower] = field(default_factory=list)
    belief: ls.Belief = ls.Belief()
    expected_can_count: int = 0
    send_error: str = ""   # a TICK that could not be sent: the drop happens at its DONE


#: Frames from outside the lockstep (a user's cansend, a dropped autopilot's last frames) are
#: picked up at this period of simulated time; frames of a live autopilot at each of its ticks.
UNSYNCED_BUS_POLL_PERIOD_US = 50_000
#: A rebooted autopilot is back this long (simulated) after it exited: a small board's boot.
REBOOT_BOOT_S = 2.0
#: Wall time to wait for the process of an autopilot whose socket closed, to read its exit status.
EXIT_STATUS_WAIT_S = 5.0


@dataclass
class VehicleBus:
    bus: can.BusABC
    decoder: codec.TransferDecoder
    escs: list[EscNode]
    pan: PanServoNode | None = None     # the optical head's pan axis, with the optical link
    next_poll_us: int = 0
    log_backlog: list[can.Message] = field(default_factory=list)


def spoofers(scenario: Scenario, start_positions_ne_m: np.ndarray) -> list[tuple[Spoofer, tuple[float, float]]]:
    """The scenario's attackers with their modems' positions; one left unplaced sits where
    the fleet starts (the middle of the vehicles' start positions)."""
    centre_n_m, centre_e_m = (float(v) for v in start_positions_ne_m.mean(axis=0))
    return [(Spoofer(sp), (centre_n_m if sp.north_m is None else sp.north_m,
                           centre_e_m if sp.east_m is None else sp.east_m)) for sp in scenario.spoof]


class World:
    def __init__(
        self,
        scenario: Scenario,
        initial_states: np.ndarray,
        buses: list[can.BusABC],
        thruster_params: ThrusterParams = ThrusterParams(),
        model_params: medusa.MedusaParams = medusa.MedusaParams(),
        run_log=None,
        acoustic_log_path: FsPath | None = None,
        optical_log_path: FsPath | None = None,
    ) -> None:
        n = scenario.vehicles
        if initial_states.shape != (n, 6):
            raise ValueError(f"initial_states must be ({n}, 6), got {initial_states.shape}")
        self.scenario = scenario
        self.n = n
        self.dt_us = round(US_PER_S / scenario.physics_rate_hz)
        self.dt_s = self.dt_us / US_PER_S
        self.t_us = 0
        self.state = initial_states.astype(float).copy()
        self.model_params = model_params
        self.thruster_params = thruster_params
        self.bank = ThrusterBank(n, thruster_params, self.dt_s)
        self.thrust_N = np.zeros((n, ESC_COUNT))
        self.current = OceanCurrent(
            (scenario.current.north_m_s, scenario.current.east_m_s),
            scenario.current.walk_std_m_s_per_sqrt_s,
            scenario.current.walk_limit_m_s,
            np.random.default_rng([scenario.seed, RNG_CURRENT]),
        )
        self.sensors = [
            NavSensorSuite(scenario.sensors, np.random.default_rng([scenario.seed, RNG_SENSORS, i + 1]))
            for i in range(n)
        ]
        self.vbus = [
            VehicleBus(
                bus=b,
                decoder=codec.TransferDecoder(),
                escs=[EscNode(nid, k, i, self.bank, scenario.esc) for k, nid in enumerate(codec.ESC_NODE_IDS)],
                pan=PanServoNode(scenario.pan) if scenario.optical.enabled else None,
            )
            for i, b in enumerate(buses)
        ]
        self.autopilots: dict[int, AutopilotEndpoint] = {}
        self.run_log = run_log
        self.acoustic = AcousticNetwork(n, scenario.acoustic, scenario.modem,
                                        np.random.default_rng([scenario.seed, RNG_ACOUSTIC]),
                                        ideal=parse_comms(scenario.comms)[0] == "continuous",
                                        log_path=acoustic_log_path,
                                        spoofers=spoofers(scenario, self.state[:, MEDIUM_XY_COLUMNS]))
        self.optical: OpticalNetwork | None = None
        if scenario.optical.enabled:
            self.optical = OpticalNetwork(n, scenario.optical,
                                          np.random.default_rng([scenario.seed, RNG_OPTICAL]),
                                          log_path=optical_log_path)
            self._step_optical()    # the heads' geometry at t = 0, for the first log row
        self._log_period_us = round(US_PER_S / scenario.log_rate_hz)
        self._next_log_us = 0
        self._kills = sorted((round(f.kill_at_s * US_PER_S), f.vehicle) for f in scenario.faults)
        # (time, vehicle id) of the restarts to come: the faults' and the reboots'
        self._restarts = sorted((round(f.restart_at_s * US_PER_S), f.vehicle) for f in scenario.faults
                                if f.restart_at_s is not None)
        #: set by the launcher: start vehicle id's autopilot again, return its endpoint (HELLO read)
        self.restart_autopilot: Callable[[int], AutopilotEndpoint] | None = None
        #: vehicle id -> restarts done, and the windows [from_s, to_s] it was down (to_s None: still)
        self.restarts: dict[int, int] = {vid: 0 for vid in range(1, n + 1)}
        self.down_windows: dict[int, list[list[float | None]]] = {vid: [] for vid in range(1, n + 1)}
        self.pacer = Pacer(scenario.speedup)
        self._thruster_delay_us = round(thruster_params.delay_s * US_PER_S)
        # vehicle index -> (autopilot, tick time) of ticks sent whose DONE is not read yet
        self._outstanding: dict[int, tuple[AutopilotEndpoint, int]] = {}
        self._deferred_rows: list[tuple[TruthSnapshot, OpticalSnapshot | None]] = []
        # hull contacts and the closest approach, from the truth at every physics step
        self.separation = SeparationMonitor(n, scenario.hull)
        self._check_separation()
        self.on_progress: Callable[[World], None] | None = None
        #: set from another thread (e.g. a test or a UI) to end the run at the next step
        self.stop_requested = False
        self.ticks_sent = 0
        #: False: every tick's DONE is read in the step that sent it (the strict order, the same
        #: run), so that after a step no autopilot is still computing: the ground station's
        #: lockstep (sitl.ground_lockstep) needs that
        self.pipelined = True

    # ------------------------------------------------------------------ setup
    def attach(self, endpoint: AutopilotEndpoint) -> None:
        # Kept in vehicle order, not in the order the autopilots said HELLO (a wall-clock
        # race): the world serves them in this order, and so logs their acoustic frames in it.
        # The outstanding ticks are entered in this order too, at simulated times, so one sort
        # here makes every later order a function of the seed.
        self.autopilots[endpoint.vehicle_index] = endpoint
        self.autopilots = dict(sorted(self.autopilots.items()))

    # --------------------------------------------------------------- running
    @property
    def t_s(self) -> float:
        return self.t_us / US_PER_S

    def live_autopilots(self) -> list[AutopilotEndpoint]:
        return [ap for ap in self.autopilots.values() if ap.alive]

    def all_missions_complete(self) -> bool:
        live = self.live_autopilots()
        if self._restarts:
            return False  # a vehicle coming back has its mission to finish
        return bool(live) and all(ap.belief.mission_state == ls.MISSION_COMPLETE for ap in live)

    def run(self, duration_s: float) -> None:
        end_us = round(duration_s * US_PER_S)
        progress_period_us = round(PROGRESS_PERIOD_S * US_PER_S)
        next_progress_us = progress_period_us
        while self.t_us < end_us and not self.stop_requested:
            self.step()
            if self.scenario.stop_when_complete and not self.scenario.no_mission and self.all_missions_complete():
                break
            if self.on_progress is not None and self.t_us >= next_progress_us:
                next_progress_us += progress_period_us
                self.on_progress(self)
        self.finish()

    def finish(self) -> None:
        """Collect every tick still outstanding and write the last log row."""
        for index in list(self._outstanding):
            ap, tick_t_us = self._outstanding.pop(index)
            self._collect(ap, tick_t_us)
        self._flush_deferred_rows()
        self._write_log(force=True)

    def step(self) -> None:
        t_us = self.t_us
        # DONE of a pipelined tick is needed before that autopilot's next tick, not sooner.
        for index, (ap, tick_t_us) in list(self._outstanding.items()):
            if t_us >= tick_t_us + ap.tick_period_us:
                del self._outstanding[index]
                self._collect(ap, tick_t_us)
        if not self._outstanding:
            self._flush_deferred_rows()
        self._inject_faults(t_us)
        for ap in self.autopilots.values():
            if not (ap.alive and t_us >= ap.next_tick_us):
                continue
            self._send_tick(ap, t_us)
            if self.pipelined and ap.tick_period_us <= self._thruster_delay_us:
                # The autopilot's commands of this tick cannot act on the thrusters before
                # the pure thruster delay has passed, so the world steps the tick's physics
                # while the autopilot computes, and collects its answer before the next tick.
                self._outstanding[ap.vehicle_index] = (ap, t_us)
            else:
                self._collect(ap, t_us)
        for i, vb in enumerate(self.vbus):
            if i in self._outstanding or t_us < vb.next_poll_us:
                continue
            # Between lockstep ticks only frames from outside the lockstep can arrive.
            self._service_bus(i, vb, None, t_us)
            vb.next_poll_us = t_us + UNSYNCED_BUS_POLL_PERIOD_US
        thrust_rows = None
        for i, vb in enumerate(self.vbus):
            for k, esc in enumerate(vb.escs):
                if t_us < esc.due_us:
                    continue  # most physics steps: nothing is due at this ESC
                if thrust_rows is None:
                    thrust_rows = self.thrust_N.tolist()
                frames = esc.step(t_us, thrust_rows[i][k])
                for f in frames:
                    vb.bus.send(f)
                    self._log_frame(i, vb, f)
            if vb.pan is not None and t_us >= vb.pan.next_event_us():
                for f in vb.pan.step(t_us):
                    vb.bus.send(f)
                    self._log_frame(i, vb, f)
        self._write_log()
        # Physics from t to t + dt with the thrust the ESCs produce over this step.
        self.thrust_N = self.bank.step(t_us)
        tau = body_wrench(self.thrust_N, self.thruster_params)
        current = self.current.step(self.dt_s)
        self.state = medusa.step(self.state, tau, current, self.dt_s, self.model_params)
        self.t_us = t_us + self.dt_us
        self._check_separation()
        for i, suite in enumerate(self.sensors):
            due_us = suite.next_due_us
            if due_us is None or self.t_us < due_us:
                continue  # most physics steps: no sensor of this vehicle reads
            ap = self.autopilots.get(i)
            readings = suite.sample(self.t_us, self.state[i])
            if ap is not None and ap.alive and readings:
                ap.pending.extend(lockstep_sample(r) for r in readings)
        self.acoustic.step(self.t_us, self.state[:, MEDIUM_XY_COLUMNS])
        for i in range(self.n):
            rx = self.acoustic.take_received(i)
            ap = self.autopilots.get(i)
            if rx and ap is not None and ap.alive:
                ap.pending_modem.extend(rx)
        if self.optical is not None:
            self._step_optical()
        self.pacer.wait_until(self.t_s)

    def _check_separation(self) -> None:
        for ev in self.separation.update(self.t_us, self.state):
            log.warning("hull contact: vehicles %d and %d at t=%.2f s, closing at %.3f m/s",
                        ev.vehicle_i, ev.vehicle_j, ev.t_s, ev.closing_speed_m_s)
            if self.run_log is not None:
                self.run_log.contact(ev)
            if self.scenario.stop_on_contact:
                self.stop_requested = True

    def _step_optical(self) -> None:
        pan_rad = [vb.pan.advance(self.t_us) for vb in self.vbus]
        self.optical.step(self.t_us, self.state, pan_rad)
        if not self.optical.has_output():
            return
        for i in range(self.n):
            rx = self.optical.take_received(i)
            power = self.optical.take_power(i)
            ap = self.autopilots.get(i)
            if ap is not None and ap.alive:
                ap.pending_optical.extend(rx)
                ap.pending_optical_power.extend(power)

    # ------------------------------------------------------------- lockstep
    def _send_tick(self, ap: AutopilotEndpoint, t_us: int) -> None:
        vb = self.vbus[ap.vehicle_index]
        ap.seq += 1
        ap.next_tick_us += ap.tick_period_us
        # Packed straight from the pending lists (the bytes of encode_tick of the same Tick).
        frame = ls.encode_tick_values(ap.seq, t_us, _sender_id(vb.bus), _tx_count(vb.bus), ap.pending,
                                      ap.pending_modem, self.acoustic.status(ap.vehicle_index),
                                      ap.pending_optical, ap.pending_optical_power,
                                      (self.optical.status(ap.vehicle_index) if self.optical is not None
                                       else ls.ModemStatus()))
        ap.pending.clear()
        ap.pending_modem.clear()
        ap.pending_optical.clear()
        ap.pending_optical_power.clear()
        try:
            ap.link.send(frame)
            self.ticks_sent += 1
        except OSError as exc:
            # Dropped when its DONE is due, as when the send succeeds and the read fails: which
            # of the two sees an exiting autopilot's closed socket is the OS's timing.
            ap.send_error = f"lockstep send failed: {exc}"

    def _collect(self, ap: AutopilotEndpoint, tick_t_us: int) -> None:
        """The autopilot's DONE for its tick at tick_t_us, then its CAN frames of that tick."""
        i = ap.vehicle_index
        vb = self.vbus[i]
        assert i not in self._outstanding, "a tick is collected once, after leaving _outstanding"
        self._await_done(ap, tick_t_us)
        self._service_bus(i, vb, ap, tick_t_us)
        # Frames the world sent while the tick was outstanding come after the tick's own
        # in the log, which is their order in simulated time.
        backlog, vb.log_backlog = vb.log_backlog, []
        for f in backlog:
            self._log_frame(i, vb, f)
        vb.next_poll_us = tick_t_us + UNSYNCED_BUS_POLL_PERIOD_US

    def _log_frame(self, i: int, vb: VehicleBus, f: can.Message) -> None:
        if self.run_log is None:
            return
        if i in self._outstanding:
            vb.log_backlog.append(f)
        else:
            self.run_log.can_frame(i, f)

    def _await_done(self, ap: AutopilotEndpoint, t_us: int) -> None:
        if not ap.alive:
            return
        if ap.send_error:
            self._drop(ap, t_us, ap.send_error, exited=True)
            return
        try:
            reply = ap.link.recv()
        except TimeoutError:
            self._drop(ap, t_us, f"no answer within {self.scenario.lockstep_timeout_s} s (wall)")
            return
        except (ls.PeerClosed, OSError) as exc:
            self._drop(ap, t_us, f"autopilot exited ({exc})", exited=True)
            return
        except ls.ProtocolError as exc:
            self._drop(ap, t_us, f"protocol error: {exc}")
            return
        if not isinstance(reply, ls.Done) or reply.seq != ap.seq:
            self._drop(ap, t_us, f"unexpected lockstep reply {reply!r}")
            return
        ap.belief = reply.belief
        ap.expected_can_count = reply.can_tx_count
        if reply.modem_tx:
            # The frames reach the modem's queue now (in a pipelined tick, one tick after the
            # autopilot wrote them: the serial line and modem firmware latency).
            self.acoustic.submit(ap.vehicle_index, reply.modem_tx, self.t_us)
        if reply.optical_tx and self.optical is not None:
            # A vehicle without an optical modem writes to a port with nothing behind it.
            self.optical.submit(ap.vehicle_index, reply.optical_tx, self.t_us)

    def _service_bus(self, i: int, vb: VehicleBus, ap: AutopilotEndpoint | None, t_us: int) -> None:
        frames: list[can.Message]
        if ap is not None and ap.alive:
            try:
                frames = vb.bus.recv_until(ap.can_sender_id, ap.expected_can_count, self.scenario.lockstep_timeout_s)
            except TimeoutError:
                self._drop(ap, t_us, "its CAN frames never arrived")
                frames = vb.bus.drain()
        else:
            frames = vb.bus.drain()
        for f in frames:
            if self.run_log is not None:
                self.run_log.can_frame(i, f)
            decoded = vb.decoder.feed(f)
            if decoded is not None:
                for esc in vb.escs:
                    esc.on_transfer(t_us, decoded)
                if vb.pan is not None:
                    vb.pan.on_transfer(t_us, decoded)

    def _drop(self, ap: AutopilotEndpoint, t_us: int, reason: str, exited: bool = False) -> None:
        """``exited``: its socket closed, so its process is ending: a reboot is restarted."""
        if not ap.alive:
            return
        ap.alive = False
        ap.dropped_at_us = t_us
        ap.link.close()
        self.down_windows[ap.vehicle_id].append([t_us / US_PER_S, None])
        if exited and self._exit_status(ap) == ls.REBOOT_EXIT_STATUS:
            reason = "rebooted (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)"
            bisect.insort(self._restarts, (t_us + round(REBOOT_BOOT_S * US_PER_S), ap.vehicle_id))
        ap.drop_reason = reason
        log.warning("vehicle %d dropped from lockstep at t=%.2f s: %s", ap.vehicle_id, t_us / US_PER_S, reason)

    @staticmethod
    def _exit_status(ap: AutopilotEndpoint) -> int | None:
        if ap.process is None:
            return None
        try:
            return ap.process.wait(timeout=EXIT_STATUS_WAIT_S)
        except subprocess.TimeoutExpired:
            return None  # a process that closed its socket and lives on is not rebooting

    def _inject_faults(self, t_us: int) -> None:
        while self._kills and self._kills[0][0] <= t_us:
            if self._kills[0][1] - 1 in self._outstanding:
                return  # at its next tick boundary, so the kill lands at the same point every run
            _, vehicle_id = self._kills.pop(0)
            ap = self.autopilots.get(vehicle_id - 1)
            if ap is not None and ap.process is not None and ap.alive:
                ap.process.kill()
                ap.process.wait()
                self._drop(ap, t_us, "killed by scenario fault injection")
        while self._restarts and self._restarts[0][0] <= t_us:
            _, vehicle_id = self._restarts.pop(0)
            self._restart(vehicle_id, t_us)

    def _restart(self, vehicle_id: int, t_us: int) -> None:
        old = self.autopilots.get(vehicle_id - 1)
        if old is not None and old.alive:
            return  # never went down (its kill found it gone already, say)
        if self.restart_autopilot is None:
            log.warning("vehicle %d: no launcher to restart its autopilot", vehicle_id)
            return
        ap = self.restart_autopilot(vehicle_id)
        ap.next_tick_us = t_us
        self.attach(ap)
        self.restarts[vehicle_id] += 1
        windows = self.down_windows[vehicle_id]
        if windows and windows[-1][1] is None:
            windows[-1][1] = t_us / US_PER_S
        log.warning("vehicle %d: autopilot restarted at t=%.2f s", vehicle_id, t_us / US_PER_S)

    # --------------------------------------------------------------- logging
    def _write_log(self, force: bool = False) -> None:
        if (self.run_log is None and self.optical is None) or (not force and self.t_us < self._next_log_us):
            return
        if not force:
            self._next_log_us += self._log_period_us
        snap = TruthSnapshot(
            t_us=self.t_us,
            state=self.state.tolist(),
            current_ne_m_s=tuple(self.current.velocity_ne_m_s.tolist()),
            thrust_N=self.thrust_N.tolist(),
            rpm=self.bank.rpm.tolist(),
            commanded_percent=self.bank.commanded_percent.tolist(),
        )
        optical = self.optical.snapshot(self.t_us) if self.optical is not None else None
        if self._outstanding:
            # the beliefs at this time are still being computed
            self._deferred_rows.append((snap, optical))
        else:
            self._emit_rows(snap, optical)

    def _flush_deferred_rows(self) -> None:
        for snap, optical in self._deferred_rows:
            self._emit_rows(snap, optical)
        self._deferred_rows.clear()

    def _emit_rows(self, snap: TruthSnapshot, optical: OpticalSnapshot | None) -> None:
        if self.run_log is not None:
            self.run_log.sample(snap, self.autopilots)
        if optical is not None:
            self.optical.log_row(optical, self.autopilots)


def _sender_id(bus: can.BusABC) -> int:
    return getattr(bus, "sender_id", 0)


def _tx_count(bus: can.BusABC) -> int:
    return getattr(bus, "tx_count", 0)
