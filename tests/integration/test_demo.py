"""``python -m sitl.demo``: three fleets side by side (the scenario, its rough-alignment twin,
its periodic-broadcast twin), the report page over them, the main folder's path last.

On a small scenario of the paper's kind (two vehicles 1.2 m abreast on one short lane, the
optical link on) so that it takes seconds; `make demo` runs it on sitl/scenarios/paper.toml.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from .fleet_helpers import scenario

SMALL_PAPER = """
vehicles = 2
seed = 4
duration_s = 200.0
speedup = "max"
comms = "state"
align = "refined"
gcs_port = 0
formation_offsets_m = [-0.6, 0.6]

[lawnmower]
legs = 1
leg_length_m = 40.0

[[starts]]
along_m = 0.0

[[starts]]
along_m = 0.0

[optical]
enabled = true

[optical_plan]
1 = "partner 2 legs 0-0"
2 = "partner 1 legs 0-0"
"""


def test_the_demo_runs_the_twins_writes_the_page_and_ends_with_the_folder(tmp_path):
    toml = tmp_path / "small_paper.toml"
    toml.write_text(SMALL_PAPER)
    ports = scenario()    # bases of this test's own; the demo steps them for its twins
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sitl.demo", "--scenario", str(toml), "--out", str(out), "--quiet",
         "--can-port-base", str(ports.can_port_base), "--mavlink-port-base", str(ports.mavlink_port_base)],
        capture_output=True, text=True, timeout=600, cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[-1] == str(out.resolve())
    assert any(line.startswith("   rough twin:") for line in lines)
    assert any(line.startswith("periodic twin:") for line in lines)
    reports = {name: json.loads((folder / "report.json").read_text())
               for name, folder in (("main", out), ("rough", out / "twins" / "rough"),
                                    ("periodic", out / "twins" / "periodic"))}
    assert reports["main"]["comms"] == "state" and reports["periodic"]["comms"] == "periodic:2"
    assert {r["seed"] for r in reports.values()} == {4}
    assert reports["main"]["optical"]["pairs"]["1-2"]["locks"] >= 1
    assert reports["rough"]["optical"]["pairs"]["1-2"]["locks"] == 0
    assert not (reports["periodic"].get("optical") or {}).get("pairs")   # no optical head there
    page = (out / "report.html").read_text()
    assert "Fig. 5" in page and "Fig. 9" in page
    assert len(list((out / "figures").glob("*.png"))) >= 6


def test_the_periodic_twin_moves_and_broadcasts_the_same_without_its_optical_head(tmp_path):
    """Why the demo's periodic twin runs without the optical head: with it or without, its
    trajectories, gammas and acoustic log are the same bytes."""
    toml = tmp_path / "small_paper.toml"
    toml.write_text(SMALL_PAPER)
    ports = scenario()
    runs = {}
    for name, extra in (("with", ()), ("without", ("--set", "optical.enabled=false"))):
        runs[name] = tmp_path / name
        proc = subprocess.run(
            [sys.executable, "-m", "sitl.fleet", "--scenario", str(toml), "--out", str(runs[name]), "--quiet",
             "--comms", "periodic:2", "--duration", "60", *extra,
             "--can-port-base", str(ports.can_port_base), "--mavlink-port-base", str(ports.mavlink_port_base)],
            capture_output=True, text=True, timeout=600, cwd=Path(__file__).resolve().parents[2])
        assert proc.returncode == 0, proc.stderr
    assert (runs["with"] / "optical.csv").exists() and not (runs["without"] / "optical.csv").exists()
    for name in ("fleet.csv", "acoustic.csv", "vehicle_1.csv", "vehicle_2.csv", "vehicle_1_coord.csv"):
        assert (runs["with"] / name).read_bytes() == (runs["without"] / name).read_bytes(), name
