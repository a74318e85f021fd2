"""Each gain's declared unit against the dimensions of the law it enters.

A small dimension algebra over the registry's unit strings ("N s/m", "1/(N2 m2)", "s2/rad2"):
for every term of a law, gain unit x signal unit must be the unit of what the term adds to.
Radians count as dimensionless (SI), so "rad/s" and "1/s" agree; N is kg m/s^2.
"""

from __future__ import annotations

import re
from collections import Counter

import pytest

from autopilot.params import PARAMETERS, ParamStore

# Plane angles (rad, deg), information (bit, B: bytes) and counts are dimensionless.
_BASE = {"m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "rad": {}, "deg": {}, "Hz": {"s": -1},
         "N": {"kg": 1, "m": 1, "s": -2}, "bit": {}, "B": {}}
#: Logarithmic units (a level against a reference) have no place in a product of dimensions.
LOGARITHMIC_UNITS = {"dBm"}
_TOKEN = re.compile(r"^([A-Za-z]+)(-?\d*)$")


def dims(unit: str) -> dict[str, int]:
    """Base-dimension exponents of a unit string: space-separated factors, one '/', optional ()."""
    numerator, _, denominator = unit.partition("/")
    total: Counter[str] = Counter()
    for sign, part in ((1, numerator), (-1, denominator)):
        for token in part.replace("(", " ").replace(")", " ").split():
            if token == "1":
                continue
            match = _TOKEN.match(token)
            if match is None or match.group(1) not in _BASE:
                raise ValueError(f"unknown unit factor {token!r} in {unit!r}")
            power = int(match.group(2) or 1)
            for base, exponent in _BASE[match.group(1)].items():
                total[base] += sign * power * exponent
    return {k: v for k, v in total.items() if v}


def times(*units: str) -> dict[str, int]:
    total: Counter[str] = Counter()
    for u in units:
        total.update(dims(u))
    return {k: v for k, v in total.items() if v}


# (parameter, the signal it multiplies, the unit of the term it makes), from the laws' equations.
LAW_TERMS = [
    # Lapierre (autopilot.control.path_following): s_dot = u cos(theta) + k1 s1
    ("PF_K1", "m", "m/s"),
    # r = delta_dot - gamma y1 u (sin theta - sin delta)/(theta - delta) - k2 (theta - delta) + c_c s_dot
    ("PF_GAMMA", "m m/s", "rad/s"),
    ("PF_K2", "rad", "rad/s"),
    # delta = -theta_a tanh(k_delta y1)
    ("PF_K_DELTA", "m", ""),
    ("PF_THETA_A_RAD", "", "rad"),
    # surge PI: force = ff + kp e + ki integral(e), e in m/s
    ("SPD_KP", "m/s", "N"),
    ("SPD_KI", "m", "N"),
    ("SPD_FMAX_N", "", "N"),
    # yaw LQR cost: q_v v^2 + q_r r^2 + q_int (integral r)^2 + r_N N^2 is dimensionless
    ("YAW_Q_V", "m2/s2", ""),
    ("YAW_Q_R", "rad2/s2", ""),
    ("YAW_Q_INT", "rad2", ""),
    ("YAW_R_N", "N2 m2", ""),
    ("YAW_TMAX_NM", "", "N m"),
]


def test_dimension_algebra() -> None:
    assert dims("N s/m") == {"kg": 1, "s": -1}
    assert dims("1/(N2 m2)") == {"kg": -2, "m": -4, "s": 4}
    assert dims("rad/s") == dims("1/s") == dims("Hz")
    assert dims("1/m2") == dims("1/(m m)") != dims("1/(m s)")
    with pytest.raises(ValueError):
        dims("furlong")


@pytest.mark.parametrize("name,signal,term", LAW_TERMS)
def test_gain_unit_matches_the_law(name: str, signal: str, term: str) -> None:
    declared = ParamStore.definition(name).unit
    assert times(declared, signal) == dims(term), f"{name} declared {declared!r}"


def test_every_unit_in_the_registry_parses() -> None:
    for p in PARAMETERS:
        if p.unit not in LOGARITHMIC_UNITS:
            dims(p.unit)
