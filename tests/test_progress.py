"""The launcher's progress display (sitl.progress): a live bar on a terminal, lines in a pipe."""

from __future__ import annotations

import io
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest

from sitl.progress import PLAIN_LINES_PER_RUN, ProgressDisplay, ProgressSample


def sample(t_s: float, **kw) -> ProgressSample:
    fields = dict(t_s=t_s, wall_s=t_s / 20.0, progress_min_pct=t_s / 10.0, progress_max_pct=t_s / 10.0 + 0.5,
                  vehicles_down=0, coordination_error_m=0.25, broadcasts=int(t_s // 100), optical_up=1,
                  optical_pairs=3)
    fields.update(kw)
    return ProgressSample(**fields)


def test_a_pipe_gets_a_plain_line_every_tenth_of_the_run_whatever_the_fleet():
    out = io.StringIO()
    display = ProgressDisplay(out, duration_s=1000.0)
    assert not display.live                       # StringIO is not a terminal
    for k in range(1, 101):                       # a sample every 10 simulated seconds
        display.update(sample(10.0 * k))
    display.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == PLAIN_LINES_PER_RUN
    assert "\r" not in out.getvalue()
    first = lines[0]
    assert first.startswith("t=  100.0 s ( 10% of 1000 s)")
    for word in ("20.0x", "mission 10.0-10.5%", "coord 0.25 m", "acoustic tx 1", "optical up 1/3"):
        assert word in first


def test_the_line_has_one_min_max_pair_not_a_column_per_vehicle():
    text = sample(50.0, progress_min_pct=3.0, progress_max_pct=97.0, vehicles_down=2).fields()
    assert "mission 3.0-97.0%" in text and "down 2" in text
    bare = sample(50.0, progress_min_pct=None, progress_max_pct=None, coordination_error_m=None,
                  optical_up=None, wall_s=0.0).fields()
    assert bare == "-x  mission -  coord -  acoustic tx 0"


def test_a_terminal_gets_one_bar_redrawn_in_place():
    out = io.StringIO()
    display = ProgressDisplay(out, duration_s=200.0, live=True)
    for k in range(1, 21):
        display.update(sample(10.0 * k))
    display.write("fleet: a warning")
    display.close()
    text = out.getvalue()
    assert "\r" in text                           # tqdm redraws the line in place
    assert "fleet: a warning" in text
    assert "t=200/200 s" in text and "optical up 1/3" in text
    assert text.count("\n") <= 3                  # the bar, the warning, the bar left at the end


def test_a_terminal_that_reports_no_size_still_gets_the_bar():
    """A launcher whose stderr is a pty nobody sized (0 x 0, as `script` makes without a
    terminal of its own) draws the bar at a fixed size."""
    master, slave = os.openpty()                  # a new pty is 0 x 0 until someone sizes it
    code = ("import sys\nfrom sitl.progress import ProgressDisplay\nfrom tests.test_progress import sample\n"
            "d = ProgressDisplay(sys.stderr, duration_s=200.0)\nassert d.live\n"
            "[d.update(sample(10.0 * k)) for k in range(1, 21)]\nd.close()")
    try:
        assert os.get_terminal_size(slave).columns == 0
        proc = subprocess.run([sys.executable, "-c", code], stderr=slave, stdout=subprocess.PIPE, timeout=60,
                              cwd=Path(__file__).resolve().parents[1])
        text = b""
        while select.select([master], [], [], 0.0)[0]:
            text += os.read(master, 65536)
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0, text
    assert b"t=200/200 s" in text and b"optical up 1/3" in text


def test_bad_duration_is_refused():
    with pytest.raises(ValueError):
        ProgressDisplay(io.StringIO(), duration_s=0.0)


def test_a_big_fleet_is_named_by_its_worst_vehicles_not_a_column_each():
    text = sample(50.0, progress_min_pct=3.0, progress_max_pct=4.0, vehicles_down=5,
                  down_ids=(4, 9, 12, 20, 28), last_vehicle=17, worst_cross_track=(23, 2.345)).fields()
    assert "mission 3.0-4.0% (last v17)" in text
    assert "down 5 (v4,v9,v12 +2)" in text
    assert "worst v23 xt 2.35 m" in text
    assert len(text) < 160                        # one line, however many vehicles
