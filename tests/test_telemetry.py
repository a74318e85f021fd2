"""Tests of autopilot.mavlink.telemetry: field values and units, and that each message packs
and parses back unchanged through the project dialect."""

import math

import pytest

from autopilot.mavlink import telemetry as tm
from messages.dialect import load
from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin

mav = load()


def roundtrip(msg):
    """Pack with a vehicle-side MAVLink object and parse with a GCS-side one."""
    tx = mav.MAVLink(None, srcSystem=3, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
    rx = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    out = rx.parse_buffer(msg.pack(tx))
    assert out is not None and len(out) == 1
    assert out[0].get_type() == msg.get_type()
    return out[0]


def snap(**kw):
    base = dict(time_boot_ms=123_456, armed=True, mission_active=True, nav_valid=True,
                system_status=mav.MAV_STATE_ACTIVE, north_m=100.0, east_m=-50.0, psi_rad=math.pi / 2,
                u_m_s=0.5, r_rad_s=0.1, course_rad=math.pi / 2, ground_speed_m_s=0.6,
                mission_seq=3, mission_count=6, mission_state=mav.MISSION_STATE_ACTIVE,
                battery_voltage_V=14.8, battery_current_A=2.5)
    base.update(kw)
    return tm.VehicleSnapshot(**base)


def test_default_stream_rates_are_the_documented_ones():
    assert tm.DEFAULT_STREAM_RATES_HZ == {"HEARTBEAT": 1, "SYS_STATUS": 1, "ATTITUDE": 10,
                                          "LOCAL_POSITION_NED": 5, "GLOBAL_POSITION_INT": 5,
                                          "MISSION_CURRENT": 1, "MEDUSA_COORD_STATE": 1,
                                          "MEDUSA_MODEM_STATUS": 1, "MEDUSA_OPTICAL_STATUS": 1}
    for name in tm.DEFAULT_STREAM_RATES_HZ:
        assert hasattr(mav, f"MAVLINK_MSG_ID_{name}")


def test_heartbeat_armed_on_mission_is_submarine_generic_auto_armed():
    m = roundtrip(tm.heartbeat(snap()))
    assert m.type == mav.MAV_TYPE_SUBMARINE
    assert m.autopilot == mav.MAV_AUTOPILOT_GENERIC
    assert m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.base_mode & mav.MAV_MODE_FLAG_AUTO_ENABLED
    assert m.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not m.base_mode & (mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                              | mav.MAV_MODE_FLAG_HIL_ENABLED | mav.MAV_MODE_FLAG_TEST_ENABLED)
    assert m.custom_mode == tm.CUSTOM_MODE_AUTO
    assert m.system_status == mav.MAV_STATE_ACTIVE
    assert m.mavlink_version == 3


def test_heartbeat_disarmed_idle_is_hold_standby_without_armed_or_auto():
    m = roundtrip(tm.heartbeat(snap(armed=False, mission_active=False, system_status=mav.MAV_STATE_STANDBY)))
    assert not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert not m.base_mode & mav.MAV_MODE_FLAG_AUTO_ENABLED
    assert m.custom_mode == tm.CUSTOM_MODE_HOLD
    assert m.system_status == mav.MAV_STATE_STANDBY


def test_heartbeat_cooperative_mission_reports_coop_custom_mode():
    assert roundtrip(tm.heartbeat(snap(coop_active=True))).custom_mode == tm.CUSTOM_MODE_COOP


def test_derive_system_status_standby_active_critical():
    assert tm.derive_system_status(False, False, False) == mav.MAV_STATE_STANDBY
    assert tm.derive_system_status(True, False, False) == mav.MAV_STATE_STANDBY
    assert tm.derive_system_status(True, True, False) == mav.MAV_STATE_ACTIVE
    assert tm.derive_system_status(True, True, True) == mav.MAV_STATE_CRITICAL


def test_sys_status_battery_in_mV_and_cA_and_sensor_bits():
    m = roundtrip(tm.sys_status(snap(load_pct=12.3, comm_errors=7, comm_drop_rate_pct=1.25)))
    assert m.voltage_battery == 14_800
    assert m.current_battery == 250
    assert m.battery_remaining == -1
    assert m.load == 123
    assert m.errors_comm == 7 and m.drop_rate_comm == 125
    for bit in (mav.MAV_SYS_STATUS_SENSOR_GPS, mav.MAV_SYS_STATUS_SENSOR_3D_MAG,
                mav.MAV_SYS_STATUS_SENSOR_3D_GYRO, mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
                mav.MAV_SYS_STATUS_SENSOR_BATTERY):
        assert m.onboard_control_sensors_present & bit
        assert m.onboard_control_sensors_enabled & bit
        assert m.onboard_control_sensors_health & bit


def test_sys_status_unknown_battery_and_unhealthy_nav_and_escs():
    m = roundtrip(tm.sys_status(snap(battery_voltage_V=None, battery_current_A=None, nav_valid=False,
                                     escs_healthy=False)))
    assert m.voltage_battery == tm.UINT16_MAX
    assert m.current_battery == -1
    assert not m.onboard_control_sensors_present & mav.MAV_SYS_STATUS_SENSOR_BATTERY
    assert not m.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_GPS
    assert not m.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert m.onboard_control_sensors_present & mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS


def test_sys_status_clamps_out_of_range_values_instead_of_raising():
    m = roundtrip(tm.sys_status(snap(battery_voltage_V=1e9, battery_current_A=-5.0, load_pct=500.0,
                                     comm_errors=10**9)))
    assert m.voltage_battery == tm.UINT16_MAX - 1
    assert m.current_battery == 0
    assert m.load == 1000
    assert m.errors_comm == tm.UINT16_MAX


def test_attitude_yaw_wrapped_to_pi_and_yaw_rate():
    m = roundtrip(tm.attitude(snap(psi_rad=3 * math.pi / 2, r_rad_s=-0.2)))
    assert m.yaw == pytest.approx(-math.pi / 2, abs=1e-6)
    assert m.roll == 0 and m.pitch == 0
    assert m.yawspeed == pytest.approx(-0.2)
    assert m.time_boot_ms == 123_456


def test_local_position_ned_north_east_depth_and_ground_velocity():
    m = roundtrip(tm.local_position_ned(snap(depth_m=1.5, course_rad=0.0, ground_speed_m_s=2.0)))
    assert (m.x, m.y, m.z) == pytest.approx((100.0, -50.0, 1.5))
    assert (m.vx, m.vy, m.vz) == pytest.approx((2.0, 0.0, 0.0), abs=1e-6)


def test_navigation_messages_are_not_built_while_nav_is_invalid():
    s = snap(nav_valid=False)
    assert tm.attitude(s) is None
    assert tm.local_position_ned(s) is None
    assert tm.global_position_int(s, DEFAULT_ORIGIN) is None


def test_global_position_int_from_local_estimate_heading_90_deg_is_9000_cdeg():
    origin = GeodeticOrigin(38.6936, -9.2232, alt_m=2.0)
    m = roundtrip(tm.global_position_int(snap(), origin))
    lat, lon = origin.to_geodetic(100.0, -50.0)
    assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)
    assert m.hdg == 9000
    # Course 90 deg at 0.6 m/s: all east.
    assert (m.vx, m.vy, m.vz) == (0, 60, 0)
    assert m.alt == 2000 and m.relative_alt == 0
    # Back through the origin to within the degE7 quantum (~1 cm).
    n, e = origin.to_local_ne(m.lat * 1e-7, m.lon * 1e-7)
    assert (n, e) == pytest.approx((100.0, -50.0), abs=0.02)


@pytest.mark.parametrize("psi_deg, hdg", [(0.0, 0), (-90.0, 27000), (359.996, 0), (359.99, 35999),
                                          (720.0 + 45.0, 4500)])
def test_heading_cdeg_is_0_to_35999(psi_deg, hdg):
    assert tm.heading_cdeg(math.radians(psi_deg)) == hdg


def test_heading_unknown_is_uint16_max():
    assert tm.heading_cdeg(float("nan")) == tm.UINT16_MAX


def test_global_position_int_beyond_local_frame_is_not_built():
    assert tm.global_position_int(snap(north_m=1e6), DEFAULT_ORIGIN) is None


def test_global_position_int_clamps_velocity_to_int16_cm_s():
    m = roundtrip(tm.global_position_int(snap(course_rad=0.0, ground_speed_m_s=1e4), DEFAULT_ORIGIN))
    assert m.vx == tm.INT16_MAX


def test_mission_current_total_excludes_home_and_reports_state():
    m = roundtrip(tm.mission_current(snap()))
    assert (m.seq, m.total) == (3, 5)
    assert m.mission_state == mav.MISSION_STATE_ACTIVE
    assert m.mission_mode == tm.MISSION_MODE_IN_MISSION


def test_mission_current_without_mission_is_uint16_max_no_mission():
    m = roundtrip(tm.mission_current(snap(mission_count=0, mission_seq=0, mission_active=False)))
    assert m.total == tm.UINT16_MAX
    assert m.mission_state == mav.MISSION_STATE_NO_MISSION
    assert m.mission_mode == tm.MISSION_MODE_SUSPENDED


def test_autopilot_version_has_required_and_given_capabilities():
    m = roundtrip(tm.autopilot_version(4, mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST))
    for bit in (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT, mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST):
        assert m.capabilities & bit
    assert not m.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert m.uid == 4
    # 0.1.0 as (major)(minor)(patch)(type): 0x00010000 | FIRMWARE_VERSION_TYPE_DEV.
    major, minor, patch = (int(p) for p in tm.metadata.version(tm.PACKAGE_NAME).split(".")[:3])
    assert m.flight_sw_version == (major << 24 | minor << 16 | patch << 8 | mav.FIRMWARE_VERSION_TYPE_DEV)


def test_autopilot_version_rejects_contradictory_param_encodings():
    with pytest.raises(ValueError):
        tm.autopilot_version(1, mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                             | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


def test_statustext_short_is_one_message_with_id_0():
    [m] = [roundtrip(x) for x in tm.statustext(mav.MAV_SEVERITY_WARNING, "ESC 1 lost")]
    assert (m.severity, m.text, m.id, m.chunk_seq) == (mav.MAV_SEVERITY_WARNING, "ESC 1 lost", 0, 0)


def test_statustext_over_50_chars_is_split_in_chunks_sharing_an_id():
    text = "".join(chr(ord("a") + i % 26) for i in range(120))
    msgs = [roundtrip(x) for x in tm.statustext(mav.MAV_SEVERITY_INFO, text, text_id=42)]
    assert [m.chunk_seq for m in msgs] == [0, 1, 2]
    assert {m.id for m in msgs} == {42}
    assert "".join(m.text for m in msgs) == text
    assert [len(m.text) for m in msgs] == [50, 50, 20]


def test_statustext_filling_last_chunk_gets_empty_terminator():
    msgs = [roundtrip(x) for x in tm.statustext(mav.MAV_SEVERITY_INFO, "x" * 100, text_id=5)]
    assert [m.text for m in msgs] == ["x" * 50, "x" * 50, ""]


def test_statustext_never_splits_a_utf8_character():
    text = "é" * 30  # 2 bytes each: 60 bytes
    msgs = [roundtrip(x) for x in tm.statustext(mav.MAV_SEVERITY_INFO, text, text_id=9)]
    # pymavlink decodes .text as ASCII; the wire bytes are in _text_raw (NUL padded).
    raw = [m._text_raw.rstrip(b"\0") for m in msgs]
    assert [len(b) for b in raw] == [50, 10]
    assert b"".join(raw).decode("utf-8") == text
    assert all(b.decode("utf-8") for b in raw)


def test_next_statustext_id_skips_zero():
    assert tm.next_statustext_id(1) == 2
    assert tm.next_statustext_id(tm.UINT16_MAX) == 1


def test_statustext_rejects_bad_severity():
    with pytest.raises(ValueError):
        tm.statustext(99, "x")


def test_optical_status_carries_the_head_its_partner_and_the_bulk_link():
    m = roundtrip(tm.medusa_optical_status(snap(
        optical_partner=2, pan_angle_rad=-1.25, optical_rx_power_dbm=-31.5,
        align_state=mav.MEDUSA_ALIGN_STATE_LOCKED, optical_link_up=True, bulk_bytes_rx=123_456,
        bulk_bytes_tx=7_890)))
    assert (m.partner, m.align_state, m.link_up, m.bytes_rx, m.bytes_tx) == (
        2, mav.MEDUSA_ALIGN_STATE_LOCKED, 1, 123_456, 7_890)
    assert m.pan_angle == pytest.approx(-1.25) and m.rx_power == pytest.approx(-31.5)
    assert m.time_boot_ms == 123_456


def test_optical_status_without_a_partner_or_reading_is_idle_and_nan():
    m = roundtrip(tm.medusa_optical_status(snap()))
    assert (m.partner, m.align_state, m.link_up, m.bytes_rx, m.bytes_tx) == (
        0, mav.MEDUSA_ALIGN_STATE_IDLE, 0, 0, 0)
    assert math.isnan(m.rx_power)


def test_optical_status_byte_counts_saturate_instead_of_raising():
    m = roundtrip(tm.medusa_optical_status(snap(bulk_bytes_rx=1 << 40, bulk_bytes_tx=-3)))
    assert (m.bytes_rx, m.bytes_tx) == (tm.UINT32_MODULUS - 1, 0)
