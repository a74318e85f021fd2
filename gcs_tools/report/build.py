"""Build the report of one run folder: tables, then figures, then the page.

Reads:   the run folder RUN and its twins RUN/twins/rough and RUN/twins/periodic (optional).
Writes:  RUN/figures/*.png and RUN/report.html.
Params:  none beyond the tables' and figures' module constants.

Every figure is drawn from a table built first (tables_motion, tables_links), so what the
page shows is what the tests check; each caption says what is drawn and from what.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from gcs_tools.report import claims as cl
from gcs_tools.report import figures as fg
from gcs_tools.report import metrics as mt
from gcs_tools.report import tables_links as tl
from gcs_tools.report import tables_motion as tm
from gcs_tools.report.page import FigureEntry, render_page
from gcs_tools.report.run_folder import RunFolder, load_run, load_twins

PAGE_NAME = "report.html"
FIGURES_DIR = "figures"
#: How close the defaults' closing range must be to the run's logged optical range to call
#: them consistent, m.
RANGE_MATCH_TOLERANCE_M = 0.01


def _fig5_caption(t: tl.PowerCurveTable, run: RunFolder) -> str:
    widths = t.usable_width_deg()
    both = t.usable_width_deg(both_heads=True)
    logged = run.report.get("optical", {}).get("range_m")
    if logged is None:
        match = "this run logs no optical range"
    elif abs(float(logged) - t.closing_range_m) <= RANGE_MATCH_TOLERANCE_M:
        match = f"their closing range {t.closing_range_m:.2f} m equals the {float(logged):g} m this run logged"
    else:
        match = (f"their closing range {t.closing_range_m:.2f} m differs from the {float(logged):g} m this "
                 "run logged, so this run's [optical] section was not the default")
    ranges = " and ".join(f"{d:g} m" for d in t.ranges_m)
    spans = ", ".join(f"{w:.1f}° at {d:g} m" for d, w in zip(t.ranges_m, widths, strict=True))
    spans_both = ", ".join(f"{w:.1f}° at {d:g} m" for d, w in zip(t.ranges_m, both, strict=True))
    return (f"Fig. 5: received optical power against beam misalignment at {ranges}, from the channel model "
            f"sitl.optical.link_budget (Lambertian LED, Beer-Lambert water, PIN receiver) with the DEFAULT "
            f"[optical] parameters (LED {t.led_power_W:.2f} W, calibrated for BER 1e-6 at 2 m): the scenario "
            f"is not copied into the run folder; {match}. Thin: the transmitter off boresight by the angle, "
            f"receiver on boresight; wide and pale: both heads off by it (the receiver's field of view cuts the "
            f"curve). Dotted: the receiver sensitivity {t.sensitivity_dbm:.1f} dBm. Width above sensitivity: "
            f"{spans} (transmitter only); {spans_both} (both heads).")


def _fig6_caption(t: tl.CommGraphTable) -> str:
    pairs = ", ".join(f"{p} ({s:.0f} s)" for p, s in sorted(t.optical_up_s.items())) or "none"
    return (f"Fig. 6: the communication graph in use. Blue arrows: acoustic links, sender to receiver, "
            f"labelled with the frames the receiver decoded (acoustic.csv rx events; "
            f"{sum(t.acoustic_heard.values())} in all). Orange: optical pairs whose link was ever up "
            f"(optical.csv link_up, total up time): {pairs}. Nodes sit at the vehicles' start positions.")


def _fig7a_caption(t: tm.TrajectoryTable) -> str:
    times = ", ".join(f"{x:.0f}" for x in t.snapshot_t_s) or "none"
    return ("Fig. 7a: cooperative path following, north-east. Coloured: the true tracks "
            "(vehicle_<i>.csv); dashed grey: the planned paths rebuilt from missions/vehicle_<i>.waypoints "
            "with the simulator's path geometry (in the default origin's frame); black lines join the "
            f"formation at t = {times} s (evenly from the first mission start to the last completion).")


def _fig7b_caption(main: tm.GammaTable, twin: tm.GammaTable | None) -> str:
    counts = ", ".join(f"vehicle {v}: {n}" for v, n in main.broadcasts().items())
    twin_text = (f"right: the periodic twin ({twin.comms}), {sum(twin.broadcasts().values())} broadcasts"
                 if twin is not None else "right: no baseline run (twins/periodic absent)")
    return (f"Fig. 7b: each vehicle's coordination state γ (vehicle_<i>_coord.csv) with its broadcast "
            f"instants (sent = 1) marked on the curve and, below, as a raster. Left: this run "
            f"({main.comms}; {counts}); {twin_text}. Same seed in both.")


def _fig8_caption(letter: str, pair: str, t: tm.BeamTable | None) -> str:
    if t is None:
        return f"Fig. 8{letter}: pair {pair} was never scheduled and within optical range in this run."
    return (f"Fig. 8{letter}: zoomed-in portion of paths {t.vehicles[0]} and {t.vehicles[1]} while pair {pair} "
            f"aligns, t = {t.t0_s:.0f} to {t.t1_s:.0f} s (from {tm.FIG8_LEAD_S:g} s before the pair first "
            f"came in range), poses and beam axes every {tm.FIG8_STEP_S:g} s; purple where the link is up "
            "(a lane running north-south is drawn turned a quarter clockwise, north to the right). "
            "The pan angle is not logged: each beam axis is drawn at the true bearing to the partner plus "
            "the head's true misalignment from optical.csv (misalignment = axis - bearing, "
            "sitl.optical.medium.pointing_errors_rad).")


def _fig9_caption(t: tl.MisalignmentTable) -> str:
    rough = "rough twin (twins/rough, same seed, --align rough)" if t.rough is not None else \
        "no baseline run for the case without refinement (twins/rough absent)"
    return ("Fig. 9: evolution of the misalignment Δφ (each head's true beam axis minus its true bearing to "
            "the partner, optical.csv) with refinement (this run, left) and without it (right: "
            f"{rough}), per pair, drawn only while the pair is scheduled and within the optical range; "
            "the RMS is sqrt(time-mean((Δφi² + Δφj²)/2)) over that time, as report.json.")


def _channel_caption(main: tl.ChannelUseTable, twin: tl.ChannelUseTable | None) -> str:
    width_s = main.bin_edges_s[1] - main.bin_edges_s[0]
    twin_text = "right: the periodic twin" if twin is not None else "right: no baseline run"
    return (f"Acoustic channel use (no paper figure; the congestion Fig. 7's text says triggering avoids): "
            f"transmissions per {width_s:.0f} s bin per vehicle (acoustic.csv tx), channel airtime per bin "
            "(each vehicle's airtime in report.json spread evenly over its frames), receptions missed "
            "(peers that decoded no copy of a frame) and frames refused by the modems. Left: this run; "
            f"{twin_text}.")


def _timeline_caption() -> str:
    return ("Optical link timeline (no paper figure; the intermittency Fig. 9's text expects): per pair, "
            "grey where both ends are scheduled with each other and within the optical range, green where "
            "the link is up (each end decoded a frame from the other within the world's window).")


def _bulk_caption(t: tl.BulkProgressTable) -> str:
    return ("Bulk-transfer progress (no paper figure; the data flow Fig. 8's text claims): verified bytes "
            f"delivered over the optical link against time, from the vehicles' transfer logs (complete "
            f"events), {t.bytes_delivered / mt.BYTES_PER_MB:.2f} MB in all, with the {len(t.resume_t_s)} "
            "resumes marked (a pull interrupted by a link loss and continued from its offset).")


def build_report(run_dir: str | Path) -> Path:
    """Write RUN/report.html and RUN/figures/*.png; returns the page's path.

    RunFolderError if RUN is not a run folder; an absent twin only blanks its panels.
    """
    run = load_run(run_dir)
    twins = load_twins(run)
    rough, periodic = twins["rough"], twins["periodic"]
    out = run.path / FIGURES_DIR
    out.mkdir(exist_ok=True)

    power = tl.power_curve_table()
    graph = tl.comm_graph_table(run)
    traj = tm.trajectory_table(run)
    gamma_main = tm.gamma_table(run)
    gamma_twin = tm.gamma_table(periodic) if periodic is not None else None
    beams = [(letter, pair, tm.beam_table(run, pair)) for letter, pair in zip("ab", tm.FIG8_PAIRS, strict=True)]
    misalign = tl.misalignment_table(run, rough)
    channel_main = tl.channel_use_table(run)
    channel_twin = tl.channel_use_table(periodic) if periodic is not None else None
    timeline = tl.link_timeline_table(run)
    bulk = tl.bulk_progress_table(run)

    jobs = [
        ("Fig. 5", fg.fig5_power, "fig5_power.png", (power,), _fig5_caption(power, run)),
        ("Fig. 6", fg.fig6_graph, "fig6_graph.png", (graph,), _fig6_caption(graph)),
        ("Fig. 7a", fg.fig7a_trajectories, "fig7a_trajectories.png", (traj,), _fig7a_caption(traj)),
        ("Fig. 7b", fg.fig7b_gamma, "fig7b_gamma.png", (gamma_main, gamma_twin),
         _fig7b_caption(gamma_main, gamma_twin)),
    ]
    jobs += [(f"Fig. 8{letter}", fg.fig8_beams, f"fig8{letter}_beams_{pair}.png", (table,),
              _fig8_caption(letter, pair, table)) for letter, pair, table in beams]
    jobs += [
        ("Fig. 9", fg.fig9_misalignment, "fig9_misalignment.png", (misalign,), _fig9_caption(misalign)),
        ("Acoustic channel use", fg.acoustic_use, "acoustic_use.png", (channel_main, channel_twin),
         _channel_caption(channel_main, channel_twin)),
        ("Optical link timeline", fg.link_timeline, "optical_timeline.png", (timeline,), _timeline_caption()),
        ("Bulk transfer", fg.bulk_progress, "bulk_progress.png", (bulk,), _bulk_caption(bulk)),
    ]
    _draw_all([(fn, out / name, tables) for _, fn, name, tables, _ in jobs])
    entries = [FigureEntry(title, f"{FIGURES_DIR}/{name}", caption) for title, _, name, _, caption in jobs]
    runs = (run, rough, periodic)
    rows = mt.metrics_table(runs)
    claims = cl.paper_claims(run, periodic, misalign, power)
    # Folder names, not the path RUN was given as: the page is the same bytes however RUN is
    # spelled, and wherever the folder is moved (its figures are relative links too). Resolved
    # first, since "." has no name.
    meta = [("run folder", run.path.resolve().name), ("seed", str(run.report.get("seed", "?"))),
            ("acoustic comms", str(run.report.get("comms", "?"))),
            ("simulated time", f"{float(run.report.get('sim_time_s') or 0.0):.1f} s"),
            ("vehicles", ", ".join(str(v) for v in run.vehicle_ids)),
            ("rough twin", _inside(rough, run) if rough else "no baseline run"),
            ("periodic twin", _inside(periodic, run) if periodic else "no baseline run")]
    page = run.path / PAGE_NAME
    page.write_text(render_page(f"MEDUSA fleet run report: {run.path.name}", meta, entries, rows,
                                [r is not None for r in runs], claims), encoding="utf-8")
    return page


#: The figures being drawn: forked workers read their job from here by index, so the tables
#: reach them with the fork's memory instead of being pickled.
_JOBS: list[tuple[Callable[..., Path], Path, tuple]] = []


def _draw_job(index: int) -> Path:
    fn, path, tables = _JOBS[index]
    return fn(*tables, path)


def _draw_all(jobs: list[tuple[Callable[..., Path], Path, tuple]]) -> None:
    """Draw every figure: on a fork pool of one worker per core where fork exists (matplotlib
    draws on one core; each figure is a worker's job), else in this process. The PNG files are
    the same either way; the page of a demo run takes 6.8 s instead of 8.5 on 2 cores."""
    global _JOBS
    workers = min(len(jobs), os.cpu_count() or 1)
    # Fork only a process without other threads (one of them could hold a lock the child
    # would then wait on forever).
    if workers <= 1 or threading.active_count() > 1 or "fork" not in mp.get_all_start_methods():
        for fn, path, tables in jobs:
            fn(*tables, path)
        return
    _JOBS = jobs
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
            list(pool.map(_draw_job, range(len(jobs))))
    finally:
        _JOBS = []


def _inside(twin: RunFolder, run: RunFolder) -> str:
    """Where the twin sits, relative to the run folder (e.g. ``twins/rough``)."""
    return twin.path.relative_to(run.path).as_posix()   # load_twins joins it to run.path
