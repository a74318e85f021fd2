"""The control laws' configuration comes from the parameter registry, through autopilot.law_config only.

The law modules declare no defaults of their own; what law_config builds from a ParamStore
carries exactly the registry's values, parameter by parameter.
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools

import pytest

from autopilot import law_config
from autopilot.control import inner_loops, path_following
from autopilot.control.inner_loops import design_yaw_rate_lqr
from autopilot.control.vehicle_model import HARDWARE_TOP_SPEED_M_S, VehicleModel
from autopilot.params import ParamStore

MODEL = VehicleModel()

# Each law configuration field and the parameter it must carry.
SURGE_FIELDS = {"kp_N_s_m": "SPD_KP", "ki_N_m": "SPD_KI", "output_limit_N": "SPD_FMAX_N"}
WEIGHT_FIELDS = {"sway_s2_m2": "YAW_Q_V", "yaw_rate_s2_rad2": "YAW_Q_R", "integral_1_rad2": "YAW_Q_INT",
                 "torque_1_N2_m2": "YAW_R_N"}
LAPIERRE_FIELDS = {"k1_1_s": "PF_K1", "k2_1_s": "PF_K2", "gamma_1_m2": "PF_GAMMA",
                   "theta_a_rad": "PF_THETA_A_RAD", "k_delta_1_m": "PF_K_DELTA"}

# DSOR's Lapierre.cpp defaults in the paper's symbols, and its surge reference clamp (facts.md).
PAPER_K1_1_S, PAPER_K2_1_S, PAPER_GAMMA_1_M2 = 0.3, 1.0, 0.3
DSOR_SURGE_CLAMP_M_S = (0.0, 1.5)


def _declared(name: str) -> float:
    return ParamStore.definition(name).default


def _other_value(name: str) -> float:
    """An in-range value different from the default (to see that a field follows its parameter)."""
    p = ParamStore.definition(name)
    return p.default + 0.5 * (p.maximum - p.default) if p.maximum > p.default else 0.5 * (p.minimum + p.default)


@pytest.mark.parametrize("cls", [inner_loops.SurgePiGains, inner_loops.YawLqrWeights, inner_loops.YawLqrGains,
                                 inner_loops.YawLqrSchedule, path_following.LapierreGains])
def test_law_configuration_classes_have_no_defaults(cls: type) -> None:
    for f in dataclasses.fields(cls):
        if f.init:
            assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, f.name


def test_law_functions_take_their_limits_and_weights_as_arguments() -> None:
    for fn, arg in ((inner_loops.YawRateLqr.__init__, "output_limit_N_m"),
                    (inner_loops.design_yaw_rate_lqr, "weights"),
                    (inner_loops.design_yaw_rate_schedule, "weights")):
        assert inspect.signature(fn).parameters[arg].default is inspect.Parameter.empty
    for name in ("SURGE_KP_N_S_M", "SURGE_KI_N_M", "SURGE_OUTPUT_LIMIT_N", "YAW_OUTPUT_LIMIT_N_M"):
        assert not hasattr(inner_loops, name)


@pytest.mark.parametrize("fields,build", [
    (SURGE_FIELDS, law_config.surge_gains),
    (WEIGHT_FIELDS, law_config.yaw_lqr_weights),
    (LAPIERRE_FIELDS, law_config.lapierre_gains),
])
def test_built_configuration_equals_the_declared_values(fields: dict[str, str], build) -> None:
    config = build(ParamStore())
    assert {f: getattr(config, f) for f in fields} == {f: _declared(name) for f, name in fields.items()}
    assert {f.name for f in dataclasses.fields(config)} == set(fields)


@pytest.mark.parametrize("fields,build", [
    (SURGE_FIELDS, law_config.surge_gains),
    (WEIGHT_FIELDS, law_config.yaw_lqr_weights),
    (LAPIERRE_FIELDS, law_config.lapierre_gains),
])
def test_each_field_follows_its_own_parameter(fields: dict[str, str], build) -> None:
    for field, name in fields.items():
        config = build(ParamStore(overrides={name: _other_value(name)}))
        for other_field, other_name in fields.items():
            expected = _other_value(name) if other_field == field else _declared(other_name)
            assert getattr(config, other_field) == expected, (field, other_field)


def test_yaw_rate_controller_is_the_registry_design_scheduled_over_the_speed_range() -> None:
    p = ParamStore()
    lqr = law_config.yaw_rate_controller(p, MODEL)
    weights = law_config.yaw_lqr_weights(p)
    assert lqr.output_limit_N_m == _declared("YAW_TMAX_NM")
    assert lqr.schedule.weights == weights
    speeds = lqr.schedule.speeds_m_s
    assert speeds[0] == 0.0 and speeds[-1] == pytest.approx(HARDWARE_TOP_SPEED_M_S)
    assert max(b - a for a, b in itertools.pairwise(speeds)) <= _declared("YAW_SCHED_DU_M_S") + 1e-12
    for design in lqr.schedule.designs:
        assert design == design_yaw_rate_lqr(MODEL, design.cruise_speed_m_s, weights)


def test_yaw_rate_schedule_spacing_follows_its_parameter() -> None:
    coarse = law_config.yaw_rate_controller(ParamStore(overrides={"YAW_SCHED_DU_M_S": 0.5}), MODEL)
    assert len(coarse.schedule.speeds_m_s) == 5  # 0 .. 1.62 m/s in four steps of at most 0.5


def test_lapierre_defaults_are_the_papers_symbols_with_dsor_values() -> None:
    gains = law_config.lapierre_gains(ParamStore())
    assert (gains.k1_1_s, gains.k2_1_s, gains.gamma_1_m2) == (PAPER_K1_1_S, PAPER_K2_1_S, PAPER_GAMMA_1_M2)
    assert ParamStore.definition("PF_GAMMA").unit == "1/m2"


def test_surge_reference_is_clamped_to_dsor_range_when_the_thrust_allows() -> None:
    # With the full 72 N the hull holds 1.62 m/s, so the 1.5 m/s clamp is the binding one.
    full = ParamStore(overrides={"SPD_FMAX_N": ParamStore.definition("SPD_FMAX_N").maximum})
    assert law_config.speed_reference_limits_m_s(full, MODEL) == DSOR_SURGE_CLAMP_M_S
    slow = ParamStore(overrides={"SPD_REF_MAX_M_S": 0.4})
    assert law_config.speed_reference_limits_m_s(slow, MODEL) == (0.0, 0.4)
