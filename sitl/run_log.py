"""The run folder: per-vehicle time series (truth beside belief), candump logs, metrics.

Writes, for vehicle i:
- `vehicle_<i>.csv`: one row every log period; truth, thrusters, the autopilot's belief
  and the truth cross-track error against the vehicle's planned path. Numbers are
  written with fixed precision, so two runs with the same seed give identical files.
- `vehicle_<i>_can.log`: every frame on the vehicle's CAN bus in candump's log format
  (python-can's CanutilsLogWriter), timestamps in simulated seconds.

and for the fleet `fleet.csv` (the coordination error at every log row) and `contacts.csv`
(one row per hull contact event, sitl.separation; the header alone when there was none).

Keeps the cross-track statistics that `report.json` gives (RMS on the straight legs,
after a settling time).  The truth cross-track and progress are measured on the
simulator's own path of each mission (sitl.path_geometry), not with the autopilot's code.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import can

from messages import lockstep as ls
from messages.units import US_PER_S
from sitl.coordination_metrics import CoordinationMetrics
from sitl.dynamics import medusa
from sitl.path_geometry import ReferencePath
from sitl.separation import CONTACT_CSV_COLUMNS, ContactEvent

# The direction mark that ends a candump log line (as python-can's CanutilsLogWriter writes it).
_CANDUMP_RX_EOL = " R\n"
_CANDUMP_TX_EOL = " T\n"

CSV_COLUMNS = (
    "t_s", "north_m", "east_m", "psi_rad", "u_m_s", "v_m_s", "r_rad_s",
    "current_north_m_s", "current_east_m_s",
    "thrust_port_N", "thrust_stbd_N", "rpm_port", "rpm_stbd", "esc_cmd_port_pct", "esc_cmd_stbd_pct",
    "est_north_m", "est_east_m", "est_psi_rad", "est_u_m_s", "est_s_m", "est_cross_track_m", "mission_state",
    "cross_track_m", "on_straight", "autopilot_alive", "gamma_true",
)
FLEET_CSV_COLUMNS = ("t_s", "coordination_error_m")
# Cross-track statistics start this long after the vehicle's mission started, once it has
# settled onto its path.
CROSS_TRACK_SETTLE_S = 30.0
# Window for the local closest-point search, so a vehicle never snaps to another lane.
CLOSEST_POINT_WINDOW_M = 20.0


@dataclass
class CrossTrackStats:
    sum_sq_m2: float = 0.0
    samples: int = 0
    max_abs_m: float = 0.0

    def add(self, e_m: float) -> None:
        self.sum_sq_m2 += e_m * e_m
        self.samples += 1
        self.max_abs_m = max(self.max_abs_m, abs(e_m))

    @property
    def rms_m(self) -> float | None:
        return math.sqrt(self.sum_sq_m2 / self.samples) if self.samples else None


@dataclass
class VehicleTrack:
    path: ReferencePath | None
    s_hint_m: float | None = None
    stats: CrossTrackStats = field(default_factory=CrossTrackStats)
    mission_started_s: float | None = None  # first row with the mission running
    #: the truth cross-track of the latest row if the vehicle was then running on a straight
    #: leg (for the progress display's worst vehicle), else None; m
    latest_cross_track_m: float | None = None


@dataclass(frozen=True)
class TruthSnapshot:
    """The world's truth at one instant, as plain lists, for a CSV row written later."""

    t_us: int
    state: list[list[float]]             # per vehicle: medusa state vector (m, rad, m/s, rad/s)
    current_ne_m_s: tuple[float, float]
    thrust_N: list[list[float]]          # per vehicle: port, starboard
    rpm: list[list[float]]
    commanded_percent: list[list[float]]


def _f(x: float, digits: int = 4) -> str:
    # Fixed precision keeps files identical across runs and platforms' repr quirks.
    return f"{x:.{digits}f}"


# A vehicle row's fields in fixed precision, as printf templates: "%.Nf" % x is the text of
# _f(x, N) (both are Python's fixed-point float formatting) and "%s" % n that of the csv module
# for an int. None of those texts holds a comma, quote or line break, so the csv module would
# quote none of them and the row is these texts joined by commas (tests/test_run_log_rows.py).
# The truth: t, state (6), current (2), thrust (2), rpm (2), commanded % (2)
_TRUTH_ROW = ",".join(["%.2f"] + ["%.4f"] * 8 + ["%.3f"] * 2 + ["%.1f"] * 2 + ["%.2f"] * 2)
# the belief: north, east, psi, u, s, cross-track, mission state; empty without a belief
_BELIEF_ROW = ",".join(["%.4f"] * 4 + ["%.3f", "%.4f", "%s"])
_NO_BELIEF_ROW = "," * 6
# the truth cross-track (empty off the path), on a straight, autopilot alive, gamma
_TRACK_ROW = "%.4f,%s,%s,%.6f\n"
_NO_CROSS_TRACK_ROW = ",%s,%s,%.6f\n"


def _vehicle_row(t_s: float, x: list[float], cur: tuple[float, float], thrust: list[float], rpm: list[float],
                 cmd: list[float], b: ls.Belief | None, cross_m: float | None, straight: bool, alive: int,
                 gamma: float) -> str:
    """One line of vehicle_<i>.csv, the text csv.writer writes for the row of CSV_COLUMNS."""
    truth = _TRUTH_ROW % (t_s, x[0], x[1], x[2], x[3], x[4], x[5], cur[0], cur[1],
                          thrust[0], thrust[1], rpm[0], rpm[1], cmd[0], cmd[1])
    belief = (_BELIEF_ROW % (b.north_m, b.east_m, b.psi_rad, b.u_m_s, b.s_m, b.cross_track_m, b.mission_state)
              if b else _NO_BELIEF_ROW)
    track = (_TRACK_ROW % (cross_m, int(straight), alive, gamma) if cross_m is not None
             else _NO_CROSS_TRACK_ROW % (int(straight), alive, gamma))
    return f"{truth},{belief},{track}"


class RunLog:
    def __init__(self, out_dir: FsPath, vehicle_ids: list[int], paths: list[ReferencePath | None],
                 can_channel_labels: list[str], coord_converged_m: float = 1.0,
                 coord_steady_after_s: float = 0.0) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        self.out_dir = out_dir
        self.vehicle_ids = vehicle_ids
        self.tracks = [VehicleTrack(p) for p in paths]
        self._csv_files = [open(out_dir / f"vehicle_{vid}.csv", "w", newline="") for vid in vehicle_ids]
        self._csv = [csv.writer(f, lineterminator="\n") for f in self._csv_files]
        for w in self._csv:
            w.writerow(CSV_COLUMNS)
        self._can_labels = can_channel_labels
        self._can_writers = [
            can.CanutilsLogWriter(str(out_dir / f"vehicle_{vid}_can.log"), channel=label)
            for vid, label in zip(vehicle_ids, can_channel_labels, strict=True)
        ]
        self.can_frames = [0] * len(vehicle_ids)
        self._last_t_us: int | None = None
        self.coordination = CoordinationMetrics(coord_converged_m, coord_steady_after_s)
        lengths = [p.length_m for p in paths if p is not None]
        self._mean_length_m = sum(lengths) / len(lengths) if lengths else 0.0
        self._fleet_file = open(out_dir / "fleet.csv", "w", newline="")
        self._fleet_csv = csv.writer(self._fleet_file, lineterminator="\n")
        self._fleet_csv.writerow(FLEET_CSV_COLUMNS)
        self._contacts_file = open(out_dir / "contacts.csv", "w", newline="")
        self._contacts_csv = csv.writer(self._contacts_file, lineterminator="\n")
        self._contacts_csv.writerow(CONTACT_CSV_COLUMNS)

    def contact(self, event: ContactEvent) -> None:
        """A row of contacts.csv: the start of a hull contact."""
        self._contacts_csv.writerow(event.csv_row())

    def can_frame(self, i: int, msg: can.Message) -> None:
        label = self._can_labels[i]
        msg.channel = label
        writer = self._can_writers[i]
        timestamp = msg.timestamp
        if (type(label) is str and msg.is_extended_id
                and not (msg.is_error_frame or msg.is_remote_frame or msg.is_fd)
                and writer.last_timestamp is not None and timestamp is not None
                and timestamp >= writer.last_timestamp):
            # Every SITL frame after the first: the line CanutilsLogWriter writes, without
            # its per-frame branches (tests/test_run_log_can.py checks the two agree). The
            # writer's own path keeps the first frame and every other kind of frame.
            channel = f"can{label}" if label.isdigit() else label
            eol = _CANDUMP_RX_EOL if msg.is_rx else _CANDUMP_TX_EOL
            writer.file.write(f"({timestamp:f}) {channel} {msg.arbitration_id:08X}#{msg.data.hex().upper()}{eol}")
        else:
            writer.on_message_received(msg)
        self.can_frames[i] += 1

    def sample(self, snap: TruthSnapshot, autopilots: dict) -> None:
        """One CSV row per vehicle: the truth in ``snap`` beside each autopilot's belief at that time."""
        if snap.t_us == self._last_t_us:
            return
        self._last_t_us = snap.t_us
        t_s = snap.t_us / US_PER_S
        cur = snap.current_ne_m_s
        gammas: list[float] = []
        all_running = True
        for i, f in enumerate(self._csv_files):
            x = snap.state[i]
            thrust, rpm, cmd = snap.thrust_N[i], snap.rpm[i], snap.commanded_percent[i]
            ap = autopilots.get(i)
            b = ap.belief if ap is not None else None
            alive = int(ap is not None and ap.alive)
            track = self.tracks[i]
            cross_m, straight = self._cross_track(track, x[medusa.X_M], x[medusa.Y_M])
            running = b is not None and b.mission_state == ls.MISSION_ACTIVE
            if running and track.mission_started_s is None:
                track.mission_started_s = t_s
            settled = (cross_m is not None and straight and running
                       and t_s - track.mission_started_s >= CROSS_TRACK_SETTLE_S)
            if settled:
                track.stats.add(cross_m)
            track.latest_cross_track_m = cross_m if settled else None
            gamma = self._gamma(track)
            gammas.append(gamma)
            all_running = all_running and running
            f.write(_vehicle_row(t_s, x, cur, thrust, rpm, cmd, b, cross_m, straight, alive, gamma))
        error_m = self.coordination.add(t_s, gammas, self._mean_length_m) if all_running and gammas else None
        self._fleet_csv.writerow((_f(t_s, 2), _f(error_m) if error_m is not None else ""))

    @staticmethod
    def _gamma(track: VehicleTrack) -> float:
        """True progress s / L along the vehicle's own path (0 before it, 1 past its end)."""
        if track.path is None or track.s_hint_m is None:
            return 0.0
        return min(1.0, max(0.0, track.s_hint_m / track.path.length_m))

    @staticmethod
    def _cross_track(track: VehicleTrack, north_m: float, east_m: float) -> tuple[float | None, bool]:
        if track.path is None:
            return None, False
        if track.s_hint_m is None:
            s = track.path.closest_s(north_m, east_m)
        else:
            s = track.path.closest_s(north_m, east_m, near_s_m=track.s_hint_m, window_m=CLOSEST_POINT_WINDOW_M)
        track.s_hint_m = s
        # Past either end of the path the distance is not a cross-track error.
        if s <= 0.0 or s >= track.path.length_m:
            return None, False
        return track.path.cross_track_m(north_m, east_m, s), track.path.on_straight(s)

    def close(self) -> None:
        self._contacts_file.close()
        self._fleet_file.close()
        for f in self._csv_files:
            f.close()
        for w in self._can_writers:
            w.stop()
