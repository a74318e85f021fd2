"""Scenario: everything a fleet run needs, from a TOML file plus command-line overrides.

The file `sitl/scenarios/demo.toml` holds the defaults (the demo's three-vehicle
lawnmower); any key left out of a user's file takes the default declared here.
Unknown keys are an error, so a typo never silently runs the default.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from autopilot.coop.coordination import CommGraph
from autopilot.optical_config import ALIGN_MODES
from autopilot.params import PARAMETERS
from messages.comms_modes import parse_comms
from messages.coord_graph import CoordGraphError, format_coord_graph, parse_coord_graph
from messages.hull import HullParams, check_lateral_offsets, check_start_poses
from messages.optical_plan import OpticalPlanError, PlanEntry, parse_optical_plan
from messages.ports import CAN_PORT_BASE, GCS_PORT, MAVLINK_PORT_BASE, PORT_MAX, UNPRIVILEGED_PORT_MIN
from messages.signing_key import SigningKeyError, signing_key_from_hex
from sitl.acoustic.medium import AcousticParams
from sitl.acoustic.spoofer import SpoofSpec
from sitl.devices.acoustic_modem import ModemParams
from sitl.devices.esc import EscParams
from sitl.devices.nav_sensors import NavSensorParams
from sitl.devices.pan_servo import PanServoParams
from sitl.formation_fit import fit_formation
from sitl.optical.spec import OpticalSpec
from sitl.scenario_settings import settings_table

DEFAULT_SCENARIO = Path(__file__).with_name("scenarios") / "demo.toml"
#: coop_neighbours' values, and the autopilot's COOP_NBR_MODE of each resolved one.
NEIGHBOUR_MODES = ("auto", "line", "heard", "explicit")
COOP_NBR_MODE = {"line": 0, "heard": 1, "explicit": 2}
#: With coop_neighbours = "auto", fleets up to this size use the line graph (the paper's three).
LINE_GRAPH_MAX_VEHICLES = 3


@dataclass(frozen=True)
class LawnmowerSpec:
    legs: int = 4
    leg_length_m: float = 100.0
    lane_spacing_m: float = 20.0
    turn_radius_m: float = 10.0
    heading_deg: float = 0.0
    speed_m_s: float = 0.5
    first_turn: str = "right"


@dataclass(frozen=True)
class CurrentSpec:
    north_m_s: float = 0.0
    east_m_s: float = 0.0
    walk_std_m_s_per_sqrt_s: float = 0.0
    walk_limit_m_s: float = 0.2


@dataclass(frozen=True)
class VehicleStart:
    """Initial pose relative to the start of the vehicle's own path, in that path's frame."""

    along_m: float = 0.0
    right_m: float = 0.0
    heading_error_deg: float = 0.0


@dataclass(frozen=True)
class FaultSpec:
    vehicle: int
    kill_at_s: float
    #: the launcher starts the killed autopilot again at this simulated time (None: it stays dead)
    restart_at_s: float | None = None


@dataclass(frozen=True)
class Scenario:
    vehicles: int = 3
    seed: int = 1
    duration_s: float = 1500.0
    speedup: float | None = None  # None = as fast as possible; 1.0 = real time
    physics_rate_hz: float = 100.0
    log_rate_hz: float = 10.0
    lockstep_timeout_s: float = 10.0
    can_port_base: int = CAN_PORT_BASE  # vehicle i's CAN bus is UDP port (base + i)
    formation_spacing_m: float = 3.0
    formation_offsets_m: tuple[float, ...] = ()
    origin_lat_deg: float = 38.6936
    origin_lon_deg: float = -9.2232
    stop_when_complete: bool = True
    no_mission: bool = False
    # How missions reach the vehicles: "mavlink" (the launcher uploads them as a ground
    # station, arms and sends the cooperative start) or "file" (given at boot, autostarted).
    mission_upload: str = "mavlink"
    # Simulated time of the cooperative start (mavlink upload): a hard time when the user sets
    # it (coop_start_fixed, set by load_scenario when a scenario file gives coop_start_s);
    # otherwise the earliest start, and the start follows the setup (sitl.ground_setup).
    coop_start_s: float = 20.0
    coop_start_fixed: bool = False
    setup_speedup: float = 10.0      # at most this pace of the world while the ground station sets up
    setup_timeout_s: float = 10.0    # simulated seconds a ground-station step may take
    mavlink_port_base: int = MAVLINK_PORT_BASE  # vehicle i answers MAVLink on UDP 127.0.0.1:(base + i)
    gcs_port: int = GCS_PORT         # every vehicle also streams telemetry to 127.0.0.1:gcs_port; 0 = off
    signing_key_hex: str = ""        # 64 hex digits: every vehicle signs and requires signed writes
    # 64 hex digits, the fleet's key on the acoustic link: every MEDUSA_COORD_STATE is signed
    # and only validly signed, fresh ones are acted on
    acoustic_signing_key_hex: str = ""
    # Cooperative path following: how vehicles decide to broadcast gamma over the acoustic
    # link: "continuous" (ideal exchange, every control step, no channel), "periodic:HZ",
    # "time" (eq. 14) or "state" (eq. 15).
    comms: str = "state"
    # Beam alignment law of every vehicle's optical head for the whole run: "rough"
    # (eqs. 16-20) or "refined" (eq. 21's sweep on top); sets OPT_ALIGN_MODE.
    align: str = "refined"
    # The coordination graph (the autopilots' COOP_NBR_MODE): "line" (i-1, i+1: our reading of
    # the paper's three-vehicle Fig. 6), "heard" (every vehicle heard within COOP_NBR_TOUT_S,
    # the acoustic link being a broadcast medium), "explicit" (the edges of coord_graph, put on
    # every vehicle as upload/coord_graph.txt), or "auto": the line up to
    # LINE_GRAPH_MAX_VEHICLES vehicles, heard above (a line's connectivity falls as 1/N^2).
    coop_neighbours: str = "auto"
    coord_graph: tuple[tuple[int, int], ...] = ()   # explicit mode's edges, [[1, 2], [2, 3], ...]
    coord_converged_m: float = 1.0   # coordination error at or below which the fleet counts as converged
    coord_steady_after_s: float = 30.0  # steady-state statistics start this long after convergence
    lawnmower: LawnmowerSpec = LawnmowerSpec()
    current: CurrentSpec = CurrentSpec()
    sensors: NavSensorParams = NavSensorParams()
    esc: EscParams = EscParams()
    starts: tuple[VehicleStart, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    # Attackers in the water (sitl/acoustic/spoofer.py): each an extra modem that forges
    # MEDUSA_COORD_STATE in a vehicle's name on a schedule
    spoof: tuple[SpoofSpec, ...] = ()
    autopilot_params: dict[str, float] = field(default_factory=dict)
    acoustic: AcousticParams = AcousticParams()
    modem: ModemParams = ModemParams()
    # The optical link (off unless enabled): link budget, modem, heads; and each vehicle's
    # pan servo, which exists only with the optical link.
    optical: OpticalSpec = OpticalSpec()
    pan: PanServoParams = PanServoParams()
    # The optical schedule the ground uploads, vehicle id (a string, as TOML keys are) ->
    # plan text in the format of messages.optical_plan. Empty: the default lane rule for
    # every vehicle; given: exactly these plans, a vehicle left out has no optical partner.
    optical_plan: dict[str, str] = field(default_factory=dict)
    # Every vehicle's hull footprint and the margin plans keep (messages.hull): the world
    # records contacts of the footprints, the launcher refuses formations and starts that
    # break the margin.
    hull: HullParams = HullParams()
    # true: the first hull contact ends the run (the launcher exits 1); false: only recorded
    stop_on_contact: bool = False

    def offsets_m(self) -> list[float]:
        if self.formation_offsets_m:
            if len(self.formation_offsets_m) < self.vehicles:
                raise ValueError(
                    f"formation_offsets_m has {len(self.formation_offsets_m)} entries for {self.vehicles} vehicles")
            return list(self.formation_offsets_m[: self.vehicles])
        centre = (self.vehicles - 1) / 2.0
        return [(i - centre) * self.formation_spacing_m for i in range(self.vehicles)]

    def optical_plans(self) -> dict[int, list[PlanEntry]] | None:
        """The ``[optical_plan]`` table parsed per vehicle id, or None for the default rule."""
        if not self.optical_plan:
            return None
        plans: dict[int, list[PlanEntry]] = {}
        for key, text in self.optical_plan.items():
            if not (str(key).isascii() and str(key).isdigit() and 1 <= int(key) <= self.vehicles):
                raise ValueError(f"[optical_plan] key {key!r} is not a vehicle id 1..{self.vehicles}")
            if not isinstance(text, str):
                raise ValueError(f"[optical_plan] {key}: the plan must be a string of plan lines")
            try:
                plans[int(key)] = parse_optical_plan(text, int(key))
            except OpticalPlanError as exc:
                raise ValueError(f"[optical_plan] vehicle {key}: {exc}") from None
            for entry in plans[int(key)]:
                if entry.partner > self.vehicles:
                    raise ValueError(f"[optical_plan] vehicle {key}: partner {entry.partner} is not "
                                     f"in a fleet of {self.vehicles}")
        return plans

    def neighbour_mode(self) -> str:
        """The graph every autopilot uses: coop_neighbours with "auto" resolved."""
        if self.coop_neighbours != "auto":
            return self.coop_neighbours
        return "line" if self.vehicles <= LINE_GRAPH_MAX_VEHICLES else "heard"

    def _check_coord_graph(self) -> None:
        if self.coop_neighbours not in NEIGHBOUR_MODES:
            raise ValueError(f"coop_neighbours must be one of {list(NEIGHBOUR_MODES)}, got {self.coop_neighbours!r}")
        if "COOP_NBR_MODE" in self.autopilot_params:
            raise ValueError("set the coordination graph with the scenario's coop_neighbours key, "
                             "not with COOP_NBR_MODE in [autopilot_params]")
        if self.coop_neighbours != "explicit":
            if self.coord_graph:
                raise ValueError("coord_graph is given but coop_neighbours is not \"explicit\"")
            return
        if not self.coord_graph:
            raise ValueError("coop_neighbours = \"explicit\" needs coord_graph, a list of [i, j] edges")
        try:
            edges = parse_coord_graph(format_coord_graph(self.coord_graph))
        except (CoordGraphError, TypeError, ValueError) as exc:
            raise ValueError(f"coord_graph: {exc}") from None
        outside = sorted({v for e in edges for v in e if v > self.vehicles})
        if outside:
            raise ValueError(f"coord_graph names vehicle(s) {outside}, the fleet has {self.vehicles}")
        try:
            CommGraph.from_edges(edges, ids=range(1, self.vehicles + 1))
        except ValueError as exc:
            raise ValueError(f"coord_graph: {exc}") from None

    def start(self, index: int) -> VehicleStart:
        return self.starts[index] if index < len(self.starts) else VehicleStart()

    def start_poses(self) -> list[tuple[float, float, float]]:
        """Each vehicle's start (along_m, right_m, heading_rad) in the frame of the survey's
        first leg, its origin at the reference path's start: every vehicle's path starts
        abreast at its lateral offset (gcs_tools.survey), and its [[starts]] entry moves it
        from there (as sitl.fleet.initial_states places it)."""
        return [(self.start(i).along_m, offset + self.start(i).right_m,
                 math.radians(self.start(i).heading_error_deg)) for i, offset in enumerate(self.offsets_m())]

    def _check_separation(self) -> None:
        """Formation lanes at least beam + margin apart, and no two start footprints too close."""
        key = "formation_offsets_m" if self.formation_offsets_m else "formation_spacing_m"
        check_lateral_offsets(self.offsets_m(), self.hull, key)
        check_start_poses(self.start_poses(), self.hull, "[[starts]]",
                          "move them apart with along_m / right_m in [[starts]], or widen "
                          f"{key}")

    def validate(self) -> Scenario:
        if not 1 <= self.vehicles <= 255:
            raise ValueError(f"vehicles must be 1..255, got {self.vehicles}")
        if not self.duration_s > 0:
            raise ValueError("duration_s must be positive")
        if self.speedup is not None and not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise ValueError(f"speedup must be a positive factor or 'max', got {self.speedup}")
        if not 10.0 <= self.physics_rate_hz <= 10000.0:
            raise ValueError("physics_rate_hz must be within 10..10000")
        if not 0 < self.log_rate_hz <= self.physics_rate_hz:
            raise ValueError("log_rate_hz must be positive and at most physics_rate_hz")
        if not UNPRIVILEGED_PORT_MIN <= self.can_port_base <= PORT_MAX - self.vehicles:
            raise ValueError("can_port_base out of range")
        parse_comms(self.comms)
        if self.align not in ALIGN_MODES:
            raise ValueError(f"align must be one of {sorted(ALIGN_MODES)}, got {self.align!r}")
        if "OPT_ALIGN_MODE" in self.autopilot_params:
            raise ValueError("set the alignment law with the scenario's align key (or --align), "
                             "not with OPT_ALIGN_MODE in [autopilot_params]")
        if not (self.coord_steady_after_s >= 0 and math.isfinite(self.coord_steady_after_s)):
            raise ValueError("coord_steady_after_s must be a finite time >= 0 s")
        if not (self.coord_converged_m > 0 and math.isfinite(self.coord_converged_m)):
            raise ValueError("coord_converged_m must be a positive distance")
        if self.mission_upload not in ("mavlink", "file"):
            raise ValueError(f"mission_upload must be 'mavlink' or 'file', got {self.mission_upload!r}")
        if not (self.coop_start_s >= 0 and math.isfinite(self.coop_start_s)):
            raise ValueError("coop_start_s must be a finite time >= 0 s")
        if not isinstance(self.coop_start_fixed, bool):
            raise ValueError(f"coop_start_fixed must be true or false, got {self.coop_start_fixed!r}")
        if not (self.setup_speedup > 0 and math.isfinite(self.setup_speedup)):
            raise ValueError("setup_speedup must be a positive factor")
        if not self.setup_timeout_s > 0:
            raise ValueError("setup_timeout_s must be positive")
        if not UNPRIVILEGED_PORT_MIN <= self.mavlink_port_base <= PORT_MAX - self.vehicles:
            raise ValueError("mavlink_port_base out of range")
        if not (self.gcs_port == 0 or UNPRIVILEGED_PORT_MIN <= self.gcs_port <= PORT_MAX):
            raise ValueError(f"gcs_port must be 0 (off) or a port {UNPRIVILEGED_PORT_MIN}..{PORT_MAX}")
        for key_name in ("signing_key_hex", "acoustic_signing_key_hex"):
            if getattr(self, key_name):
                try:
                    signing_key_from_hex(getattr(self, key_name))
                except SigningKeyError as exc:
                    raise ValueError(f"{key_name}: {exc}") from None
        for f in self.faults:
            if not 1 <= f.vehicle <= self.vehicles:
                raise ValueError(f"fault names vehicle {f.vehicle}, fleet has {self.vehicles}")
            if f.restart_at_s is not None and not f.restart_at_s > f.kill_at_s:
                raise ValueError(f"[[faults]] vehicle {f.vehicle}: restart_at_s = {f.restart_at_s:g} must be "
                                 f"after kill_at_s = {f.kill_at_s:g}")
        for k, sp in enumerate(self.spoof, start=1):
            if not isinstance(sp, SpoofSpec):
                raise ValueError(f"[[spoof]] #{k} must be a table of {[f.name for f in fields(SpoofSpec)]}")
            if sp.as_vehicle > self.vehicles:
                raise ValueError(f"[[spoof]] #{k}: as_vehicle = {sp.as_vehicle} is not a vehicle of this fleet "
                                 f"(1..{self.vehicles})")
        if not isinstance(self.stop_on_contact, bool):
            raise ValueError(f"stop_on_contact must be true or false, got {self.stop_on_contact!r}")
        self._check_separation()
        self._check_coord_graph()
        self.optical_plans()
        if self.optical.enabled:
            pan_max_deg = self.autopilot_params.get("OPT_PAN_MAX_DEG", _default_param("OPT_PAN_MAX_DEG"))
            if pan_max_deg > self.pan.travel_deg:
                raise ValueError(f"[pan] travel_deg = {self.pan.travel_deg:g} is less than the autopilot's "
                                 f"OPT_PAN_MAX_DEG = {pan_max_deg:g}: the servo would refuse its commands")
        return self


def _default_param(name: str) -> float:
    """A parameter's default, from the autopilot's registry (the only place it lives)."""
    return next(p.default for p in PARAMETERS if p.name == name)


_NESTED = {"lawnmower": LawnmowerSpec, "current": CurrentSpec, "sensors": NavSensorParams, "esc": EscParams,
           "acoustic": AcousticParams, "modem": ModemParams, "optical": OpticalSpec, "pan": PanServoParams,
           "hull": HullParams}
#: The scenario's tables (``[lawnmower]``...), whose keys a setting names as ``TABLE.KEY``.
SCENARIO_TABLES = _NESTED


def _build(cls, table: dict[str, Any], where: str):
    known = {f.name for f in fields(cls)}
    unknown = set(table) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
    try:
        return cls(**table)
    except ValueError as exc:
        raise ValueError(f"{where} {exc}") from None


def load_scenario(path: Path | None = None, settings: dict[str, Any] | None = None, **overrides: Any) -> Scenario:
    """Defaults <- demo.toml <- the user's file <- settings <- overrides (e.g. from the command line).

    ``settings`` are NAME -> value pairs (sitl.scenario_settings: ``lawnmower.legs``,
    ``ETC_THETA``...), merged as one more file would be.

    The formation geometry the user left to the defaults is then fitted to the fleet size
    (sitl.formation_fit); what the user's file or the overrides set is kept as given."""
    data: dict[str, Any] = {}
    explicit: set[str] = {k for k, v in overrides.items() if v is not None}
    for p in [DEFAULT_SCENARIO] + ([path] if path is not None and Path(path) != DEFAULT_SCENARIO else []):
        with open(p, "rb") as fh:
            table = tomllib.load(fh)
        if p != DEFAULT_SCENARIO:
            explicit |= _key_names(table)
        _merge(data, table)
    if settings:
        table = settings_table(settings, Scenario, _NESTED)
        explicit |= _key_names(table)
        _merge(data, table)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in _NESTED:
            kwargs[key] = _build(_NESTED[key], value, f"[{key}]")
        elif key == "starts":
            kwargs[key] = tuple(_build(VehicleStart, v, "[[starts]]") for v in value)
        elif key == "faults":
            kwargs[key] = tuple(_build(FaultSpec, v, "[[faults]]") for v in value)
        elif key == "spoof":
            kwargs[key] = _spoof_table(value)
        elif key == "formation_offsets_m":
            kwargs[key] = tuple(float(v) for v in value)
        elif key == "coord_graph":
            kwargs[key] = _edges(value)
        elif key == "speedup":
            kwargs[key] = parse_speedup(value)
        else:
            kwargs[key] = value
    scenario = _build(Scenario, kwargs, "scenario")
    scenario = replace(scenario, **{k: v for k, v in overrides.items() if v is not None})
    if "coop_start_s" in explicit:
        scenario = replace(scenario, coop_start_fixed=True)
    return fit_formation(scenario, explicit).validate()


def _edges(value: Any) -> tuple[tuple[int, int], ...]:
    """coord_graph's [[i, j], ...] as a tuple of pairs; ValueError for another shape."""
    if not isinstance(value, list) or not all(isinstance(e, list) and len(e) == 2 for e in value):
        raise ValueError(f"coord_graph must be a list of [i, j] edges, got {value!r}")
    if not all(isinstance(v, int) and not isinstance(v, bool) for e in value for v in e):
        raise ValueError(f"coord_graph: vehicle ids must be integers, got {value!r}")
    return tuple((e[0], e[1]) for e in value)


def _spoof_table(value: Any) -> tuple[SpoofSpec, ...]:
    """The ``[[spoof]]`` array of tables, each entry checked, named by its place if wrong."""
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ValueError("spoof must be an array of tables: [[spoof]] as_vehicle = 2, from_s = 200, ...")
    required = {f.name for f in fields(SpoofSpec) if f.default is MISSING}
    specs = []
    for k, table in enumerate(value, start=1):
        missing = required - set(table)
        if missing:
            raise ValueError(f"[[spoof]] #{k}: missing key(s) {sorted(missing)}")
        specs.append(_build(SpoofSpec, table, f"[[spoof]] #{k}"))
    return tuple(specs)


def _key_names(table: dict[str, Any]) -> set[str]:
    """The keys a TOML table sets, a nested table's as "table.key" (and the table's own name)."""
    names = set()
    for key, value in table.items():
        names.add(key)
        if isinstance(value, dict):
            names |= {f"{key}.{sub}" for sub in value}
    return names


def parse_speedup(value: Any) -> float | None:
    if isinstance(value, str):
        if value.strip().lower() == "max":
            return None
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"speedup must be a number or 'max', got {value!r}") from None
    return float(value)


def _merge(into: dict[str, Any], new: dict[str, Any]) -> None:
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v
