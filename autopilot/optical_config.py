"""The optical subsystem's configuration, built from the parameter registry.

The alignment laws (`autopilot.control.alignment`) are pure and take their gains as
arguments; `autopilot.params` is the only place a default lives. This module is the one
place that reads the OPT_* parameters into those gains (beside `autopilot.law_config`,
which does the same for the other laws), so a test can hold them against the registry.

Reads: a `ParamStore`. Writes: nothing; returns gain objects and limits in SI units.
"""

from __future__ import annotations

import math

from autopilot.control.alignment import AlignmentGains
from autopilot.params import ParamStore

#: OPT_ALIGN_MODE values: the rough law alone, or refined by the sweep.
ALIGN_MODE_ROUGH = 0
ALIGN_MODE_REFINED = 1
#: The laws by name, as a launcher or a scenario says them (``--align rough|refined``).
ALIGN_MODES: dict[str, int] = {"rough": ALIGN_MODE_ROUGH, "refined": ALIGN_MODE_REFINED}
W_PER_MW = 1e-3
DB_PER_DECADE_POWER = 10.0


def dbm_to_W(power_dbm: float) -> float:
    return W_PER_MW * 10.0 ** (power_dbm / DB_PER_DECADE_POWER)


def alignment_gains(p: ParamStore) -> AlignmentGains:
    """The refined alignment's constants (eq. 21), in SI units."""
    return AlignmentGains(
        sweep_slow_hz=p["OPT_SWP_F_HZ"],
        sweep_a0_rad=math.radians(p["OPT_SWP_A0_DEG"]),
        sweep_amax_rad=math.radians(p["OPT_SWP_AMAX_DEG"]),
        sweep_growth=p["OPT_SWP_GROWTH"],
        lock_power_W=dbm_to_W(p["OPT_LOCK_DBM"]),
        unlock_s=p["OPT_UNLOCK_S"])


def pan_travel_rad(p: ParamStore) -> float:
    """Largest pan angle either side of the bow, rad (for `alignment.clamp_pan_rad`)."""
    return math.radians(p["OPT_PAN_MAX_DEG"])


def pan_rate_hz(p: ParamStore) -> float:
    """Rate of the alignment law and of the pan actuator command, Hz."""
    return p["OPT_PAN_RATE_HZ"]


def refined(p: ParamStore) -> bool:
    """Whether the refined alignment (eq. 21) runs on top of the rough one (OPT_ALIGN_MODE)."""
    return p.get_int("OPT_ALIGN_MODE") == ALIGN_MODE_REFINED


def refine_range_m(p: ParamStore) -> float:
    """Estimated range to the partner beyond which the refinement does not sweep, m."""
    return p["OPT_REFINE_RNG_M"]
