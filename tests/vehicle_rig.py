"""An autopilot in one process for the subsystem tests: the vehicle on a CAN bus of the test's
choosing, its task table, the world's ESC nodes, and a ground link over a socket-less endpoint.

`VehicleRig.run_until(t_s)` steps it as `autopilot.main` does, tick by tick: the world's
CAN frames and sensor readings in, the ground link's service, the task table, the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from autopilot.links.acoustic_link import AcousticLink
from autopilot.links.ground_link import GroundLink
from autopilot.main import task_table
from autopilot.mavlink.endpoint import EndpointCounters
from autopilot.params import ParamStore
from autopilot.scheduler import Scheduler
from autopilot.subsystems.can_bus import CanBusPort
from autopilot.vehicle import Vehicle
from gcs_tools.survey import mission_items as planned_items
from messages import lockstep as ls
from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN

from .can_world import DELIVERY_GUARD_S, US_PER_S, CanWorld
from .mavlink_wire import Wire

mav = load()
VEHICLE_ID = 1
COMPONENT_ID = mav.MAV_COMP_ID_AUTOPILOT1
CRUISE_M_S = 0.5
#: an L-shaped mission: 40 m north, then 20 m east, with a 5 m turn
WAYPOINTS_NE_M = [(0.0, 0.0), (40.0, 0.0), (40.0, 20.0)]
TURN_RADII_M = [0.0, 5.0, 0.0]


def mission_items():
    return planned_items(WAYPOINTS_NE_M, TURN_RADII_M, CRUISE_M_S, DEFAULT_ORIGIN)


@dataclass
class FakeEndpoint:
    """The MAVLink endpoint without its socket: messages in through `inbox`, out into `sent`."""

    system_id: int = VEHICLE_ID
    component_id: int = COMPONENT_ID
    counters: EndpointCounters = field(default_factory=EndpointCounters)
    inbox: list[Any] = field(default_factory=list)
    sent: list[Any] = field(default_factory=list)
    wire: Wire = field(default_factory=lambda: Wire(VEHICLE_ID, COMPONENT_ID))

    def deliver(self, msg: Any) -> None:
        """A ground station's message, packed and parsed as the vehicle would receive it."""
        self.inbox.append(self.wire.to_vehicle(msg))

    def receive(self, now_us: int) -> list[Any]:
        out, self.inbox = self.inbox, []
        return out

    def send(self, msg: Any, now_us: int) -> None:
        self.sent.append(msg)

    def send_fields(self, encoder: Any, values: tuple, now_us: int) -> None:
        self.sent.append(encoder.message(values))

    def take(self, kind: str | None = None) -> list[Any]:
        """Messages sent since the last take (only those of type ``kind`` if given)."""
        out, self.sent = self.sent, []
        return [m for m in out if kind is None or m.get_type() == kind]

    def close(self) -> None:
        pass


def make_params(overrides: dict[str, float] | None = None) -> ParamStore:
    return ParamStore(None, {"SYSID_THISMAV": VEHICLE_ID, **(overrides or {})})


class VehicleRig:
    def __init__(self, autopilot_bus, world_bus, overrides: dict[str, float] | None = None,
                 extra_subsystems=(), ground: bool = True, params: ParamStore | None = None, bulk=None,
                 fs_root=None, pan=None, storage=None) -> None:
        # params: a store the extra subsystems already hold (else one from the overrides)
        self.params = params if params is not None else make_params(overrides)
        self.autopilot_bus = autopilot_bus
        self.world = CanWorld(world_bus, pan)
        self.can = CanBusPort(autopilot_bus, DELIVERY_GUARD_S)
        self.vehicle = Vehicle(self.params, self.can, AcousticLink(VEHICLE_ID), extra_subsystems=extra_subsystems,
                               bulk=bulk, fs_root=fs_root)
        self.endpoint = FakeEndpoint()
        self.ground = (GroundLink(self.vehicle, self.params, self.endpoint, DEFAULT_ORIGIN, storage=storage)
                       if ground else None)
        self.scheduler = Scheduler(task_table(self.vehicle, self.ground))
        self.tick_period_us = round(US_PER_S / self.params["SCHED_LOOP_HZ"])
        self.t_us = 0
        self.seq = 0
        self.pose_ne_psi = (0.0, 0.0, 0.0)   # what the sensors report (north_m, east_m, heading_rad)

    def readings(self, t_us: int) -> tuple[ls.SensorSample, ...]:
        n, e, psi = self.pose_ne_psi
        return (ls.PositionSample(t_us, north_m=n, east_m=e), ls.HeadingSample(t_us, heading_rad=psi),
                ls.SurgeSpeedSample(t_us, surge_speed_m_s=0.0), ls.YawRateSample(t_us, yaw_rate_rad_s=0.0))

    def step(self) -> None:
        """One lockstep tick, in autopilot.main's order."""
        t_us = self.t_us
        self.world.step(t_us, self.autopilot_bus)
        self.seq += 1
        self.vehicle.on_tick(self.world.tick(self.seq, t_us, self.readings(t_us)))
        if self.ground is not None:
            self.ground.service(t_us)
        self.scheduler.run(t_us)
        if self.ground is not None:
            self.ground.report()
        self.t_us += self.tick_period_us

    def run_until(self, t_s: float) -> None:
        while self.t_us <= round(t_s * US_PER_S):
            self.step()
