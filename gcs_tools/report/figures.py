"""The report's figures: one function per figure, each drawing one data table into a PNG.

Reads:   the tables of ``tables_motion`` and ``tables_links`` (never the run folder).
Writes:  one PNG per call at the path it is given (matplotlib's Agg canvas through
         ``matplotlib.figure.Figure``: no pyplot state, no display).
Params:  the sizes and styles below.

A panel whose data is missing (no baseline twin, no optical log) says so in the panel
instead of failing, so that a partial run folder still makes a complete page.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gcs_tools.report.tables_links import (
    ChannelUseTable,
    CommGraphTable,
    LinkTimelineTable,
    MisalignmentTable,
    PowerCurveTable,
)
from gcs_tools.report.tables_motion import BeamTable, GammaTable, TrajectoryTable

DPI = 110
WIDE_IN = (10.0, 4.2)
TALL_IN = (10.0, 6.5)
SQUARE_IN = (6.0, 5.0)
#: Fig. 8: drawn length of a beam axis, m (the pair is about 1.2 m apart).
BEAM_ARROW_M = 0.6
#: Fig. 6: layout of the graph nodes when the start positions are too close to tell apart, m.
GRAPH_MIN_SPREAD_M = 0.5
#: Fig. 5: how far below the sensitivity the power axis goes, dB.
FIG5_SPAN_BELOW_SENSITIVITY_DB = 30.0
#: Bulk progress is drawn in MB.
BYTES_PER_MB = 1e6
#: Fig. 8: beam-axis colours, apart from the vehicles' own.
LINK_UP_COLOR = "tab:purple"
LINK_DOWN_COLOR = "0.55"
NO_BASELINE = "no baseline run"
NO_DATA = "no data in this run"
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _color(vid: int) -> str:
    return _COLORS[(vid - 1) % len(_COLORS)]


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=12, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


# ------------------------------------------------------------------------------ Fig. 5

def fig5_power(table: PowerCurveTable, path: Path) -> Path:
    fig = Figure(figsize=WIDE_IN)
    ax = fig.add_subplot()
    floor_dbm = table.sensitivity_dbm - FIG5_SPAN_BELOW_SENSITIVITY_DB
    for k, d in enumerate(table.ranges_m):
        color = _COLORS[k % len(_COLORS)]
        # Both heads: wide and pale underneath, since inside the receiver's FOV it nearly
        # coincides with the transmitter-only curve (cos(psi) is flat there).
        for curve, style, lw, alpha, what in ((table.both_heads_dbm[k], "-", 5.0, 0.35, "both heads off"),
                                              (table.tx_only_dbm[k], "-", 1.2, 1.0, "transmitter off")):
            y = np.where(np.isfinite(curve), curve, np.nan)
            ax.plot(table.misalign_deg, y, style, lw=lw, alpha=alpha, color=color, label=f"{d:g} m, {what}")
    ax.axhline(table.sensitivity_dbm, color="k", lw=1, ls=":",
               label=f"receiver sensitivity {table.sensitivity_dbm:.1f} dBm")
    ax.set_ylim(bottom=floor_dbm)
    ax.set_xlabel("misalignment Δφ (deg)")
    ax.set_ylabel("received optical power (dBm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower center")
    return _save(fig, path)


# ------------------------------------------------------------------------------ Fig. 6

def fig6_graph(table: CommGraphTable, path: Path) -> Path:
    fig = Figure(figsize=SQUARE_IN)
    ax = fig.add_subplot()
    vids = list(table.vehicles)
    if not vids:
        _empty(ax, NO_DATA)
        return _save(fig, path)
    pos = _graph_layout(table)
    for (sender, receiver), count in sorted(table.acoustic_heard.items()):
        if sender not in pos or receiver not in pos:
            continue
        (x0, y0), (x1, y1) = pos[sender], pos[receiver]
        # Bend each direction to its own side, so i->j and j->i do not overlap.
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "lw": 1.2,
                                "connectionstyle": "arc3,rad=0.2", "shrinkA": 14, "shrinkB": 14})
        mx, my = 0.5 * (x0 + x1) + 0.12 * (y1 - y0), 0.5 * (y0 + y1) - 0.12 * (x1 - x0)
        ax.text(mx, my, f"{sender}→{receiver}: {count}", fontsize=8, color="tab:blue", ha="center")
    for pair, up_s in sorted(table.optical_up_s.items()):
        i, j = (int(v) for v in pair.split("-"))
        if i in pos and j in pos:
            (x0, y0), (x1, y1) = pos[i], pos[j]
            ax.plot([x0, x1], [y0, y1], color="tab:orange", lw=4, alpha=0.6, zorder=1)
            ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1), f"optical {up_s:.0f} s up", fontsize=8,
                    color="tab:red", ha="center", va="bottom")
    for vid, (x, y) in pos.items():
        ax.scatter([x], [y], s=600, color=_color(vid), zorder=3)
        ax.text(x, y, str(vid), ha="center", va="center", color="white", fontsize=12, zorder=4)
    ax.plot([], [], color="tab:blue", label="acoustic: sender → receiver, frames decoded")
    ax.plot([], [], color="tab:orange", lw=4, alpha=0.6, label="optical: pair link ever up")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.02))
    ax.set_aspect("equal")
    ax.margins(0.35)
    ax.set_xticks([])
    ax.set_yticks([])
    return _save(fig, path)


def _graph_layout(table: CommGraphTable) -> dict[int, tuple[float, float]]:
    """Start positions (east, north) if they are spread out, else a circle."""
    vids = [v for v in table.vehicles if v in table.start_east_m]
    if len(vids) == len(table.vehicles):
        xs = [table.start_east_m[v] for v in vids]
        ys = [table.start_north_m[v] for v in vids]
        distinct = len(set(zip(xs, ys, strict=True))) == len(vids)
        if distinct and max(xs) - min(xs) + max(ys) - min(ys) >= GRAPH_MIN_SPREAD_M:
            # Collinear starts (abreast) are lifted onto an arc so every edge shows.
            span = max(xs) - min(xs) or 1.0
            return {v: (x, y + 0.3 * span * math.sin(math.pi * (x - min(xs)) / span))
                    for v, x, y in zip(vids, xs, ys, strict=True)}
    n = len(table.vehicles)
    return {v: (math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n))
            for k, v in enumerate(table.vehicles)}


# ----------------------------------------------------------------------------- Fig. 7a

def fig7a_trajectories(table: TrajectoryTable, path: Path) -> Path:
    fig = Figure(figsize=TALL_IN)
    ax = fig.add_subplot()
    if not table.tracks:
        _empty(ax, NO_DATA)
        return _save(fig, path)
    for tr in table.tracks:
        if tr.planned_east_m is not None:
            ax.plot(tr.planned_east_m, tr.planned_north_m, ls="--", lw=0.8, color="0.5")
        ax.plot(tr.east_m, tr.north_m, color=_color(tr.vehicle), lw=1.2, label=f"vehicle {tr.vehicle}")
    ax.plot([], [], ls="--", color="0.5", label="planned paths")
    for k, t in enumerate(table.snapshot_t_s):
        ax.plot(table.snapshot_east_m[k], table.snapshot_north_m[k], "k-", lw=0.8)
        for m, tr in enumerate(table.tracks):
            ax.plot(table.snapshot_east_m[k, m], table.snapshot_north_m[k, m], "o", ms=5, color=_color(tr.vehicle))
        ax.annotate(f"t={t:.0f} s", (table.snapshot_east_m[k, -1], table.snapshot_north_m[k, -1]),
                    textcoords="offset points", xytext=(6, 4), fontsize=7)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 7b

def fig7b_gamma(main: GammaTable, twin: GammaTable | None, path: Path) -> Path:
    fig = Figure(figsize=TALL_IN)
    grid = fig.add_gridspec(2, 2, height_ratios=(3, 1))
    for col, (table, title) in enumerate(((main, "this run"), (twin, "periodic twin"))):
        top = fig.add_subplot(grid[0, col])
        bottom = fig.add_subplot(grid[1, col], sharex=top)
        if table is None or not table.series:
            _empty(top, NO_BASELINE if table is None else NO_DATA)
            _empty(bottom, NO_BASELINE if table is None else NO_DATA)
            top.set_title(title)
            continue
        for s in table.series:
            top.plot(s.t_s, s.gamma, color=_color(s.vehicle), lw=1, label=f"γ{s.vehicle}")
            top.plot(s.broadcast_t_s, s.broadcast_gamma, "|", color=_color(s.vehicle), ms=10)
            bottom.eventplot([s.broadcast_t_s], lineoffsets=s.vehicle, linelengths=0.8, colors=_color(s.vehicle))
        counts = ", ".join(f"{v}: {n}" for v, n in table.broadcasts().items())
        top.set_title(f"{title} ({table.comms}); broadcasts {counts}", fontsize=9)
        top.set_ylabel("coordination state γ")
        top.grid(alpha=0.3)
        top.legend(fontsize=8)
        bottom.set_ylabel("vehicle")
        bottom.set_yticks([s.vehicle for s in table.series])
        bottom.set_xlabel("t (s)")
    return _save(fig, path)


# ------------------------------------------------------------------------------ Fig. 8

def fig8_beams(table: BeamTable | None, path: Path) -> Path:
    """North-east, or turned a quarter clockwise (north to the right, east down) when the
    window runs north-south, so that a lane fills the width; never mirrored."""
    fig = Figure(figsize=WIDE_IN)
    ax = fig.add_subplot()
    if table is None:
        _empty(ax, "pair never in optical range in this run")
        return _save(fig, path)
    north = np.concatenate(table.track_north_m)
    east = np.concatenate(table.track_east_m)
    turned = bool(len(north)) and np.ptp(north) > np.ptp(east)

    def xy(n, e):
        return (n, e) if turned else (e, n)

    for k, vid in enumerate(table.vehicles):
        ax.plot(*xy(table.track_north_m[k], table.track_east_m[k]), color=_color(vid), lw=1, label=f"vehicle {vid}")
    for snap in table.snapshots:
        for k, vid in enumerate(table.vehicles):
            n, e, a = snap.north_m[k], snap.east_m[k], snap.axis_rad[k]
            tip = xy(n + BEAM_ARROW_M * math.cos(a), e + BEAM_ARROW_M * math.sin(a))
            ax.plot(*xy(n, e), "o", ms=4, color=_color(vid))
            color = LINK_UP_COLOR if snap.link_up else LINK_DOWN_COLOR
            ax.annotate("", xy=tip, xytext=xy(n, e), arrowprops={"arrowstyle": "->", "color": color, "lw": 1})
        ax.plot(*xy(np.array(snap.north_m), np.array(snap.east_m)), ":", color="0.7", lw=0.8)
    ax.plot([], [], color=LINK_UP_COLOR, label="beam axis, link up")
    ax.plot([], [], color=LINK_DOWN_COLOR, label="beam axis, link down")
    ax.set_title(f"pair {table.pair}, t = {table.t0_s:.0f} to {table.t1_s:.0f} s", fontsize=9)
    ax.set_xlabel("north (m)" if turned else "east (m)")
    ax.set_ylabel("east (m), increasing downwards" if turned else "north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if turned:
        ax.invert_yaxis()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


# ------------------------------------------------------------------------------ Fig. 9

def fig9_misalignment(table: MisalignmentTable, path: Path) -> Path:
    n = max(1, len(table.pairs))
    fig = Figure(figsize=(10.0, 2.6 * n + 0.6))
    if not table.pairs:
        _empty(fig.add_subplot(), NO_DATA)
        return _save(fig, path)
    for row, pair in enumerate(table.pairs):
        for col, (series, title) in enumerate(((table.refined.get(pair), "with refinement (this run)"),
                                               (None if table.rough is None else table.rough.get(pair),
                                                "without refinement (rough twin)"))):
            ax = fig.add_subplot(n, 2, 2 * row + col + 1)
            if series is None:
                _empty(ax, NO_BASELINE if table.rough is None else NO_DATA)
                ax.set_title(f"{pair}: {title}", fontsize=9)
                continue
            i, j = pair.split("-")
            ax.plot(series.t_s, series.misalign_i_deg, lw=0.7, label=f"head {i}")
            ax.plot(series.t_s, series.misalign_j_deg, lw=0.7, label=f"head {j}")
            rms = "n/a" if series.rms_deg is None else f"{series.rms_deg:.1f}°"
            ax.set_title(f"{pair}: {title}, RMS {rms}", fontsize=9)
            ax.set_ylabel("Δφ (deg)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
            if row == n - 1:
                ax.set_xlabel("t (s)")
    return _save(fig, path)


# ----------------------------------------------------------------- channel-use figures

def acoustic_use(main: ChannelUseTable, twin: ChannelUseTable | None, path: Path) -> Path:
    fig = Figure(figsize=TALL_IN)
    for col, (table, title) in enumerate(((main, "this run"), (twin, "periodic twin"))):
        top = fig.add_subplot(2, 2, col + 1)
        bottom = fig.add_subplot(2, 2, col + 3, sharex=top)
        if table is None:
            _empty(top, NO_BASELINE)
            _empty(bottom, NO_BASELINE)
            top.set_title(title, fontsize=9)
            continue
        # Stacked histograms as filled stairs: one artist per series, where bars drew one
        # rectangle per bin (thousands per panel, most of the page's drawing time).
        edges = table.bin_edges_s
        width_s = float(edges[1] - edges[0])
        base = np.zeros(len(edges) - 1)
        for vid, counts in table.tx_per_vehicle.items():
            top.stairs(base + counts, edges, baseline=base, fill=True, color=_color(vid), label=f"vehicle {vid}")
            base = base + counts
        top.set_title(f"{title} ({table.comms}): transmissions per {width_s:.0f} s", fontsize=9)
        top.set_ylabel("frames sent")
        top.legend(fontsize=7)
        bottom.stairs(table.airtime_percent, edges, color="k", label="airtime %")
        twin_ax = bottom.twinx()
        twin_ax.stairs(table.lost_receptions, edges, fill=True, color="tab:red", alpha=0.4,
                       label="receptions missed")
        twin_ax.stairs(table.lost_receptions + table.refused, edges, baseline=table.lost_receptions, fill=True,
                       color="tab:purple", alpha=0.4, label="refused by modem")
        twin_ax.set_ylabel("frames lost")
        twin_ax.legend(fontsize=7, loc="upper right")
        bottom.set_ylabel("channel airtime (%)")
        bottom.set_xlabel("t (s)")
    return _save(fig, path)


def link_timeline(table: LinkTimelineTable, path: Path) -> Path:
    fig = Figure(figsize=WIDE_IN)
    ax = fig.add_subplot()
    if not table.pairs:
        _empty(ax, NO_DATA)
        return _save(fig, path)
    labels = []
    for k, (pair, lt) in enumerate(sorted(table.pairs.items())):
        ax.broken_barh(list(lt.in_range_intervals), (k - 0.4, 0.8), color="0.85")
        ax.broken_barh(list(lt.up_intervals), (k - 0.25, 0.5), color="tab:green")
        labels.append(pair)
    ax.set_yticks(range(len(labels)), labels)
    ax.barh([], [], color="0.85", label="scheduled and within optical range")
    ax.barh([], [], color="tab:green", label="link up (both ends decoding)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pair")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    ax.grid(alpha=0.3, axis="x")
    return _save(fig, path)


def bulk_progress(table, path: Path) -> Path:
    fig = Figure(figsize=WIDE_IN)
    ax = fig.add_subplot()
    if not len(table.t_s) and not len(table.resume_t_s):
        _empty(ax, NO_DATA)
        return _save(fig, path)
    mb = 1.0 / BYTES_PER_MB
    ax.step(table.t_s, table.bytes_cumulative * mb, where="post", color="k", label="all pulls")
    for vid, (t, cum) in sorted(table.per_vehicle.items()):
        ax.step(t, cum * mb, where="post", color=_color(vid), lw=0.8, label=f"pulled by vehicle {vid}")
    ax.plot(table.resume_t_s, table.resume_bytes_at * mb, "x", color="tab:red", ms=5, label="resume")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("verified bytes delivered (MB)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
