"""Coordination error metrics: convergence time and steady statistics."""

import math

import pytest

from sitl.coordination_metrics import CoordinationMetrics

MEAN_LENGTH_M = 500.0


def test_error_is_the_widest_gamma_spread_in_metres():
    m = CoordinationMetrics(converged_m=1.0)
    assert m.add(10.0, [0.10, 0.102, 0.101], MEAN_LENGTH_M) == pytest.approx(1.0)


def test_converged_time_and_steady_window():
    m = CoordinationMetrics(converged_m=1.0, steady_after_s=10.0)
    # 6 m at the start, decaying, one late excursion above the threshold at t = 50 s
    errors = {t: 6.0 * math.exp(-t / 5.0) for t in range(0, 100)}
    errors[50] = 1.5
    for t, e in errors.items():
        m.add(float(t), [0.0, e / MEAN_LENGTH_M], MEAN_LENGTH_M)
    s = m.summary()
    assert s["converged_s"] == 51.0  # the error stays in the band only after the excursion
    tail = [errors[t] for t in range(61, 100)]
    assert s["coordination_error_max_m"] == pytest.approx(max(tail))
    assert s["coordination_error_rms_m"] == pytest.approx(math.sqrt(sum(e * e for e in tail) / len(tail)))


def test_never_converged_gives_none():
    m = CoordinationMetrics(converged_m=0.1)
    for t in range(10):
        m.add(float(t), [0.0, 0.01], MEAN_LENGTH_M)
    assert m.summary()["converged_s"] is None


def _metrics(errors_m: dict[int, float]) -> CoordinationMetrics:
    m = CoordinationMetrics(converged_m=1.0)
    for t, e in errors_m.items():
        m.add(float(t), [0.0, e / MEAN_LENGTH_M], MEAN_LENGTH_M)
    return m


def test_reconvergence_is_timed_from_the_end_of_the_disturbance():
    # within 1 m, then 4 m apart until t = 60 s (the outage ends at 40 s), within 1 m after
    m = _metrics({t: (4.0 if 20 <= t < 60 else 0.5) for t in range(100)})
    assert m.reconverged_after_s(40.0) == 20.0
    assert m.reconverged_after_s(70.0) == 0.0              # already within for good
    assert _metrics({t: 0.5 for t in range(100)}).reconverged_after_s(40.0) == 0.0
    assert _metrics({t: 2.0 for t in range(100)}).reconverged_after_s(40.0) is None
    assert m.reconverged_after_s(200.0) is None             # nothing recorded after it
