"""The ground link over the vehicle's interface, in one process (virtual CAN bus, no socket).

Commands reach the vehicle only as vehicle commands; a refusal comes back as DENIED with a
STATUSTEXT giving the vehicle's reason; events come from the vehicle's outbox, progress
before texts; a further protocol server plugs in as a `MavlinkService`.
"""

from __future__ import annotations

from typing import Any

import pytest

from autopilot.links.ground_link import GroundLink
from autopilot.mavlink import telemetry
from autopilot.subsystems.mission_manager import vehicle_mission
from messages import lockstep as ls
from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN

from .can_world import US_PER_S, bus_pair
from .mavlink_wire import GCS_COMP, GCS_SYS
from .vehicle_rig import (
    VEHICLE_ID,
    FakeEndpoint,
    VehicleRig,
    make_params,
    mission_items,
)

mav = load()


@pytest.fixture
def rig(request: pytest.FixtureRequest):
    autopilot_bus, world_bus = bus_pair("virtual", request.node.nodeid)
    yield VehicleRig(autopilot_bus, world_bus)
    autopilot_bus.shutdown()
    world_bus.shutdown()


def command(rig: VehicleRig, cmd: int, *params: float) -> list[Any]:
    """Send a COMMAND_LONG, run one tick; the ground link's replies of that tick."""
    p = (list(params) + [0.0] * 7)[:7]
    rig.endpoint.deliver(mav.MAVLink_command_long_message(VEHICLE_ID, 1, cmd, 0, *p))
    rig.endpoint.take()
    rig.step()
    return rig.endpoint.take()


def texts(replies: list[Any]) -> list[str]:
    """The STATUSTEXTs among ``replies``, chunks of one text (same non-zero id) joined."""
    out: list[tuple[int, list[str]]] = []
    for m in replies:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id and out and out[-1][0] == m.id:
            out[-1][1].append(m.text)
        else:
            out.append((m.id, [m.text]))
    return ["".join(parts) for _, parts in out]


def ack(replies: list[Any]) -> int:
    (a,) = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    return a.result


def upload(rig: VehicleRig) -> None:
    """Install the test mission in the mission server as an upload would."""
    rig.ground.mission.load(mission_items())
    rig.step()


def test_refusal_is_denied_after_a_statustext_with_the_reason(rig):
    replies = command(rig, mav.MAV_CMD_MISSION_START, 0, 0)
    kinds = [m.get_type() for m in replies if m.get_type() in ("STATUSTEXT", "COMMAND_ACK")]
    assert kinds == ["STATUSTEXT", "COMMAND_ACK"]
    assert ack(replies) == mav.MAV_RESULT_DENIED
    (text,) = [m for m in replies if m.get_type() == "STATUSTEXT"]
    assert text.severity == mav.MAV_SEVERITY_WARNING and text.text == "mission start denied: no mission"


def test_pause_without_a_mission_is_denied_with_its_reason(rig):
    replies = command(rig, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
    assert ack(replies) == mav.MAV_RESULT_DENIED
    assert texts(replies) == ["pause denied: no mission running"]


def test_uploaded_mission_reaches_the_vehicle_and_starts(rig):
    upload(rig)
    assert rig.vehicle.status().mission.loaded
    assert ack(command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)) == mav.MAV_RESULT_ACCEPTED
    replies = command(rig, mav.MAV_CMD_MISSION_START, 0, 0)
    assert ack(replies) == mav.MAV_RESULT_ACCEPTED
    assert texts(replies) == ["mission started at item 1"]
    # The vehicle sits on the first waypoint (item 2): reached at the first control step.
    assert [m.seq for m in replies if m.get_type() == "MISSION_ITEM_REACHED"] == [2]


def test_partial_mission_start_is_denied(rig):
    upload(rig)
    command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    replies = command(rig, mav.MAV_CMD_MISSION_START, 1, 2)
    assert ack(replies) == mav.MAV_RESULT_DENIED
    assert texts(replies) == ["mission start denied: partial missions are not supported"]


def test_cooperative_start_in_the_past_is_denied(rig):
    upload(rig)
    command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.run_until(2.0)
    replies = command(rig, mav.MAV_CMD_MEDUSA_COOP_START, 1.0, 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS, 0.0)
    assert ack(replies) == mav.MAV_RESULT_DENIED
    (text,) = texts(replies)
    assert text.startswith("cooperative start denied: start time 1.00 s is in the past")


def test_cooperative_start_now_runs_cooperatively(rig):
    upload(rig)
    command(rig, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    replies = command(rig, mav.MAV_CMD_MEDUSA_COOP_START, 0.0, 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS, 0.0)
    assert ack(replies) == mav.MAV_RESULT_ACCEPTED
    rig.run_until(rig.t_us / US_PER_S + 1.0)
    beats = rig.endpoint.take("HEARTBEAT")
    assert beats and beats[-1].custom_mode == telemetry.CUSTOM_MODE_COOP


def test_items_reached_are_reported_before_the_texts_of_the_same_tick(rig):
    upload(rig)
    rig.vehicle.arm()
    rig.vehicle.start_mission()
    rig.ground.report()
    rig.endpoint.take()
    rig.vehicle.pause()
    rig.vehicle.resume()
    rig.vehicle.mission.progress_m(0.0, 0.0)
    rig.vehicle.mission.advance(1e6)  # to the end: every item, then "mission complete"
    rig.ground.report()
    replies = rig.endpoint.take()
    kinds = [m.get_type() for m in replies if m.get_type() in ("MISSION_ITEM_REACHED", "STATUSTEXT")]
    assert kinds == ["MISSION_ITEM_REACHED"] * 3 + ["STATUSTEXT"] * 3
    assert [m.seq for m in replies if m.get_type() == "MISSION_ITEM_REACHED"] == [2, 3, 4]
    assert texts(replies) == ["mission paused", "mission continued", "mission complete"]


def test_boot_mission_is_served_and_keeps_running(rig):
    """As autopilot.main does with --mission and MIS_AUTOSTART: the ground link serves the
    mission the vehicle already flies, and does not load it again (which would stop it)."""
    items = mission_items()
    rig.vehicle.load_mission(vehicle_mission(items, DEFAULT_ORIGIN, rig.params["MIS_SPEED_M_S"]))
    rig.ground.serve_boot_mission(items)
    rig.vehicle.arm()
    rig.vehicle.start_mission()
    rig.run_until(1.0)
    assert rig.vehicle.status().mission.state == ls.MISSION_ACTIVE
    assert rig.ground.mission.items == items
    current = rig.endpoint.take("MISSION_CURRENT")
    assert current and current[-1].mission_state == mav.MISSION_STATE_ACTIVE


def test_service_builds_no_vehicle_status_yet_mission_current_has_the_state_after_the_tasks(rig, monkeypatch):
    """service() leaves the mission state to report() (after the tasks): a status built before
    the tasks would be stale at once. MISSION_CURRENT, streamed or requested, still reads it
    fresh (here: the MISSION_SET_CURRENT answer in the tick after the start)."""
    upload(rig)
    rig.vehicle.arm()
    rig.vehicle.start_mission()
    rig.run_until(0.5)
    builds = []
    status = rig.vehicle.status
    monkeypatch.setattr(rig.vehicle, "status", lambda: builds.append(1) or status())
    rig.ground.service(rig.t_us)
    assert builds == []
    rig.endpoint.deliver(mav.MAVLink_mission_set_current_message(VEHICLE_ID, 1, 2))
    rig.endpoint.take()
    rig.step()
    (current,) = [m for m in rig.endpoint.take("MISSION_CURRENT") if m.seq == 2][:1]
    assert current.mission_state == mav.MISSION_STATE_ACTIVE


class EchoService:
    """A further protocol server (a file server, say): answers FILE_TRANSFER_PROTOCOL."""

    def __init__(self) -> None:
        self.handled: list[Any] = []
        self.polls: list[float] = []

    def accepts(self, msg_type: str) -> bool:
        return msg_type == "FILE_TRANSFER_PROTOCOL"

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        self.handled.append(msg)
        return [mav.MAVLink_file_transfer_protocol_message(0, GCS_SYS, GCS_COMP, bytes(msg.payload))]

    def poll(self, now_s: float) -> list[Any]:
        self.polls.append(now_s)
        return []


def test_a_further_mavlink_service_gets_its_protocol_and_its_poll(rig):
    service = EchoService()
    endpoint = FakeEndpoint()
    ground = GroundLink(rig.vehicle, make_params(), endpoint, DEFAULT_ORIGIN, services=[service])
    payload = bytes(range(251))
    endpoint.deliver(mav.MAVLink_file_transfer_protocol_message(0, VEHICLE_ID, 1, payload))
    endpoint.deliver(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    ground.service(50_000)
    assert len(service.handled) == 1 and service.polls == [0.05]
    (reply,) = endpoint.take("FILE_TRANSFER_PROTOCOL")
    assert bytes(reply.payload) == payload
