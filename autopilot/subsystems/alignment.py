"""Beam alignment: where the optical head points, toward which partner, on which leg.

Each run of the alignment task (before the pan command, at the same rate):

1. The schedule. The optical plan (``<fs_root>/upload/optical_plan.txt``, format in
   `messages.optical_plan`) and each partner's mission (``upload/paths/vehicle_<j>.waypoints``,
   QGC WPL 110, turned into its path exactly as that partner's own autopilot does:
   `mission_from_items` then `build_path`) are read when the vehicle's mission becomes active
   (the cooperative start) and again whenever one of those files changes (their size and
   modification time, looked at every PLAN_POLL_PERIOD_S). A file that is absent or refused
   leaves no plan or no path for that partner: a refusal is reported once as a STATUSTEXT.
2. The partner: the plan's entry for the leg the mission manager says the vehicle is on, if
   the mission is active and that partner's path is known; otherwise there is none, the head
   is parked on the bow and the state is IDLE.
3. The rough angle (eqs. 16-20, `autopilot.control.alignment`): from the vehicle's OWN
   believed position and heading (the navigation estimate the control step used) to the
   partner's ESTIMATED position p_hat = p_d_j(L_j gamma_hat_j), gamma_hat_j the coordination
   session's estimate of that vehicle (never its true position). Before the partner has been
   heard, gamma_hat_j is the vehicle's own gamma: the value the coordination drives every
   gamma to, so the best guess there is. Without a navigation estimate the state is ROUGH
   and the head holds its last angle.
4. With OPT_ALIGN_MODE refined, the sweep state machine (`BeamAligner`, eq. 21) on top,
   fed with the last photodiode reading of the optical modem (dBm, from the tick): the end
   with the lower system id sweeps at twice OPT_SWP_F_HZ. A new partner starts a new aligner.
   While the partner's estimated range is beyond OPT_REFINE_RNG_M the link cannot close, so
   no power will ever answer a sweep: the aligner is reset and the head holds the rough angle.
5. The pan target (angle from the bow) for the pan axis, clamped to +-OPT_PAN_MAX_DEG.

The head is taken to sit at the vehicle's reference point (the autopilot has no mounting
offset of its own; the default head sits there too).

Reads: the mission's state and leg, the navigation estimate, the coordination session's
estimates, the photodiode readings (each tick), the pan servo's feedback, the plan and path
files. Writes: the pan target (`pan_target_rad`), `OpticalHeadStatus`, STATUSTEXTs.
Rate: OPT_PAN_RATE_HZ. Parameters: OPT_ALIGN_MODE, OPT_PAN_MAX_DEG, OPT_SWP_*, OPT_LOCK_DBM,
OPT_UNLOCK_S, OPT_REFINE_RNG_M, MIS_SPEED_M_S (the partners' mission speed when their file sets none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Protocol

from autopilot import optical_config
from autopilot.control import alignment as law
from autopilot.mission.path import Path, build_path
from autopilot.mission.waypoints import mission_from_items
from autopilot.nav.filter import NavEstimate
from autopilot.params import ParamStore
from autopilot.scheduler import Task
from autopilot.subsystems.base import Outbox, StatusText, mav
from autopilot.subsystems.mission_manager import MissionStatus
from autopilot.subsystems.navigation import NavigationStatus
from messages import lockstep as ls
from messages.geodesy import GeodeticOrigin
from messages.medusa_dialect import (
    MEDUSA_ALIGN_STATE_IDLE,
    MEDUSA_ALIGN_STATE_LOCKED,
    MEDUSA_ALIGN_STATE_ROUGH,
    MEDUSA_ALIGN_STATE_SWEEPING,
)
from messages.optical_plan import OpticalPlanError, PlanEntry, partner_on_leg, read_optical_plan
from messages.wpl import read_wpl

#: Simulated seconds between two looks at the plan and path files' sizes and times.
PLAN_POLL_PERIOD_S = 1.0
UPLOAD_DIR = "upload"
PLAN_FILE = "optical_plan.txt"
PATHS_DIR = "paths"
PARKED_RAD = 0.0

_STATES = {law.AlignState.ROUGH: MEDUSA_ALIGN_STATE_ROUGH, law.AlignState.SWEEPING: MEDUSA_ALIGN_STATE_SWEEPING,
           # Centring is the end of a sweep: the ground sees it as sweeping.
           law.AlignState.CENTRING: MEDUSA_ALIGN_STATE_SWEEPING,
           law.AlignState.LOCKED: MEDUSA_ALIGN_STATE_LOCKED}


def partner_path_file(fs_root: FsPath, vehicle_id: int) -> FsPath:
    return fs_root / UPLOAD_DIR / PATHS_DIR / f"vehicle_{vehicle_id}.waypoints"


def plan_file(fs_root: FsPath) -> FsPath:
    return fs_root / UPLOAD_DIR / PLAN_FILE


@dataclass(frozen=True)
class OpticalHeadStatus:
    partner_id: int = 0                        # the scheduled optical partner; 0 for none
    pan_angle_rad: float = math.nan            # the pan servo's feedback, rad from the bow, + starboard
    rx_power_dbm: float = math.nan             # the last photodiode reading; NaN before the first
    align_state: int = MEDUSA_ALIGN_STATE_IDLE  # a MEDUSA_ALIGN_STATE value


class MissionLegs(Protocol):
    """The mission manager as the alignment sees it."""

    @property
    def leg_index(self) -> int | None: ...
    def status(self) -> MissionStatus: ...


class OwnEstimate(Protocol):
    """The navigation subsystem: its status holds the estimate the control step used."""

    def status(self) -> NavigationStatus: ...


class PartnerEstimates(Protocol):
    """The coordination subsystem as the alignment sees it."""

    def gamma_hat(self, vehicle_id: int, t_s: float) -> float | None: ...


class PanFeedback(Protocol):
    @property
    def position_rad(self) -> float: ...


class BeamAlignment:
    def __init__(self, params: ParamStore, navigation: OwnEstimate, mission: MissionLegs,
                 coordination: PartnerEstimates, outbox: Outbox, fs_root: FsPath | None,
                 origin: GeodeticOrigin) -> None:
        self._params = params
        self._nav = navigation
        self._mission = mission
        self._coordination = coordination
        self._outbox = outbox
        self._fs_root = fs_root
        self._origin = origin
        self._own_id = params.get_int("SYSID_THISMAV")
        self.pan: PanFeedback | None = None    # the pan axis, once built (it reads our target)
        self._plan: list[PlanEntry] = []
        self._watched: list[tuple[str, FsPath]] | None = None  # _files(), until the plan changes
        self._paths: dict[int, Path] = {}
        self._signature: tuple | None = None
        self._next_poll_s = 0.0
        self._was_active = False
        self._reported: set[str] = set()
        self._gains = optical_config.alignment_gains(params)
        self._aligner: law.BeamAligner | None = None
        self._partner = 0
        self._state = MEDUSA_ALIGN_STATE_IDLE
        self._target_rad: float | None = PARKED_RAD
        self._power_dbm = math.nan
        self._last_status: OpticalHeadStatus | None = None

    # ------------------------------------------------------------ views
    def pan_target_rad(self) -> float | None:
        """The head's angle from the bow to command (rad), or None to hold the last."""
        return self._target_rad

    @property
    def partner_id(self) -> int:
        return self._partner

    @property
    def locks(self) -> int:
        """Locks of the current partner's aligner (0 without one)."""
        return self._aligner.locks if self._aligner is not None else 0

    def status(self) -> OpticalHeadStatus:
        pan_rad = self.pan.position_rad if self.pan is not None else math.nan
        last = self._last_status
        # Built again only when a value changed; the angles are compared by identity (the
        # same float object is the same value, and -0.0 is never taken for 0.0 nor a NaN
        # missed), which holds while the servo's feedback and the reading stay the same.
        if last is None or last.partner_id != self._partner or last.align_state != self._state \
                or last.pan_angle_rad is not pan_rad or last.rx_power_dbm is not self._power_dbm:
            last = self._last_status = OpticalHeadStatus(self._partner, pan_rad, self._power_dbm, self._state)
        return last

    # ------------------------------------------------------------ the task
    def alignment_task(self, t_s: float, dt_s: float) -> None:
        mission = self._mission.status()
        active = mission.state == ls.MISSION_ACTIVE
        if (active and not self._was_active) or t_s >= self._next_poll_s:
            self._next_poll_s = t_s + PLAN_POLL_PERIOD_S
            self._reload(force=active and not self._was_active)
        self._was_active = active
        leg = self._mission.leg_index
        partner = partner_on_leg(self._plan, leg) if active and leg is not None else None
        path = self._paths.get(partner) if partner is not None else None
        if partner is None or path is None:
            self._idle()
            return
        if partner != self._partner or self._aligner is None:
            self._partner = partner
            self._aligner = law.BeamAligner(
                self._gains, law.sweep_frequency_hz(self._own_id, partner, self._gains.sweep_slow_hz),
                optical_config.refined(self._params))
        self._point(t_s, path)

    def _point(self, t_s: float, path: Path) -> None:
        assert self._aligner is not None
        est: NavEstimate | None = self._nav.status().estimate
        gamma_hat = self._coordination.gamma_hat(self._partner, t_s)
        if gamma_hat is None:
            mission = self._mission.status()
            gamma_hat = mission.s_m / mission.path_length_m if mission.path_length_m > 0.0 else None
        rough_rad = None
        range_m = math.inf
        if est is not None and est.valid and gamma_hat is not None and math.isfinite(gamma_hat):
            p_hat = law.neighbour_estimate_ne_m(path.point, path.length_m, gamma_hat)
            rough_rad = law.beam_angle_rad((est.north_m, est.east_m), p_hat)
            range_m = math.hypot(p_hat[0] - est.north_m, p_hat[1] - est.east_m)
        if est is None or rough_rad is None:
            self._state = MEDUSA_ALIGN_STATE_ROUGH
            self._target_rad = None   # nothing to point at yet: hold
            return
        if range_m > optical_config.refine_range_m(self._params):
            self._aligner.reset()
            beam_rad = rough_rad
        else:
            power_W = optical_config.dbm_to_W(self._power_dbm) if math.isfinite(self._power_dbm) else math.nan
            beam_rad = self._aligner.update(t_s, rough_rad, power_W)
        self._state = _STATES[self._aligner.state]
        self._target_rad = law.clamp_pan_rad(law.pan_command_rad(beam_rad, est.psi_rad),
                                             optical_config.pan_travel_rad(self._params))

    def _idle(self) -> None:
        self._partner = 0
        self._aligner = None
        self._state = MEDUSA_ALIGN_STATE_IDLE
        self._target_rad = PARKED_RAD

    # ------------------------------------------------------------ the files
    def _files(self) -> list[tuple[str, FsPath]]:
        """The watched files and their names; kept while the plan that names them is."""
        assert self._fs_root is not None
        if self._watched is None:
            files = [plan_file(self._fs_root)] + [partner_path_file(self._fs_root, e.partner) for e in self._plan]
            self._watched = [(str(f), f) for f in files]
        return self._watched

    @staticmethod
    def _stamp(path: FsPath) -> tuple[int, int] | None:
        try:
            st = path.stat()
        except OSError:
            return None
        return st.st_size, st.st_mtime_ns

    def _reload(self, force: bool) -> None:
        if self._fs_root is None:
            return
        signature = tuple((name, self._stamp(f)) for name, f in self._files())
        if signature == self._signature and not force:
            return
        self._plan = self._read_plan()
        self._watched = None
        self._paths = {}
        for partner in sorted({e.partner for e in self._plan}):
            path = self._read_path(partner)
            if path is not None:
                self._paths[partner] = path
        # The plan may name new partners: their files are part of what is watched now.
        self._signature = tuple((name, self._stamp(f)) for name, f in self._files())

    def _read_plan(self) -> list[PlanEntry]:
        assert self._fs_root is not None
        path = plan_file(self._fs_root)
        if not path.exists():
            return []
        try:
            return read_optical_plan(path, self._own_id)
        except (OpticalPlanError, OSError) as exc:
            self._report(f"optical plan refused: {exc}")
            return []

    def _read_path(self, partner: int) -> Path | None:
        assert self._fs_root is not None
        file = partner_path_file(self._fs_root, partner)
        if not file.exists():
            return None
        try:
            m = mission_from_items(read_wpl(file), self._origin, self._params["MIS_SPEED_M_S"])
            return build_path(m.waypoints_ne_m, m.turn_radii_m)
        except (ValueError, OSError) as exc:
            self._report(f"path of optical partner {partner} refused: {exc}")
            return None

    def _report(self, text: str) -> None:
        if text not in self._reported:   # once, not at every poll
            self._reported.add(text)
            self._outbox.post(StatusText(mav.MAV_SEVERITY_WARNING, text))

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return [Task("alignment", optical_config.pan_rate_hz(self._params), self.alignment_task)]

    def on_tick(self, tick: ls.Tick) -> None:
        if tick.optical_power:
            self._power_dbm = tick.optical_power[-1].power_dbm

    def on_param_changed(self, name: str) -> None:
        if name.startswith("OPT_"):
            # New gains or a new law: the next step starts a fresh aligner for the partner.
            self._gains = optical_config.alignment_gains(self._params)
            self._aligner = None
