"""Underwater optical line-of-sight link budget: Lambertian LED, Beer-Lambert water, PIN receiver.

Reads:   a range in metres, the two heads' pointing errors in rad, and an
         ``OpticalLinkParams``.
Writes:  nothing; pure functions of their arguments (and ``python -m
         sitl.optical.link_budget --fig5`` / ``--calibration`` print tables).
Params:  ``OpticalLinkParams``: LED power (W) and half-power angle (rad), transmit and
         receive optics efficiencies, water type (Beer-Lambert extinction, 1/m), receiver
         aperture (m^2) and field of view (rad), responsivity (A/W), background and dark
         currents (A), temperature (K), load resistance (ohm), amplifier noise figure (dB),
         bit rate (bit/s), noise bandwidth per bit rate, largest frame (bytes), hard range
         limit (m), and the calibration target (range m, BER).

Model (Kahn and Barry 1997; Arnon 2010; Zeng et al. 2017), horizontal plane, both heads at
the same depth:

- Received power, W:
      P_r = P_t eta_t eta_r (m + 1) / (2 pi d^2) cos^m(phi) A cos(psi) exp(-c d)
  for |psi| <= FOV, |phi| < pi/2 and d <= max_range_m, else 0. phi is the transmitter's
  pointing error (its beam axis against the line to the receiver), psi the receiver's.
  m = -ln 2 / ln cos(theta_half) is the Lambertian order of an LED of half-power angle
  theta_half. The receiver has a flat window and a baffle that sets its field of view and
  no concentrator, so its gain g(psi) is 1 inside the FOV: the receiver's pointing enters
  as cos(psi) and as the FOV cut. Ranges below ``FAR_FIELD_MIN_RANGE_M`` count as that
  range (the point-source formula diverges at d -> 0; hulls never get that close).
- Photocurrent I = R P_r. Noise variance, A^2:
      sigma^2 = 2 q (I + I_bg + I_dark) B + 4 k T B F / R_L  (+ interference, below)
  with B = bandwidth_per_bit_rate * bit rate (1: NRZ OOK) and F the noise factor.
  Light from other transmitters (``interference_power_W``) adds its shot noise and, being
  OOK with equiprobable bits, a variance (R P_int)^2 / 4 around its mean, which an adaptive
  decision threshold removes.
- SNR = I^2 / sigma^2; OOK BER = Q(sqrt(SNR) / 2); a BER of 1e-6 needs SNR = 19.56 dB.
  Frame error rate FER = 1 - (1 - BER)^bits.

Calibration of the defaults (the modem the paper cites has no datasheet): a 10 degree LED
(m = 45.3) behind 0.8-efficient optics, coastal water (c = 0.305 1/m), a 1 mm^2 PIN
photodiode (0.25 A/W) behind a 0.7-efficient window and filter with a 6 degree field of
view (half angle), 1 kOhm load, 3 dB amplifier, 1 Mbit/s. These make the receiver thermal-noise limited
with a sensitivity of -36.6 dBm for BER 1e-6. The LED power is not a free number: it is
DERIVED (``calibrated_led_power_W``) so that the boresight BER at ``calibration_range_m``
= 2 m (the paper's range) is exactly ``calibration_ber`` = 1e-6, i.e. a 280-byte frame
(the largest MAVLink 2 frame) gets through with probability 99.8 %. That gives P_t = 0.39 W,
a plausible blue LED. The link "closes" at a range when its boresight BER <= the calibration
BER, so the defaults close up to 2 m and no further: at 2.2 m the FER of a 280-byte frame
is ~22 %, at 2.5 m ~100 %. Giving ``led_power_W`` explicitly fixes the hardware instead (then
a murkier water shortens the closing range).

Fig. 5 of the paper (``fig5_data``): the shape of the power-vs-misalignment curve is
cos^m, the same at every range; its level falls as exp(-c d)/d^2, so against the fixed
receiver threshold the usable misalignment shrinks with range (+-15.5 degrees of
transmitter error at 1 m, 0 at 2 m).
"""

from __future__ import annotations

import argparse
import enum
import math
import sys
from dataclasses import dataclass

import numpy as np
from scipy.special import erfcinv

# --- physical constants (CODATA 2018, exact in SI) ---
ELEMENTARY_CHARGE_C = 1.602176634e-19
BOLTZMANN_J_K = 1.380649e-23

BITS_PER_BYTE = 8
W_PER_MW = 1e-3
DB_PER_DECADE_POWER = 10.0
_LN2 = math.log(2.0)
_SQRT2 = math.sqrt(2.0)
#: OOK: the decision statistic is sqrt(SNR) / 2 standard deviations from the threshold.
_OOK_Q_ARG_PER_SQRT_SNR = 0.5
#: Variance of an equiprobable on-off interferer around its mean, per (peak current)^2.
_OOK_INTERFERENCE_VARIANCE_PER_I2 = 0.25
#: Below this range the point-source formula is not used (it diverges at d -> 0).
FAR_FIELD_MIN_RANGE_M = 0.1


class WaterType(enum.StrEnum):
    """Jerlov-style water classes with their Beer-Lambert extinction coefficient."""

    PURE_SEA = "pure_sea"
    CLEAR_OCEAN = "clear_ocean"
    COASTAL = "coastal"
    TURBID_HARBOUR = "turbid_harbour"


#: Beam extinction (absorption + scattering) c in 1/m, blue-green light (Mobley 1994 as
#: quoted by Arnon 2010 and Zeng et al. 2017).
EXTINCTION_1_M: dict[WaterType, float] = {
    WaterType.PURE_SEA: 0.056,
    WaterType.CLEAR_OCEAN: 0.151,
    WaterType.COASTAL: 0.305,
    WaterType.TURBID_HARBOUR: 2.17,
}

# --- defaults (see the module docstring for the calibration) ---
DEFAULT_LED_HALF_POWER_ANGLE_RAD = math.radians(10.0)
DEFAULT_TX_OPTICS_EFFICIENCY = 0.8      # collimating lens and window
DEFAULT_RX_OPTICS_EFFICIENCY = 0.7      # window and blue-green filter
DEFAULT_WATER = WaterType.COASTAL       # MEDUSA's trials are coastal
DEFAULT_RX_APERTURE_M2 = 1e-6           # a 1 mm^2 PIN photodiode, no concentrator
#: Narrower than the LED's beam on purpose: the receiver's own pointing shows in its power
#: only through the FOV cut (cos(psi) is nearly flat), so a head that sees its partner's
#: light knows it points within the FOV; with a FOV inside the usable transmitter cone at
#: the working range (+-9 deg at 1.5 m), that head's light then reaches its partner too,
#: which lets the pair's sweeps (autopilot.control.alignment) converge.
DEFAULT_RX_FOV_HALF_ANGLE_RAD = math.radians(6.0)
DEFAULT_RESPONSIVITY_A_W = 0.25         # silicon PIN at 450-480 nm
DEFAULT_BACKGROUND_CURRENT_A = 1e-7     # daylight through the filter at a few metres depth
DEFAULT_DARK_CURRENT_A = 1e-9
DEFAULT_TEMPERATURE_K = 298.15
DEFAULT_LOAD_RESISTANCE_OHM = 1000.0
DEFAULT_AMP_NOISE_FIGURE_DB = 3.0
DEFAULT_BIT_RATE_BPS = 1e6              # AquaOptical-class modem
DEFAULT_BANDWIDTH_PER_BIT_RATE = 1.0    # NRZ OOK: noise bandwidth = bit rate
DEFAULT_MAX_FRAME_BYTES = 280           # largest MAVLink 2 frame (signed)
DEFAULT_MAX_RANGE_M = 3.0               # no link beyond; the calibrated one is dead by 2.5 m
CALIBRATION_RANGE_M = 2.0               # the paper's optical range
CALIBRATION_BER = 1e-6

# --- Fig. 5 ---
FIG5_RANGES_M = (1.0, 2.0)
FIG5_MAX_MISALIGNMENT_RAD = math.radians(30.0)
FIG5_STEP_RAD = math.radians(1.0)
_BISECTION_STEPS = 200


@dataclass(frozen=True)
class OpticalLinkParams:
    """One optical head pair's physical layer (both directions alike), SI units in names.

    ``led_power_W`` None (the default) means "derive it so that the boresight BER at
    ``calibration_range_m`` equals ``calibration_ber``"; after construction it always holds
    a number, so ``dataclasses.replace`` keeps the hardware and pass ``led_power_W=None``
    to re-calibrate.
    """

    led_power_W: float | None = None               # optical power of the LED while on
    led_half_power_angle_rad: float = DEFAULT_LED_HALF_POWER_ANGLE_RAD
    tx_optics_efficiency: float = DEFAULT_TX_OPTICS_EFFICIENCY   # eta_t, 0..1
    rx_optics_efficiency: float = DEFAULT_RX_OPTICS_EFFICIENCY   # eta_r, 0..1
    water: WaterType = DEFAULT_WATER
    rx_aperture_m2: float = DEFAULT_RX_APERTURE_M2               # detector area A
    rx_fov_half_angle_rad: float = DEFAULT_RX_FOV_HALF_ANGLE_RAD
    responsivity_A_W: float = DEFAULT_RESPONSIVITY_A_W
    background_current_A: float = DEFAULT_BACKGROUND_CURRENT_A
    dark_current_A: float = DEFAULT_DARK_CURRENT_A
    temperature_K: float = DEFAULT_TEMPERATURE_K
    load_resistance_ohm: float = DEFAULT_LOAD_RESISTANCE_OHM
    amp_noise_figure_db: float = DEFAULT_AMP_NOISE_FIGURE_DB
    bit_rate_bps: float = DEFAULT_BIT_RATE_BPS
    bandwidth_per_bit_rate: float = DEFAULT_BANDWIDTH_PER_BIT_RATE  # Hz per bit/s
    max_frame_bytes: int = DEFAULT_MAX_FRAME_BYTES
    max_range_m: float = DEFAULT_MAX_RANGE_M
    calibration_range_m: float = CALIBRATION_RANGE_M
    calibration_ber: float = CALIBRATION_BER

    def __post_init__(self) -> None:
        # Scenario files give the water by name; the dataclass is frozen, hence setattr.
        object.__setattr__(self, "water", WaterType(self.water))
        _validate(self)
        if self.led_power_W is None:
            object.__setattr__(self, "led_power_W", calibrated_led_power_W(
                self, self.calibration_range_m, self.calibration_ber))

    @property
    def lambertian_order(self) -> float:
        """m of the LED's cos^m pattern."""
        return lambertian_order(self.led_half_power_angle_rad)

    @property
    def extinction_1_m(self) -> float:
        """Beer-Lambert extinction c of the water, 1/m."""
        return EXTINCTION_1_M[self.water]

    @property
    def noise_bandwidth_hz(self) -> float:
        return self.bandwidth_per_bit_rate * self.bit_rate_bps

    @property
    def amp_noise_factor(self) -> float:
        """F, the amplifier noise figure as a power ratio (>= 1)."""
        return 10.0 ** (self.amp_noise_figure_db / DB_PER_DECADE_POWER)


def _validate(p: OpticalLinkParams) -> None:
    def number(name: str) -> float:
        value = getattr(p, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ValueError(f"OpticalLinkParams.{name} must be a finite number, got {value!r}")
        return float(value)

    for name in ("rx_aperture_m2", "responsivity_A_W", "temperature_K",
                 "load_resistance_ohm", "bit_rate_bps", "bandwidth_per_bit_rate",
                 "max_range_m", "calibration_range_m"):
        if number(name) <= 0.0:
            raise ValueError(f"OpticalLinkParams.{name} must be > 0, got {getattr(p, name)!r}")
    for name in ("background_current_A", "dark_current_A", "amp_noise_figure_db"):
        if number(name) < 0.0:
            raise ValueError(f"OpticalLinkParams.{name} must be >= 0, got {getattr(p, name)!r}")
    for name in ("tx_optics_efficiency", "rx_optics_efficiency"):
        if not 0.0 < number(name) <= 1.0:
            raise ValueError(f"OpticalLinkParams.{name} must be in (0, 1], got {getattr(p, name)!r}")
    for name in ("led_half_power_angle_rad", "rx_fov_half_angle_rad"):
        if not 0.0 < number(name) < 0.5 * math.pi:
            raise ValueError(f"OpticalLinkParams.{name} must be in (0, pi/2), got {getattr(p, name)!r}")
    if not 0.0 < number("calibration_ber") < 0.5:
        raise ValueError(f"OpticalLinkParams.calibration_ber must be in (0, 0.5), "
                         f"got {p.calibration_ber!r}")
    if p.calibration_range_m > p.max_range_m:
        raise ValueError("OpticalLinkParams.calibration_range_m must be <= max_range_m")
    if isinstance(p.max_frame_bytes, bool) or not isinstance(p.max_frame_bytes, int) \
            or p.max_frame_bytes < 1:
        raise ValueError(f"OpticalLinkParams.max_frame_bytes must be an int >= 1, "
                         f"got {p.max_frame_bytes!r}")
    if p.led_power_W is not None and number("led_power_W") <= 0.0:
        raise ValueError(f"OpticalLinkParams.led_power_W must be > 0 or None, got {p.led_power_W!r}")


def _check_finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def lambertian_order(half_power_angle_rad: float) -> float:
    """m = -ln 2 / ln cos(theta_half): 45.3, 11.1, 4.8, 1.0 for 10, 20, 30, 60 degrees."""
    theta = _check_finite("half_power_angle_rad", half_power_angle_rad)
    if not 0.0 < theta < 0.5 * math.pi:
        raise ValueError(f"half_power_angle_rad must be in (0, pi/2), got {theta!r}")
    return -_LN2 / math.log(math.cos(theta))


def channel_gain(range_m: float, tx_pointing_error_rad: float, rx_pointing_error_rad: float,
                 params: OpticalLinkParams) -> float:
    """P_r / P_t (dimensionless): everything of the link equation but the LED power."""
    d_m = _check_finite("range_m", range_m)
    phi = abs(math.remainder(_check_finite("tx_pointing_error_rad", tx_pointing_error_rad),
                             2.0 * math.pi))
    psi = abs(math.remainder(_check_finite("rx_pointing_error_rad", rx_pointing_error_rad),
                             2.0 * math.pi))
    if d_m < 0.0:
        raise ValueError(f"range_m must be >= 0, got {range_m!r}")
    if d_m > params.max_range_m or psi > params.rx_fov_half_angle_rad or phi >= 0.5 * math.pi:
        return 0.0
    d_m = max(d_m, FAR_FIELD_MIN_RANGE_M)
    m = params.lambertian_order
    return (params.tx_optics_efficiency * params.rx_optics_efficiency
            * (m + 1.0) / (2.0 * math.pi * d_m * d_m) * math.cos(phi) ** m
            * params.rx_aperture_m2 * math.cos(psi) * math.exp(-params.extinction_1_m * d_m))


def received_power_W(range_m: float, tx_pointing_error_rad: float,
                     rx_pointing_error_rad: float, params: OpticalLinkParams) -> float:
    """Optical power on the detector, W (0 outside the FOV, behind the LED, beyond range)."""
    return params.led_power_W * channel_gain(range_m, tx_pointing_error_rad,
                                             rx_pointing_error_rad, params)


def photocurrent_A(power_W: float, params: OpticalLinkParams) -> float:
    return params.responsivity_A_W * power_W


def noise_variance_A2(signal_current_A: float, params: OpticalLinkParams,
                      interference_current_A: float = 0.0) -> float:
    """Shot (signal, interference, background, dark) plus thermal noise, A^2."""
    b_hz = params.noise_bandwidth_hz
    shot = 2.0 * ELEMENTARY_CHARGE_C * b_hz * (
        signal_current_A + interference_current_A + params.background_current_A
        + params.dark_current_A)
    thermal = (4.0 * BOLTZMANN_J_K * params.temperature_K * b_hz * params.amp_noise_factor
               / params.load_resistance_ohm)
    return shot + thermal + _OOK_INTERFERENCE_VARIANCE_PER_I2 * interference_current_A ** 2


def snr(power_W: float, params: OpticalLinkParams, interference_power_W: float = 0.0) -> float:
    """Electrical SNR I^2 / sigma^2 (linear) at a received power; 0 with no light."""
    if not (power_W >= 0.0 and interference_power_W >= 0.0):
        raise ValueError("received powers must be >= 0")
    i_a = photocurrent_A(power_W, params)
    i_int = photocurrent_A(interference_power_W, params)
    return i_a * i_a / noise_variance_A2(i_a, params, i_int)


def snr_db(power_W: float, params: OpticalLinkParams,
           interference_power_W: float = 0.0) -> float:
    value = snr(power_W, params, interference_power_W)
    return DB_PER_DECADE_POWER * math.log10(value) if value > 0.0 else -math.inf


def bit_error_rate(snr_linear: float) -> float:
    """OOK: BER = Q(sqrt(SNR) / 2) = erfc(sqrt(SNR) / (2 sqrt 2)) / 2; 0.5 with no signal."""
    if not snr_linear >= 0.0:
        raise ValueError(f"snr must be >= 0, got {snr_linear!r}")
    return 0.5 * math.erfc(_OOK_Q_ARG_PER_SQRT_SNR * math.sqrt(snr_linear) / _SQRT2)


def snr_for_ber(ber: float) -> float:
    """The linear SNR at which OOK has bit error rate ``ber`` (inverse of bit_error_rate)."""
    if not 0.0 < ber < 0.5:
        raise ValueError(f"ber must be in (0, 0.5), got {ber!r}")
    q_arg = _SQRT2 * float(erfcinv(2.0 * ber))
    return (q_arg / _OOK_Q_ARG_PER_SQRT_SNR) ** 2


def frame_error_rate(ber: float, n_bits: int) -> float:
    """1 - (1 - BER)^n_bits, without the cancellation that loses tiny FERs."""
    if isinstance(n_bits, bool) or not isinstance(n_bits, int) or n_bits < 0:
        raise ValueError(f"n_bits must be an int >= 0, got {n_bits!r}")
    if not 0.0 <= ber <= 1.0:
        raise ValueError(f"ber must be in [0, 1], got {ber!r}")
    if ber == 1.0:
        return 1.0 if n_bits else 0.0
    return -math.expm1(n_bits * math.log1p(-ber))


def sensitivity_power_W(params: OpticalLinkParams, target_ber: float | None = None) -> float:
    """The received power at which the BER is ``target_ber`` (default: the calibration BER).

    SNR_req = I^2 / (a I + b) with a = 2 q B, b = 2 q B (I_bg + I_dark) + thermal, so
    I = (SNR_req a + sqrt((SNR_req a)^2 + 4 SNR_req b)) / 2.
    """
    ber = params.calibration_ber if target_ber is None else target_ber
    required = snr_for_ber(ber)
    a = 2.0 * ELEMENTARY_CHARGE_C * params.noise_bandwidth_hz
    b = noise_variance_A2(0.0, params)
    current_A = 0.5 * (required * a + math.sqrt((required * a) ** 2 + 4.0 * required * b))
    return current_A / params.responsivity_A_W


def calibrated_led_power_W(params: OpticalLinkParams, range_m: float, target_ber: float) -> float:
    """LED power that makes the boresight BER at ``range_m`` exactly ``target_ber``."""
    gain = channel_gain(range_m, 0.0, 0.0, params)
    if gain <= 0.0:
        raise ValueError(f"no link at {range_m} m to calibrate (beyond max_range_m?)")
    return sensitivity_power_W(params, target_ber) / gain


def closing_range_m(params: OpticalLinkParams, target_ber: float | None = None) -> float:
    """Longest boresight range at which BER <= target (default: the calibration BER).

    Boresight power falls monotonically with range, so a bisection on [min, max_range_m]
    finds it; the result is capped at max_range_m.
    """
    threshold_W = sensitivity_power_W(params, target_ber)
    lo, hi = FAR_FIELD_MIN_RANGE_M, params.max_range_m
    if received_power_W(hi, 0.0, 0.0, params) >= threshold_W:
        return hi
    if received_power_W(lo, 0.0, 0.0, params) < threshold_W:
        return 0.0
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if received_power_W(mid, 0.0, 0.0, params) >= threshold_W:
            lo = mid
        else:
            hi = mid
    return lo


def usable_misalignment_rad(range_m: float, params: OpticalLinkParams, both_heads: bool,
                            threshold_W: float | None = None) -> float:
    """Largest misalignment keeping P_r >= threshold (default: the sensitivity); 0 if none.

    ``both_heads`` False: the transmitter is off by the angle and the receiver on
    boresight (closed form acos((P_th / P_0)^(1/m))); True: both heads off by it.
    """
    th_W = sensitivity_power_W(params) if threshold_W is None else threshold_W
    p0_W = received_power_W(range_m, 0.0, 0.0, params)
    if p0_W < th_W or p0_W <= 0.0:
        return 0.0
    if not both_heads:
        return math.acos((th_W / p0_W) ** (1.0 / params.lambertian_order))
    lo, hi = 0.0, params.rx_fov_half_angle_rad
    if received_power_W(range_m, hi, hi, params) >= th_W:
        return hi
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if received_power_W(range_m, mid, mid, params) >= th_W:
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class Fig5Data:
    """Received power against misalignment at several ranges (the paper's Fig. 5).

    Power arrays are (len(ranges_m), len(misalignment_rad)), in W.
    """

    ranges_m: tuple[float, ...]
    misalignment_rad: np.ndarray
    tx_only_power_W: np.ndarray        # transmitter off by the angle, receiver on boresight
    both_heads_power_W: np.ndarray     # both heads off by the angle
    threshold_W: float                 # receiver sensitivity at the calibration BER
    usable_tx_only_rad: tuple[float, ...]
    usable_both_heads_rad: tuple[float, ...]


def fig5_data(params: OpticalLinkParams | None = None,
              ranges_m: tuple[float, ...] = FIG5_RANGES_M,
              misalignment_rad: np.ndarray | None = None) -> Fig5Data:
    """The arrays of Fig. 5 (default: 1 m and 2 m, -30..30 degrees by 1 degree)."""
    p = OpticalLinkParams() if params is None else params
    if misalignment_rad is None:
        n_side = round(FIG5_MAX_MISALIGNMENT_RAD / FIG5_STEP_RAD)
        misalignment_rad = np.arange(-n_side, n_side + 1) * FIG5_STEP_RAD
    angles = np.asarray(misalignment_rad, dtype=float)
    tx_only = np.array([[received_power_W(d, a, 0.0, p) for a in angles] for d in ranges_m])
    both = np.array([[received_power_W(d, a, a, p) for a in angles] for d in ranges_m])
    return Fig5Data(
        ranges_m=tuple(ranges_m), misalignment_rad=angles, tx_only_power_W=tx_only,
        both_heads_power_W=both, threshold_W=sensitivity_power_W(p),
        usable_tx_only_rad=tuple(usable_misalignment_rad(d, p, False) for d in ranges_m),
        usable_both_heads_rad=tuple(usable_misalignment_rad(d, p, True) for d in ranges_m))


def power_dbm(power_W: float) -> float:
    return DB_PER_DECADE_POWER * math.log10(power_W / W_PER_MW) if power_W > 0.0 else -math.inf


def format_fig5(data: Fig5Data) -> str:
    """Fig. 5 as a text table: power in dBm per misalignment, then threshold and widths."""
    header = ["misalign_deg"]
    header += [f"tx_{d:g}m_dBm" for d in data.ranges_m]
    header += [f"both_{d:g}m_dBm" for d in data.ranges_m]
    lines = ["  ".join(f"{h:>13}" for h in header)]
    for k, angle in enumerate(data.misalignment_rad):
        row = [f"{math.degrees(angle):13.1f}"]
        row += [f"{power_dbm(data.tx_only_power_W[r, k]):13.2f}" for r in range(len(data.ranges_m))]
        row += [f"{power_dbm(data.both_heads_power_W[r, k]):13.2f}"
                for r in range(len(data.ranges_m))]
        lines.append("  ".join(row))
    lines.append(f"# receiver threshold (sensitivity at the calibration BER): "
                 f"{power_dbm(data.threshold_W):.2f} dBm")
    for d, tx, both in zip(data.ranges_m, data.usable_tx_only_rad, data.usable_both_heads_rad, strict=True):
        lines.append(f"# usable misalignment at {d:g} m: transmitter only +-{math.degrees(tx):.2f} deg, "
                     f"both heads +-{math.degrees(both):.2f} deg")
    return "\n".join(lines)


def format_calibration(params: OpticalLinkParams) -> str:
    """How the defaults were derived: the numbers a reader needs to reproduce them."""
    p = params
    frame_bits = p.max_frame_bytes * BITS_PER_BYTE
    lines = [
        f"Lambertian order m = {p.lambertian_order:.2f} "
        f"(half-power angle {math.degrees(p.led_half_power_angle_rad):g} deg)",
        f"water {p.water.value}: c = {p.extinction_1_m} 1/m",
        f"SNR for BER {p.calibration_ber:g}: "
        f"{DB_PER_DECADE_POWER * math.log10(snr_for_ber(p.calibration_ber)):.2f} dB",
        f"receiver sensitivity: {power_dbm(sensitivity_power_W(p)):.2f} dBm",
        f"LED power: {p.led_power_W:.4g} W "
        f"(calibrated for BER {p.calibration_ber:g} at {p.calibration_range_m:g} m)",
        f"closing range: {closing_range_m(p):.3f} m",
    ]
    for d_m in (1.0, 1.5, 2.0, 2.2, 2.5):
        p_W = received_power_W(d_m, 0.0, 0.0, p)
        ber = bit_error_rate(snr(p_W, p))
        lines.append(f"  {d_m:4.1f} m: {power_dbm(p_W):7.2f} dBm, SNR {snr_db(p_W, p):6.2f} dB, "
                     f"BER {ber:.3g}, FER({p.max_frame_bytes} B) "
                     f"{frame_error_rate(ber, frame_bits):.3g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl.optical.link_budget",
                                     description="Optical link budget of the SITL (defaults).")
    parser.add_argument("--fig5", action="store_true",
                        help="received power against misalignment at 1 m and 2 m (paper Fig. 5)")
    parser.add_argument("--calibration", action="store_true",
                        help="how the default LED power is derived, and the link at a few ranges")
    args = parser.parse_args(argv)
    params = OpticalLinkParams()
    if not (args.fig5 or args.calibration):
        parser.print_help()
        return 2
    if args.calibration:
        print(format_calibration(params))
    if args.fig5:
        print(format_fig5(fig5_data(params)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
