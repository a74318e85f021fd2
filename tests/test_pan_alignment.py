"""The optical head's pan axis and its beam alignment, in one process on python-can's `virtual` bus.

The world's side is the simulated pan servo (sitl.devices.pan_servo) on the same channel;
the alignment's inputs (navigation estimate, mission leg, coordination estimates,
photodiode readings) are fakes the test sets, and its files are written in a temporary
file root. No process, no socket, simulated time only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import can
import pytest

from autopilot.links.pan_link import PanLink, float16_toward_zero_within
from autopilot.nav.filter import NavEstimate
from autopilot.params import ParamStore
from autopilot.scheduler import Scheduler
from autopilot.subsystems.alignment import BeamAlignment, partner_path_file, plan_file
from autopilot.subsystems.base import Outbox, StatusText
from autopilot.subsystems.can_bus import CanBusPort
from autopilot.subsystems.mission_manager import MissionStatus
from autopilot.subsystems.navigation import NavigationStatus
from autopilot.subsystems.pan_axis import PanAxis
from gcs_tools.survey import mission_items
from messages import dronecan as codec
from messages import lockstep as ls
from messages.geodesy import DEFAULT_ORIGIN
from messages.medusa_dialect import (
    MEDUSA_ALIGN_STATE_IDLE,
    MEDUSA_ALIGN_STATE_LOCKED,
    MEDUSA_ALIGN_STATE_ROUGH,
    MEDUSA_ALIGN_STATE_SWEEPING,
)
from messages.optical_plan import write_optical_plan
from messages.units import US_PER_S
from messages.wpl import write_wpl
from sitl.devices.pan_servo import PanServoNode, PanServoParams

from .can_world import DELIVERY_GUARD_S

OWN_ID = 2
CRUISE_M_S = 0.5
TICK_US = 50_000
#: float16 resolution of an angle around 1..4 rad, rad
FLOAT16_STEP_RAD = 2e-3
#: partners' straight paths, 100 m north; vehicle 1 10 m to the west, vehicle 3 10 m to the east
PARTNER_EAST_M = {1: -10.0, 3: 10.0}
PATH_LENGTH_M = 100.0
DARK_DBM = -60.0
BRIGHT_DBM = -30.0


# ----------------------------------------------------------------- the world's side
class ServoWorld:
    """The simulated pan servo on the world's end of the channel."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.servo = PanServoNode(PanServoParams())
        self.decoder = codec.TransferDecoder()
        self.commands: list[tuple[float, int, int, float]] = []   # (t_s, actuator, type, value)

    def step(self, t_us: int) -> None:
        while (frame := self.bus.recv(0.0)) is not None:
            decoded = self.decoder.feed(frame)
            if decoded is None:
                continue
            if decoded.data_type_name == codec.ARRAY_COMMAND_TYPE_NAME:
                for c in decoded.payload.commands:
                    self.commands.append((decoded.timestamp_s, int(c.actuator_id), int(c.command_type),
                                          float(c.command_value)))
            self.servo.on_transfer(t_us, decoded)
        for f in self.servo.step(t_us):
            self.bus.send(f)


@dataclass
class Target:
    rad: float | None = 0.0

    def pan_target_rad(self) -> float | None:
        return self.rad


class PanRig:
    def __init__(self, buses, target: Target, overrides: dict[str, float] | None = None, servo: bool = True) -> None:
        autopilot_bus, world_bus = buses
        self.params = ParamStore(None, {"SYSID_THISMAV": OWN_ID, **(overrides or {})})
        self.port = CanBusPort(autopilot_bus, DELIVERY_GUARD_S)
        self.link = PanLink(autopilot_bus, self.params.get_int("CAN_NODE_ID"))
        self.port.attach(self.link)
        self.axis = PanAxis(self.params, self.link, target)
        self.world = ServoWorld(world_bus) if servo else None
        self.world_bus = world_bus
        self.scheduler = Scheduler(self.axis.tasks())
        self.t_us = 0

    def run_until(self, t_s: float) -> None:
        while self.t_us <= round(t_s * US_PER_S):
            if self.world is not None:
                self.world.step(self.t_us)
            tick = ls.Tick(0, self.t_us, 0, 0, ())
            self.port.on_tick(tick)
            self.axis.on_tick(tick)
            self.scheduler.run(self.t_us)
            self.t_us += TICK_US


# ------------------------------------------------------------------------ pan axis
def test_the_axis_is_not_commanded_until_its_servo_is_heard(buses):
    rig = PanRig(buses, Target(0.5), servo=False)
    rig.run_until(2.0)
    assert rig.link.commands_sent == 0
    assert rig.world_bus.recv(0.0) is None
    assert math.isnan(rig.axis.status().position_rad) and rig.axis.status().feedback_age_s is None


def test_the_target_goes_out_as_an_array_command_position_at_the_pan_rate(buses):
    rig = PanRig(buses, Target(0.5))
    rig.run_until(3.0)
    cmds = rig.world.commands
    assert cmds and {(a, t) for _, a, t, _ in cmds} == {(codec.PAN_ACTUATOR_ID, codec.COMMAND_TYPE_POSITION)}
    assert all(v == pytest.approx(0.5, abs=FLOAT16_STEP_RAD) for *_, v in cmds)
    rate_hz = rig.params["OPT_PAN_RATE_HZ"]
    span_s = cmds[-1][0] - cmds[0][0]
    assert len(cmds) - 1 == round(span_s * rate_hz)
    # the servo turned the head there, and says so
    assert rig.world.servo.position_rad == pytest.approx(0.5, abs=FLOAT16_STEP_RAD)
    assert rig.axis.status().position_rad == pytest.approx(0.5, abs=FLOAT16_STEP_RAD)


def test_no_new_target_repeats_the_last_command(buses):
    target = Target(0.3)
    rig = PanRig(buses, target)
    rig.run_until(1.0)
    target.rad = None
    rig.run_until(2.0)
    assert rig.world.commands[-1][3] == pytest.approx(0.3, abs=FLOAT16_STEP_RAD)
    assert rig.world.servo.timeouts == 0


def test_commands_are_clamped_to_the_travel_and_the_servo_takes_them(buses):
    target = Target(math.radians(179.0))
    rig = PanRig(buses, target)
    rig.run_until(3.0)
    travel_rad = math.radians(rig.params["OPT_PAN_MAX_DEG"])
    assert rig.world.commands[-1][3] <= travel_rad
    assert rig.world.commands[-1][3] == pytest.approx(travel_rad, abs=FLOAT16_STEP_RAD)
    assert rig.world.servo.rejected["out_of_travel"] == 0
    target.rad = -math.radians(250.0)
    rig.run_until(6.0)
    assert rig.world.commands[-1][3] == pytest.approx(-travel_rad, abs=FLOAT16_STEP_RAD)
    assert rig.world.servo.rejected["out_of_travel"] == 0


@pytest.mark.parametrize("limit_deg", [170.0, 120.0, 45.0])
def test_float16_rounding_never_goes_past_the_limit(limit_deg):
    limit = math.radians(limit_deg)
    for value in (limit, -limit):
        sent = float16_toward_zero_within(value, limit)
        assert abs(sent) <= limit
        assert sent == pytest.approx(value, abs=FLOAT16_STEP_RAD)


def test_feedback_age_grows_when_the_servo_falls_silent(buses):
    rig = PanRig(buses, Target(0.2))
    rig.run_until(2.0)
    age_s = rig.axis.status().feedback_age_s
    assert age_s is not None and age_s <= 1.0 / PanServoParams().status_rate_hz
    rig.world = None
    rig.run_until(4.0)
    assert rig.axis.status().feedback_age_s == pytest.approx(2.0, abs=0.2)


def _status_frames(position: float, actuator_id: int = codec.PAN_ACTUATOR_ID, node_id: int = codec.PAN_SERVO_NODE_ID,
                   t_s: float = 0.0) -> list[can.Message]:
    payload = codec.actuator_status(actuator_id=actuator_id, position=position, force=math.nan, speed=0.0,
                                    power_rating_pct=0)
    return codec.encode_broadcast(payload, source_node_id=node_id, transfer_id=0,
                                  priority=codec.PRIORITY_ACTUATOR_STATUS, timestamp_s=t_s)


def test_garbage_and_unusable_status_are_counted_never_taken():
    bus = can.Bus(interface="virtual", channel="pan-garbage", preserve_timestamps=True)
    link = PanLink(bus, node_id=10)
    try:
        for f in _status_frames(math.nan):
            link.ingest(f)
        for f in _status_frames(0.4, actuator_id=5):
            link.ingest(f)
        link.ingest(can.Message(arbitration_id=0x1234, data=b"\x01\x02", is_extended_id=False))
        link.ingest(can.Message(arbitration_id=0x1E000000 | codec.PAN_SERVO_NODE_ID, data=b"\xff" * 8,
                                is_extended_id=True))
        for f in _status_frames(0.4, node_id=31):   # another node's actuator: not ours, not garbage
            link.ingest(f)
        assert link.feedback is None
        assert link.rejected["not_finite"] == 1 and link.rejected["other_actuator"] == 1
        assert link.garbage >= 4
        for f in _status_frames(0.4, t_s=1.5):
            link.ingest(f)
        assert link.feedback is not None and link.feedback.position_rad == pytest.approx(0.4, abs=FLOAT16_STEP_RAD)
        assert link.feedback.t_s == pytest.approx(1.5)
    finally:
        bus.shutdown()


# ----------------------------------------------------------------------- alignment
@dataclass
class FakeNav:
    north_m: float = 50.0
    east_m: float = 0.0
    psi_rad: float = 0.0

    def status(self) -> NavigationStatus:
        est = NavEstimate(0.0, self.north_m, self.east_m, self.psi_rad, CRUISE_M_S, 0.0, 0.0, 0.0,
                          self.psi_rad, CRUISE_M_S, 0.1, True)
        return NavigationStatus(est, 0)


@dataclass
class FakeMission:
    leg_index: int | None = 0
    state: int = ls.MISSION_ACTIVE
    s_m: float = 50.0
    path_length_m: float = PATH_LENGTH_M

    def status(self) -> MissionStatus:
        return MissionStatus(True, self.state, False, True, self.s_m, self.path_length_m)


@dataclass
class FakeCoordination:
    gamma: dict[int, float] = field(default_factory=dict)

    def gamma_hat(self, vehicle_id: int, t_s: float) -> float | None:
        return self.gamma.get(vehicle_id)


@dataclass
class FakePan:
    position_rad: float = 0.25


def write_partner(fs_root, partner: int) -> None:
    east_m = PARTNER_EAST_M[partner]
    path = partner_path_file(fs_root, partner)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_wpl(mission_items([(0.0, east_m), (PATH_LENGTH_M, east_m)], [0.0, 0.0], CRUISE_M_S, DEFAULT_ORIGIN), path)


def write_plan(fs_root, entries) -> None:
    plan_file(fs_root).parent.mkdir(parents=True, exist_ok=True)
    write_optical_plan(plan_file(fs_root), entries)


class AlignRig:
    def __init__(self, fs_root, overrides: dict[str, float] | None = None) -> None:
        self.params = ParamStore(None, {"SYSID_THISMAV": OWN_ID, **(overrides or {})})
        self.nav, self.mission, self.coord = FakeNav(), FakeMission(), FakeCoordination()
        self.outbox = Outbox()
        self.align = BeamAlignment(self.params, self.nav, self.mission, self.coord, self.outbox, fs_root,
                                   DEFAULT_ORIGIN)
        self.align.pan = FakePan()
        self.t_s = 0.0
        self.power_dbm: float | None = None

    def step(self, dt_s: float = 0.1) -> None:
        power = (ls.OpticalPower(round(self.t_s * US_PER_S), self.power_dbm),) if self.power_dbm is not None else ()
        self.align.on_tick(ls.Tick(0, round(self.t_s * US_PER_S), 0, 0, (), optical_power=power))
        self.align.alignment_task(self.t_s, dt_s)
        self.t_s = round(self.t_s + dt_s, 6)

    def run(self, duration_s: float) -> None:
        end_s = self.t_s + duration_s
        while self.t_s < end_s:
            self.step()


@pytest.fixture
def paired(tmp_path) -> AlignRig:
    write_plan(tmp_path, [(1, 0, 1), (3, 2, 3)])
    write_partner(tmp_path, 1)
    write_partner(tmp_path, 3)
    rig = AlignRig(tmp_path)
    rig.coord.gamma = {1: 0.5, 3: 0.5}
    return rig


def test_without_files_there_is_no_partner_and_the_head_is_parked(tmp_path):
    rig = AlignRig(tmp_path)
    rig.run(2.0)
    st = rig.align.status()
    assert (st.partner_id, st.align_state) == (0, MEDUSA_ALIGN_STATE_IDLE)
    assert rig.align.pan_target_rad() == 0.0
    assert st.pan_angle_rad == 0.25 and math.isnan(st.rx_power_dbm)
    rig = AlignRig(None)
    rig.run(1.0)
    assert rig.align.status().partner_id == 0 and rig.align.pan_target_rad() == 0.0


def test_the_partner_follows_the_plan_leg_by_leg(paired):
    seen = []
    for leg in range(6):
        paired.mission.leg_index = leg
        paired.run(0.5)
        seen.append(paired.align.status().partner_id)
    assert seen == [1, 1, 3, 3, 0, 0]
    assert paired.align.status().align_state == MEDUSA_ALIGN_STATE_IDLE
    assert paired.align.pan_target_rad() == 0.0


def test_no_partner_unless_the_mission_is_active(paired):
    paired.mission.state = ls.MISSION_IDLE
    paired.run(1.0)
    assert paired.align.status().partner_id == 0
    paired.mission.state = ls.MISSION_ACTIVE
    paired.run(0.2)
    assert paired.align.status().partner_id == 1
    paired.mission.state = ls.MISSION_COMPLETE
    paired.run(0.2)
    assert paired.align.status().partner_id == 0


def test_a_partner_without_its_path_file_is_no_partner(tmp_path):
    write_plan(tmp_path, [(1, 0, 1), (3, 2, 3)])
    write_partner(tmp_path, 3)
    rig = AlignRig(tmp_path)
    rig.coord.gamma = {1: 0.5, 3: 0.5}
    rig.run(1.0)
    assert rig.align.status().partner_id == 0
    rig.mission.leg_index = 2
    rig.run(0.2)
    assert rig.align.status().partner_id == 3


def test_the_rough_angle_points_at_the_partners_estimated_position(paired):
    # own position (50, 0) heading north; partner 1's path runs north 10 m to the west
    paired.run(0.5)
    assert paired.align.status().align_state == MEDUSA_ALIGN_STATE_ROUGH
    assert paired.align.pan_target_rad() == pytest.approx(-math.pi / 2)     # abeam to port
    paired.coord.gamma[1] = 0.6                                             # estimated 10 m ahead
    paired.run(0.2)
    assert paired.align.pan_target_rad() == pytest.approx(-math.pi / 4)
    paired.nav.psi_rad = math.radians(-30.0)                                # the hull turns to port
    paired.run(0.2)
    assert paired.align.pan_target_rad() == pytest.approx(-math.pi / 4 + math.radians(30.0))
    paired.mission.leg_index = 2                                            # partner 3, to starboard
    paired.coord.gamma[3] = 0.5
    paired.nav.psi_rad = 0.0
    paired.run(0.2)
    assert paired.align.pan_target_rad() == pytest.approx(math.pi / 2)


def test_before_the_partner_is_heard_its_gamma_is_taken_as_the_own_gamma(paired):
    paired.coord.gamma = {}
    paired.mission.s_m = 60.0     # own gamma 0.6: the partner is taken to be at 60 m on its path
    paired.run(0.5)
    assert paired.align.pan_target_rad() == pytest.approx(-math.pi / 4)   # 10 m ahead, 10 m to port


def test_a_bad_plan_is_reported_once_and_leaves_the_head_parked(tmp_path):
    plan_file(tmp_path).parent.mkdir(parents=True)
    plan_file(tmp_path).write_text("partner 1 legs 0-1\npartner 2 legs 2-3\n")   # itself
    rig = AlignRig(tmp_path)
    rig.run(5.0)
    texts = [e.text for e in rig.outbox.drain() if isinstance(e, StatusText)]
    assert len(texts) == 1 and "line 2" in texts[0] and "own optical partner" in texts[0]
    assert rig.align.status().partner_id == 0 and rig.align.pan_target_rad() == 0.0


def test_a_changed_plan_is_read_again(paired, tmp_path):
    paired.run(0.5)
    assert paired.align.status().partner_id == 1
    write_plan(tmp_path, [(3, 0, 3)])
    paired.run(1.5)
    assert paired.align.status().partner_id == 3


def _bright_when_aligned(rig: AlignRig, true_bearing_rad: float, tolerance_rad: float) -> None:
    """The photodiode as the world would report it: bright while the head points within
    ``tolerance_rad`` of the true bearing, dark otherwise (hidden from the autopilot)."""
    target = rig.align.pan_target_rad()
    axis_rad = rig.nav.psi_rad + (target if target is not None else 0.0)
    error_rad = math.remainder(axis_rad - true_bearing_rad, 2 * math.pi)
    rig.power_dbm = BRIGHT_DBM if abs(error_rad) <= tolerance_rad else DARK_DBM


@pytest.mark.parametrize("mode, locks", [(1, True), (0, False)])
def test_the_refined_law_finds_a_bias_the_rough_one_keeps(tmp_path, mode, locks):
    write_plan(tmp_path, [(1, 0, 1)])
    write_partner(tmp_path, 1)
    # the test's partner is 10 m away: let the refinement work at that range
    rig = AlignRig(tmp_path, {"OPT_ALIGN_MODE": mode, "OPT_REFINE_RNG_M": 20.0})
    rig.coord.gamma = {1: 0.5}                    # estimated abeam (rough: -90 deg)...
    true_bearing_rad = -math.pi / 2 + math.radians(8.0)   # ...truly 8 deg further forward
    tolerance_rad = math.radians(3.0)
    for _ in range(600):
        _bright_when_aligned(rig, true_bearing_rad, tolerance_rad)
        rig.step()
    final_error_rad = abs(rig.align.pan_target_rad() - true_bearing_rad)
    if locks:
        assert rig.align.status().align_state == MEDUSA_ALIGN_STATE_LOCKED and rig.align.locks >= 1
        assert final_error_rad <= tolerance_rad
        assert rig.align.status().rx_power_dbm == BRIGHT_DBM
    else:
        assert rig.align.status().align_state == MEDUSA_ALIGN_STATE_ROUGH and rig.align.locks == 0
        assert final_error_rad == pytest.approx(math.radians(8.0))


def test_the_lower_id_end_sweeps_twice_as_fast(paired):
    paired.run(0.2)
    assert paired.align._aligner.sweep_f_hz == pytest.approx(paired.params["OPT_SWP_F_HZ"])      # 2 with 1
    paired.mission.leg_index = 2
    paired.run(0.2)
    assert paired.align._aligner.sweep_f_hz == pytest.approx(2 * paired.params["OPT_SWP_F_HZ"])  # 2 with 3


# ---------------------------------------------------------------- the whole vehicle
def test_the_vehicle_points_its_head_at_the_partner_and_reports_it(buses, tmp_path):
    from autopilot.subsystems.mission_manager import vehicle_mission
    from autopilot.vehicle import belief

    from .vehicle_rig import CRUISE_M_S as RIG_CRUISE_M_S
    from .vehicle_rig import VehicleRig
    from .vehicle_rig import mission_items as rig_mission_items

    write_plan(tmp_path, [(2, 0, 1)])
    path = partner_path_file(tmp_path, 2)
    path.parent.mkdir(parents=True, exist_ok=True)
    # partner 2 runs parallel to the rig's first leg, 10 m to the east
    write_wpl(mission_items([(0.0, 10.0), (40.0, 10.0)], [0.0, 0.0], CRUISE_M_S, DEFAULT_ORIGIN), path)
    servo = PanServoNode(PanServoParams())
    rig = VehicleRig(*buses, overrides={"OPT_ALIGN_MODE": 0}, ground=False, fs_root=tmp_path, pan=servo)
    v = rig.vehicle
    assert [t.name for t in rig.scheduler.tasks][-2:] == ["alignment", "pan_command"]
    rig.run_until(1.0)
    assert v.status().optical.partner_id == 0 and servo.commands_applied > 0   # parked, commanded
    assert servo.position_rad == pytest.approx(0.0, abs=FLOAT16_STEP_RAD)
    assert v.load_mission(vehicle_mission(rig_mission_items(), DEFAULT_ORIGIN, RIG_CRUISE_M_S)).accepted
    assert v.arm().accepted and v.start_mission().accepted
    rig.run_until(4.0)
    st = v.status().optical
    assert (st.partner_id, st.align_state) == (2, MEDUSA_ALIGN_STATE_ROUGH)
    assert servo.position_rad == pytest.approx(math.pi / 2, abs=math.radians(1.0))   # to starboard
    assert st.pan_angle_rad == pytest.approx(servo.position_rad, abs=math.radians(2.0))
    b = belief(v.status())
    assert (b.optical_partner, b.align_state) == (2, MEDUSA_ALIGN_STATE_ROUGH)
    assert sum(servo.rejected.values()) == 0


def test_beyond_the_refine_range_the_head_holds_the_rough_angle(tmp_path):
    write_plan(tmp_path, [(1, 0, 1)])
    write_partner(tmp_path, 1)                      # 10 m to the west: far beyond
    rig = AlignRig(tmp_path, {"OPT_REFINE_RNG_M": 9.0})
    rig.coord.gamma = {1: 0.5}
    rig.power_dbm = DARK_DBM
    rig.run(20.0)
    assert rig.align.status().align_state == MEDUSA_ALIGN_STATE_ROUGH
    assert rig.align.pan_target_rad() == pytest.approx(-math.pi / 2)
    rig.params.set("OPT_REFINE_RNG_M", 11.0, persist=False)   # now within: dark power starts a sweep
    rig.run(5.0)
    assert rig.align.status().align_state == MEDUSA_ALIGN_STATE_SWEEPING


def test_the_status_follows_the_pan_feedback_and_the_reading_even_to_minus_zero(tmp_path):
    rig = AlignRig(tmp_path)
    rig.align.pan.position_rad = 0.0
    first = rig.align.status()
    assert rig.align.status() is first  # nothing changed: the same status
    rig.align.pan.position_rad = -0.0
    assert math.copysign(1.0, rig.align.status().pan_angle_rad) == -1.0
    rig.power_dbm = -30.0
    rig.step()
    assert rig.align.status().rx_power_dbm == -30.0
