"""The optical network in the world: head geometry, frames, the pan servo on the bus, optical.csv.

The world test runs in process with no autopilot: CAN frames are injected on a vehicle's bus
as an autopilot would send them, and the truth is read back from the world.
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest

from messages import dronecan as codec
from messages import lockstep as ls
from sitl.devices.pan_servo import PanServoParams
from sitl.dynamics import medusa
from sitl.optical.network import OPTICAL_LOG_COLUMNS, OpticalNetwork, head_geometry
from sitl.optical.spec import OpticalSpec
from sitl.scenario import DEFAULT_SCENARIO, Scenario, load_scenario
from sitl.world import World

STEP_US = 10_000
SIDE_BY_SIDE_M = 1.5
STARBOARD_RAD = math.pi / 2
#: float16 command resolution near a quarter turn, rad
FLOAT16_ABS_RAD = 2e-3


class ListBus:
    """A vehicle's CAN bus as the world uses it without autopilots: send, and drain."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        self.inbox: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def drain(self) -> list[can.Message]:
        out, self.inbox = self.inbox, []
        return out


def side_by_side(n: int = 2) -> np.ndarray:
    """Vehicles heading north in a row to the east, SIDE_BY_SIDE_M apart."""
    states = np.zeros((n, medusa.STATE_DIM))
    states[:, medusa.Y_M] = np.arange(n) * SIDE_BY_SIDE_M
    return states


def pan_command(angle_rad: float, t_s: float) -> list[can.Message]:
    return codec.encode_broadcast(
        codec.actuator_array_command([(codec.PAN_ACTUATOR_ID, codec.COMMAND_TYPE_POSITION, angle_rad)]),
        codec.AUTOPILOT_NODE_ID, 0, codec.PRIORITY_ACTUATOR_COMMAND, t_s)


def test_head_geometry_adds_the_mounting_offset_in_body_axes_and_the_pan() -> None:
    states = np.zeros((2, medusa.STATE_DIM))
    states[1, medusa.X_M], states[1, medusa.PSI_RAD] = 10.0, STARBOARD_RAD   # heading east
    positions, axes = head_geometry(states, [0.1, -0.2], forward_m=0.5, starboard_m=0.2)
    assert positions[0] == pytest.approx([0.5, 0.2])
    assert positions[1] == pytest.approx([10.0 - 0.2, 0.5])
    assert axes == pytest.approx([0.1, STARBOARD_RAD - 0.2])


def test_frames_power_and_link_up_between_two_heads_that_face_each_other() -> None:
    net = OpticalNetwork(2, OpticalSpec(enabled=True), np.random.default_rng(1))
    states = side_by_side()
    facing = [STARBOARD_RAD, -STARBOARD_RAD]
    net.submit(0, (b"from one",), 0)
    net.submit(1, (b"", b"from two"), 0)          # the empty frame is refused
    for t_us in range(0, 10 * STEP_US, STEP_US):
        net.step(t_us, states, facing)
    assert [rx.data for rx in net.take_received(1)] == [b"from one"]
    assert [rx.data for rx in net.take_received(0)] == [b"from two"]
    assert net.take_received(0) == ()
    assert net.refused == [0, 1] and net.status(1).dropped == 1
    readings = net.take_power(0)
    assert len(readings) == 2                                      # 0 and 50 ms at 20 Hz
    expected_dbm = 10 * math.log10(net.medium.received_power_W(0) / 1e-3)
    assert readings[-1].power_dbm == pytest.approx(expected_dbm, abs=1.0)
    snap = net.snapshot(9 * STEP_US)
    (pair,) = snap.pairs
    assert pair.range_m == pytest.approx(SIDE_BY_SIDE_M)
    assert pair.misalign_i_rad == pytest.approx(0.0, abs=1e-12)
    assert pair.rx_i_from_j and pair.rx_j_from_i
    late = net.snapshot(round(net.spec.link_up_window_s * 1e6) + STEP_US)
    assert not late.pairs[0].rx_i_from_j                           # the window has passed


def optical_scenario(**optical) -> Scenario:
    return replace(Scenario(vehicles=2, seed=3), optical=OpticalSpec(enabled=True, **optical),
                   pan=PanServoParams(command_timeout_s=5.0)).validate()


def test_world_servo_commands_on_the_bus_turn_the_heads_and_the_light_arrives(tmp_path: Path) -> None:
    scenario = optical_scenario()
    buses = [ListBus(), ListBus()]
    log_path = tmp_path / "optical.csv"
    world = World(scenario, side_by_side(), buses, optical_log_path=log_path)
    for _ in range(20):
        world.step()
    assert world.optical.medium.power_from_W(1, 0) == 0.0          # both heads look ahead
    # vehicle 1 turns to starboard, toward vehicle 2, which turns to port; plus some garbage
    garbage = pan_command(0.0, world.t_s)[0]
    garbage.data = bytearray(garbage.data)
    garbage.data[2:4] = b"\x00\x7e"                                 # float16 NaN
    buses[0].inbox = pan_command(STARBOARD_RAD, world.t_s) + [garbage]
    buses[1].inbox = pan_command(-STARBOARD_RAD, world.t_s)
    turn_s = STARBOARD_RAD / scenario.pan.max_rate_rad_s
    while world.t_s < 0.2 + turn_s + 0.3:
        world.step()
    pans = [vb.pan.position_rad for vb in world.vbus]
    assert pans == pytest.approx([STARBOARD_RAD, -STARBOARD_RAD], abs=FLOAT16_ABS_RAD)
    assert world.vbus[0].pan.rejected["not_finite"] == 1
    assert world.optical.medium.pointing_error_rad(0, 1) == pytest.approx(0.0, abs=FLOAT16_ABS_RAD)
    assert world.optical.medium.power_from_W(1, 0) > 0.0
    assert world.optical.medium.power_from_W(0, 1) > 0.0
    # the servo answers on the bus: its Status from its node, with the true position
    decoder = codec.TransferDecoder()
    statuses = [d for d in (decoder.feed(f) for f in buses[0].sent)
                if d is not None and d.data_type_name == codec.ACTUATOR_STATUS_TYPE_NAME]
    assert statuses and {d.source_node_id for d in statuses} == {codec.PAN_SERVO_NODE_ID}
    assert statuses[-1].payload.position == pytest.approx(STARBOARD_RAD, abs=FLOAT16_ABS_RAD)
    world.finish()
    world.optical.close()
    with open(log_path) as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == OPTICAL_LOG_COLUMNS and {r["pair"] for r in rows} == {"1-2"}
    assert float(rows[0]["misalign_i_deg"]) == pytest.approx(-90.0)   # bow north, partner east
    assert rows[0]["power_i_dbm"] == "" and rows[-1]["power_i_dbm"] != ""
    assert abs(float(rows[-1]["misalign_i_deg"])) < 0.5
    assert rows[-1]["partner_i"] == "" and rows[-1]["link_up"] == "0"   # no autopilot, no frames


def test_same_seed_same_optical_log(tmp_path: Path) -> None:
    def run(seed: int) -> str:
        scenario = replace(optical_scenario(power_noise_db=1.0), seed=seed)
        world = World(scenario, side_by_side(), [ListBus(), ListBus()])
        world.vbus[0].pan.on_transfer(0, codec.TransferDecoder().feed(pan_command(STARBOARD_RAD, 0.0)[0]))
        world.vbus[1].pan.on_transfer(0, codec.TransferDecoder().feed(pan_command(-STARBOARD_RAD, 0.0)[0]))
        readings = []
        take_power = world.optical.take_power

        def recorded(vehicle: int):
            out = take_power(vehicle)
            readings.extend(p.power_dbm for p in out)
            return out

        world.optical.take_power = recorded     # what the world hands the autopilots
        for _ in range(150):
            world.step()
        assert len(readings) > 2 * 150 * STEP_US * world.optical.spec.power_report_rate_hz / 1e6 - 2
        return repr(readings)

    assert run(5) == run(5) != run(6)


def test_with_the_optical_link_off_the_world_has_no_optical_hardware() -> None:
    world = World(Scenario(vehicles=2).validate(), side_by_side(), [ListBus(), ListBus()])
    for _ in range(120):
        world.step()
    assert world.optical is None and all(vb.pan is None for vb in world.vbus)
    decoder = codec.TransferDecoder()
    sources = {d.source_node_id for bus in world.vbus for d in
               (decoder.feed(f) for f in bus.bus.sent) if d is not None}
    assert sources == set(codec.ESC_NODE_IDS)


def test_the_demo_scenario_declares_every_optical_key_with_optics_off() -> None:
    with open(DEFAULT_SCENARIO, "rb") as fh:
        demo = tomllib.load(fh)
    assert set(demo["optical"]) == set(OpticalSpec.__dataclass_fields__)
    assert set(demo["pan"]) == set(PanServoParams.__dataclass_fields__)
    scenario = load_scenario()
    assert scenario.optical == OpticalSpec() and not scenario.optical.enabled
    assert scenario.pan == PanServoParams()
    assert scenario.optical.link_params() == OpticalSpec().link_params()


def test_every_optical_key_is_checked() -> None:
    for key in OpticalSpec.__dataclass_fields__:
        bad = "not a number" if key != "water" else "milk"
        if key == "enabled":
            bad = 1
        with pytest.raises(ValueError, match=key):
            OpticalSpec(**{key: bad})


@pytest.mark.parametrize("toml, message", [
    ("[optical]\nenabled = true\nrx_fov_half_angle_deg = 95.0\n", r"\[optical\] rx_fov_half_angle_deg"),
    ("[optical]\nwater = 'milk'\n", r"\[optical\] water"),
    ("[optical]\ncalibration_range_m = 4.0\n", r"\[optical\] calibration_range_m"),
    ("[optical]\nbeam_deg = 4.0\n", r"\[optical\]: unknown key"),
    ("[pan]\nmax_rate_deg_s = -1.0\n", r"\[pan\] max_rate_deg_s"),
    ("[optical]\nenabled = true\n[pan]\ntravel_deg = 120.0\n", r"\[pan\] travel_deg .* OPT_PAN_MAX_DEG"),
])
def test_scenario_errors_name_the_table_and_key(tmp_path: Path, toml: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_a_servo_travel_that_covers_the_autopilots_clamp_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "ok.toml"
    path.write_text("[optical]\nenabled = true\n[pan]\ntravel_deg = 120.0\n"
                    "[autopilot_params]\nOPT_PAN_MAX_DEG = 110.0\n")
    assert load_scenario(path).pan.travel_deg == 120.0


def test_status_and_output_flag_agree_with_the_modems_at_every_step() -> None:
    """The lockstep status is the modem's status (queue, sent, dropped), and has_output says
    whether take_received / take_power would give anything, step by step."""
    net = OpticalNetwork(3, OpticalSpec(enabled=True), np.random.default_rng(4))
    states = side_by_side(3)
    facing = [STARBOARD_RAD, -STARBOARD_RAD, 0.0]
    for k in range(60):
        t_us = k * STEP_US
        if k % 7 == 0:
            net.submit(k % 3, (b"x" * (1 + 37 * k % 280), b"", b"y" * 300), t_us)
        net.step(t_us, states, facing)
        for i in range(3):
            st = net.modems[i].status
            assert net.status(i) == ls.ModemStatus(st.queue_len, st.sent, st.dropped)
        waiting = net.has_output()
        taken = [(net.take_received(i), net.take_power(i)) for i in range(3)]
        assert waiting == any(rx or power for rx, power in taken)
        assert not net.has_output()
