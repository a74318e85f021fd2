"""Tests of autopilot.coop.triggers: each trigger sends exactly when its function h >= 0
(eqs. 14 and 15, periodic, continuous), and the guards and parameter checks around it."""

import itertools
import math

import pytest

from autopilot.coop.triggers import (
    LONE_VEHICLE_SIGMA_I,
    ContinuousTrigger,
    PeriodicTrigger,
    StateTrigger,
    StateTriggerParams,
    TimeTrigger,
    TimeTriggerParams,
    Trigger,
    TriggerState,
    trigger_for_mode,
)
from messages.dialect import load

mav = load()

CHECK_DT_S = 0.05  # ETC check period of these tests
# Thresholds of these tests, in gamma (the triggers' own unit; the registry's are in metres).
ETA = TimeTriggerParams(c1=0.005, c2=0.1, alpha_per_s=0.2)
EQ15 = StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=1e-6)
NOW = {"start_time_s": 0.0, "min_inter_event_s": 0.0}  # armed from t = 0, no inter-event guard


def time_trigger(params=ETA, **kw):
    return TimeTrigger(params=params, **{**NOW, **kw})


def state_trigger(params=EQ15, sigma_i=1.0, **kw):
    return StateTrigger(params=params, sigma_i=sigma_i, **{**NOW, **kw})


def run_checks(trigger, duration_s, error_at=lambda t, last: 0.0, start_s=0.0):
    """Check the trigger every CHECK_DT_S from start_s, recording the broadcasts it asks for.
    error_at(t, last_sent_s) gives e_i; returns (send times, [(t, h, sent)])."""
    sent_at, log, last = [], [], None
    for k in range(round((duration_s - start_s) / CHECK_DT_S) + 1):
        t = start_s + k * CHECK_DT_S
        state = TriggerState(own_error=error_at(t, last), own_estimate=0.0, last_sent_s=last)
        h, send = trigger.value(t, state), trigger.should_send(t, state)
        log.append((t, h, send))
        if send:
            sent_at.append(t)
            last = t
    return sent_at, log


# --- continuous and periodic ----------------------------------------------------------------


def test_continuous_sends_at_every_check():
    sent_at, log = run_checks(ContinuousTrigger(**NOW), 2.0)
    assert len(sent_at) == len(log) == 41
    assert all(h == 0.0 for _, h, _ in log)


def test_periodic_sends_on_slots_from_the_start_time():
    trigger = PeriodicTrigger(rate_hz=2.0, start_time_s=0.25, min_inter_event_s=0.0)
    sent_at, log = run_checks(trigger, 10.0)
    expected = [0.25 + 0.5 * k for k in range(20)]
    assert sent_at == pytest.approx(expected, abs=1e-9)
    assert all(send == (h >= 0.0) for _, h, send in log)


def test_periodic_with_unaligned_checks_sends_once_per_period_at_first_check_after_slot():
    trigger = PeriodicTrigger(rate_hz=3.0, start_time_s=1.0, min_inter_event_s=0.0)
    sent_at, _ = run_checks(trigger, 11.0)
    assert len(sent_at) == 31  # slots 1, 1 1/3, ..., 11 s
    for k, t in enumerate(sent_at):
        slot = 1.0 + k / 3.0
        assert slot - 1e-9 <= t < slot + CHECK_DT_S


def test_periodic_after_a_gap_sends_once_not_a_burst():
    trigger = PeriodicTrigger(rate_hz=1.0, **NOW)
    state = TriggerState(last_sent_s=2.0)
    assert trigger.next_slot_s(2.0) == pytest.approx(3.0)
    assert trigger.should_send(7.3, state)
    assert not trigger.should_send(7.35, TriggerState(last_sent_s=7.3))
    assert trigger.should_send(8.0, TriggerState(last_sent_s=7.3))


# --- time-dependent (eq. 14) -------------------------------------------------------------------


def test_time_threshold_decays_as_eta():
    trigger = time_trigger(TimeTriggerParams(c1=0.005, c2=0.1, alpha_per_s=0.2), start_time_s=20.0)
    assert trigger.eta(20.0) == pytest.approx(0.105)
    assert trigger.eta(25.0) == pytest.approx(0.005 + 0.1 / math.e)
    values = [trigger.eta(20.0 + k) for k in range(100)]
    assert all(a > b for a, b in itertools.pairwise(values))
    assert trigger.eta(1000.0) == pytest.approx(0.005, abs=1e-12)
    # h = |e| - eta(t): the sign of e does not matter
    for e in (-0.05, 0.05):
        assert trigger.value(25.0, TriggerState(own_error=e)) == pytest.approx(0.05 - trigger.eta(25.0))


def test_time_trigger_fires_exactly_when_error_reaches_eta():
    """e_i grows at a constant drift after each send; each send happens at the first check
    at which |e_i| >= eta(t), and nowhere else."""
    trigger = time_trigger(TimeTriggerParams(c1=0.002, c2=0.02, alpha_per_s=0.1))
    drift_per_s = 0.001

    def error(t, last):
        return math.inf if last is None else -drift_per_s * (t - last)

    sent_at, log = run_checks(trigger, 60.0, error)
    assert sent_at[0] == 0.0 and len(sent_at) > 5
    for (_t, h, send) in log:
        assert send == (h >= 0.0)
    # the analytic crossing time after each send, then the first check at or after it
    for last, nxt in itertools.pairwise(sent_at):
        lo, hi = last, last + 100.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if drift_per_s * (mid - last) >= trigger.eta(mid) else (mid, hi)
        assert hi - 1e-9 <= nxt < hi + CHECK_DT_S + 1e-9


def test_time_trigger_not_armed_before_start():
    trigger = time_trigger(start_time_s=10.0)
    never_sent = TriggerState()
    assert not trigger.should_send(9.99, never_sent) and trigger.value(9.99, never_sent) == -math.inf
    assert trigger.should_send(10.0, never_sent)


# --- state-dependent (eq. 15) ------------------------------------------------------------------


def test_state_trigger_value_is_eq_15():
    trigger = state_trigger(StateTriggerParams(theta_i=0.6, sigma=0.25, eps0=1e-6), sigma_i=2.0)
    state = TriggerState(own_error=0.004, own_estimate=0.50, neighbour_estimates=(0.49, 0.53))
    threshold = 0.6 * 0.25 / 2.0 * ((0.50 - 0.49) ** 2 + (0.50 - 0.53) ** 2) + 1e-6
    assert trigger.threshold(state) == pytest.approx(threshold)
    assert trigger.value(1.0, state) == pytest.approx(0.004 ** 2 - threshold)


def test_state_trigger_fires_exactly_at_the_crossing():
    trigger = state_trigger(sigma_i=2.0)
    base = TriggerState(own_estimate=0.5, neighbour_estimates=(0.49, 0.52), last_sent_s=0.0)
    threshold = trigger.threshold(base)
    at = math.sqrt(threshold)
    for e, expected in ((0.999 * at, False), (1.001 * at, True), (-1.001 * at, True), (0.0, False)):
        state = TriggerState(own_error=e, own_estimate=0.5, neighbour_estimates=(0.49, 0.52), last_sent_s=0.0)
        assert trigger.should_send(1.0, state) is expected
        assert (trigger.value(1.0, state) >= 0.0) is expected


def test_state_trigger_threshold_grows_with_disagreement_and_floors_at_eps0():
    trigger = state_trigger(StateTriggerParams(theta_i=0.5, sigma=0.25, eps0=4e-6))
    agreed = TriggerState(own_error=0.0015, own_estimate=0.3, neighbour_estimates=(0.3,))
    apart = TriggerState(own_error=0.0015, own_estimate=0.3, neighbour_estimates=(0.2,))
    assert trigger.threshold(agreed) == pytest.approx(4e-6)
    assert not trigger.should_send(1.0, agreed)          # 0.0015^2 < 4e-6
    assert trigger.threshold(apart) > trigger.threshold(agreed)
    assert trigger.should_send(1.0, TriggerState(own_error=0.003, own_estimate=0.3, neighbour_estimates=(0.3,)))


# --- common guards ---------------------------------------------------------------------------


@pytest.mark.parametrize("trigger", [
    ContinuousTrigger(**NOW), PeriodicTrigger(rate_hz=0.5, **NOW), time_trigger(), state_trigger(),
])
def test_every_trigger_fires_first_time_and_not_before_start(trigger):
    never_sent = TriggerState()  # e_i = +inf: the neighbours know nothing yet
    assert trigger.should_send(0.0, never_sent)
    late = type(trigger)(**{**_fields(trigger), "start_time_s": 5.0})
    assert not late.should_send(4.9, never_sent) and late.should_send(5.0, never_sent)


def _fields(trigger):
    return {name: getattr(trigger, name) for name in trigger.__dataclass_fields__}


def test_minimum_inter_event_time_spaces_broadcasts():
    trigger = ContinuousTrigger(start_time_s=0.0, min_inter_event_s=0.3)
    sent_at, _ = run_checks(trigger, 3.0)
    gaps = [b - a for a, b in itertools.pairwise(sent_at)]
    assert all(g == pytest.approx(0.3) for g in gaps) and len(sent_at) == 11  # 0, 0.3, ..., 3 s


def test_never_two_broadcasts_at_one_instant_and_never_on_nan():
    assert not ContinuousTrigger(**NOW).should_send(2.0, TriggerState(last_sent_s=2.0))
    assert not state_trigger().should_send(2.0, TriggerState(own_error=math.nan))
    assert not time_trigger().should_send(2.0, TriggerState(own_error=math.nan))


def test_base_trigger_has_no_function():
    with pytest.raises(NotImplementedError):
        Trigger(**NOW).value(0.0, TriggerState())


# --- parameters and modes -----------------------------------------------------------------------


def _eta(**kw):
    return TimeTriggerParams(**{**ETA.__dict__, **kw})


def _eq15(**kw):
    return StateTriggerParams(**{**EQ15.__dict__, **kw})


@pytest.mark.parametrize("make", [
    lambda: PeriodicTrigger(rate_hz=0.0, **NOW), lambda: PeriodicTrigger(rate_hz=-1.0, **NOW),
    lambda: PeriodicTrigger(rate_hz=math.inf, **NOW),
    lambda: _eta(c1=0.0), lambda: _eta(c2=-0.1), lambda: _eta(alpha_per_s=-1.0), lambda: _eta(c1=math.nan),
    lambda: _eq15(theta_i=0.0), lambda: _eq15(theta_i=1.0), lambda: _eq15(sigma=0.0),
    lambda: _eq15(eps0=0.0), lambda: _eq15(eps0=True), lambda: state_trigger(sigma_i=0.0),
    lambda: time_trigger(params=EQ15), lambda: state_trigger(params=ETA),
    lambda: ContinuousTrigger(start_time_s=-1.0, min_inter_event_s=0.0),
    lambda: ContinuousTrigger(start_time_s=0.0, min_inter_event_s=-0.1),
    lambda: ContinuousTrigger(start_time_s=math.nan, min_inter_event_s=0.0),
])
def test_bad_trigger_parameters_rejected(make):
    with pytest.raises(ValueError):
        make()


MODE_KW = dict(periodic_rate_hz=0.5, n_neighbours=2, min_inter_event_s=0.2, time_template=ETA,
               state_template=EQ15)


def test_trigger_for_mode_maps_each_comms_mode():
    kw = MODE_KW
    assert type(trigger_for_mode(mav.MEDUSA_COMMS_MODE_CONTINUOUS, 3.0, **kw)) is ContinuousTrigger
    periodic = trigger_for_mode(mav.MEDUSA_COMMS_MODE_PERIODIC, 3.0, **kw)
    assert isinstance(periodic, PeriodicTrigger) and periodic.period_s == 2.0
    timed = trigger_for_mode(mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED, 3.0,
                             **{**kw, "time_template": _eta(c1=0.01)})
    assert isinstance(timed, TimeTrigger) and timed.params.c1 == 0.01 and timed.start_time_s == 3.0
    state = trigger_for_mode(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 3.0, **kw)
    assert isinstance(state, StateTrigger) and state.params == EQ15
    assert state.sigma_i == 2.0 and state.min_inter_event_s == 0.2
    lone = trigger_for_mode(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0, **{**kw, "n_neighbours": 0})
    assert lone.sigma_i == LONE_VEHICLE_SIGMA_I


@pytest.mark.parametrize("mode, kw", [
    (mav.MEDUSA_COMMS_MODE_ENUM_END, {}), (-1, {}),
    (mav.MEDUSA_COMMS_MODE_PERIODIC, {"periodic_rate_hz": 0.0}),
    (mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, {"n_neighbours": -1}),
])
def test_trigger_for_mode_rejects_unknown_mode_and_bad_rate(mode, kw):
    with pytest.raises(ValueError):
        trigger_for_mode(mode, 0.0, **{**MODE_KW, **kw})
