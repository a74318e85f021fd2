"""Pair geometry in Python floats (sitl.optical.pair_geometry) against the array reference.

The medium works out ranges, pointing errors and powers with ``pair_geometry``; the numpy
functions of sitl.optical.medium stay the reference, and the two must agree bit for bit
(runs are compared byte for byte), signs of zeros included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.dynamics import medusa
from sitl.optical import pair_geometry as pg
from sitl.optical.link_budget import OpticalLinkParams
from sitl.optical.medium import OpticalMedium, OpticalParams, PowerModel, pointing_errors_rad
from sitl.optical.network import head_geometry, head_lists

LINK = OpticalLinkParams()


def _bits(values) -> list[bytes]:
    return [v.tobytes() for v in np.asarray(values, dtype=float).ravel()]


def _random_heads(rng: np.random.Generator, n: int, spread_m: float):
    positions = rng.uniform(-spread_m, spread_m, size=(n, 2))
    axes = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, size=n)
    if n >= 2:
        # one pair aimed at each other (give or take a few degrees), so some light gets through
        dn, de = positions[1] - positions[0]
        axes[0] = math.atan2(de, dn) + rng.normal(0.0, 0.05)
        axes[1] = axes[0] + math.pi + rng.normal(0.0, 0.05)
    return positions, axes


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 8, 9, 12])
def test_pair_geometry_equals_the_reference_arrays_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    model = PowerModel(LINK, n)
    lit_pairs = 0
    for trial in range(400):
        positions, axes = _random_heads(rng, n, spread_m=[0.05, 1.0, 2.5, 40.0][trial % 4])
        err = pointing_errors_rad(positions, axes)
        power = model.matrix_W(positions, err)
        north, east = positions[:, 0].tolist(), positions[:, 1].tolist()
        geo = pg.pair_geometry(north, east, axes.tolist(), model)
        assert _bits(geo.errors_rad) == _bits(err)
        assert _bits(geo.power_W) == _bits(power)
        assert _bits(geo.row_power_W) == _bits([float(power[r].sum()) for r in range(n)])
        ranges = [[float(np.hypot(*(positions[j] - positions[i]))) for j in range(n)] for i in range(n)]
        assert _bits(geo.range_m) == _bits(ranges)
        lit_pairs += int(np.count_nonzero(power > 0.0))
    if n >= 2:
        assert lit_pairs > 0        # the comparison covered lit pairs, not only dark ones


def test_row_sum_is_numpy_sum_for_short_and_long_rows() -> None:
    rng = np.random.default_rng(5)
    for length in range(0, 20):
        for _ in range(200):
            values = (rng.uniform(0.0, 1.0, length) * 10.0 ** rng.integers(-12, 3, length)).tolist()
            assert pg.row_sum(values) == float(np.array(values).sum())
    assert math.copysign(1.0, pg.row_sum([-0.0, -0.0])) == math.copysign(1.0, float(np.array([-0.0, -0.0]).sum()))


def test_medium_advance_with_arrays_or_lists_gives_the_same_geometry() -> None:
    rng = np.random.default_rng(9)
    a = OpticalMedium(3, OpticalParams(), np.random.default_rng(1))
    b = OpticalMedium(3, OpticalParams(), np.random.default_rng(1))
    for step in range(50):
        positions, axes = _random_heads(rng, 3, spread_m=1.5)
        a.advance(step * 10_000, positions, axes)
        b.advance_heads(step * 10_000, positions[:, 0].tolist(), positions[:, 1].tolist(), axes.tolist())
        err = pointing_errors_rad(positions, axes)
        for i in range(3):
            assert a.received_power_W(i) == b.received_power_W(i)
            for j in range(3):
                assert a.pointing_error_rad(i, j) == b.pointing_error_rad(i, j) == err[i, j]
                assert a.power_from_W(i, j) == b.power_from_W(i, j)
                assert a.range_m(i, j) == b.range_m(i, j)


def test_advance_heads_rejects_bad_geometry() -> None:
    medium = OpticalMedium(2, OpticalParams(), np.random.default_rng(1))
    with pytest.raises(ValueError):
        medium.advance_heads(0, [0.0], [0.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        medium.advance_heads(0, [0.0, math.nan], [0.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        medium.advance_heads(0, [0.0, 1.0], [0.0, 1.0], [0.0, math.inf])


def test_head_lists_equal_the_array_head_geometry_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(500):
        n = int(rng.integers(1, 6))
        states = rng.uniform(-500.0, 500.0, size=(n, medusa.STATE_DIM))
        states[:, medusa.PSI_RAD] = rng.uniform(-20.0, 20.0, n)
        pan = rng.uniform(-math.pi, math.pi, n).tolist()
        forward_m, starboard_m = rng.uniform(-1.0, 1.0, 2).tolist()
        positions, axes = head_geometry(states, pan, forward_m, starboard_m)
        north, east, axes_list = head_lists(states, pan, forward_m, starboard_m)
        assert _bits(north) == _bits(positions[:, 0]) and _bits(east) == _bits(positions[:, 1])
        assert _bits(axes_list) == _bits(axes)
