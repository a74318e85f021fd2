"""A small synthetic run folder for the report's tests: no fleet is run.

Three vehicles abreast on straight lanes northward, 1.2 m apart, logged at 10 Hz for
``DURATION_S``; the CSV headers are the writers' own column constants, and report.json's
optical section is computed by sitl.optical_metrics from the very rows optical.csv holds,
so the report's numbers can be checked against the stack's own definitions.

``make_run(root, align, comms)`` writes one run folder; ``make_run_with_twins`` writes the
main run (refined, state-triggered) with twins/rough and twins/periodic.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from autopilot.coop.session import LOG_COLUMNS as COORD_COLUMNS
from autopilot.subsystems.bulk_transfer import TRANSFER_LOG_COLUMNS
from gcs_tools.survey import mission_items
from messages.geodesy import DEFAULT_ORIGIN
from messages.wpl import write_wpl
from sitl.acoustic.network import ACOUSTIC_LOG_COLUMNS
from sitl.optical.network import OPTICAL_LOG_COLUMNS
from sitl.optical_metrics import OpticalRow, optical_report
from sitl.run_log import CSV_COLUMNS, FLEET_CSV_COLUMNS

DT_S = 0.1
DURATION_S = 30.0
START_S = 2.0                 # the cooperative start: missions run from here
SPEED_M_S = 0.5
LANE_EAST_M = {1: -1.2, 2: 0.0, 3: 1.2}
LANE_LENGTH_M = 20.0
OPTICAL_RANGE_M = 2.0
LOCKED = 3                    # MEDUSA_ALIGN_STATE_LOCKED
FILE_BYTES = 120000
#: Broadcast instants of the state trigger per vehicle (the periodic twin sends at 2 Hz).
STATE_BROADCASTS_S = {1: (2.0, 9.0), 2: (2.1, 5.0, 20.0), 3: (2.2,)}
PERIODIC_HZ = 2.0
#: The reception of vehicle 1's first frame by vehicle 3 is lost (a collision, say).
LOST_RX = (1, 3)
#: Pointing-error amplitude of each head, deg: refinement keeps it small, rough does not.
MISALIGN_AMPLITUDE_DEG = {"refined": 1.5, "rough": 9.0}
#: Pair 2-3 is scheduled from here on (pair 1-2 before), s.
SWITCH_S = 16.0
#: Vehicle 1 pulls two files from vehicle 2: (t_s, file, event, offset).
TRANSFER_EVENTS = ((4.0, "sss_0001.bin", "start", 0), (8.0, "sss_0001.bin", "resume", 30000),
                   (12.0, "sss_0001.bin", "complete", FILE_BYTES), (12.0, "sss_0002.bin", "start", 0),
                   (18.0, "sss_0002.bin", "complete", FILE_BYTES))


def _times() -> np.ndarray:
    return np.round(np.arange(0.0, DURATION_S, DT_S), 2)


def _write(path: Path, columns, rows) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        w.writerows(rows)


def _north_m(t_s: float) -> float:
    return SPEED_M_S * max(0.0, t_s - START_S)


def _vehicle_rows(vid: int):
    for t in _times():
        n = _north_m(t)
        state = 0 if t < START_S else (2 if n >= LANE_LENGTH_M else 1)
        row = dict.fromkeys(CSV_COLUMNS, "0")
        row.update(t_s=f"{t:.2f}", north_m=f"{n:.4f}", east_m=f"{LANE_EAST_M[vid]:.4f}", psi_rad="0.0",
                   mission_state=str(state), gamma_true=f"{n / LANE_LENGTH_M:.6f}", autopilot_alive="1")
        yield [row[c] for c in CSV_COLUMNS]


def _broadcasts(comms: str) -> dict[int, list[float]]:
    if comms == "state":
        return {v: list(ts) for v, ts in STATE_BROADCASTS_S.items()}
    step = 1.0 / PERIODIC_HZ
    return {v: [round(START_S + k * step, 2) for k in range(int((DURATION_S - START_S) / step))]
            for v in LANE_EAST_M}


def _coord_rows(sent_s: list[float]):
    sent = {round(t, 2) for t in sent_s}
    for t in _times():
        if t < START_S:
            continue
        yield [f"{t:.2f}", f"{_north_m(t) / LANE_LENGTH_M:.9f}", "inf", int(round(t, 2) in sent),
               f"{SPEED_M_S:.4f}", "0", "0"]


def _acoustic_rows(broadcasts: dict[int, list[float]]):
    rows, seq = [], 0
    for vid, times in broadcasts.items():
        for k, t in enumerate(times):
            frame = f"fd08{vid:02x}{seq:04x}"
            seq += 1
            rows.append((t, f"{t:.6f}", "tx", vid, "", frame))
            for other in LANE_EAST_M:
                if other != vid and not (k == 0 and (vid, other) == LOST_RX):
                    rows.append((t + 0.5, f"{t + 0.5:.6f}", "rx", other, vid, frame))
    rows.sort(key=lambda r: r[0])
    return [r[1:] for r in rows]


def _optical_rows(align: str) -> list[OpticalRow]:
    amp = MISALIGN_AMPLITUDE_DEG[align]
    rows = []
    for k, t in enumerate(_times()):
        for i, j in ((1, 2), (1, 3), (2, 3)):
            range_m = abs(LANE_EAST_M[j] - LANE_EAST_M[i])
            scheduled = (i, j) == ((1, 2) if t < SWITCH_S else (2, 3))
            mi = amp * math.sin(0.7 * k) if scheduled else -90.0
            mj = amp * math.cos(0.5 * k) if scheduled else 90.0
            up = scheduled and max(abs(mi), abs(mj)) < 5.0
            rows.append(OpticalRow(
                float(t), i, j, range_m, round(mi, 3), round(mj, 3), -30.0 if up else None,
                -30.0 if up else None, LOCKED if up else 1, j if scheduled else 0, LOCKED if up else 1,
                i if scheduled else 0, up, up))
    return rows


def _optical_csv_row(r: OpticalRow) -> tuple:
    def opt(x):
        return "" if x is None else f"{x:.2f}"
    return (f"{r.t_s:.2f}", r.pair, f"{r.range_m:.4f}", f"{r.misalign_i_deg:.3f}", f"{r.misalign_j_deg:.3f}",
            opt(r.power_i_dbm), opt(r.power_j_dbm), r.align_state_i, r.partner_i, r.align_state_j,
            r.partner_j, int(r.rx_i_from_j), int(r.rx_j_from_i), int(r.link_up))


def make_run(root: Path, align: str = "refined", comms: str = "state") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "missions").mkdir(exist_ok=True)
    broadcasts = _broadcasts(comms)
    for vid, east in LANE_EAST_M.items():
        _write(root / f"vehicle_{vid}.csv", CSV_COLUMNS, _vehicle_rows(vid))
        _write(root / f"vehicle_{vid}_coord.csv", COORD_COLUMNS, _coord_rows(broadcasts[vid]))
        write_wpl(mission_items([(0.0, east), (LANE_LENGTH_M, east)], [0.0, 0.0], SPEED_M_S, DEFAULT_ORIGIN),
                  root / "missions" / f"vehicle_{vid}.waypoints")
    transfers = [(f"{t:.3f}", 2, name, ev, off, FILE_BYTES) for t, name, ev, off in TRANSFER_EVENTS]
    _write(root / "vehicle_1_transfers.csv", TRANSFER_LOG_COLUMNS, transfers)
    _write(root / "fleet.csv", FLEET_CSV_COLUMNS, [(f"{t:.2f}", "0.1" if t >= START_S else "") for t in _times()])
    _write(root / "acoustic.csv", ACOUSTIC_LOG_COLUMNS, _acoustic_rows(broadcasts))
    rows = _optical_rows(align)
    _write(root / "optical.csv", OPTICAL_LOG_COLUMNS, [_optical_csv_row(r) for r in rows])
    optical = optical_report(rows, OPTICAL_RANGE_M, [])
    completes = [e for e in TRANSFER_EVENTS if e[2] == "complete"]
    optical["bulk"] = {"files_completed": len(completes), "bytes_delivered": FILE_BYTES * len(completes),
                       "bytes_corrupted": 0, "bytes_lost": 0,
                       "resumes": sum(e[2] == "resume" for e in TRANSFER_EVENTS), "goodput_bit_s": 1.0e5}
    report = {
        "comms": comms if comms == "state" else f"periodic:{PERIODIC_HZ:g}", "seed": 1,
        "sim_time_s": DURATION_S, "wall_time_s": 3.0, "real_time_factor": 10.0, "cpu_time_s": {},
        "fleet": {"converged_s": 0.0, "coordination_error_rms_m": 0.1, "coordination_error_max_m": 0.2},
        "vehicles": {str(v): {"broadcasts": len(ts), "airtime_percent": 0.5 * len(ts), "cross_track_rms_m": 0.01,
                              "mission_complete": True, "path_length_m": LANE_LENGTH_M, "lost_collision": 0}
                     for v, ts in broadcasts.items()},
        "optical": optical,
    }
    (root / "report.json").write_text(json.dumps(report, indent=1))
    return root


def make_run_with_twins(root: Path, twins: tuple[str, ...] = ("rough", "periodic")) -> Path:
    make_run(root)
    if "rough" in twins:
        make_run(root / "twins" / "rough", align="rough")
    if "periodic" in twins:
        make_run(root / "twins" / "periodic", comms="periodic")
    return root
