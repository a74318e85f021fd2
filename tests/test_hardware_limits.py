"""Force, torque and speed limits follow from the thrusters and the hull, and the registry obeys them."""

from __future__ import annotations

import pytest

from autopilot import law_config
from autopilot.control.allocation import allocate
from autopilot.control.vehicle_model import (
    HARDWARE_SURGE_FORCE_N,
    HARDWARE_TOP_SPEED_M_S,
    HARDWARE_YAW_TORQUE_N_M,
    ThrusterGeometry,
    VehicleModel,
)
from autopilot.params import ParamStore

GEOMETRY = ThrusterGeometry()
MODEL = VehicleModel()
#: Just past a limit: allocation must then scale down.
BEYOND = 1.01


def test_medusa_limits_are_two_saturated_thrusters_at_0_15_m() -> None:
    # facts.md: 36 N per thruster at y = -0.15 and +0.15 m.
    assert HARDWARE_SURGE_FORCE_N == pytest.approx(2.0 * GEOMETRY.max_thrust_N)
    assert HARDWARE_YAW_TORQUE_N_M == pytest.approx(GEOMETRY.max_thrust_N * 0.3)
    assert HARDWARE_SURGE_FORCE_N == pytest.approx(72.0, rel=1e-4)
    assert HARDWARE_YAW_TORQUE_N_M == pytest.approx(10.8, rel=1e-4)
    assert MODEL.surge_drag_force_N(HARDWARE_TOP_SPEED_M_S) == pytest.approx(HARDWARE_SURGE_FORCE_N)


@pytest.mark.parametrize("geometry", [GEOMETRY, ThrusterGeometry(port_y_m=-0.1, starboard_y_m=0.25),
                                      ThrusterGeometry(port_y_m=0.0, starboard_y_m=0.2, max_thrust_N=20.0)])
def test_derived_limits_are_where_allocation_saturates(geometry: ThrusterGeometry) -> None:
    for force_N, torque_N_m in ((geometry.max_surge_force_N, 0.0), (0.0, geometry.max_yaw_torque_N_m)):
        port, stbd = allocate(force_N, torque_N_m, geometry)
        assert max(abs(port), abs(stbd)) == pytest.approx(geometry.max_thrust_N)
        port, stbd = allocate(BEYOND * force_N, BEYOND * torque_N_m, geometry)
        assert max(abs(port), abs(stbd)) == pytest.approx(geometry.max_thrust_N)  # scaled back


def test_registry_limits_never_exceed_the_hardware() -> None:
    definition = ParamStore.definition
    assert definition("SPD_FMAX_N").maximum <= HARDWARE_SURGE_FORCE_N
    assert definition("YAW_TMAX_NM").maximum <= HARDWARE_YAW_TORQUE_N_M
    assert definition("YAW_TMAX_NM").default <= HARDWARE_YAW_TORQUE_N_M
    for name in ("MIS_SPEED_M_S", "SPD_REF_MAX_M_S"):
        assert definition(name).maximum <= HARDWARE_TOP_SPEED_M_S
    # Rounded down by at most a hundredth, so that a ground station can type the maximum.
    assert definition("YAW_TMAX_NM").maximum > HARDWARE_YAW_TORQUE_N_M - 0.01
    assert definition("MIS_SPEED_M_S").maximum > HARDWARE_TOP_SPEED_M_S - 0.01


def test_controllers_are_built_with_limits_within_the_hardware() -> None:
    p = ParamStore()
    assert law_config.surge_gains(p).output_limit_N <= HARDWARE_SURGE_FORCE_N
    assert law_config.yaw_rate_controller(p, MODEL).output_limit_N_m <= HARDWARE_YAW_TORQUE_N_M


@pytest.mark.parametrize("force_limit_N", [20.0, 60.0, 72.0])
def test_speed_reference_never_asks_more_than_the_force_limit_holds(force_limit_N: float) -> None:
    p = ParamStore(overrides={"SPD_FMAX_N": force_limit_N, "SPD_REF_MAX_M_S": ParamStore.definition(
        "SPD_REF_MAX_M_S").maximum})
    lo_m_s, hi_m_s = law_config.speed_reference_limits_m_s(p, MODEL)
    assert lo_m_s == 0.0
    assert MODEL.surge_drag_force_N(hi_m_s) <= force_limit_N * (1.0 + 1e-12)


def test_default_speed_reference_stops_where_60_N_holds_the_hull() -> None:
    # The real vehicles' 60 N surge limit holds 1.48 m/s: below both the 1.5 m/s clamp and the
    # largest mission speed, so the clamp on the reference is the force's.
    p = ParamStore()
    _, hi_m_s = law_config.speed_reference_limits_m_s(p, MODEL)
    assert hi_m_s == pytest.approx(MODEL.surge_speed_held_m_s(p["SPD_FMAX_N"]))
    assert hi_m_s < p["SPD_REF_MAX_M_S"] < ParamStore.definition("MIS_SPEED_M_S").maximum
    assert hi_m_s == pytest.approx(1.477, abs=1e-3)


def test_surge_speed_held_inverts_the_drag() -> None:
    for u_m_s in (-0.7, 0.0, 0.3, 1.2):
        assert MODEL.surge_speed_held_m_s(MODEL.surge_drag_force_N(u_m_s)) == pytest.approx(u_m_s)
    linear_only = VehicleModel(xu_N_s_m=-10.0, xuu_N_s2_m2=0.0)
    assert linear_only.surge_speed_held_m_s(5.0) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        VehicleModel(xu_N_s_m=0.0, xuu_N_s2_m2=0.0).surge_speed_held_m_s(1.0)
