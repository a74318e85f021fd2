"""The autopilot's declared parameters: each one declared once, here.

Every parameter has a name (at most 16 characters, the MAVLink PARAM_VALUE limit), a
unit, a default, an allowed range, a description, and says whether it only takes effect
at the next start (``reboot_required``: task rates, identities, boot behaviour; the
parameter server then tells the ground station so). The parameter table served over
MAVLink, the `.param` files and the docs are all derived from `PARAMETERS`; nothing
else declares a tunable number. Values persist per vehicle in a MAVProxy-style
`.param` file ("NAME value" per line), which MAVProxy's `param load` also reads.

Limits the hardware sets are not declared here but derived from the thruster geometry
and the firmware's hull model (`autopilot.control.vehicle_model`): the surge-force and
yaw-torque limits and the speed parameters may only be set at or below them. Their
declared maxima are the derived values rounded down to LIMIT_RESOLUTION, so that a ground
station can type the maximum.

Reads: the persisted `.param` file at start. Writes: that file on every accepted set.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from autopilot.control.vehicle_model import (
    HARDWARE_SURGE_FORCE_N,
    HARDWARE_TOP_SPEED_M_S,
    HARDWARE_YAW_TORQUE_N_M,
)
from messages.atomic_file import write_atomic
from messages.param_file import format_param_file, read_param_file

PARAM_NAME_MAX_CHARS = 16
#: How markdown_table marks a parameter that takes effect only at the next start.
REBOOT_MARK = "reboot"
#: Derived maxima are rounded down to this step (in their own unit).
LIMIT_RESOLUTION = 0.01


def _round_down(value: float) -> float:
    # The final round() drops the binary noise of the product, so the result prints as typed.
    return round(math.floor(value / LIMIT_RESOLUTION) * LIMIT_RESOLUTION, 9)


#: 72 N, 10.8 N m and 1.61 m/s for the MEDUSA thrusters and hull.
SURGE_FORCE_MAX_N = _round_down(HARDWARE_SURGE_FORCE_N)
YAW_TORQUE_MAX_N_M = _round_down(HARDWARE_YAW_TORQUE_N_M)
SPEED_MAX_M_S = _round_down(HARDWARE_TOP_SPEED_M_S)


@dataclass(frozen=True)
class ParamDef:
    name: str
    unit: str
    default: float
    minimum: float
    maximum: float
    description: str
    integer: bool = False
    reboot_required: bool = False

    def __post_init__(self) -> None:
        if len(self.name) > PARAM_NAME_MAX_CHARS:
            raise ValueError(f"parameter name {self.name!r} is longer than {PARAM_NAME_MAX_CHARS} characters")
        if not self.minimum <= self.default <= self.maximum:
            raise ValueError(f"parameter {self.name}: default {self.default} outside [{self.minimum}, {self.maximum}]")


P = ParamDef
PARAMETERS: tuple[ParamDef, ...] = (
    # --- identity and scheduling -------------------------------------------------
    P("SYSID_THISMAV", "", 1, 1, 255, "MAVLink system id of this vehicle (= vehicle id)", integer=True,
      reboot_required=True),
    P("SCHED_LOOP_HZ", "Hz", 20, 1, 400, "Base loop rate: the lockstep tick rate every task rate divides", integer=True,
      reboot_required=True),
    P("CTRL_RATE_HZ", "Hz", 10, 1, 100, "Rate of the control loop (path following + inner loops), as on MEDUSA",
      reboot_required=True),
    P("ESC_CMD_RATE_HZ", "Hz", 20, 1, 400, "Rate of DroneCAN esc.RawCommand broadcasts", reboot_required=True),
    P("ESC_MON_RATE_HZ", "Hz", 10, 1, 100, "Rate of the ESC status monitor", reboot_required=True),
    P("CAN_NODE_ID", "", 10, 1, 125, "DroneCAN node id of the autopilot", integer=True, reboot_required=True),
    P("ESC_STATUS_TMO_S", "s", 1.0, 0.1, 10.0, "ESC status age after which an ESC is reported lost"),
    # --- mission ---------------------------------------------------------------
    P("MIS_SPEED_M_S", "m/s", 0.5, 0.05, SPEED_MAX_M_S,
      "Cruise speed when the mission sets none (at most the top speed the thrusters hold)"),
    P("MIS_END_TOL_M", "m", 0.5, 0.0, 20.0, "Arc length before the path end at which the mission is complete"),
    P("MIS_AUTOSTART", "", 1, 0, 1, "Start the loaded mission at boot (1) or wait for a start command (0)",
      integer=True, reboot_required=True),
    # --- surge speed PI (DSOR values) ------------------------------------------
    P("SPD_KP", "N s/m", 6.034, 0.0, 100.0, "Surge speed PI proportional gain"),
    P("SPD_KI", "N/m", 0.997, 0.0, 100.0, "Surge speed PI integral gain"),
    P("SPD_FMAX_N", "N", 60.0, 1.0, SURGE_FORCE_MAX_N,
      "Surge force command limit (the real vehicles' 60 N; at most the two thrusters' sum)"),
    P("SPD_REF_MAX_M_S", "m/s", 1.5, 0.05, SPEED_MAX_M_S,
      "Upper clamp on the surge speed reference (DSOR's 1.5); the speed SPD_FMAX_N holds clamps it too"),
    # --- yaw rate LQR, scheduled on surge speed ---------------------------------
    P("YAW_SCHED_DU_M_S", "m/s", 0.1, 0.01, 1.0,
      "Largest spacing of the LQR design speeds (0 to the top speed; gains interpolated between)"),
    P("YAW_Q_V", "s2/m2", 0.0, 0.0, 1e6, "LQR state weight on sway speed"),
    P("YAW_Q_R", "s2/rad2", 0.1, 0.0, 1e6, "LQR state weight on yaw rate"),
    P("YAW_Q_INT", "1/rad2", 0.003, 0.0, 1e6, "LQR state weight on the integral of yaw-rate error"),
    P("YAW_R_N", "1/(N2 m2)", 0.015625, 1e-6, 1e6, "LQR input weight on yaw moment"),
    P("YAW_TMAX_NM", "N m", YAW_TORQUE_MAX_N_M, 0.1, YAW_TORQUE_MAX_N_M,
      "Yaw moment command limit (default: all the two thrusters give in opposition)"),
    # --- Lapierre path following, in the paper's symbols (DSOR's values) ----------
    P("PF_K1", "1/s", 0.3, 0.0, 10.0, "Along-track gain k1: the virtual target's speed on s1"),
    P("PF_K2", "1/s", 1.0, 0.0, 10.0, "Heading error gain k2"),
    P("PF_GAMMA", "1/m2", 0.3, 0.0, 10.0, "Cross-track coupling gamma: the y1 u (sin - sin)/(theta - delta) term"),
    P("PF_THETA_A_RAD", "rad", 0.8, 0.0, 1.5, "Maximum approach angle theta_a"),
    P("PF_K_DELTA", "1/m", 1.0, 0.0, 10.0, "Approach angle shaping k_delta"),
    P("PF_MIN_GSPD_M_S", "m/s", 0.05, 0.0, 1.0, "Below this ground speed, heading replaces course over ground"),
    # --- cooperative path following (paper section 3) -----------------------------
    P("COOP_NBR_MODE", "", 0, 0, 2,
      "Neighbours of the speed law: 0 line (COOP_NBR_MASK, the paper's reading), 1 heard (every "
      "vehicle heard within COOP_NBR_TOUT_S), 2 explicit (the graph file upload/coord_graph.txt)",
      integer=True),
    P("COOP_NBR_MASK", "", 0, 0, 16777215,
      "Line mode's neighbours: bit k-1 set = vehicle k (1..24); 0 = the line "
      "graph of the paper's Fig. 6 (vehicles i-1 and i+1)", integer=True),
    P("COOP_NBR_TOUT_S", "s", 300.0, 1.0, 3600.0,
      "Heard mode: a vehicle not heard for this long leaves the graph (its estimate is never used "
      "older than this)"),
    P("COOP_KXI_RATIO", "", 0.5, 0.01, 0.95,
      "Coordination gain k_xi as a fraction of u_L (< 1 keeps the speed positive)"),
    P("COOP_PAPER_LAW", "", 0, 0, 1,
      "1: eq. 11 as printed, tanh of the normalised disagreement (slope 1, the gain shrinks as the "
      "path grows); 0: slope COOP_K_ARC_PER_M on the disagreement in metres", integer=True),
    P("COOP_K_ARC_PER_M", "1/m", 0.4, 1e-4, 100.0,
      "Slope of the speed law's tanh on the arc-length disagreement (k_gamma / L), with COOP_PAPER_LAW 0"),
    P("COOP_USE_MEAN", "", 2, 0, 2,
      "Speed law over neighbours: 0 sum (paper), 1 mean (DSOR stack), 2 by the neighbour mode "
      "(sum on the line, mean on the heard and explicit graphs, whose degree may be large)", integer=True),
    P("COOP_DELAY_COMP", "", 1, 0, 1,
      "1: compensate each received gamma for its age (sample time in the frame)", integer=True),
    P("ETC_CHECK_HZ", "Hz", 10, 1, 20, "Rate of the event-triggered communication check (after each control step)",
      reboot_required=True),
    P("ETC_MIN_GAP_S", "s", 1.0, 0.0, 60.0, "Minimum time between two coordination broadcasts (modem airtime)"),
    P("ETC_MAX_GAP_S", "s", 120.0, 1.0, 3600.0,
      "Heard mode: longest time between two broadcasts of an event-triggered vehicle, so that its "
      "neighbours keep hearing it (below COOP_NBR_TOUT_S)"),
    P("ETC_C1_M", "m", 2.5, 1e-3, 500.0,
      "Time trigger (eq. 14): floor c1 of eta(t) = c1 + c2 exp(-alpha t), as along-path error"),
    P("ETC_C2_M", "m", 50.0, 0.0, 5000.0, "Time trigger (eq. 14): decaying part c2 of eta(t), as along-path error"),
    P("ETC_ALPHA", "1/s", 0.2, 0.0, 100.0, "Time trigger (eq. 14): decay rate alpha of eta(t)"),
    P("ETC_THETA", "", 0.5, 1e-3, 0.999, "State trigger (eq. 15): theta_i (an assumption, see the README)"),
    P("ETC_SIGMA", "", 0.25, 1e-6, 100.0, "State trigger (eq. 15): sigma (an assumption, see the README)"),
    P("ETC_EPS0_M2", "m2", 0.25, 1e-6, 1e4,
      "State trigger (eq. 15): floor eps0 of the threshold on |e|^2, as squared along-path error"),
    # --- optical beam alignment on the modem's pan axis (paper section 4) ----------
    P("OPT_ENABLE", "", 1, 0, 1,
      "1: the vehicle carries the optical modem on its pan axis; 0: it has none, and the beam alignment, "
      "pan axis and bulk-transfer subsystems are not built (their tasks would find no hardware)",
      integer=True, reboot_required=True),
    P("OPT_PAN_RATE_HZ", "Hz", 10, 1, 50, "Rate of the beam alignment law and of the pan axis actuator command"),
    P("OPT_ALIGN_MODE", "", 1, 0, 1,
      "Beam alignment law: 0 rough (eqs. 16-20, the partner's estimated position only), 1 refined "
      "(eq. 21: the sweep around the rough angle, lock on received power)", integer=True),
    P("OPT_REFINE_RNG_M", "m", 2.0, 0.1, 100.0,
      "Refined alignment sweeps only while the partner's estimated range is at most this (beyond, "
      "the link cannot close and the head holds the rough angle)"),
    P("OPT_PAN_MAX_DEG", "deg", 170.0, 10.0, 180.0,
      "Pan axis travel: commands are clamped to +-this angle from the bow"),
    P("OPT_SWP_F_HZ", "Hz", 0.2, 0.01, 2.0,
      "Refined alignment (eq. 21): slower sweep frequency f_sigma; the lower system id of a pair sweeps at 2x"),
    P("OPT_SWP_A0_DEG", "deg", 3.0, 0.1, 45.0, "Refined alignment: first sweep amplitude A"),
    P("OPT_SWP_AMAX_DEG", "deg", 20.0, 0.1, 90.0,
      "Refined alignment: largest sweep amplitude (the pan servo must slew 4 pi f_sigma A_max)"),
    P("OPT_SWP_GROWTH", "", 2.0, 1.0, 10.0,
      "Refined alignment: A is multiplied by this after two slow periods without lock"),
    P("OPT_LOCK_DBM", "dBm", -36.0, -90.0, 10.0,
      "Received optical power at or above which the beams count as aligned (just above the modem's sensitivity)"),
    P("OPT_UNLOCK_S", "s", 3.0, 0.0, 60.0,
      "Time the received power must stay below OPT_LOCK_DBM before the sweep restarts"),
    # --- bulk data over the optical link (MAVLink FTP between optical partners) ------
    P("OPT_BULK_HZ", "Hz", 20, 1, 400,
      "Rate of the bulk-transfer task: optical link manager, FTP client and server, optical modem output"),
    P("OPT_LINK_BPS", "bit/s", 1e6, 1e3, 1e9,
      "Bit rate of the optical modem (its datasheet): the bulk link's byte budget"),
    P("OPT_LINK_FILL", "", 0.8, 0.05, 1.0,
      "Fraction of OPT_LINK_BPS the bulk link fills (the rest: the modem's own framing and a margin)"),
    P("OPT_LINK_WIN_S", "s", 0.5, 0.05, 10.0,
      "The optical link to the partner is up while a frame from it was decoded within this window"),
    P("OPT_KEEPALIVE_HZ", "Hz", 5.0, 0.5, 50.0,
      "While a partner is scheduled, a HEARTBEAT goes over the optical link when nothing else went for 1/this"),
    P("OPT_SYNC_S", "s", 5.0, 0.5, 600.0,
      "Time between two readings of the partner's survey manifest while the optical link is up"),
    # --- survey payload: simulated side-scan records in the FTP root -----------------
    P("SURVEY_RATE_B_S", "B/s", 4000.0, 100.0, 200000.0,
      "Survey data rate while the mission runs, bytes per second (far beyond the 500 bit/s acoustic link)"),
    P("SURVEY_PING_HZ", "Hz", 10, 1, 50,
      "Side-scan ping rate: one record of SURVEY_RATE_B_S / SURVEY_PING_HZ bytes each"),
    P("SURVEY_FILE_S", "s", 30.0, 1.0, 3600.0,
      "Recording time per survey file: then it is closed and listed in the manifest"),
)
del P

_BY_NAME = {p.name: p for p in PARAMETERS}


class ParamError(ValueError):
    """A parameter set was refused: unknown name, bad value or out of range."""


class ParamStore:
    """Current values of the declared parameters, persisted to a `.param` file."""

    def __init__(self, path: Path | None = None, overrides: dict[str, float] | None = None) -> None:
        self._values: dict[str, float] = {p.name: float(p.default) for p in PARAMETERS}
        self.path = path
        if path is not None and path.exists():
            for name, value in read_param_file(path):
                if name in _BY_NAME:
                    try:
                        self._values[name] = self._checked(name, value)
                    except ParamError:
                        pass  # a stale or hand-edited file never stops the vehicle booting
        for name, value in (overrides or {}).items():
            self._values[name] = self._checked(name, value)

    @staticmethod
    def definition(name: str) -> ParamDef:
        try:
            return _BY_NAME[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(round(self._values[name]))

    def __iter__(self) -> Iterator[tuple[ParamDef, float]]:
        for p in PARAMETERS:
            yield p, self._values[p.name]

    def __len__(self) -> int:
        return len(PARAMETERS)

    def set(self, name: str, value: float, persist: bool = True) -> float:
        """Validate and set; returns the stored value. Raises ParamError and changes nothing on refusal."""
        checked = self._checked(name, value)
        self._values[name] = checked
        if persist and self.path is not None:
            self.save(self.path)
        return checked

    def save(self, path: Path) -> None:
        # Atomic: a kill at any instant leaves the old file or the new one, never half of one.
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, format_param_file((p.name, v) for p, v in self))

    def _checked(self, name: str, value: float) -> float:
        p = self.definition(name)
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name}: {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ParamError(f"{name}: {v} is not finite")
        if not p.minimum <= v <= p.maximum:
            raise ParamError(f"{name}: {v:g} {p.unit} outside [{p.minimum:g}, {p.maximum:g}]")
        if p.integer:
            if v != round(v):
                raise ParamError(f"{name}: {v:g} is not an integer")
            v = float(round(v))
        return v


def markdown_table() -> str:
    """The parameter reference for the docs, derived from the declarations."""
    rows = ["| name | unit | default | range | reboot | description |", "|---|---|---|---|---|---|"]
    rows += [f"| {p.name} | {p.unit} | {p.default:g} | {p.minimum:g} .. {p.maximum:g} | "
             f"{REBOOT_MARK if p.reboot_required else ''} | {p.description} |" for p in PARAMETERS]
    return "\n".join(rows) + f"\n\n{REBOOT_MARK}: takes effect at the next start of the autopilot."
