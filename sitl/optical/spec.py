"""The scenario's ``[optical]`` table: the optical link budget, the modem and the heads.

Reads:   the keys of the table (every one with its unit in its name; defaults from the
         modules that use them, so no number is declared twice).
Writes:  nothing; ``link_params``, ``medium_params`` and ``modem_params`` build the objects
         of ``sitl.optical.link_budget``, ``sitl.optical.medium`` and
         ``sitl.devices.optical_modem``.
Params:  ``enabled`` (false: no optical hardware in the world, and the run is exactly what it
         was before the optical link existed); the link budget (LED, optics, water, receiver,
         noise, bit rate, largest frame, hard range limit, calibration target); the medium's
         per-frame overhead and head queue; the modem's receive buffer and photodiode front
         end; where the head sits on the hull; the window within which a decoded frame counts
         as "link up" in the run log.

``led_power_W = 0`` (the default) derives the LED power so that the boresight link just
closes at ``calibration_range_m`` with bit error rate ``calibration_ber`` (see
``sitl.optical.link_budget``); any other value fixes the hardware instead.

Validation errors name the key (the scenario loader adds the table name).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.devices import optical_modem as om
from sitl.optical import link_budget as lb
from sitl.optical import medium as md

M2_PER_MM2 = 1e-6
#: led_power_W value meaning "derive it from the calibration target"
LED_POWER_CALIBRATED_W = 0.0
#: A frame counts as recent for "link up" within this window: a few frame periods of an
#: FTP exchange, well under the autopilot's 3 s unlock time.
DEFAULT_LINK_UP_WINDOW_S = 0.5
_RIGHT_ANGLE_DEG = 90.0
#: Decimals kept when a default in rad is given in degrees (radians(6) back to 6.000000000000001).
_DEG_DECIMALS = 9


def _deg(angle_rad: float) -> float:
    return round(math.degrees(angle_rad), _DEG_DECIMALS)

@dataclass(frozen=True)
class OpticalSpec:
    """The ``[optical]`` table; the defaults are those of the modules that use the values."""

    enabled: bool = False
    # --- link budget (sitl.optical.link_budget) ---
    led_power_W: float = LED_POWER_CALIBRATED_W
    led_half_power_angle_deg: float = _deg(lb.DEFAULT_LED_HALF_POWER_ANGLE_RAD)
    tx_optics_efficiency: float = lb.DEFAULT_TX_OPTICS_EFFICIENCY
    rx_optics_efficiency: float = lb.DEFAULT_RX_OPTICS_EFFICIENCY
    water: str = lb.DEFAULT_WATER.value
    rx_aperture_mm2: float = lb.DEFAULT_RX_APERTURE_M2 / M2_PER_MM2
    rx_fov_half_angle_deg: float = _deg(lb.DEFAULT_RX_FOV_HALF_ANGLE_RAD)
    responsivity_A_W: float = lb.DEFAULT_RESPONSIVITY_A_W
    background_current_A: float = lb.DEFAULT_BACKGROUND_CURRENT_A
    dark_current_A: float = lb.DEFAULT_DARK_CURRENT_A
    temperature_K: float = lb.DEFAULT_TEMPERATURE_K
    load_resistance_ohm: float = lb.DEFAULT_LOAD_RESISTANCE_OHM
    amp_noise_figure_db: float = lb.DEFAULT_AMP_NOISE_FIGURE_DB
    bit_rate_bps: float = lb.DEFAULT_BIT_RATE_BPS
    noise_bandwidth_Hz_per_bps: float = lb.DEFAULT_BANDWIDTH_PER_BIT_RATE
    max_frame_bytes: int = lb.DEFAULT_MAX_FRAME_BYTES
    max_range_m: float = lb.DEFAULT_MAX_RANGE_M
    calibration_range_m: float = lb.CALIBRATION_RANGE_M
    calibration_ber: float = lb.CALIBRATION_BER
    # --- medium (sitl.optical.medium) ---
    frame_overhead_bits: int = md.DEFAULT_FRAME_OVERHEAD_BITS
    tx_queue_frames: int = md.DEFAULT_TX_QUEUE_FRAMES
    # --- modem and photodiode front end (sitl.devices.optical_modem) ---
    rx_buffer_frames: int = om.DEFAULT_RX_BUFFER_FRAMES
    power_report_rate_hz: float = om.DEFAULT_POWER_REPORT_RATE_HZ
    power_noise_db: float = om.DEFAULT_POWER_NOISE_DB
    power_resolution_db: float = om.DEFAULT_POWER_RESOLUTION_DB
    power_floor_dbm: float = om.DEFAULT_POWER_FLOOR_DBM
    power_saturation_dbm: float = om.DEFAULT_POWER_SATURATION_DBM
    # --- the head on the hull, from the centre of mass (the paper's p_t, p_r), body axes ---
    head_forward_m: float = 0.0
    head_starboard_m: float = 0.0
    # --- run log ---
    link_up_window_s: float = DEFAULT_LINK_UP_WINDOW_S

    def __post_init__(self) -> None:
        _validate(self)

    def link_params(self) -> lb.OpticalLinkParams:
        return lb.OpticalLinkParams(
            led_power_W=None if self.led_power_W == LED_POWER_CALIBRATED_W else float(self.led_power_W),
            led_half_power_angle_rad=math.radians(self.led_half_power_angle_deg),
            tx_optics_efficiency=float(self.tx_optics_efficiency),
            rx_optics_efficiency=float(self.rx_optics_efficiency),
            water=lb.WaterType(self.water),
            rx_aperture_m2=self.rx_aperture_mm2 * M2_PER_MM2,
            rx_fov_half_angle_rad=math.radians(self.rx_fov_half_angle_deg),
            responsivity_A_W=float(self.responsivity_A_W),
            background_current_A=float(self.background_current_A),
            dark_current_A=float(self.dark_current_A),
            temperature_K=float(self.temperature_K),
            load_resistance_ohm=float(self.load_resistance_ohm),
            amp_noise_figure_db=float(self.amp_noise_figure_db),
            bit_rate_bps=float(self.bit_rate_bps),
            bandwidth_per_bit_rate=float(self.noise_bandwidth_Hz_per_bps),
            max_frame_bytes=self.max_frame_bytes,
            max_range_m=float(self.max_range_m),
            calibration_range_m=float(self.calibration_range_m),
            calibration_ber=float(self.calibration_ber))

    def medium_params(self) -> md.OpticalParams:
        return md.OpticalParams(link=self.link_params(), frame_overhead_bits=self.frame_overhead_bits,
                                tx_queue_frames=self.tx_queue_frames)

    def modem_params(self) -> om.OpticalModemParams:
        return om.OpticalModemParams(
            rx_buffer_frames=self.rx_buffer_frames,
            power_report_rate_hz=float(self.power_report_rate_hz),
            power_noise_db=float(self.power_noise_db),
            power_resolution_db=float(self.power_resolution_db),
            power_floor_dbm=float(self.power_floor_dbm),
            power_saturation_dbm=float(self.power_saturation_dbm))


# key -> (lowest, highest, lowest allowed itself, highest allowed itself); None: unbounded
_NUMBER_RANGES: dict[str, tuple[float | None, float | None, bool, bool]] = {
    "led_power_W": (0.0, None, True, False),
    "led_half_power_angle_deg": (0.0, _RIGHT_ANGLE_DEG, False, False),
    "tx_optics_efficiency": (0.0, 1.0, False, True),
    "rx_optics_efficiency": (0.0, 1.0, False, True),
    "rx_aperture_mm2": (0.0, None, False, False),
    "rx_fov_half_angle_deg": (0.0, _RIGHT_ANGLE_DEG, False, False),
    "responsivity_A_W": (0.0, None, False, False),
    "background_current_A": (0.0, None, True, False),
    "dark_current_A": (0.0, None, True, False),
    "temperature_K": (0.0, None, False, False),
    "load_resistance_ohm": (0.0, None, False, False),
    "amp_noise_figure_db": (0.0, None, True, False),
    "bit_rate_bps": (0.0, None, False, False),
    "noise_bandwidth_Hz_per_bps": (0.0, None, False, False),
    "max_range_m": (0.0, None, False, False),
    "calibration_range_m": (0.0, None, False, False),
    "calibration_ber": (0.0, 0.5, False, False),
    "power_report_rate_hz": (0.0, None, False, False),
    "power_noise_db": (0.0, None, True, False),
    "power_resolution_db": (0.0, None, False, False),
    "power_floor_dbm": (None, None, False, False),
    "power_saturation_dbm": (None, None, False, False),
    "head_forward_m": (None, None, False, False),
    "head_starboard_m": (None, None, False, False),
    "link_up_window_s": (0.0, None, False, False),
}
_INT_MINIMUMS = {"max_frame_bytes": 1, "frame_overhead_bits": 0, "tx_queue_frames": 1,
                 "rx_buffer_frames": 1}


def _validate(spec: OpticalSpec) -> None:
    if not isinstance(spec.enabled, bool):
        raise ValueError(f"enabled must be true or false, got {spec.enabled!r}")
    waters = [w.value for w in lb.WaterType]
    if spec.water not in waters:
        raise ValueError(f"water must be one of {waters}, got {spec.water!r}")
    for key, minimum in _INT_MINIMUMS.items():
        value = getattr(spec, key)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{key} must be an integer >= {minimum}, got {value!r}")
    for key, (low, high, low_ok, high_ok) in _NUMBER_RANGES.items():
        value = getattr(spec, key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{key} must be a finite number, got {value!r}")
        if low is not None and (value < low or (value == low and not low_ok)):
            raise ValueError(f"{key} must be {'>=' if low_ok else '>'} {low:g}, got {value!r}")
        if high is not None and (value > high or (value == high and not high_ok)):
            raise ValueError(f"{key} must be {'<=' if high_ok else '<'} {high:g}, got {value!r}")
    if spec.calibration_range_m > spec.max_range_m:
        raise ValueError(f"calibration_range_m ({spec.calibration_range_m:g}) must be <= "
                         f"max_range_m ({spec.max_range_m:g})")
    if spec.power_saturation_dbm <= spec.power_floor_dbm:
        raise ValueError("power_saturation_dbm must be above power_floor_dbm")
