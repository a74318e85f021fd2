"""Optical link budget (sitl.optical.link_budget): closed forms, calibration, Fig. 5."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl.optical import link_budget as lb
from sitl.optical.link_budget import OpticalLinkParams, WaterType

DEFAULT = OpticalLinkParams()
MAX_FRAME_BITS = DEFAULT.max_frame_bytes * lb.BITS_PER_BYTE


@pytest.mark.parametrize("half_angle_deg, order", [(10, 45.3), (20, 11.1), (30, 4.8), (60, 1.0)])
def test_lambertian_orders(half_angle_deg: float, order: float) -> None:
    m = lb.lambertian_order(math.radians(half_angle_deg))
    assert m == pytest.approx(order, abs=0.05)
    # The definition: the pattern is at half power at the half angle.
    assert math.cos(math.radians(half_angle_deg)) ** m == pytest.approx(0.5)


def test_lambertian_order_rejects_bad_angles() -> None:
    for bad in (0.0, -0.1, math.pi / 2, math.nan):
        with pytest.raises(ValueError):
            lb.lambertian_order(bad)


def test_boresight_level_is_inverse_square_times_beer_lambert() -> None:
    p = DEFAULT
    m = lb.lambertian_order(p.led_half_power_angle_rad)
    for water in WaterType:
        pw = replace(p, water=water)
        c = lb.EXTINCTION_1_M[water]
        for d in (0.5, 1.0, 1.7, 2.0, 2.9):
            expected = (pw.led_power_W * pw.tx_optics_efficiency * pw.rx_optics_efficiency
                        * (m + 1) / (2 * math.pi * d * d) * pw.rx_aperture_m2 * math.exp(-c * d))
            assert lb.received_power_W(d, 0.0, 0.0, pw) == pytest.approx(expected, rel=1e-12)
        # Ratio between two ranges: (d1/d2)^2 exp(-c (d2 - d1)), whatever the other factors.
        ratio = lb.received_power_W(2.0, 0.0, 0.0, pw) / lb.received_power_W(1.0, 0.0, 0.0, pw)
        assert ratio == pytest.approx(0.25 * math.exp(-c), rel=1e-12)


def test_water_table_from_the_facts() -> None:
    assert {w.value: c for w, c in lb.EXTINCTION_1_M.items()} == {
        "pure_sea": 0.056, "clear_ocean": 0.151, "coastal": 0.305, "turbid_harbour": 2.17}
    assert OpticalLinkParams(water="turbid_harbour").extinction_1_m == 2.17


def test_misalignment_shape_is_cos_m_for_the_transmitter_and_cos_for_the_receiver() -> None:
    p = DEFAULT
    m = p.lambertian_order
    p0 = lb.received_power_W(1.5, 0.0, 0.0, p)
    for deg in np.linspace(-40.0, 40.0, 33):
        phi = math.radians(deg)
        assert lb.received_power_W(1.5, phi, 0.0, p) == pytest.approx(p0 * math.cos(phi) ** m,
                                                                      rel=1e-12)
    for psi in np.linspace(-0.99, 0.99, 15) * p.rx_fov_half_angle_rad:
        assert lb.received_power_W(1.5, 0.0, psi, p) == pytest.approx(p0 * math.cos(psi), rel=1e-12)
    # The shape does not depend on the range.
    phi = math.radians(7.0)
    shapes = [lb.received_power_W(d, phi, 0.0, p) / lb.received_power_W(d, 0.0, 0.0, p)
              for d in (0.5, 1.0, 2.0)]
    assert shapes == pytest.approx([shapes[0]] * 3, rel=1e-12)


def test_zero_outside_the_fov_behind_the_led_and_beyond_range() -> None:
    p = DEFAULT
    fov = p.rx_fov_half_angle_rad
    assert lb.received_power_W(1.0, 0.0, fov * 0.999, p) > 0.0
    assert lb.received_power_W(1.0, 0.0, fov * 1.001, p) == 0.0
    assert lb.received_power_W(1.0, 0.0, -fov * 1.001, p) == 0.0
    assert lb.received_power_W(1.0, math.pi / 2, 0.0, p) == 0.0
    assert lb.received_power_W(1.0, math.pi, 0.0, p) == 0.0
    assert lb.received_power_W(p.max_range_m, 0.0, 0.0, p) > 0.0
    assert lb.received_power_W(p.max_range_m * 1.001, 0.0, 0.0, p) == 0.0
    # Angles are taken modulo a turn.
    assert lb.received_power_W(1.0, 2 * math.pi + 0.05, 0.0, p) == pytest.approx(
        lb.received_power_W(1.0, 0.05, 0.0, p))


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError):
        lb.received_power_W(-1.0, 0.0, 0.0, DEFAULT)
    with pytest.raises(ValueError):
        lb.received_power_W(1.0, math.nan, 0.0, DEFAULT)
    with pytest.raises(ValueError):
        lb.frame_error_rate(1e-3, -1)
    with pytest.raises(ValueError):
        lb.snr(-1e-9, DEFAULT)
    for bad in ({"rx_aperture_m2": 0.0}, {"tx_optics_efficiency": 1.5}, {"water": "mud"},
                {"rx_fov_half_angle_rad": 2.0}, {"calibration_range_m": 10.0},
                {"max_frame_bytes": 0}, {"led_power_W": -1.0}, {"bit_rate_bps": math.inf}):
        with pytest.raises(ValueError):
            OpticalLinkParams(**bad)


def test_noise_variance_and_snr_closed_form() -> None:
    p = DEFAULT
    power_W = 3e-7
    i_A = p.responsivity_A_W * power_W
    b_hz = p.bit_rate_bps
    f = 10 ** (p.amp_noise_figure_db / 10)
    sigma2 = (2 * lb.ELEMENTARY_CHARGE_C * b_hz * (i_A + p.background_current_A + p.dark_current_A)
              + 4 * lb.BOLTZMANN_J_K * p.temperature_K * b_hz * f / p.load_resistance_ohm)
    assert lb.noise_variance_A2(i_A, p) == pytest.approx(sigma2, rel=1e-12)
    assert lb.snr(power_W, p) == pytest.approx(i_A ** 2 / sigma2, rel=1e-12)
    # Interference lowers the SNR.
    assert lb.snr(power_W, p, 1e-7) < lb.snr(power_W, p)


def test_ook_ber_and_its_inverse() -> None:
    # BER = Q(sqrt(SNR)/2): an SNR of 19.56 dB gives 1e-6 (facts: "about 19.5 dB").
    assert 10 * math.log10(lb.snr_for_ber(1e-6)) == pytest.approx(19.56, abs=0.01)
    for ber in (1e-9, 1e-6, 1e-3, 0.1):
        assert lb.bit_error_rate(lb.snr_for_ber(ber)) == pytest.approx(ber, rel=1e-9)
    assert lb.bit_error_rate(0.0) == 0.5
    # Q(x) with x = sqrt(SNR)/2 = 3: 1.3499e-3.
    assert lb.bit_error_rate(36.0) == pytest.approx(1.3499e-3, rel=1e-4)


def test_frame_error_rate() -> None:
    assert lb.frame_error_rate(1e-6, 2240) == pytest.approx(1 - (1 - 1e-6) ** 2240, rel=1e-12)
    assert lb.frame_error_rate(1e-20, 2240) == pytest.approx(2240e-20, rel=1e-9)
    assert lb.frame_error_rate(0.5, 0) == 0.0
    assert lb.frame_error_rate(1.0, 8) == 1.0


def test_defaults_close_at_two_metres_and_not_further() -> None:
    p = DEFAULT
    assert p.calibration_range_m == 2.0
    assert lb.closing_range_m(p) == pytest.approx(2.0, abs=1e-9)
    ber_2m = lb.bit_error_rate(lb.snr(lb.received_power_W(2.0, 0.0, 0.0, p), p))
    assert ber_2m == pytest.approx(p.calibration_ber, rel=1e-6)
    fer_2m = lb.frame_error_rate(ber_2m, MAX_FRAME_BITS)
    assert fer_2m < 0.01          # the largest frame gets through 99 % of the time
    ber_25 = lb.bit_error_rate(lb.snr(lb.received_power_W(2.5, 0.0, 0.0, p), p))
    assert lb.frame_error_rate(ber_25, MAX_FRAME_BITS) > 0.95
    ber_15 = lb.bit_error_rate(lb.snr(lb.received_power_W(1.5, 0.0, 0.0, p), p))
    assert lb.frame_error_rate(ber_15, MAX_FRAME_BITS) < 1e-9


def test_led_power_is_derived_from_the_target_reproducibly() -> None:
    p = DEFAULT
    gain = lb.channel_gain(2.0, 0.0, 0.0, p)
    assert p.led_power_W == pytest.approx(lb.sensitivity_power_W(p) / gain, rel=1e-12)
    assert p.led_power_W == OpticalLinkParams().led_power_W
    # A plausible LED: between 0.1 W and 1 W of light.
    assert 0.1 < p.led_power_W < 1.0
    # Re-calibrating for another water keeps the 2 m closing range ...
    clear = OpticalLinkParams(water=WaterType.CLEAR_OCEAN)
    assert lb.closing_range_m(clear) == pytest.approx(2.0, abs=1e-9)
    assert clear.led_power_W < p.led_power_W
    # ... fixing the hardware instead makes turbid water shorten it.
    turbid_same_led = replace(p, water=WaterType.TURBID_HARBOUR)
    assert turbid_same_led.led_power_W == p.led_power_W
    assert lb.closing_range_m(turbid_same_led) < 1.5


def test_sensitivity_solves_the_snr_equation() -> None:
    p = DEFAULT
    s_W = lb.sensitivity_power_W(p)
    assert lb.snr(s_W, p) == pytest.approx(lb.snr_for_ber(p.calibration_ber), rel=1e-9)
    assert lb.power_dbm(s_W) == pytest.approx(-36.6, abs=0.1)


def test_fig5_curve_narrows_with_range() -> None:
    data = lb.fig5_data()
    assert data.ranges_m == (1.0, 2.0)
    near, far = data.tx_only_power_W
    assert np.all(near >= far)
    assert np.argmax(near) == np.argmax(far) == len(data.misalignment_rad) // 2
    # Closed form of the usable width at 1 m: acos((P_th / P_0)^(1/m)).
    p = DEFAULT
    p0 = lb.received_power_W(1.0, 0.0, 0.0, p)
    expected = math.acos((data.threshold_W / p0) ** (1 / p.lambertian_order))
    assert data.usable_tx_only_rad[0] == pytest.approx(expected, rel=1e-12)
    assert math.degrees(data.usable_tx_only_rad[0]) > 10.0
    assert data.usable_tx_only_rad[1] < math.radians(0.5)     # just closes at 2 m
    assert data.usable_both_heads_rad[0] > data.usable_both_heads_rad[1]
    # The table agrees with the widths: above threshold exactly inside them.
    above = data.misalignment_rad[near >= data.threshold_W]
    assert max(abs(above)) <= data.usable_tx_only_rad[0]
    text = lb.format_fig5(data)
    assert "usable misalignment at 1 m" in text and "usable misalignment at 2 m" in text


def test_cli_prints_fig5(capsys: pytest.CaptureFixture[str]) -> None:
    assert lb.main(["--fig5"]) == 0
    out = capsys.readouterr().out
    assert "tx_1m_dBm" in out and "tx_2m_dBm" in out
    assert len([line for line in out.splitlines() if not line.startswith("#")]) == 62
    assert lb.main(["--calibration"]) == 0
    assert "closing range: 2.000 m" in capsys.readouterr().out
