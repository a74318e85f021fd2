"""Data tables of the link figures (paper Figs. 5, 6, 9 and the channel-use plots).

Reads:   a ``RunFolder``: acoustic.csv (tx/rx/refused events), optical.csv (per pair and
         log instant: range, true pointing errors, schedule, link up), the transfer logs,
         and report.json; Fig. 5 reads only the optical channel model
         (sitl.optical.link_budget) with its default parameters.
Writes:  nothing; each function returns a frozen dataclass that a figure draws and a test
         checks.
Params:  the module constants below.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from gcs_tools.report.run_folder import RunFolder, Table, n_rows
from gcs_tools.report.tables_motion import optical_range_m, pair_rows, pair_vehicles, scheduled_in_range
from sitl.optical import link_budget as lb

#: Fig. 5: misalignment grid, finer than link_budget's table so the widths are read well.
FIG5_MAX_MISALIGN_DEG = 30.0
FIG5_STEP_DEG = 0.1
#: Channel-use plots: how many time bins the run is cut into.
CHANNEL_BINS = 60
PERCENT = 100.0


# ----------------------------------------------------------------------------- Fig. 5

@dataclass(frozen=True)
class PowerCurveTable:
    """Fig. 5: received power (dBm, -inf with no light) against misalignment per range."""

    ranges_m: tuple[float, ...]
    misalign_deg: np.ndarray
    tx_only_dbm: np.ndarray            # (ranges, angles): transmitter off, receiver on boresight
    both_heads_dbm: np.ndarray         # both heads off by the angle
    sensitivity_dbm: float
    closing_range_m: float             # of these parameters (the run logs its own)
    led_power_W: float

    def usable_width_deg(self, both_heads: bool = False) -> tuple[float, ...]:
        """Per range, the width of the angle interval where power >= sensitivity (0: none)."""
        curves = self.both_heads_dbm if both_heads else self.tx_only_dbm
        step = float(self.misalign_deg[1] - self.misalign_deg[0]) if len(self.misalign_deg) > 1 else 0.0
        return tuple(max(0.0, (int(np.count_nonzero(c >= self.sensitivity_dbm)) - 1) * step)
                     for c in curves)


def power_curve_table(params: lb.OpticalLinkParams | None = None,
                      ranges_m: tuple[float, ...] = lb.FIG5_RANGES_M) -> PowerCurveTable:
    p = lb.OpticalLinkParams() if params is None else params
    n_side = round(FIG5_MAX_MISALIGN_DEG / FIG5_STEP_DEG)
    angles_deg = np.arange(-n_side, n_side + 1) * FIG5_STEP_DEG
    data = lb.fig5_data(p, ranges_m, np.radians(angles_deg))
    to_dbm = np.vectorize(lb.power_dbm, otypes=[float])
    return PowerCurveTable(tuple(ranges_m), angles_deg, to_dbm(data.tx_only_power_W),
                           to_dbm(data.both_heads_power_W), lb.power_dbm(data.threshold_W),
                           lb.closing_range_m(p), float(p.led_power_W))


# ----------------------------------------------------------------------------- Fig. 6

@dataclass(frozen=True)
class CommGraphTable:
    """Fig. 6: who heard whom acoustically, and which optical pairs were ever up."""

    vehicles: tuple[int, ...]
    acoustic_heard: dict[tuple[int, int], int]     # (sender, receiver) -> frames decoded
    optical_up_s: dict[str, float]                 # pair -> time with the link up, s
    start_north_m: dict[int, float]                # where each vehicle started (layout)
    start_east_m: dict[int, float]


def comm_graph_table(run: RunFolder) -> CommGraphTable:
    ac = run.acoustic()
    heard: Counter[tuple[int, int]] = Counter()
    if n_rows(ac):
        rx = ac["event"] == "rx"
        for sender, receiver in zip(ac["peer"][rx], ac["vehicle"][rx], strict=True):
            heard[(int(sender), int(receiver))] += 1
    up_s = {}
    for pair, lt in link_timeline_table(run).pairs.items():
        total = float(sum(d for _, d in lt.up_intervals))
        if total > 0.0:
            up_s[pair] = total
    north, east = {}, {}
    for vid in run.vehicle_ids:
        v = run.vehicle(vid)
        if n_rows(v):
            north[vid], east[vid] = float(v["north_m"][0]), float(v["east_m"][0])
    return CommGraphTable(tuple(run.vehicle_ids), dict(heard), up_s, north, east)


# ----------------------------------------------------------------------------- Fig. 9

@dataclass(frozen=True)
class MisalignmentSeries:
    """One pair in one run: both heads' true pointing errors while scheduled and in range."""

    pair: str
    t_s: np.ndarray
    misalign_i_deg: np.ndarray         # NaN outside the in-range time
    misalign_j_deg: np.ndarray
    rms_deg: float | None              # sqrt(time-mean of (d_i^2 + d_j^2) / 2), as report.json
    in_range_s: float                  # the time the RMS is taken over


@dataclass(frozen=True)
class MisalignmentTable:
    """Fig. 9: per pair, the refined (main) run and the rough twin (None if absent)."""

    pairs: tuple[str, ...]
    refined: dict[str, MisalignmentSeries]
    rough: dict[str, MisalignmentSeries] | None


def misalignment_series(run: RunFolder, pair: str) -> MisalignmentSeries | None:
    rows = pair_rows(run, pair)
    if not n_rows(rows):
        return None
    i, j = pair_vehicles(pair)
    keep = scheduled_in_range(rows, i, j, optical_range_m(run))
    t = rows["t_s"]
    # Each row stands for the time until the next (sitl.optical_metrics), the last for none.
    dt = np.append(np.diff(t), 0.0)
    mi = np.where(keep, rows["misalign_i_deg"], np.nan)
    mj = np.where(keep, rows["misalign_j_deg"], np.nan)
    in_range_s = float(dt[keep].sum())
    rms = None
    if in_range_s > 0.0:
        sq = 0.5 * (rows["misalign_i_deg"] ** 2 + rows["misalign_j_deg"] ** 2)
        rms = math.sqrt(float((sq * dt)[keep].sum()) / in_range_s)
    return MisalignmentSeries(pair, t, mi, mj, rms, in_range_s)


def run_pairs(run: RunFolder) -> tuple[str, ...]:
    opt = run.optical()
    return tuple(sorted(set(opt["pair"].tolist()))) if n_rows(opt) else ()


def misalignment_table(main: RunFolder, rough: RunFolder | None) -> MisalignmentTable:
    """Only pairs that were ever in range: the others have no misalignment to speak of."""
    refined = {p: s for p in run_pairs(main) if (s := misalignment_series(main, p)) and s.rms_deg is not None}
    rough_series = None
    if rough is not None:
        rough_series = {p: s for p in refined if (s := misalignment_series(rough, p)) is not None}
    return MisalignmentTable(tuple(refined), refined, rough_series)


# ----------------------------------------------------------------- acoustic channel use

@dataclass(frozen=True)
class ChannelUseTable:
    """Acoustic channel use per time bin: transmissions per vehicle, airtime, losses."""

    comms: str
    bin_edges_s: np.ndarray                    # (bins + 1,)
    tx_per_vehicle: dict[int, np.ndarray]      # vehicle -> transmissions per bin
    airtime_percent: np.ndarray                # channel busy per bin, summed over senders
    lost_receptions: np.ndarray                # per bin of the transmission: peers that missed it
    refused: np.ndarray                        # frames the modems refused, per bin


def channel_use_table(run: RunFolder, bins: int = CHANNEL_BINS) -> ChannelUseTable:
    """Airtime per frame is not logged; each vehicle's total (report.json) is spread evenly
    over its transmissions (they are all one coordination message, one length)."""
    sim_s = float(run.report.get("sim_time_s") or 0.0)
    ac = run.acoustic()
    if sim_s <= 0.0 and n_rows(ac):
        sim_s = float(ac["t_s"].max())
    edges = np.linspace(0.0, max(sim_s, 1.0), bins + 1)
    zeros = np.zeros(bins)
    vehicles = run.vehicle_ids
    if not n_rows(ac):
        return ChannelUseTable(str(run.report.get("comms", "?")), edges,
                               {v: zeros.copy() for v in vehicles}, zeros.copy(), zeros.copy(), zeros.copy())
    tx = ac["event"] == "tx"
    per_vehicle, airtime_s = {}, zeros.copy()
    for vid in vehicles:
        times = ac["t_s"][tx & (ac["vehicle"] == vid)]
        counts = np.histogram(times, edges)[0].astype(float)
        per_vehicle[vid] = counts
        meta = run.report.get("vehicles", {}).get(str(vid), {})
        total_air_s = PERCENT ** -1 * float(meta.get("airtime_percent") or 0.0) * sim_s
        if times.size:
            airtime_s += counts * total_air_s / times.size
    bin_s = np.diff(edges)
    lost = _lost_receptions(ac, len(vehicles), edges)
    refused = np.histogram(ac["t_s"][ac["event"] == "refused"], edges)[0].astype(float)
    return ChannelUseTable(str(run.report.get("comms", "?")), edges, per_vehicle,
                           PERCENT * airtime_s / bin_s, lost, refused)


def _lost_receptions(ac: Table, n_vehicles: int, edges: np.ndarray) -> np.ndarray:
    """Per bin: (peers - receptions) of each transmission, matched by sender and bytes."""
    heard: Counter[tuple[int, str]] = Counter()
    rx = ac["event"] == "rx"
    for peer, frame in zip(ac["peer"][rx], ac["frame_hex"][rx], strict=True):
        heard[(int(peer), str(frame))] += 1
    tx = np.flatnonzero(ac["event"] == "tx")
    lost_t = []
    for k in tx:
        key = (int(ac["vehicle"][k]), str(ac["frame_hex"][k]))
        # A frame repeated byte for byte shares the receptions out in order.
        got = min(heard[key], n_vehicles - 1)
        heard[key] -= got
        lost_t += [ac["t_s"][k]] * (n_vehicles - 1 - got)
    return np.histogram(np.array(lost_t, dtype=float), edges)[0].astype(float)


# ---------------------------------------------------------------- optical link timeline

@dataclass(frozen=True)
class PairTimeline:
    pair: str
    up_intervals: tuple[tuple[float, float], ...]        # (start_s, duration_s), link up
    in_range_intervals: tuple[tuple[float, float], ...]  # scheduled and within range


@dataclass(frozen=True)
class LinkTimelineTable:
    pairs: dict[str, PairTimeline]


def intervals(t_s: np.ndarray, on: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Runs of True in ``on`` as (start, duration); a row lasts until the next row."""
    if not len(t_s):
        return ()
    dt = np.append(np.diff(t_s), 0.0)
    out, start, length = [], None, 0.0
    for t, d, flag in zip(t_s, dt, on, strict=True):
        if flag:
            if start is None:
                start, length = float(t), 0.0
            length += float(d)
        elif start is not None:
            out.append((start, length))
            start = None
    if start is not None:
        out.append((start, length))
    return tuple(out)


def link_timeline_table(run: RunFolder) -> LinkTimelineTable:
    out = {}
    for pair in run_pairs(run):
        rows = pair_rows(run, pair)
        i, j = pair_vehicles(pair)
        out[pair] = PairTimeline(pair, intervals(rows["t_s"], rows["link_up"] == 1),
                                 intervals(rows["t_s"], scheduled_in_range(rows, i, j, optical_range_m(run))))
    return LinkTimelineTable(out)


# ------------------------------------------------------------------ bulk-transfer progress

@dataclass(frozen=True)
class BulkProgressTable:
    """Bytes of verified files delivered over time (all pulls), with the resumes."""

    t_s: np.ndarray                           # completion instants, sorted
    bytes_cumulative: np.ndarray
    per_vehicle: dict[int, tuple[np.ndarray, np.ndarray]]   # puller -> (t_s, cumulative bytes)
    resume_t_s: np.ndarray
    resume_bytes_at: np.ndarray               # the fleet total when each resume happened

    @property
    def bytes_delivered(self) -> int:
        return int(self.bytes_cumulative[-1]) if len(self.bytes_cumulative) else 0


def bulk_progress_table(run: RunFolder) -> BulkProgressTable:
    done_t, done_b, resumes, per_vehicle = [], [], [], {}
    for vid in run.vehicle_ids:
        tr = run.transfers(vid)
        if not n_rows(tr):
            continue
        done = tr["event"] == "complete"
        t, b = tr["t_s"][done], tr["bytes"][done]
        order = np.argsort(t, kind="stable")
        per_vehicle[vid] = (t[order], np.cumsum(b[order]))
        done_t.append(t)
        done_b.append(b)
        resumes.append(tr["t_s"][tr["event"] == "resume"])
    t_all = np.concatenate(done_t) if done_t else np.zeros(0)
    b_all = np.concatenate(done_b) if done_b else np.zeros(0)
    order = np.argsort(t_all, kind="stable")
    t_all, cum = t_all[order], np.cumsum(b_all[order])
    resume_t = np.sort(np.concatenate(resumes)) if resumes else np.zeros(0)
    idx = np.searchsorted(t_all, resume_t, side="right") - 1
    at = np.where(idx >= 0, cum[np.clip(idx, 0, None)] if len(cum) else 0.0, 0.0)
    return BulkProgressTable(t_all, cum, per_vehicle, resume_t, np.asarray(at, dtype=float))
