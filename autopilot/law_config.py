"""Each control law's configuration, built from the parameter registry: the one bridge.

The laws (`autopilot.control.*`, `autopilot.coop.*`) are pure and take their gains as
arguments; `autopilot.params` is the only place a default lives. This module is the only
place that reads parameters into a law's gains, so a test can hold every law's
configuration against the registry's declared values.

Reads: a `ParamStore`. Writes: nothing; returns gain and trigger objects.
"""

from __future__ import annotations

import math

from autopilot.control import inner_loops, path_following
from autopilot.control.vehicle_model import HARDWARE_TOP_SPEED_M_S, VehicleModel
from autopilot.coop import coordination
from autopilot.coop.coordination import CoordinationParams
from autopilot.coop.triggers import StateTriggerParams, TimeTriggerParams
from autopilot.params import ParamStore

_DEFAULT_MODEL = VehicleModel()


def surge_gains(p: ParamStore) -> inner_loops.SurgePiGains:
    """SPD_KP, SPD_KI and the surge force limit SPD_FMAX_N (declared at most the thrusters' 72 N)."""
    return inner_loops.SurgePiGains(kp_N_s_m=p["SPD_KP"], ki_N_m=p["SPD_KI"], output_limit_N=p["SPD_FMAX_N"])


def yaw_lqr_weights(p: ParamStore) -> inner_loops.YawLqrWeights:
    return inner_loops.YawLqrWeights(sway_s2_m2=p["YAW_Q_V"], yaw_rate_s2_rad2=p["YAW_Q_R"],
                                     integral_1_rad2=p["YAW_Q_INT"], torque_1_N2_m2=p["YAW_R_N"])


def yaw_rate_controller(p: ParamStore, model: VehicleModel) -> inner_loops.YawRateLqr:
    """The yaw-rate LQR scheduled over 0 to the hardware's top speed, YAW_SCHED_DU_M_S apart at most."""
    speeds_m_s = inner_loops.schedule_speeds_m_s(HARDWARE_TOP_SPEED_M_S, p["YAW_SCHED_DU_M_S"])
    schedule = inner_loops.design_yaw_rate_schedule(model, speeds_m_s, yaw_lqr_weights(p))
    return inner_loops.YawRateLqr(schedule, model, output_limit_N_m=p["YAW_TMAX_NM"])


def lapierre_gains(p: ParamStore) -> path_following.LapierreGains:
    return path_following.LapierreGains(k1_1_s=p["PF_K1"], k2_1_s=p["PF_K2"], gamma_1_m2=p["PF_GAMMA"],
                                        theta_a_rad=p["PF_THETA_A_RAD"], k_delta_1_m=p["PF_K_DELTA"])


def speed_reference_limits_m_s(p: ParamStore, model: VehicleModel | None = None) -> tuple[float, float]:
    """(min, max) surge speed reference the guidance may hand the surge loop, m/s.

    Never backwards (0), and at most both SPD_REF_MAX_M_S (the real vehicles' 1.5 m/s clamp)
    and the speed that the surge force limit SPD_FMAX_N holds against the hull's drag (1.48 m/s
    for 60 N): a reference above that would sit the surge loop on its limit and never be met.
    ``model`` is the firmware's hull model (the vehicle's own; by default the MEDUSA one).
    """
    hull = _DEFAULT_MODEL if model is None else model
    held_m_s = hull.surge_speed_held_m_s(p["SPD_FMAX_N"])
    return 0.0, min(p["SPD_REF_MAX_M_S"], held_m_s)


#: COOP_USE_MEAN's values: the sum, the mean, or by the neighbour mode.
USE_MEAN_SUM = 0
USE_MEAN_MEAN = 1
USE_MEAN_BY_MODE = 2
#: COOP_NBR_MODE of the line graph (the one mode whose sum stays the paper's).
NBR_MODE_LINE = 0


def coordination_params(p: ParamStore, u_L_per_s: float, path_length_m: float,
                        neighbour_mode: int = NBR_MODE_LINE) -> CoordinationParams:
    """The speed law's parameters for a path of ``path_length_m`` at formation speed u_L (1/s).

    COOP_PAPER_LAW 1 gives eq. 11 as printed (tanh slope 1 on normalised gamma); 0 converts
    COOP_K_ARC_PER_M, a slope on the disagreement in metres, to the slope on gamma for this
    path, so that one value gives the same correction per metre on any path.

    COOP_USE_MEAN 2 takes the sum (eq. 11 as printed) on the line and the mean on the heard and
    explicit graphs: there the degree can be large and changes with the graph, and the sum's
    slope grows with it (29 neighbours would saturate the tanh at 1/29 of the disagreement
    that saturates it for one).
    """
    use_mean = p.get_int("COOP_USE_MEAN")
    if use_mean == USE_MEAN_BY_MODE:
        use_mean = USE_MEAN_SUM if neighbour_mode == NBR_MODE_LINE else USE_MEAN_MEAN
    if p.get_int("COOP_PAPER_LAW"):
        k_gamma = coordination.PAPER_K_GAMMA
    else:
        k_gamma = coordination.k_gamma_from_arc_length(p["COOP_K_ARC_PER_M"], path_length_m)
    return CoordinationParams.from_ratio(
        u_L_per_s, p["COOP_KXI_RATIO"], k_gamma=k_gamma,
        use_mean=use_mean == USE_MEAN_MEAN, delay_compensation=bool(p.get_int("COOP_DELAY_COMP")))


def time_trigger_template(p: ParamStore, path_length_m: float) -> TimeTriggerParams:
    """Eq. 14's threshold for a path of ``path_length_m``: c1, c2 from metres to gamma (/ L).
    The session sets the start and the guards."""
    L_m = _checked_path_length_m(path_length_m)
    return TimeTriggerParams(c1=p["ETC_C1_M"] / L_m, c2=p["ETC_C2_M"] / L_m, alpha_per_s=p["ETC_ALPHA"])


def state_trigger_template(p: ParamStore, path_length_m: float) -> StateTriggerParams:
    """Eq. 15's constants for a path of ``path_length_m``: eps0 from m^2 to gamma^2 (/ L^2);
    theta_i and sigma are ratios.  sigma_i is set from the neighbours by the session."""
    L_m = _checked_path_length_m(path_length_m)
    return StateTriggerParams(theta_i=p["ETC_THETA"], sigma=p["ETC_SIGMA"], eps0=p["ETC_EPS0_M2"] / L_m ** 2)


def _checked_path_length_m(path_length_m: float) -> float:
    if not (math.isfinite(path_length_m) and path_length_m > 0.0):
        raise ValueError(f"path length must be a finite length > 0 m, got {path_length_m}")
    return path_length_m
