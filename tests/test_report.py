"""gcs_tools.report on a small synthetic run folder (tests/report_run.py): the data tables
each figure is drawn from, checked against the run, and the page the command writes."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_tools.report import build
from gcs_tools.report import claims as cl
from gcs_tools.report import tables_links as tl
from gcs_tools.report import tables_motion as tm
from gcs_tools.report.__main__ import main
from gcs_tools.report.run_folder import load_run, load_twins
from tests import report_run as rr

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return rr.make_run_with_twins(tmp_path_factory.mktemp("report") / "run")


@pytest.fixture(scope="module")
def runs(run_dir):
    main_run = load_run(run_dir)
    return main_run, load_twins(main_run)


@pytest.fixture(scope="module")
def page(run_dir):
    assert main([str(run_dir)]) == 0
    return (run_dir / "report.html").read_text()


# --------------------------------------------------------------------------- tables

def test_fig7b_broadcast_markers_equal_report_broadcasts(runs):
    main_run, twins = runs
    for run in (main_run, twins["periodic"]):
        expected = {int(v): m["broadcasts"] for v, m in run.report["vehicles"].items()}
        table = tm.gamma_table(run)
        assert table.broadcasts() == expected
        for s in table.series:   # each marker sits on its vehicle's gamma curve
            assert np.allclose(s.broadcast_gamma, np.interp(s.broadcast_t_s, s.t_s, s.gamma))
    assert sum(tm.gamma_table(twins["periodic"]).broadcasts().values()) > \
        sum(tm.gamma_table(main_run).broadcasts().values())


def test_fig9_refined_rms_is_lower_than_rough_and_matches_report(runs):
    main_run, twins = runs
    table = tl.misalignment_table(main_run, twins["rough"])
    assert table.pairs == ("1-2", "2-3")     # 1-3 is never scheduled: no misalignment to show
    for pair in table.pairs:
        refined, rough = table.refined[pair], table.rough[pair]
        assert refined.rms_deg < rough.rms_deg
        # the same definition as report.json's (sitl.optical_metrics), from the same rows
        assert refined.rms_deg == pytest.approx(
            main_run.report["optical"]["pairs"][pair]["misalignment_rms_deg"], rel=1e-9)
        assert rough.rms_deg == pytest.approx(
            twins["rough"].report["optical"]["pairs"][pair]["misalignment_rms_deg"], rel=1e-9)
        # outside the in-range time the series is blank, not the parked head's -90 deg
        assert np.nanmax(np.abs(refined.misalign_i_deg)) <= rr.MISALIGN_AMPLITUDE_DEG["refined"]
    assert cl.refinement_claim(table).verdict == cl.HOLDS


def test_fig5_curves_narrow_with_range():
    table = tl.power_curve_table()
    assert table.ranges_m == (1.0, 2.0)
    for both in (False, True):
        w1, w2 = table.usable_width_deg(both_heads=both)
        assert w1 > w2 >= 0.0
    # the curves are the link budget's, peaking on boresight, lower at the longer range
    mid = len(table.misalign_deg) // 2
    assert table.misalign_deg[mid] == 0.0
    assert np.all(table.tx_only_dbm[:, mid] >= table.tx_only_dbm.max(axis=1) - 1e-9)
    assert table.tx_only_dbm[0, mid] > table.tx_only_dbm[1, mid]
    assert cl.power_curve_claim(table).verdict == cl.HOLDS


def test_fig8_beam_axis_is_bearing_plus_misalignment(runs):
    main_run, _ = runs
    table = tm.beam_table(main_run, "1-2")
    assert table is not None and table.vehicles == (1, 2)
    rows = tm.pair_rows(main_run, "1-2")
    for snap in table.snapshots:
        k = int(np.argmin(np.abs(rows["t_s"] - snap.t_s)))
        # vehicle 2 is due east of vehicle 1: bearing 90 deg one way, -90 the other
        assert math.degrees(snap.axis_rad[0]) == pytest.approx(90.0 + rows["misalign_i_deg"][k])
        assert math.remainder(math.degrees(snap.axis_rad[1]) + 90.0 - rows["misalign_j_deg"][k], 360.0) == \
            pytest.approx(0.0, abs=1e-9)
    assert tm.beam_table(main_run, "1-3") is None      # never in range


def test_fig6_graph_and_channel_use_count_the_acoustic_log(runs):
    main_run, _ = runs
    graph = tl.comm_graph_table(main_run)
    sent = {v: len(ts) for v, ts in rr.STATE_BROADCASTS_S.items()}
    for (sender, receiver), heard in graph.acoustic_heard.items():
        assert heard == sent[sender] - ((sender, receiver) == rr.LOST_RX)
    assert set(graph.optical_up_s) == {"1-2", "2-3"}
    use = tl.channel_use_table(main_run)
    assert {v: int(c.sum()) for v, c in use.tx_per_vehicle.items()} == sent
    assert use.lost_receptions.sum() == 1
    # airtime spread over the bins adds back up to each vehicle's total
    bin_s = np.diff(use.bin_edges_s)
    total_percent = sum(m["airtime_percent"] for m in main_run.report["vehicles"].values())
    assert (use.airtime_percent * bin_s).sum() / main_run.report["sim_time_s"] == pytest.approx(total_percent)


def test_bulk_progress_and_timeline_match_the_report(runs):
    main_run, _ = runs
    bulk = tl.bulk_progress_table(main_run)
    assert bulk.bytes_delivered == main_run.report["optical"]["bulk"]["bytes_delivered"]
    assert len(bulk.resume_t_s) == main_run.report["optical"]["bulk"]["resumes"]
    timeline = tl.link_timeline_table(main_run)
    for pair, lt in timeline.pairs.items():
        up_s = sum(d for _, d in lt.up_intervals)
        assert up_s == pytest.approx(main_run.report["optical"]["pairs"][pair]["link_up_total_s"])


def test_trajectories_have_planned_paths_and_snapshots(runs):
    main_run, _ = runs
    table = tm.trajectory_table(main_run)
    assert [t.vehicle for t in table.tracks] == [1, 2, 3]
    for tr in table.tracks:   # the planned lane, rebuilt from the mission file
        assert np.allclose(tr.planned_east_m, rr.LANE_EAST_M[tr.vehicle], atol=0.02)
        assert tr.planned_north_m.max() == pytest.approx(rr.LANE_LENGTH_M, abs=0.02)
    assert len(table.snapshot_t_s) == tm.FIG7A_SNAPSHOTS
    assert table.snapshot_t_s[0] == pytest.approx(rr.START_S)


# ----------------------------------------------------------------------------- page

def test_page_images_exist_are_png_and_nothing_is_fetched(run_dir, page):
    sources = re.findall(r'<img[^>]*\ssrc="([^"]+)"', page)
    assert len(sources) >= 10
    for src in sources:
        assert src.startswith("figures/") and src.endswith(".png")
        assert (run_dir / src).read_bytes()[:8] == PNG_MAGIC
    assert not re.search(r'(src|href)\s*=\s*["\']?\s*(https?:)?//', page, re.IGNORECASE)
    assert "<script" not in page and "<link" not in page
    for name in ("Fig. 5:", "Fig. 6:", "Fig. 7a:", "Fig. 7b:", "Fig. 8a:", "Fig. 8b:", "Fig. 9:"):
        assert name in page


def test_page_claims_and_metrics_with_both_twins(page):
    assert page.count(">holds<") == 4
    assert "no baseline run" not in page


def test_missing_twins_say_no_baseline(tmp_path, capsys):
    run_dir = rr.make_run_with_twins(tmp_path / "run", twins=("rough",))
    assert main([str(run_dir)]) == 0
    assert capsys.readouterr().out.strip() == str(run_dir / "report.html")
    page = (run_dir / "report.html").read_text()
    assert "no baseline run" in page and ">no baseline<" in page    # the CPF claim lacks its twin
    shutil.rmtree(run_dir / "twins")
    assert main([str(run_dir)]) == 0
    assert page.count(">no baseline<") < (run_dir / "report.html").read_text().count(">no baseline<")


@pytest.mark.parametrize("make", [lambda p: p / "absent", lambda p: p])
def test_bad_input_is_one_line_on_stderr_and_exit_1(tmp_path, capsys, make):
    assert main([str(make(tmp_path))]) == 1
    err = capsys.readouterr().err
    assert err.startswith("python -m gcs_tools.report: ") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_figures_drawn_on_the_fork_pool_are_the_bytes_drawn_in_one_process(run_dir, page, monkeypatch):
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: the page is always drawn in one process")
    # A process of its own has no other threads, so it draws on the pool (this one may not);
    # it counts the pools it opened.
    code = ("import sys\nfrom gcs_tools.report import build\nopened = []\n"
            "class Counted(build.ProcessPoolExecutor):\n"
            "    def __init__(self, *args, **kwargs):\n"
            "        opened.append(1)\n        super().__init__(*args, **kwargs)\n"
            "build.ProcessPoolExecutor = Counted\nbuild.build_report(sys.argv[1])\nprint(len(opened))")
    proc = subprocess.run([sys.executable, "-c", code, str(run_dir)], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1"
    pooled = {p.name: p.read_bytes() for p in (run_dir / "figures").glob("*.png")}
    monkeypatch.setattr(build.os, "cpu_count", lambda: 1)   # one worker: drawn in this process
    build.build_report(run_dir)
    serial = {p.name: p.read_bytes() for p in (run_dir / "figures").glob("*.png")}
    assert len(pooled) >= 10 and pooled == serial


def test_the_page_is_the_same_bytes_however_the_run_folder_is_named_or_moved(run_dir, tmp_path, monkeypatch):
    """The command rebuilds the demo's page from the run folder alone: the same bytes from an
    absolute path, a relative one, or a copy of the folder somewhere else."""
    assert main([str(run_dir.resolve())]) == 0
    absolute = (run_dir / "report.html").read_bytes()
    monkeypatch.chdir(run_dir.parent)
    assert main([run_dir.name]) == 0
    assert (run_dir / "report.html").read_bytes() == absolute
    moved = tmp_path / "elsewhere" / run_dir.name
    shutil.copytree(run_dir, moved)
    assert main([str(moved)]) == 0
    assert (moved / "report.html").read_bytes() == absolute
    assert str(run_dir.parent) not in absolute.decode()      # no path outside the folder
    assert b"twins/rough" in absolute and b"twins/periodic" in absolute
