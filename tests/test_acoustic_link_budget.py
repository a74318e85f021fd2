"""Acoustic link budget (sitl.acoustic.link_budget): Thorp, spreading, noise, SNR, FER."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl.acoustic import link_budget as lb
from sitl.acoustic.link_budget import ErrorModel, LinkBudgetParams

FRAME_BITS = 20 * 8          # a ~20-byte MAVLink 2 frame
DEFAULT = LinkBudgetParams()


def test_thorp_known_values() -> None:
    # 10 kHz: 0.1089 + 1.0476 + 0.0275 + 0.003 = 1.187 dB/km ("about 1.2 dB/km").
    assert lb.thorp_absorption_db_per_km(10.0) == pytest.approx(1.187, abs=1e-3)
    # 1 kHz: ~0.07 dB/km; 25 kHz: ~6.1 dB/km.
    assert lb.thorp_absorption_db_per_km(1.0) == pytest.approx(0.069, abs=1e-3)
    assert lb.thorp_absorption_db_per_km(25.0) == pytest.approx(6.105, abs=1e-3)


def test_thorp_increases_with_frequency_and_rejects_bad_input() -> None:
    values = [lb.thorp_absorption_db_per_km(f) for f in np.linspace(0.1, 100.0, 200)]
    assert all(np.diff(values) > 0.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            lb.thorp_absorption_db_per_km(bad)


def test_transmission_loss_spreading_plus_absorption() -> None:
    a_db_per_km = lb.thorp_absorption_db_per_km(25.0)
    assert lb.transmission_loss_db(1000.0, 25.0) == pytest.approx(45.0 + a_db_per_km)
    # Spherical spreading: 20 log10(d).
    assert lb.transmission_loss_db(100.0, 25.0, spreading_k=2.0) == pytest.approx(
        40.0 + 0.1 * a_db_per_km)


def test_transmission_loss_clamps_below_one_metre() -> None:
    at_1m = lb.transmission_loss_db(1.0, 25.0)
    assert at_1m == pytest.approx(lb.thorp_absorption_db_per_km(25.0) / 1000.0)
    assert lb.transmission_loss_db(0.0, 25.0) == at_1m
    assert lb.transmission_loss_db(0.3, 25.0) == at_1m
    with pytest.raises(ValueError):
        lb.transmission_loss_db(-1.0, 25.0)


def test_transmission_loss_monotone_in_range() -> None:
    losses = [lb.transmission_loss_db(d, 25.0) for d in np.linspace(1.0, 10_000.0, 500)]
    assert all(np.diff(losses) > 0.0)


def test_noise_limits_match_single_components() -> None:
    # At 1 Hz turbulence dominates: 17 - 30 log10(0.001) = 107 dB.
    assert lb.ambient_noise_psd_db(0.001) == pytest.approx(107.0, abs=0.1)
    # At 1 MHz thermal noise dominates: -15 + 20 log10(1000) = 45 dB.
    assert lb.ambient_noise_psd_db(1000.0) == pytest.approx(45.0, abs=0.1)


def test_noise_components_sum_as_powers() -> None:
    # At 25 kHz without wind, shipping (-7.6 dB), turbulence (-24.9), wind (33.6 at
    # w = 0) and thermal (13.0) add in power to 33.6 + small terms.
    total_db = lb.ambient_noise_psd_db(25.0, shipping=0.5, wind_m_s=0.0)
    wind_only_db = 50.0 + 20 * math.log10(25.0) - 40 * math.log10(25.4)
    thermal_db = -15.0 + 20 * math.log10(25.0)
    assert total_db > wind_only_db
    assert total_db == pytest.approx(
        10 * math.log10(10 ** (wind_only_db / 10) + 10 ** (thermal_db / 10)), abs=0.05)


def test_noise_rises_with_wind_and_shipping() -> None:
    assert lb.ambient_noise_psd_db(25.0, wind_m_s=10.0) > lb.ambient_noise_psd_db(
        25.0, wind_m_s=5.0) > lb.ambient_noise_psd_db(25.0, wind_m_s=0.0)
    # Shipping matters around 100 Hz.
    assert lb.ambient_noise_psd_db(0.1, shipping=1.0) > lb.ambient_noise_psd_db(
        0.1, shipping=0.0) + 5.0
    with pytest.raises(ValueError):
        lb.ambient_noise_psd_db(25.0, shipping=1.5)
    with pytest.raises(ValueError):
        lb.ambient_noise_psd_db(25.0, wind_m_s=-1.0)


def test_snr_is_source_level_minus_loss_minus_band_noise() -> None:
    expected = (DEFAULT.source_level_db - lb.transmission_loss_db(1000.0, DEFAULT.freq_khz)
                - lb.ambient_noise_psd_db(DEFAULT.freq_khz) - 10 * math.log10(1000.0))
    assert lb.snr_db(1000.0, DEFAULT) == pytest.approx(expected)
    louder = replace(DEFAULT, source_level_db=DEFAULT.source_level_db + 10.0)
    assert lb.snr_db(1000.0, louder) == pytest.approx(lb.snr_db(1000.0, DEFAULT) + 10.0)
    wider = replace(DEFAULT, bandwidth_khz=10 * DEFAULT.bandwidth_khz)
    assert lb.snr_db(1000.0, wider) == pytest.approx(lb.snr_db(1000.0, DEFAULT) - 10.0)


def test_snr_monotone_decreasing_in_range() -> None:
    snrs = [lb.snr_db(d, DEFAULT) for d in np.linspace(1.0, 10_000.0, 500)]
    assert all(np.diff(snrs) < 0.0)


def test_bfsk_ber_formula() -> None:
    # B / R = 2 (3.01 dB), so Eb/N0 = 10 (linear) at SNR = 10 dB - 3.01 dB.
    snr = 10.0 - 10 * math.log10(2.0)
    assert lb.bit_error_rate(snr, DEFAULT) == pytest.approx(0.5 * math.exp(-5.0))
    assert lb.bit_error_rate(-100.0, DEFAULT) == pytest.approx(0.5)


def test_fer_from_ber_and_bits() -> None:
    snr = 8.0
    ber = lb.bit_error_rate(snr, DEFAULT)
    assert lb.frame_error_rate(snr, FRAME_BITS, DEFAULT) == pytest.approx(
        1.0 - (1.0 - ber) ** FRAME_BITS)
    assert lb.frame_error_rate(snr, 0, DEFAULT) == 0.0
    fers = [lb.frame_error_rate(snr, n, DEFAULT) for n in (8, 80, 160, 512)]
    assert fers == sorted(fers) and fers[0] < fers[-1]
    with pytest.raises(ValueError):
        lb.frame_error_rate(snr, -1, DEFAULT)


def test_per_threshold_model_is_a_step() -> None:
    step = replace(DEFAULT, error_model=ErrorModel.PER_THRESHOLD)
    assert step.per_threshold_db == 8.0
    assert lb.frame_error_rate(8.0, FRAME_BITS, step) == 0.0
    assert lb.frame_error_rate(30.0, FRAME_BITS, step) == 0.0
    assert lb.frame_error_rate(7.99, FRAME_BITS, step) == 1.0


def test_default_link_ranges_like_unetstack() -> None:
    def fer(range_m: float, params: LinkBudgetParams = DEFAULT) -> float:
        return lb.frame_error_rate(lb.snr_db(range_m, params), FRAME_BITS, params)

    assert fer(100.0) < 1e-12                  # near-certain
    assert fer(1000.0) < 1e-6                  # still good at 1 km
    assert fer(2000.0) < 0.05
    assert fer(2500.0) > 0.5                   # failing beyond ~2-3 km
    assert fer(3000.0) > 0.999
    assert fer(5000.0) == pytest.approx(1.0)
    fers = [fer(d) for d in np.linspace(100.0, 5000.0, 200)]
    assert all(np.diff(fers) >= 0.0)
    # More wind, more noise, shorter range.
    windy = replace(DEFAULT, wind_speed_m_s=15.0)
    assert fer(2000.0, windy) > fer(2000.0)


@pytest.mark.parametrize("field, value", [
    ("freq_khz", 0.0), ("bandwidth_khz", -1.0), ("bit_rate_bps", 0.0),
    ("spreading_k", math.nan), ("source_level_db", math.inf), ("shipping_activity", 1.5),
    ("wind_speed_m_s", -0.1), ("error_model", "bfsk")])
def test_bad_parameters_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError):
        LinkBudgetParams(**{field: value})


def test_error_model_may_be_given_by_name() -> None:
    # Scenario files carry the model as a string.
    assert LinkBudgetParams(error_model="per_threshold").error_model is ErrorModel.PER_THRESHOLD
