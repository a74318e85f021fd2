"""The vehicle's subsystems and its task table, in one process on python-can's `virtual` bus.

No process and no socket: the world's ESC nodes sit on the same virtual channel, sensor
readings are typed lockstep samples, the ground link has a socket-less endpoint.
"""

from __future__ import annotations

import math
import re

import pytest

from autopilot.coop.session import CoopCommand
from autopilot.main import task_table
from autopilot.mavlink import telemetry
from autopilot.scheduler import Task
from autopilot.subsystems.base import ItemReached, StatusText
from autopilot.subsystems.mission_manager import vehicle_mission
from autopilot.subsystems.navigation import Navigation
from messages import lockstep as ls
from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN
from sitl.devices.esc import EscParams

from .vehicle_rig import CRUISE_M_S, VehicleRig, mission_items

mav = load()
VEHICLE_TASKS = [("control", "CTRL_RATE_HZ"), ("etc_check", "ETC_CHECK_HZ"),
                 ("esc_command", "ESC_CMD_RATE_HZ"), ("esc_monitor", "ESC_MON_RATE_HZ"),
                 ("alignment", "OPT_PAN_RATE_HZ"), ("pan_command", "OPT_PAN_RATE_HZ")]
#: Rows of the subsystems autopilot.main adds only with an option, documented after those.
OPTIONAL_TASKS = [("survey_record", "SURVEY_PING_HZ")]


@pytest.fixture
def rig(buses) -> VehicleRig:
    return VehicleRig(*buses)


def texts(events) -> list[str]:
    return [e.text for e in events if isinstance(e, StatusText)]


def sent_texts(rig: VehicleRig) -> list[str]:
    """STATUSTEXTs the ground link has sent since the last look."""
    return [m.text for m in rig.endpoint.take("STATUSTEXT")]


def started(rig: VehicleRig) -> VehicleRig:
    v = rig.vehicle
    assert v.load_mission(vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S)).accepted
    assert v.arm().accepted and v.start_mission().accepted
    return rig


# ------------------------------------------------------------------ task table
def test_task_table_runs_the_vehicle_tasks_then_the_telemetry_streams(rig):
    rows = [(t.name, t.rate_hz) for t in rig.scheduler.tasks]
    assert rows[:len(VEHICLE_TASKS)] == [(name, rig.params[p]) for name, p in VEHICLE_TASKS]
    streams = rows[len(VEHICLE_TASKS):]
    assert streams == [(f"tlm_{name.lower()}", hz) for name, hz in telemetry.DEFAULT_STREAM_RATES_HZ.items()]


def test_task_rates_follow_their_parameters(buses):
    rig = VehicleRig(*buses, overrides={"CTRL_RATE_HZ": 5, "ETC_CHECK_HZ": 4, "ESC_CMD_RATE_HZ": 8,
                                        "ESC_MON_RATE_HZ": 2})
    assert [t.rate_hz for t in rig.scheduler.tasks[:4]] == [5, 4, 8, 2]


def test_task_table_docstring_is_the_table_that_runs(rig):
    documented = re.findall(r"^\s+(\w+)\s+([A-Z][A-Z_]*_HZ)\s", task_table.__doc__, re.MULTILINE)
    assert documented == VEHICLE_TASKS + OPTIONAL_TASKS
    assert all(t.name.startswith("tlm_") for t in rig.scheduler.tasks[len(VEHICLE_TASKS):])
    assert "tlm_<message>" in task_table.__doc__


def test_without_a_ground_link_only_the_vehicle_tasks_run(buses):
    rig = VehicleRig(*buses, ground=False)
    assert [t.name for t in rig.scheduler.tasks] == [name for name, _ in VEHICLE_TASKS]


def test_a_vehicle_without_the_optical_head_builds_none_of_its_subsystems(buses):
    rig = VehicleRig(*buses, overrides={"OPT_ENABLE": 0})
    optical_rows = {"alignment", "pan_command"}
    names = [t.name for t in rig.scheduler.tasks]
    assert names[:len(VEHICLE_TASKS) - len(optical_rows)] == \
        [name for name, _ in VEHICLE_TASKS if name not in optical_rows]
    assert not optical_rows & set(names)
    v = rig.vehicle
    assert v.alignment is None and v.pan is None and v.pan_link is None
    assert v.status().optical == rig.vehicle.status().optical.__class__()  # the "no head" default
    assert "tlm_medusa_optical_status" in names  # the ground still sees that there is no link


class CountingSubsystem:
    """A subsystem from outside the vehicle (an optical modem, say): one task, both hooks."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self.ticks: list[int] = []
        self.runs: list[float] = []
        self.changed: list[str] = []

    def tasks(self) -> list[Task]:
        return [Task("optical", self.rate_hz, lambda t_s, dt_s: self.runs.append(t_s))]

    def on_tick(self, tick: ls.Tick) -> None:
        self.ticks.append(tick.t_us)

    def on_param_changed(self, name: str) -> None:
        self.changed.append(name)


def test_one_more_subsystem_adds_its_row_and_gets_every_tick(buses):
    extra = CountingSubsystem(rate_hz=2.0)
    rig = VehicleRig(*buses, extra_subsystems=[extra])
    names = [t.name for t in rig.scheduler.tasks]
    assert names[:len(VEHICLE_TASKS) + 1] == [name for name, _ in VEHICLE_TASKS] + ["optical"]
    rig.run_until(1.0)
    assert len(extra.ticks) == rig.seq and extra.runs == [0.0, 0.5, 1.0]
    assert rig.vehicle.parameter_changed("SPD_KP").accepted and extra.changed == ["SPD_KP"]


# ------------------------------------------------------ control through the ESCs
def test_a_started_mission_drives_both_thrusters_forward_over_can(rig):
    started(rig).run_until(2.0)
    assert rig.vehicle.status().navigation.estimate.valid
    assert rig.world.raw_commands, "no RawCommand reached the ESC nodes"
    # One command per tick at ESC_CMD_RATE_HZ, stamped with its simulated time; the world
    # takes each in at its next step.
    period_s = 1.0 / rig.params["ESC_CMD_RATE_HZ"]
    stamps = [t_s for t_s, _ in rig.world.raw_commands]
    assert stamps == pytest.approx([k * period_s for k in range(rig.seq - 1)])
    assert all(c > 0 for c in rig.world.raw_commands[-1][1])
    assert all(esc.commands_applied > 0 for esc in rig.world.escs)


def test_esc_status_reaches_the_monitor_and_the_status(rig):
    rig.run_until(1.0)
    escs = rig.vehicle.status().escs
    assert escs.lost == ()
    assert escs.battery_voltage_V == pytest.approx(EscParams().bus_voltage_V)
    rig.world.silent = {0}
    rig.run_until(1.0 + 4 * rig.params["ESC_STATUS_TMO_S"])
    assert rig.vehicle.status().escs.lost == (0,)


def test_idle_vehicle_commands_zero_thrust(rig):
    rig.run_until(1.0)
    assert rig.world.raw_commands and all(cmd == [0, 0] for _, cmd in rig.world.raw_commands)


def test_disarm_stops_the_thrusters_at_once(rig):
    started(rig).run_until(1.0)
    assert rig.vehicle.guidance.raw_command() != (0, 0)
    rig.vehicle.drain_outbox()
    assert rig.vehicle.disarm().accepted
    assert rig.vehicle.guidance.raw_command() == (0, 0)
    status = rig.vehicle.status()
    assert not status.mission.armed and status.mission.state == ls.MISSION_IDLE
    assert texts(rig.vehicle.drain_outbox()) == ["disarmed"]


# ------------------------------------------------------------- mission commands
@pytest.mark.parametrize("setup, command, reason", [
    ([], "start", "no mission"),
    (["arm"], "start", "no mission"),
    (["load"], "start", "not armed"),
    (["load", "arm"], "partial", "partial missions are not supported"),
    (["load", "arm"], "past", "start time 0.50 s is in the past (now 1.00 s)"),
    ([], "pause", "no mission running"),
    (["load", "arm", "start"], "resume", "mission is not paused"),
])
def test_refused_commands_say_why(rig, setup, command, reason):
    rig.run_until(1.0)
    v = rig.vehicle
    actions = {"arm": v.arm, "start": v.start_mission,
               "load": lambda: v.load_mission(vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S))}
    for name in setup:
        assert actions[name]().accepted
    before = v.status()
    result = {"start": v.start_mission, "pause": v.pause, "resume": v.resume,
              "partial": lambda: v.start_mission(1, 2),
              "past": lambda: v.start_cooperative(CoopCommand(0.5, 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS, 0.0)),
              }[command]()
    assert not result.accepted and result.refusal == reason
    assert v.status().mission == before.mission


def test_start_from_an_item_begins_on_the_leg_to_it(rig):
    v = rig.vehicle
    m = vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S)
    v.load_mission(m)
    v.arm()
    last = m.waypoint_seqs[-1]
    assert v.start_mission(last).accepted
    assert v.status().mission.s_m == m.waypoint_s_m[-2]
    assert texts(v.drain_outbox())[-1] == f"mission started at item {last}"


def test_mission_reports_each_waypoint_then_completes(rig):
    m = vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S)
    started(rig).vehicle.drain_outbox()
    mission = rig.vehicle.mission
    mission.progress_m(0.0, 0.0)
    reached = []
    while not mission.advance(1.0):
        reached += [e.seq for e in rig.vehicle.drain_outbox() if isinstance(e, ItemReached)]
    events = rig.vehicle.drain_outbox()
    reached += [e.seq for e in events if isinstance(e, ItemReached)]
    assert reached == list(m.waypoint_seqs)
    assert texts(events) == ["mission complete"]
    assert rig.vehicle.status().mission.state == ls.MISSION_COMPLETE


def test_pause_holds_the_thrusters_and_resume_continues(rig):
    started(rig).run_until(1.0)
    assert rig.vehicle.pause().accepted
    rig.run_until(2.0)
    assert rig.world.raw_commands[-1][1] == [0, 0]
    assert rig.vehicle.resume().accepted
    rig.run_until(3.0)
    assert all(c > 0 for c in rig.world.raw_commands[-1][1])
    assert sent_texts(rig)[-2:] == ["mission paused", "mission continued"]  # through the ground link


def test_outbox_gives_each_event_once(rig):
    rig.vehicle.arm()
    assert texts(rig.vehicle.drain_outbox()) == ["armed"]
    assert rig.vehicle.drain_outbox() == ()


def test_status_is_a_frozen_copy(rig):
    before = rig.vehicle.status()
    started(rig).run_until(1.0)
    with pytest.raises(AttributeError):
        before.mission.armed = False  # type: ignore[misc]
    assert not before.mission.armed and rig.vehicle.status().mission.armed


# --------------------------------------------------------------- cooperation
def coop(start_s: float) -> CoopCommand:
    return CoopCommand(start_s, 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS, 0.0)


def test_cooperative_start_waits_for_its_time(rig):
    v = rig.vehicle
    v.load_mission(vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S))
    v.arm()
    assert v.start_cooperative(coop(2.0)).accepted
    rig.run_until(1.9)
    assert v.status().mission.state == ls.MISSION_IDLE and v.status().coordination.cooperative
    assert all(cmd == [0, 0] for _, cmd in rig.world.raw_commands)
    rig.run_until(3.0)
    assert v.status().mission.state == ls.MISSION_ACTIVE
    assert sent_texts(rig)[-1] == "cooperative mission running"
    assert all(c > 0 for c in rig.world.raw_commands[-1][1])


@pytest.mark.parametrize("ending", ["disarm", "load_mission", "clear_mission"])
def test_the_session_ends_with_its_mission(rig, ending):
    v = rig.vehicle
    m = vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S)
    v.load_mission(m)
    v.arm()
    v.start_cooperative(coop(0.0))
    assert v.status().coordination.cooperative
    getattr(v, ending)(*([m] if ending == "load_mission" else []))
    assert not v.status().coordination.cooperative
    assert v.status().mission.state == ls.MISSION_IDLE


def test_a_refused_session_keeps_the_running_one(rig):
    v = rig.vehicle
    v.load_mission(vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S))
    v.arm()
    assert v.start_cooperative(coop(0.0)).accepted
    bad = CoopCommand(0.0, 0.0, mav.MEDUSA_COMMS_MODE_CONTINUOUS + 100, 0.0)
    result = v.start_cooperative(bad)
    assert not result.accepted and result.refusal
    assert v.status().coordination.cooperative


# ------------------------------------------------------------------ navigation
def test_navigation_reads_each_sample_by_its_fields():
    nav = Navigation()
    assert nav.status().estimate is None
    nav.on_tick(ls.Tick(1, 100_000, 0, 0, (
        ls.PositionSample(100_000, north_m=12.0, east_m=-7.0), ls.HeadingSample(100_000, heading_rad=0.4),
        ls.SurgeSpeedSample(100_000, surge_speed_m_s=0.6), ls.YawRateSample(100_000, yaw_rate_rad_s=0.05))))
    est = nav.estimate(0.1)
    assert est.valid and nav.status().estimate == est
    assert (est.north_m, est.east_m) == pytest.approx((12.0, -7.0), abs=1e-9)
    assert est.psi_rad == pytest.approx(0.4, abs=1e-9)
    assert 0.0 < est.u_m_s <= 0.6 and 0.0 < est.r_rad_s <= 0.05


def test_navigation_counts_the_readings_its_filter_refuses():
    nav = Navigation()
    nav.ingest(ls.HeadingSample(100_000, heading_rad=math.nan))
    nav.ingest(ls.PositionSample(200_000, north_m=1.0, east_m=1.0))
    nav.ingest(ls.PositionSample(150_000, north_m=2.0, east_m=2.0))  # older than the last one
    assert nav.status().readings_rejected == 2


# ------------------------------------------------------------- the one mission function
def test_vehicle_mission_knows_where_each_item_lies():
    items = mission_items()
    m = vehicle_mission(items, DEFAULT_ORIGIN, CRUISE_M_S)
    waypoint_items = [it.seq for it in items[1:] if it.command == mav.MAV_CMD_NAV_WAYPOINT]
    assert m.waypoint_seqs == tuple(waypoint_items) and m.item_count == len(items)
    assert m.waypoint_s_m[0] == 0.0 and m.waypoint_s_m[-1] == m.path.length_m
    assert list(m.waypoint_s_m) == sorted(m.waypoint_s_m)


def test_vehicle_mission_refuses_what_it_cannot_fly():
    with pytest.raises(ValueError, match="home"):
        vehicle_mission([], DEFAULT_ORIGIN, CRUISE_M_S)


def test_the_narrow_status_views_equal_the_full_snapshot_while_it_is_stale_or_kept(rig):
    started(rig).run_until(2.0)
    vehicle = rig.vehicle
    vehicle.on_tick(ls.Tick(10_000, 2_000_000, 0, 0, ()))   # marks the snapshot stale
    view, mission = vehicle.mission_and_navigation(), vehicle.mission_status()
    full = vehicle.status()
    assert (view.mission, view.navigation, mission) == (full.mission, full.navigation, full.mission)
    kept = vehicle.mission_and_navigation()
    assert (kept.mission, kept.navigation) == (full.mission, full.navigation)
