"""Underwater acoustic link budget: absorption, spreading, ambient noise, SNR, frame errors.

Reads:   a range in metres and the link's parameters (any object with the attributes of
         ``LinkBudgetParams``; ``sitl.acoustic.medium.AcousticParams`` has them too).
Writes:  nothing; pure functions of their arguments.
Params:  ``LinkBudgetParams``: carrier frequency (kHz), receiver bandwidth (kHz), bit rate
         (bit/s), effective source level (dB re 1 uPa at 1 m), spreading exponent k,
         shipping activity (0..1), wind speed (m/s), error model and its threshold.

Models (f in kHz throughout, as the formulas are written):

- Thorp absorption (Thorp 1967, in the form of Stojanovic 2007 and ns-3 UanPropModelThorp),
  dB/km:  a(f) = 0.11 f^2/(1+f^2) + 44 f^2/(4100+f^2) + 2.75e-4 f^2 + 0.003.
- Transmission loss, dB:  TL(d) = 10 k log10(d / 1 m) + d/1000 * a(f), with k = 1.5
  ("practical" spreading, between cylindrical 1 and spherical 2). Below the 1 m reference
  distance the loss is clamped to its 1 m value (0 dB spreading), since the source level
  is defined at 1 m and the formula would otherwise go to minus infinity.
- Ambient noise power spectral density, dB re 1 uPa^2/Hz: the four components of Coates
  (1990) / Urick (1983) as given by M. Stojanovic, "On the relationship between capacity
  and distance in an underwater acoustic communication channel", ACM WUWNet 2006 (and
  SIGMOBILE MC2R 11(4), 2007), eq. (2):
      turbulence  17 - 30 log f
      shipping    40 + 20 (s - 0.5) + 26 log f - 60 log(f + 0.03)
      wind        50 + 7.5 w^0.5 + 20 log f - 40 log(f + 0.4)
      thermal     -15 + 20 log f
  summed as powers (not as dB). s is the shipping activity in [0, 1], w the wind in m/s.
- SNR in the receiver band, dB:  SL - TL - (NL(f) + 10 log10(B / 1 Hz)).
- Bit errors: non-coherent binary FSK, BER = 0.5 exp(-(Eb/N0) / 2) with Eb/N0 = SNR * B / R
  (the default), or the ns-3 UanPhyPerGenDefault step: every frame is lost below a
  threshold SNR and none above it. Frame error rate FER = 1 - (1 - BER)^bits.

Calibration of the defaults (25 kHz carrier, 1 kHz band = two FSK tones 500 Hz apart for
500 bit/s, 5 m/s wind, moderate shipping, k = 1.5): a 20-byte frame is lost with probability
~0 at 100 m and at 1 km, 0.7 % at 2 km, ~40 % at 2.3 km, ~95 % at 2.5 km and 1 beyond 3 km,
like the UnetStack protocol channel's 2 km communication range. To get there the source
level is an *effective* 140 dB re 1 uPa at 1 m: a real modem radiates far more (EvoLogics
S2C up to ~180 dB) but also loses tens of dB to multipath, Doppler and synchronisation,
which this model does not simulate.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

from messages.units import HZ_PER_KHZ, M_PER_KM

# --- Thorp absorption coefficients (f in kHz, result in dB/km) ---
_THORP_LOW_DB_PER_KM = 0.11          # boric-acid relaxation term numerator
_THORP_LOW_RELAX_KHZ2 = 1.0          # its relaxation frequency squared
_THORP_MGSO4_DB_PER_KM = 44.0        # magnesium-sulphate relaxation term numerator
_THORP_MGSO4_RELAX_KHZ2 = 4100.0     # its relaxation frequency squared
_THORP_VISCOUS_DB_PER_KM_KHZ2 = 2.75e-4  # pure-water viscous absorption per kHz^2
_THORP_FLOOR_DB_PER_KM = 0.003       # low-frequency floor

REFERENCE_RANGE_M = 1.0              # source levels are quoted at 1 m
DB_PER_DECADE_POWER = 10.0           # 10 log10 for power ratios

# --- Ambient noise components (Stojanovic 2006 eq. 2), dB re 1 uPa^2/Hz, f in kHz ---
_TURBULENCE_DB = 17.0
_TURBULENCE_SLOPE_DB_PER_DECADE = -30.0
_SHIPPING_DB = 40.0
_SHIPPING_ACTIVITY_DB = 20.0         # per unit of activity s around s = 0.5
_SHIPPING_ACTIVITY_REF = 0.5
_SHIPPING_RISE_DB_PER_DECADE = 26.0
_SHIPPING_FALL_DB_PER_DECADE = -60.0
_SHIPPING_CORNER_KHZ = 0.03
_WIND_DB = 50.0
_WIND_DB_PER_SQRT_M_S = 7.5
_WIND_RISE_DB_PER_DECADE = 20.0
_WIND_FALL_DB_PER_DECADE = -40.0
_WIND_CORNER_KHZ = 0.4
_THERMAL_DB = -15.0
_THERMAL_RISE_DB_PER_DECADE = 20.0

# --- Error models ---
_BFSK_BER_SCALE = 0.5                # BER = 0.5 exp(-Eb/N0 / 2) for non-coherent BFSK
_BFSK_EBN0_DIVISOR = 2.0
NS3_PER_THRESHOLD_DB = 8.0           # ns-3 UanPhyPerGenDefault default threshold

# --- Default link (see the module docstring for the calibration) ---
DEFAULT_FREQ_KHZ = 25.0
DEFAULT_BANDWIDTH_KHZ = 1.0
DEFAULT_BIT_RATE_BPS = 500.0
DEFAULT_SOURCE_LEVEL_DB = 140.0      # effective, dB re 1 uPa at 1 m
DEFAULT_SPREADING_K = 1.5
DEFAULT_SHIPPING_ACTIVITY = 0.5
DEFAULT_WIND_M_S = 5.0


class ErrorModel(enum.StrEnum):
    """How an SNR becomes a frame error probability."""

    BFSK_NONCOHERENT = "bfsk_noncoherent"   # BER of incoherent binary FSK, FER from bits
    PER_THRESHOLD = "per_threshold"         # ns-3 step: FER 1 below threshold, 0 at/above


class LinkBudget(Protocol):
    """The attributes ``snr_db`` and ``frame_error_rate`` read from their ``params``."""

    freq_khz: float
    bandwidth_khz: float
    bit_rate_bps: float
    source_level_db: float
    spreading_k: float
    shipping_activity: float
    wind_speed_m_s: float
    error_model: ErrorModel
    per_threshold_db: float


@dataclass(frozen=True)
class LinkBudgetParams:
    """A stand-alone link description (the medium's ``AcousticParams`` carries the same)."""

    freq_khz: float = DEFAULT_FREQ_KHZ
    bandwidth_khz: float = DEFAULT_BANDWIDTH_KHZ
    bit_rate_bps: float = DEFAULT_BIT_RATE_BPS
    source_level_db: float = DEFAULT_SOURCE_LEVEL_DB
    spreading_k: float = DEFAULT_SPREADING_K
    shipping_activity: float = DEFAULT_SHIPPING_ACTIVITY
    wind_speed_m_s: float = DEFAULT_WIND_M_S
    error_model: ErrorModel = ErrorModel.BFSK_NONCOHERENT
    per_threshold_db: float = NS3_PER_THRESHOLD_DB

    def __post_init__(self) -> None:
        # Scenario files give the model by name; the dataclass is frozen, hence setattr.
        object.__setattr__(self, "error_model", ErrorModel(self.error_model))
        validate_link_budget(self)


def validate_link_budget(params: LinkBudget) -> None:
    """Raise ValueError unless every link-budget field is usable."""
    for name in ("freq_khz", "bandwidth_khz", "bit_rate_bps", "spreading_k"):
        value = getattr(params, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    for name in ("source_level_db", "per_threshold_db"):
        value = getattr(params, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ValueError(f"{name} must be finite, got {value!r}")
    if not (0.0 <= params.shipping_activity <= 1.0):
        raise ValueError(f"shipping_activity must be in [0, 1], got "
                         f"{params.shipping_activity!r}")
    if not (math.isfinite(params.wind_speed_m_s) and params.wind_speed_m_s >= 0.0):
        raise ValueError(f"wind_speed_m_s must be finite and >= 0, got "
                         f"{params.wind_speed_m_s!r}")
    if not isinstance(params.error_model, ErrorModel):
        raise ValueError(f"error_model must be an ErrorModel, got {params.error_model!r}")


def thorp_absorption_db_per_km(freq_khz: float) -> float:
    """Thorp's absorption coefficient in dB/km at ``freq_khz``."""
    if not (math.isfinite(freq_khz) and freq_khz > 0.0):
        raise ValueError(f"freq_khz must be finite and > 0, got {freq_khz!r}")
    f2 = freq_khz * freq_khz
    return (_THORP_LOW_DB_PER_KM * f2 / (_THORP_LOW_RELAX_KHZ2 + f2)
            + _THORP_MGSO4_DB_PER_KM * f2 / (_THORP_MGSO4_RELAX_KHZ2 + f2)
            + _THORP_VISCOUS_DB_PER_KM_KHZ2 * f2
            + _THORP_FLOOR_DB_PER_KM)


def transmission_loss_db(range_m: float, freq_khz: float,
                         spreading_k: float = DEFAULT_SPREADING_K) -> float:
    """Spreading plus absorption loss in dB; ranges below 1 m count as 1 m."""
    if not (math.isfinite(range_m) and range_m >= 0.0):
        raise ValueError(f"range_m must be finite and >= 0, got {range_m!r}")
    d_m = max(range_m, REFERENCE_RANGE_M)
    spreading_db = DB_PER_DECADE_POWER * spreading_k * math.log10(d_m / REFERENCE_RANGE_M)
    return spreading_db + d_m / M_PER_KM * thorp_absorption_db_per_km(freq_khz)


def _db_to_power(level_db: float) -> float:
    return 10.0 ** (level_db / DB_PER_DECADE_POWER)


def ambient_noise_psd_db(freq_khz: float, shipping: float = DEFAULT_SHIPPING_ACTIVITY,
                         wind_m_s: float = DEFAULT_WIND_M_S) -> float:
    """Ambient noise PSD in dB re 1 uPa^2/Hz (turbulence + shipping + wind + thermal)."""
    if not (math.isfinite(freq_khz) and freq_khz > 0.0):
        raise ValueError(f"freq_khz must be finite and > 0, got {freq_khz!r}")
    if not (0.0 <= shipping <= 1.0):
        raise ValueError(f"shipping must be in [0, 1], got {shipping!r}")
    if not (math.isfinite(wind_m_s) and wind_m_s >= 0.0):
        raise ValueError(f"wind_m_s must be finite and >= 0, got {wind_m_s!r}")
    log_f = math.log10(freq_khz)
    turbulence_db = _TURBULENCE_DB + _TURBULENCE_SLOPE_DB_PER_DECADE * log_f
    shipping_db = (_SHIPPING_DB + _SHIPPING_ACTIVITY_DB * (shipping - _SHIPPING_ACTIVITY_REF)
                   + _SHIPPING_RISE_DB_PER_DECADE * log_f
                   + _SHIPPING_FALL_DB_PER_DECADE * math.log10(freq_khz + _SHIPPING_CORNER_KHZ))
    wind_db = (_WIND_DB + _WIND_DB_PER_SQRT_M_S * math.sqrt(wind_m_s)
               + _WIND_RISE_DB_PER_DECADE * log_f
               + _WIND_FALL_DB_PER_DECADE * math.log10(freq_khz + _WIND_CORNER_KHZ))
    thermal_db = _THERMAL_DB + _THERMAL_RISE_DB_PER_DECADE * log_f
    total = sum(_db_to_power(x) for x in (turbulence_db, shipping_db, wind_db, thermal_db))
    return DB_PER_DECADE_POWER * math.log10(total)


def noise_level_db(params: LinkBudget) -> float:
    """Noise power in the receiver band, dB re 1 uPa^2: PSD + 10 log10(B / 1 Hz)."""
    psd_db = ambient_noise_psd_db(params.freq_khz, params.shipping_activity,
                                  params.wind_speed_m_s)
    return psd_db + DB_PER_DECADE_POWER * math.log10(params.bandwidth_khz * HZ_PER_KHZ)


def snr_db(range_m: float, params: LinkBudget) -> float:
    """In-band SNR in dB at ``range_m``: SL - TL - noise in the band."""
    return (params.source_level_db
            - transmission_loss_db(range_m, params.freq_khz, params.spreading_k)
            - noise_level_db(params))


def ebn0_db(snr_value_db: float, params: LinkBudget) -> float:
    """Energy per bit over noise PSD in dB: SNR + 10 log10(B / R)."""
    return snr_value_db + DB_PER_DECADE_POWER * math.log10(
        params.bandwidth_khz * HZ_PER_KHZ / params.bit_rate_bps)


def bit_error_rate(snr_value_db: float, params: LinkBudget) -> float:
    """Bit error probability at an in-band SNR (dB) for the params' error model."""
    if params.error_model is ErrorModel.PER_THRESHOLD:
        # The step model has no bit errors of its own: perfect above the threshold, a
        # coin toss per bit (no information) below it.
        return 0.0 if snr_value_db >= params.per_threshold_db else _BFSK_BER_SCALE
    ebn0 = _db_to_power(ebn0_db(snr_value_db, params))
    return _BFSK_BER_SCALE * math.exp(-ebn0 / _BFSK_EBN0_DIVISOR)


def frame_error_rate(snr_value_db: float, n_bits: int, params: LinkBudget) -> float:
    """Probability that a frame of ``n_bits`` is lost at an in-band SNR (dB)."""
    if not isinstance(n_bits, int) or n_bits < 0:
        raise ValueError(f"n_bits must be an int >= 0, got {n_bits!r}")
    if math.isnan(snr_value_db):
        raise ValueError("snr_db must not be NaN")
    if params.error_model is ErrorModel.PER_THRESHOLD:
        # The ns-3 step decides the whole frame at once, whatever its length.
        return 0.0 if snr_value_db >= params.per_threshold_db or n_bits == 0 else 1.0
    ber = bit_error_rate(snr_value_db, params)
    # 1 - (1 - BER)^n without the cancellation that loses tiny FERs.
    return -math.expm1(n_bits * math.log1p(-ber))
