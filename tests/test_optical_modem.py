"""The vehicle's optical modem (sitl.devices.optical_modem): frames in and out, photodiode readings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.devices.optical_modem import OpticalModem, OpticalModemParams, power_dbm
from sitl.optical.medium import OpticalMedium, OpticalParams

STEP_US = 10_000
PARAMS = OpticalParams()
MAX_FRAME_BYTES = PARAMS.link.max_frame_bytes
QUIET = OpticalModemParams(power_noise_db=0.0)
FACING_RANGE_M = 1.5


def facing(range_m: float = FACING_RANGE_M):
    """Two heads on the north axis pointing at each other."""
    return np.array([[0.0, 0.0], [range_m, 0.0]]), np.array([0.0, math.pi])


def make(params: OpticalModemParams = QUIET, seed: int = 1):
    medium = OpticalMedium(2, PARAMS, np.random.default_rng(seed))
    rngs = np.random.default_rng(seed + 1).spawn(2)
    return medium, [OpticalModem(i, medium, params, rngs[i]) for i in range(2)]


def run(medium, modems, start_us: int, end_us: int, positions, axes) -> None:
    for t_us in range(start_us, end_us, STEP_US):
        for d in medium.advance(t_us, positions, axes):
            modems[d.receiver].deliver(d)
        for m in modems:
            m.step(t_us)


def test_frames_cross_the_water_with_their_reception_time() -> None:
    medium, modems = make()
    positions, axes = facing()
    assert modems[0].submit(b"hello", 0)
    assert modems[0].submit(b"world" * 10, 0)
    assert modems[0].status.queue_len == 2
    run(medium, modems, 0, 5 * STEP_US, positions, axes)
    got = modems[1].take_received()
    first_end_us = medium.airtime_us(5)
    assert got == [(b"hello", first_end_us), (b"world" * 10, first_end_us + medium.airtime_us(50))]
    assert modems[1].take_received() == []
    assert modems[0].take_received() == []           # a head does not hear itself
    assert modems[0].status.sent == 2 and modems[1].status.received == 2
    assert modems[0].status.queue_len == 0


def test_bad_frames_are_refused_and_counted_never_raised() -> None:
    medium, modems = make()
    assert not modems[0].submit(b"", 0)
    assert not modems[0].submit("text", 0)                        # type: ignore[arg-type]
    assert not modems[0].submit(b"x", 1.5)                        # type: ignore[arg-type]
    assert not modems[0].submit(b"x" * (MAX_FRAME_BYTES + 1), 0)
    for _ in range(PARAMS.tx_queue_frames):
        assert modems[0].submit(b"x" * MAX_FRAME_BYTES, 0)
    assert not modems[0].submit(b"x", 0)
    st = modems[0].status
    assert (st.drops_invalid, st.drops_too_long, st.drops_queue_full) == (3, 1, 1)
    assert st.dropped == 5 and st.sent == PARAMS.tx_queue_frames


def test_receive_buffer_overflow_is_counted() -> None:
    medium, modems = make(OpticalModemParams(power_noise_db=0.0, rx_buffer_frames=2))
    positions, axes = facing()
    for k in range(4):
        modems[0].submit(bytes([k + 1]), 0)
    run(medium, modems, 0, 3 * STEP_US, positions, axes)
    assert [p for p, _ in modems[1].take_received()] == [b"\x01", b"\x02"]
    assert modems[1].status.drops_rx_overflow == 2


def test_photodiode_reports_at_its_rate_what_reaches_the_detector() -> None:
    medium, modems = make()
    positions, axes = facing()
    end_us = 1_000_000
    run(medium, modems, 0, end_us, positions, axes)
    readings = modems[1].take_power_readings()
    period_us = round(1e6 / QUIET.power_report_rate_hz)
    assert [t for t, _ in readings] == list(range(0, end_us, period_us))
    floor_W = 1e-3 * 10 ** (QUIET.power_floor_dbm / 10)
    expected = power_dbm(medium.received_power_W(1) + floor_W)
    assert readings[-1][1] == pytest.approx(expected, abs=QUIET.power_resolution_db / 2)
    steps = [v / QUIET.power_resolution_db for _, v in readings]
    assert all(abs(s - round(s)) < 1e-6 for s in steps)            # quantised


def test_dark_saturated_and_noisy_readings() -> None:
    medium, modems = make()
    positions, _ = facing()
    away = np.array([math.pi, 0.0])                                 # both heads look away
    run(medium, modems, 0, 2 * STEP_US, positions, away)
    assert {v for _, v in modems[1].take_power_readings()} == {QUIET.power_floor_dbm}
    low_ceiling = OpticalModemParams(power_noise_db=0.0, power_saturation_dbm=-50.0)
    medium, modems = make(low_ceiling)
    run(medium, modems, 0, 2 * STEP_US, *facing())
    assert {v for _, v in modems[1].take_power_readings()} == {-50.0}

    noisy = OpticalModemParams(power_noise_db=1.0)

    def readings(seed: int) -> list[float]:
        medium, modems = make(noisy, seed)
        run(medium, modems, 0, 1_000_000, *facing())
        return [v for _, v in modems[1].take_power_readings()]

    a, b, c = readings(3), readings(3), readings(4)
    assert a == b and a != c
    assert np.std(a) == pytest.approx(noisy.power_noise_db, rel=0.5)


@pytest.mark.parametrize("kwargs, key", [
    ({"rx_buffer_frames": 0}, "rx_buffer_frames"),
    ({"power_report_rate_hz": 0.0}, "power_report_rate_hz"),
    ({"power_noise_db": -0.1}, "power_noise_db"),
    ({"power_resolution_db": 0.0}, "power_resolution_db"),
    ({"power_floor_dbm": math.inf}, "power_floor_dbm"),
    ({"power_saturation_dbm": -70.0}, "power_saturation_dbm"),
])
def test_bad_parameters_are_refused_by_name(kwargs, key) -> None:
    with pytest.raises(ValueError, match=key):
        OpticalModemParams(**kwargs)
