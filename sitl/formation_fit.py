"""Fit the default formation and lawnmower to the fleet size; refuse what does not fit.

Reads: a merged scenario and the names of the keys the user set (a scenario file of their
own, or a command-line option); writes nothing. Used by sitl.scenario.load_scenario.

Why: a vehicle's path is its lateral offset's parallel of the reference lawnmower, so on the
inside of a turn its radius is turn_radius_m - |offset| (gcs_tools.survey). The demo's 3 m
spacing and 10 m turns fit up to 7 vehicles; 30 vehicles abreast at 3 m span 87 m.

The rule, for a fleet whose widest offset passes MAX_OFFSET_TURN_SHARE of the turn radius:

1. ``formation_spacing_m`` left to the default shrinks to what fits the turn radius, but not
   below ``min_spacing_m`` (the hull's beam + margin, messages.hull, plus LANE_CLEARANCE_M so
   that two neighbours' cross-track errors do not bring their hulls together);
2. still too wide: ``[lawnmower] turn_radius_m`` left to the default grows until the widest
   offset fits, and ``lane_spacing_m`` left to the default grows to twice the radius (a U-turn
   of two fillets needs it);
3. a value the user set is never changed: when it blocks the fit, ValueError names the keys.

A fleet that fits as it is keeps its geometry exactly (the 3-vehicle demo is unchanged).
Explicit ``formation_offsets_m`` are never moved; only the turn radius may grow around them.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl.scenario import Scenario

#: The widest lateral offset may be at most this share of the turn radius: the innermost
#: vehicle then turns on a tenth of it (1 m on the demo's 10 m turns, as `make bench` sailed
#: 10 vehicles 2 m apart before this rule existed).
MAX_OFFSET_TURN_SHARE = 0.9
#: Lateral clearance between two neighbours' hulls an adapted spacing keeps on top of the
#: hull margin, m: about three times the demo's path-following target (0.3 m cross-track RMS).
LANE_CLEARANCE_M = 0.85
#: An adapted spacing is rounded down to this step, m (tidy mission files; never wider).
SPACING_STEP_M = 0.05
#: An adapted turn radius is rounded up to this step, m (never tighter).
TURN_RADIUS_STEP_M = 0.5
#: Keys, as load_scenario names them (a nested one as "table.key").
SPACING_KEY = "formation_spacing_m"
OFFSETS_KEY = "formation_offsets_m"
TURN_KEY = "lawnmower.turn_radius_m"
LANE_KEY = "lawnmower.lane_spacing_m"
#: A lane spacing of at least this many turn radii leaves room for a U-turn (gcs_tools.survey).
LANE_TURN_RADII = 2.0
#: Float slack when comparing a rounded geometry with its bound, m.
_SLACK_M = 1e-9


def min_spacing_m(scenario: Scenario) -> float:
    """Closest an adapted formation sails: the hull's beam + margin + LANE_CLEARANCE_M, m."""
    return scenario.hull.min_lateral_spacing_m + LANE_CLEARANCE_M


def widest_offset_m(scenario: Scenario) -> float:
    offsets = scenario.offsets_m()
    return max((abs(o) for o in offsets), default=0.0)


def fits(scenario: Scenario) -> bool:
    """Whether the widest offset is within MAX_OFFSET_TURN_SHARE of the turn radius."""
    return widest_offset_m(scenario) <= MAX_OFFSET_TURN_SHARE * scenario.lawnmower.turn_radius_m + _SLACK_M


def fit_formation(scenario: Scenario, explicit: Collection[str]) -> Scenario:
    """The scenario with its default formation geometry fitted to its fleet (module docstring)."""
    if fits(scenario):
        return scenario
    sc = scenario
    half_width = (sc.vehicles - 1) / 2.0
    if not sc.formation_offsets_m and SPACING_KEY not in explicit:
        share_m = MAX_OFFSET_TURN_SHARE * sc.lawnmower.turn_radius_m / half_width
        spacing_m = max(min_spacing_m(sc), math.floor(share_m / SPACING_STEP_M + _SLACK_M) * SPACING_STEP_M)
        sc = replace(sc, formation_spacing_m=round(min(sc.formation_spacing_m, spacing_m), 9))
        if fits(sc):
            return sc
    if TURN_KEY in explicit:
        raise ValueError(_refusal(sc, explicit))
    radius_m = math.ceil(widest_offset_m(sc) / MAX_OFFSET_TURN_SHARE / TURN_RADIUS_STEP_M - _SLACK_M) \
        * TURN_RADIUS_STEP_M
    lawnmower = replace(sc.lawnmower, turn_radius_m=radius_m)
    if lawnmower.lane_spacing_m < LANE_TURN_RADII * radius_m:
        if LANE_KEY in explicit:
            raise ValueError(_refusal(sc, explicit))
        lawnmower = replace(lawnmower, lane_spacing_m=LANE_TURN_RADII * radius_m)
    return replace(sc, lawnmower=lawnmower)


def _refusal(sc: Scenario, explicit: Collection[str]) -> str:
    """Why the fleet does not fit, naming the keys the user set that stand in the way."""
    lm = sc.lawnmower
    widest_m = widest_offset_m(sc)
    formation = (f"formation_offsets_m put a vehicle {widest_m:g} m off the centre" if sc.formation_offsets_m
                 else f"{sc.vehicles} vehicles {sc.formation_spacing_m:g} m apart (formation_spacing_m) put the "
                      f"outer ones {widest_m:g} m off the centre")
    need_m = widest_m / MAX_OFFSET_TURN_SHARE
    remedies = []
    if TURN_KEY in explicit:
        remedies.append(f"raise [lawnmower] turn_radius_m to at least {need_m:.3g} m")
    if LANE_KEY in explicit and lm.lane_spacing_m < LANE_TURN_RADII * need_m:
        remedies.append(f"raise [lawnmower] lane_spacing_m to at least {LANE_TURN_RADII * need_m:.3g} m "
                        f"(twice the turn radius)")
    if SPACING_KEY in explicit and not sc.formation_offsets_m:
        remedies.append(f"narrow formation_spacing_m (not below {sc.hull.min_lateral_spacing_m:g} m, the hull "
                        f"beam + margin)")
    if OFFSETS_KEY in explicit and sc.formation_offsets_m:
        remedies.append("bring formation_offsets_m closer to 0")
    remedies.append("or leave these keys out and the launcher fits them to the fleet")
    return (f"{formation}, beyond {MAX_OFFSET_TURN_SHARE:g} x the turn radius {lm.turn_radius_m:g} m "
            f"([lawnmower] turn_radius_m): the inside vehicle could not turn; " + ", ".join(remedies))
