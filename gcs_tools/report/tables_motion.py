"""Data tables of the motion figures (paper Figs. 7a, 7b, 8), built from a run folder.

Reads:   a ``RunFolder``: vehicle_<i>.csv (truth at the log rate), vehicle_<i>_coord.csv
         (gamma and the broadcast flag), optical.csv (true pointing errors, schedule) and
         missions/vehicle_<i>.waypoints.
Writes:  nothing; every function returns a frozen dataclass of arrays that a figure draws
         and a test checks. Pure apart from reading the (cached) run folder.
Params:  the module constants below (snapshot counts, window lengths).

Frames: north-east, metres; angles from north, clockwise positive (the simulator's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.mission.waypoints import mission_from_items
from gcs_tools.report.run_folder import RunFolder, Table, n_rows
from messages import lockstep as ls
from messages.geodesy import DEFAULT_ORIGIN
from messages.wpl import read_wpl
from sitl.path_geometry import reference_path

#: Formation snapshots drawn on the trajectories of Fig. 7a.
FIG7A_SNAPSHOTS = 6
#: Spacing of the points sampled along a planned path to draw it, m.
PATH_SAMPLE_STEP_M = 0.5
#: Any speed will do to rebuild a path's geometry (speed does not change it), m/s.
_GEOMETRY_SPEED_M_S = 1.0
#: Fig. 8: length of each zoomed window, from the pair's first instant in optical range, s.
FIG8_WINDOW_S = 24.0
#: Fig. 8: interval between drawn vehicle poses and beam axes, s.
FIG8_STEP_S = 2.0
#: Fig. 8: the window opens this long before the pair first comes in range, s.
FIG8_LEAD_S = 2.0
#: The pairs zoomed in Fig. 8 (a, b), as in the paper: path 1 with 2, path 2 with 3.
FIG8_PAIRS = ("1-2", "2-3")


# ----------------------------------------------------------------------------- Fig. 7a

@dataclass(frozen=True)
class Trajectory:
    vehicle: int
    t_s: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray
    planned_north_m: np.ndarray | None    # None: no mission file in the run folder
    planned_east_m: np.ndarray | None


@dataclass(frozen=True)
class TrajectoryTable:
    """Fig. 7a: true tracks, planned paths and formation snapshots (vehicle order)."""

    tracks: tuple[Trajectory, ...]
    snapshot_t_s: np.ndarray                       # (k,)
    snapshot_north_m: np.ndarray                   # (k, n_vehicles)
    snapshot_east_m: np.ndarray


def planned_path_ne(run: RunFolder, vid: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The planned path of vehicle ``vid`` sampled along its length, or None.

    The mission file gives latitude and longitude; they are put back into the local frame
    of the stack's default origin (the scenario's, unless a scenario moved it), and the
    path is rebuilt with the simulator's own geometry, as the fleet launcher does.
    """
    path_file = run.mission_file(vid)
    if not path_file.is_file():
        return None
    try:
        mission = mission_from_items(read_wpl(path_file), DEFAULT_ORIGIN, _GEOMETRY_SPEED_M_S)
        path = reference_path(mission.waypoints_ne_m, mission.turn_radii_m)
    except ValueError:
        return None
    n_samples = max(2, math.ceil(path.length_m / PATH_SAMPLE_STEP_M) + 1)
    poses = [path.pose(s) for s in np.linspace(0.0, path.length_m, n_samples)]
    return np.array([p[0] for p in poses]), np.array([p[1] for p in poses])


def mission_span_s(run: RunFolder) -> tuple[float, float] | None:
    """(first instant any mission runs, last vehicle's completion or end of log), or None."""
    starts, ends = [], []
    for vid in run.vehicle_ids:
        v = run.vehicle(vid)
        if not n_rows(v) or "mission_state" not in v:
            continue
        state = v["mission_state"]
        active = np.flatnonzero(state == ls.MISSION_ACTIVE)
        if active.size:
            starts.append(v["t_s"][active[0]])
        done = np.flatnonzero(state == ls.MISSION_COMPLETE)
        ends.append(v["t_s"][done[0]] if done.size else v["t_s"][-1])
    if not starts:
        return None
    return float(min(starts)), float(max(ends))


def trajectory_table(run: RunFolder, n_snapshots: int = FIG7A_SNAPSHOTS) -> TrajectoryTable:
    tracks = []
    for vid in run.vehicle_ids:
        v = run.vehicle(vid)
        if not n_rows(v):
            continue
        planned = planned_path_ne(run, vid)
        tracks.append(Trajectory(vid, v["t_s"], v["north_m"], v["east_m"],
                                 None if planned is None else planned[0],
                                 None if planned is None else planned[1]))
    span = mission_span_s(run)
    if span is None or not tracks:
        empty = np.zeros((0, len(tracks)))
        return TrajectoryTable(tuple(tracks), np.zeros(0), empty, empty)
    snap_t = np.linspace(span[0], span[1], n_snapshots)
    north = np.array([[np.interp(t, tr.t_s, tr.north_m) for tr in tracks] for t in snap_t])
    east = np.array([[np.interp(t, tr.t_s, tr.east_m) for tr in tracks] for t in snap_t])
    return TrajectoryTable(tuple(tracks), snap_t, north, east)


# ----------------------------------------------------------------------------- Fig. 7b

@dataclass(frozen=True)
class GammaSeries:
    vehicle: int
    t_s: np.ndarray
    gamma: np.ndarray
    broadcast_t_s: np.ndarray          # instants the vehicle's trigger sent its state
    broadcast_gamma: np.ndarray        # its gamma at those instants (where the marker sits)


@dataclass(frozen=True)
class GammaTable:
    """Fig. 7b: each vehicle's coordination state and its broadcast instants."""

    comms: str
    series: tuple[GammaSeries, ...]

    def broadcasts(self) -> dict[int, int]:
        return {s.vehicle: len(s.broadcast_t_s) for s in self.series}


def gamma_table(run: RunFolder) -> GammaTable:
    series = []
    for vid in run.vehicle_ids:
        c = run.coord(vid)
        if not n_rows(c):
            continue
        sent = c["sent"] == 1
        series.append(GammaSeries(vid, c["t_s"], c["gamma"], c["t_s"][sent], c["gamma"][sent]))
    return GammaTable(str(run.report.get("comms", "?")), tuple(series))


# ----------------------------------------------------------------------------- Fig. 8

@dataclass(frozen=True)
class BeamSnapshot:
    t_s: float
    north_m: tuple[float, float]       # vehicle i, vehicle j
    east_m: tuple[float, float]
    axis_rad: tuple[float, float]      # beam axis world angle, from north clockwise
    misalign_deg: tuple[float, float]
    link_up: bool


@dataclass(frozen=True)
class BeamTable:
    """Fig. 8: one pair's tracks and beam axes over a window while it aligns."""

    pair: str
    vehicles: tuple[int, int]
    t0_s: float
    t1_s: float
    track_north_m: tuple[np.ndarray, np.ndarray]
    track_east_m: tuple[np.ndarray, np.ndarray]
    snapshots: tuple[BeamSnapshot, ...]


def pair_vehicles(pair: str) -> tuple[int, int]:
    low, high = pair.split("-")
    return int(low), int(high)


def scheduled_in_range(rows: Table, i: int, j: int, range_m: float) -> np.ndarray:
    """Per row of one pair: both ends scheduled with each other and within ``range_m``.

    The definition of sitl.optical_metrics ("in range"), on columns.
    """
    return ((rows["partner_i"] == j) & (rows["partner_j"] == i) & (rows["range_m"] <= range_m))


def pair_rows(run: RunFolder, pair: str) -> Table:
    opt = run.optical()
    if not n_rows(opt):
        return {}
    mask = opt["pair"] == pair
    return {name: col[mask] for name, col in opt.items()}


def optical_range_m(run: RunFolder) -> float:
    return float(run.report.get("optical", {}).get("range_m") or math.inf)


def beam_table(run: RunFolder, pair: str, window_s: float = FIG8_WINDOW_S,
               step_s: float = FIG8_STEP_S) -> BeamTable | None:
    """The pair's first alignment: None if the pair never came in range (or no data).

    The pan angle is not logged, so each beam axis is rebuilt from the truth the world
    logs: optical.csv's misalignment is the head's axis minus its true bearing to the
    partner (sitl.optical.medium.pointing_errors_rad), so axis = bearing + misalignment.
    """
    rows = pair_rows(run, pair)
    i, j = pair_vehicles(pair)
    vi, vj = run.vehicle(i), run.vehicle(j)
    if not n_rows(rows) or not n_rows(vi) or not n_rows(vj):
        return None
    in_range = scheduled_in_range(rows, i, j, optical_range_m(run))
    if not in_range.any():
        return None
    t_first = float(rows["t_s"][np.flatnonzero(in_range)[0]])
    t0, t1 = t_first - FIG8_LEAD_S, t_first - FIG8_LEAD_S + window_s
    tracks = []
    for v in (vi, vj):
        keep = (v["t_s"] >= t0) & (v["t_s"] <= t1)
        tracks.append((v["north_m"][keep], v["east_m"][keep]))
    snapshots = []
    for t in np.arange(max(t0, rows["t_s"][0]), t1 + 0.5 * step_s, step_s):
        k = int(np.argmin(np.abs(rows["t_s"] - t)))
        tk = float(rows["t_s"][k])
        ni, ei = float(np.interp(tk, vi["t_s"], vi["north_m"])), float(np.interp(tk, vi["t_s"], vi["east_m"]))
        nj, ej = float(np.interp(tk, vj["t_s"], vj["north_m"])), float(np.interp(tk, vj["t_s"], vj["east_m"]))
        bearing_ij = math.atan2(ej - ei, nj - ni)
        mi, mj = float(rows["misalign_i_deg"][k]), float(rows["misalign_j_deg"][k])
        axes = (bearing_ij + math.radians(mi), bearing_ij + math.pi + math.radians(mj))
        snapshots.append(BeamSnapshot(tk, (ni, nj), (ei, ej), axes, (mi, mj), bool(rows["link_up"][k] == 1)))
    return BeamTable(pair, (i, j), t0, t1, (tracks[0][0], tracks[1][0]), (tracks[0][1], tracks[1][1]),
                     tuple(snapshots))
