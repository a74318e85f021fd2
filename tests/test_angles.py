"""messages.angles: the one angle wrap, its range, its exactness and its numpy twin."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from messages.angles import wrap_angle_array_rad, wrap_angle_rad

SAMPLES = 2000
SEED = 7


def _in_range(n: int) -> list[float]:
    rng = random.Random(SEED)
    return [rng.uniform(-math.pi, math.pi) for _ in range(n)] + [math.pi, math.nextafter(-math.pi, 0.0), 0.0, -0.0]


def _any(n: int) -> list[float]:
    rng = random.Random(SEED + 1)
    return [rng.uniform(-50.0, 50.0) for _ in range(n)] + [-math.pi, 3 * math.pi, -3 * math.pi, 1e6, -1e6]


def test_an_angle_in_range_comes_back_bit_for_bit() -> None:
    for a in _in_range(SAMPLES):
        assert wrap_angle_rad(a) == a and math.copysign(1.0, wrap_angle_rad(a)) == math.copysign(1.0, a)


def test_the_range_is_half_open_at_minus_pi() -> None:
    assert wrap_angle_rad(math.pi) == math.pi
    assert wrap_angle_rad(-math.pi) == math.pi


@pytest.mark.parametrize("angle_rad, wrapped_rad", [
    (1.5 * math.pi, -0.5 * math.pi), (-1.5 * math.pi, 0.5 * math.pi), (2 * math.pi, 0.0),
    (7.0, 7.0 - 2 * math.pi), (-7.0, -7.0 + 2 * math.pi), (21.0, 21.0 - 6 * math.pi)])
def test_an_angle_out_of_range_moves_by_whole_turns(angle_rad: float, wrapped_rad: float) -> None:
    assert wrap_angle_rad(angle_rad) == pytest.approx(wrapped_rad, abs=1e-12)


def test_every_result_is_in_range_and_a_whole_number_of_turns_away() -> None:
    for a in _any(SAMPLES):
        w = wrap_angle_rad(a)
        assert -math.pi < w <= math.pi
        turns = (a - w) / (2 * math.pi)
        assert turns == pytest.approx(round(turns), abs=1e-9)


def test_the_array_form_equals_the_scalar_form_bit_for_bit() -> None:
    angles = np.array(_in_range(SAMPLES) + _any(SAMPLES))
    wrapped = wrap_angle_array_rad(angles)
    assert wrapped.tolist() == [wrap_angle_rad(float(a)) for a in angles]


def test_the_array_form_leaves_an_in_range_block_untouched() -> None:
    angles = np.array(_in_range(SAMPLES))
    assert np.array_equal(wrap_angle_array_rad(angles), angles)
