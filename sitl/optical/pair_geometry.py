"""Every ordered head pair's range, pointing error and received power, in Python floats.

Reads:   the heads' true positions (north_m, east_m lists) and beam axes (rad list), and the
         constants of a ``sitl.optical.medium.PowerModel``.
Writes:  ``PairGeometry``: (n, n) nested lists of range (m), pointing error (rad) and power
         (W, [receiver][sender]), and each receiver's total power (W).

The same numbers as ``medium.pointing_errors_rad`` and ``PowerModel.matrix_W`` (which stay
the reference; tests/test_optical_pair_geometry.py holds them equal bit for bit), at a
fraction of the cost for a few heads: numpy's per-call overhead on (3, 3) arrays was most
of the optical link's share of the world's time. So the arithmetic (+ - * / %, comparisons,
max, abs: exactly rounded, the same in Python as in numpy, in the same order) is done on
Python floats, and each transcendental function is still numpy's ufunc, called once over
all pairs (so it gives what numpy gives element by element, whatever the platform's libm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from sitl.optical import link_budget as lb

if TYPE_CHECKING:
    from sitl.optical.medium import PowerModel

_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
#: numpy adds a row shorter than this one value after the other, from 0.0 (the base case of
#: its pairwise summation); longer rows are summed by numpy itself, for the same order.
_NUMPY_SEQUENTIAL_SUM_MAX = 8


@dataclass(frozen=True, slots=True)
class PairGeometry:
    """[i][j] of an ordered pair; the diagonal is 0.0 (as the reference arrays have it)."""

    range_m: list[list[float]]      # between heads i and j
    errors_rad: list[list[float]]   # head i's beam axis minus its bearing to j, (-pi, pi]
    power_W: list[list[float]]      # on receiver i's detector from sender j's LED
    row_power_W: list[float]        # on receiver i's detector from every LED

    @classmethod
    def zeros(cls, n: int) -> PairGeometry:
        """All heads at one point, before any geometry was given (the medium's start)."""
        return cls(_zeros(n), _zeros(n), _zeros(n), [0.0] * n)


def _zeros(n: int) -> list[list[float]]:
    return [[0.0] * n for _ in range(n)]


@cache
def _pairs(n: int) -> tuple[tuple[tuple[int, int], ...], tuple[int, ...]]:
    """The ordered pairs (i, j), i != j, and for each the index of its reverse (j, i)."""
    pairs = tuple((i, j) for i in range(n) for j in range(n) if i != j)
    index = {pair: k for k, pair in enumerate(pairs)}
    return pairs, tuple(index[(j, i)] for i, j in pairs)


def row_sum(values: list[float]) -> float:
    """``float(np.array(values).sum())``, summed as numpy sums it."""
    if len(values) >= _NUMPY_SEQUENTIAL_SUM_MAX:
        return float(np.add.reduce(np.array(values, dtype=float)))
    total = 0.0
    for value in values:
        total += value
    return total


def pair_geometry(north_m: list[float], east_m: list[float], axes_rad: list[float],
                  model: PowerModel) -> PairGeometry:
    """Range, pointing errors and the power matrix of the heads (lists of n floats)."""
    n = len(axes_rad)
    pairs, reverse = _pairs(n)
    # [i, j] differences are j's coordinate minus i's, as in the reference arrays
    dn = np.array([north_m[j] - north_m[i] for i, j in pairs], dtype=float)
    de = np.array([east_m[j] - east_m[i] for i, j in pairs], dtype=float)
    bearing = np.arctan2(de, dn).tolist()
    range_list = np.hypot(dn, de).tolist()
    errors = _zeros(n)
    ranges = _zeros(n)
    abs_err = []
    for k, (i, j) in enumerate(pairs):
        err = math.pi - ((math.pi - (axes_rad[i] - bearing[k])) % _TWO_PI)   # (-pi, pi]
        errors[i][j] = err
        ranges[i][j] = range_list[k]
        abs_err.append(abs(err))
    cos_abs = np.cos(abs_err).tolist()
    # [r, s]: psi is receiver r's error toward s, phi sender s's error toward r
    cos_phi = [max(cos_abs[reverse[k]], 0.0) for k in range(len(pairs))]
    d_m = [max(r, lb.FAR_FIELD_MIN_RANGE_M) for r in range_list]
    neg_extinction_1_m = -model.extinction_1_m
    lobe = (np.asarray(cos_phi, dtype=float) ** model.m).tolist()
    attenuation = np.exp([neg_extinction_1_m * d for d in d_m]).tolist()
    peak_W = model.led_power_W * model.scale_m2
    power = _zeros(n)
    for k, (r, s) in enumerate(pairs):
        d = d_m[k]
        gain = lobe[k] * cos_abs[k] * attenuation[k] / (d * d)
        lit = (range_list[k] <= model.max_range_m and abs_err[k] <= model.fov_rad
               and abs_err[reverse[k]] < _HALF_PI)
        # times 0.0 as the reference's mask does (keeps the sign of a zero the same)
        power[r][s] = peak_W * gain * (1.0 if lit else 0.0)
    return PairGeometry(ranges, errors, power, [row_sum(row) for row in power])
