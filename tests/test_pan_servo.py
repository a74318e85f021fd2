"""The simulated DroneCAN pan servo: slew and travel limits, hold, timeout, feedback, rejections."""

from __future__ import annotations

import math
import types

import pytest

from messages import dronecan as codec
from messages.units import US_PER_S
from sitl.devices.pan_servo import PanServoNode, PanServoParams

from .dronecan_reference import dronecan_decode

PHYSICS_DT_US = 10_000
PARAMS = PanServoParams()
RATE_RAD_S = PARAMS.max_rate_rad_s
#: float16 NaN, as garbage on the bus could carry it (the constructor refuses NaN)
FLOAT16_NAN_LE = b"\x00\x7e"
#: byte offset of the first entry's float16 value in a single-frame ArrayCommand
FIRST_VALUE_OFFSET = 2
#: float16 keeps about 3 decimal digits
FLOAT16_ABS_RAD = 2e-3


def us(t_s: float) -> int:
    return round(t_s * US_PER_S)


def array_command(entries, t_s: float = 0.0) -> codec.DecodedTransfer:
    frames = codec.encode_broadcast(codec.actuator_array_command(entries), codec.AUTOPILOT_NODE_ID, 0,
                                    codec.PRIORITY_ACTUATOR_COMMAND, t_s)
    decoder = codec.TransferDecoder()
    (decoded,) = [d for d in (decoder.feed(f) for f in frames) if d is not None]
    return decoded


def position(value_rad: float, actuator_id: int = codec.PAN_ACTUATOR_ID):
    return array_command([(actuator_id, codec.COMMAND_TYPE_POSITION, value_rad)])


def run(node: PanServoNode, start_us: int, end_us: int) -> list[codec.DecodedTransfer]:
    """Step the node like the world does; returns its decoded broadcasts."""
    decoder = codec.TransferDecoder()
    out = []
    for t_us in range(start_us, end_us, PHYSICS_DT_US):
        for f in node.step(t_us):
            d = decoder.feed(f)
            if d is not None:
                out.append(d)
    return out


def test_position_command_is_followed_at_the_slew_limit_then_held() -> None:
    node = PanServoNode(PARAMS)
    target_rad = math.radians(45.0)
    node.on_transfer(0, position(target_rad))
    assert node.commands_applied == 1
    quarter_s = 0.25
    assert node.advance(us(quarter_s)) == pytest.approx(RATE_RAD_S * quarter_s)
    assert node.speed_rad_s == pytest.approx(RATE_RAD_S)
    reach_s = target_rad / RATE_RAD_S
    assert node.advance(us(reach_s + 0.1)) == pytest.approx(target_rad, abs=FLOAT16_ABS_RAD)
    assert node.advance(us(reach_s + 0.3)) == node.target_rad             # held
    assert node.speed_rad_s == 0.0
    # to port, negative
    node.on_transfer(us(reach_s + 0.3), position(-target_rad))
    assert node.advance(us(reach_s + 0.3 + 0.5)) == pytest.approx(
        target_rad - RATE_RAD_S * 0.5, abs=FLOAT16_ABS_RAD)


def test_motion_does_not_depend_on_how_often_it_is_advanced() -> None:
    fine, coarse = PanServoNode(PARAMS), PanServoNode(PARAMS)
    for node in (fine, coarse):
        node.on_transfer(0, position(math.radians(120.0)))
    for t_us in range(0, us(0.8), 1_000):
        fine.advance(t_us)
    fine.advance(us(0.8))
    assert coarse.advance(us(0.8)) == pytest.approx(fine.position_rad, abs=1e-12)


def test_status_and_node_status_at_their_rates_from_the_servo_node() -> None:
    node = PanServoNode(PARAMS)
    node.on_transfer(0, position(math.radians(30.0)))
    out = run(node, 0, us(1.0))
    statuses = [d for d in out if d.data_type_name == codec.ACTUATOR_STATUS_TYPE_NAME]
    node_statuses = [d for d in out if d.data_type_name == "uavcan.protocol.NodeStatus"]
    assert len(statuses) == round(PARAMS.status_rate_hz)
    assert len(node_statuses) == round(PARAMS.node_status_rate_hz)
    assert {d.source_node_id for d in out} == {codec.PAN_SERVO_NODE_ID}
    assert codec.PAN_SERVO_NODE_ID not in (codec.AUTOPILOT_NODE_ID, *codec.ESC_NODE_IDS)
    # the status at 0.2 s: moving at the slew limit, at 18 degrees, full power, no force sensor
    at_02 = statuses[2].payload
    assert at_02.actuator_id == codec.PAN_ACTUATOR_ID
    assert at_02.position == pytest.approx(RATE_RAD_S * 0.2, abs=FLOAT16_ABS_RAD)
    assert at_02.speed == pytest.approx(RATE_RAD_S, rel=1e-3)
    assert math.isnan(at_02.force)
    assert at_02.power_rating_pct == 100
    last = statuses[-1].payload   # target reached at 1/3 s: stopped
    assert last.position == pytest.approx(math.radians(30.0), abs=FLOAT16_ABS_RAD)
    assert last.speed == 0.0 and last.power_rating_pct == 0


def test_wrong_type_out_of_travel_and_other_actuators_are_refused_and_counted() -> None:
    node = PanServoNode(PARAMS)
    node.on_transfer(0, position(0.5))
    node.on_transfer(0, array_command([(codec.PAN_ACTUATOR_ID, codec.COMMAND_TYPE_SPEED, 0.1)]))
    node.on_transfer(0, position(PARAMS.travel_rad + 0.01))
    node.on_transfer(0, position(-PARAMS.travel_rad - 0.01))
    node.on_transfer(0, position(-1.0, actuator_id=codec.PAN_ACTUATOR_ID + 1))
    assert node.target_rad == pytest.approx(0.5, abs=FLOAT16_ABS_RAD)
    assert node.rejected["command_type"] == 1
    assert node.rejected["out_of_travel"] == 2
    assert node.other_actuator == 1
    assert node.commands_applied == 1
    # an array with an entry for another actuator and one for this one: this one applies
    node.on_transfer(0, array_command([(7, codec.COMMAND_TYPE_POSITION, 1.0),
                                       (codec.PAN_ACTUATOR_ID, codec.COMMAND_TYPE_POSITION, -0.25)]))
    assert node.target_rad == -0.25 and node.other_actuator == 2


def test_garbage_never_crashes_and_is_counted() -> None:
    node = PanServoNode(PARAMS)
    (frame,) = codec.encode_broadcast(codec.actuator_array_command([(codec.PAN_ACTUATOR_ID,
                                                                     codec.COMMAND_TYPE_POSITION, 0.0)]),
                                      codec.AUTOPILOT_NODE_ID, 0, codec.PRIORITY_ACTUATOR_COMMAND, 0.0)
    data = bytearray(frame.data)
    data[FIRST_VALUE_OFFSET:FIRST_VALUE_OFFSET + 2] = FLOAT16_NAN_LE
    frame.data = data
    decoded = codec.TransferDecoder().feed(frame)
    assert decoded is not None and math.isnan(decoded.payload.commands[0].command_value)
    node.on_transfer(0, decoded)
    assert node.rejected["not_finite"] == 1
    fake = types.SimpleNamespace(data_type_name=codec.ARRAY_COMMAND_TYPE_NAME, payload=object())
    node.on_transfer(0, fake)
    assert node.rejected["malformed"] == 1
    # other message types are not looked at
    (esc,) = codec.encode_broadcast(codec.raw_command([100, 100]), codec.AUTOPILOT_NODE_ID, 0,
                                    codec.PRIORITY_RAW_COMMAND, 0.0)
    node.on_transfer(0, codec.TransferDecoder().feed(esc))
    assert node.commands_applied == 0 and node.other_actuator == 0
    assert node.advance(us(1.0)) == 0.0


def test_after_the_command_timeout_it_holds_where_it_is() -> None:
    params = PanServoParams(command_timeout_s=0.5)
    node = PanServoNode(params)
    node.on_transfer(0, position(math.radians(90.0)))
    out = run(node, 0, us(3.0))
    held_rad = params.max_rate_rad_s * params.command_timeout_s
    assert node.position_rad == pytest.approx(held_rad)
    assert node.timeouts == 1 and node.holding_after_timeout
    health = [d.payload.health for d in out if d.data_type_name == "uavcan.protocol.NodeStatus"]
    assert health[0] == codec.HEALTH_OK and health[-1] == codec.HEALTH_WARNING
    node.on_transfer(us(3.0), position(0.0))
    assert not node.holding_after_timeout
    assert node.advance(us(3.1)) == pytest.approx(held_rad - params.max_rate_rad_s * 0.1)


def test_a_command_stamped_in_the_past_acts_from_the_servos_present() -> None:
    node = PanServoNode(PARAMS)
    node.advance(us(1.0))
    node.on_transfer(us(0.5), position(math.radians(9.0)))
    assert node.position_rad == 0.0
    assert node.advance(us(1.05)) == pytest.approx(RATE_RAD_S * 0.05)
    assert node.last_command_us == us(1.0)


@pytest.mark.parametrize("kwargs, key", [
    ({"max_rate_deg_s": 0.0}, "max_rate_deg_s"),
    ({"travel_deg": 181.0}, "travel_deg"),
    ({"command_timeout_s": math.nan}, "command_timeout_s"),
    ({"status_rate_hz": -1.0}, "status_rate_hz"),
])
def test_bad_parameters_are_refused_by_name(kwargs, key) -> None:
    with pytest.raises(ValueError, match=key):
        PanServoParams(**kwargs)
    with pytest.raises(ValueError):
        PanServoNode(PARAMS, initial_position_rad=PARAMS.travel_rad + 0.1)


def test_dronecan_reads_the_servos_status_as_sent() -> None:
    node = PanServoNode(PARAMS)
    node.on_transfer(0, position(math.radians(30.0)))
    node.step(0)
    frames = node.step(us(0.2))          # one Status (single frame) at 0.2 s
    theirs = dronecan_decode(frames)
    assert theirs._type.full_name == codec.ACTUATOR_STATUS_TYPE_NAME
    assert theirs.actuator_id == codec.PAN_ACTUATOR_ID
    assert theirs.position == pytest.approx(node.position_rad, abs=FLOAT16_ABS_RAD)
    assert theirs.speed == pytest.approx(RATE_RAD_S, rel=1e-3) and math.isnan(theirs.force)
