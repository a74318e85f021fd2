"""Coordination graphs in a multi-process fleet: the heard graph against the line on a fleet
of six, and an explicit graph that the ground station puts on board over MAVLink FTP.

Six vehicles on the line converge slowly (the line's algebraic connectivity is 0.27 at six,
against 1.0 at three); the heard graph, everyone in acoustic range, converges as three do.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from sitl.fleet import run_fleet
from sitl.scenario import load_scenario

from .fleet_helpers import MAVLINK_BELOW_CAN_PORTS, read_csv, scenario

#: Simulated seconds: long enough for the heard graph to converge, too short for the line.
RUN_S = 150.0
#: The seed of the issue's measurement: 2 m apart, the line converged only after 272 s.
SEED = 9
HEARD_CONVERGED_MAX_S = 60.0
HEARD_RMS_MAX_M = 0.5


def _six(mode: str):
    base = load_scenario(None, {"coop_neighbours": mode}, vehicles=6, seed=SEED, duration_s=RUN_S)
    ports = scenario()
    return replace(base, can_port_base=ports.can_port_base, mavlink_port_base=ports.mavlink_port_base,
                   gcs_port=0).validate()


@pytest.fixture(scope="module")
def six_runs(tmp_path_factory):
    runs = {}
    for mode in ("line", "heard"):
        out = tmp_path_factory.mktemp(f"six-{mode}")
        runs[mode] = (run_fleet(_six(mode), out, quiet=True), out)
    return runs


def test_six_vehicles_converge_on_the_heard_graph_and_not_in_time_on_the_line(six_runs):
    (heard, _), (line, _) = six_runs["heard"], six_runs["line"]
    assert heard["coop_neighbours"] == "heard" and line["coop_neighbours"] == "line"
    assert heard["fleet"]["converged_s"] is not None
    assert heard["fleet"]["converged_s"] <= HEARD_CONVERGED_MAX_S
    assert heard["fleet"]["coordination_error_rms_m"] <= HEARD_RMS_MAX_M
    assert line["fleet"]["converged_s"] is None or line["fleet"]["converged_s"] > heard["fleet"]["converged_s"]


def _most_neighbours(out, vid: int) -> int:
    return max(int(r["neighbours_heard"]) for r in read_csv(out / f"vehicle_{vid}_coord.csv"))


def test_on_the_heard_graph_every_vehicle_uses_all_it_hears(six_runs):
    # each vehicle's coordination log counts the neighbours it acted on at every step: on the
    # heard graph all five others (all are in acoustic range), on the line its one or two
    _, heard_out = six_runs["heard"]
    _, line_out = six_runs["line"]
    assert [_most_neighbours(heard_out, vid) for vid in range(1, 7)] == [5] * 6
    assert [_most_neighbours(line_out, vid) for vid in range(1, 7)] == [1, 2, 2, 2, 2, 1]


def test_auto_is_the_line_for_three_and_heard_above():
    assert load_scenario(None).neighbour_mode() == "line"
    assert load_scenario(None, vehicles=4).neighbour_mode() == "heard"


def test_explicit_graph_is_put_on_board_and_bounds_each_vehicles_neighbours(tmp_path):
    ring = [[1, 2], [2, 3], [3, 4], [4, 1]]
    base = load_scenario(None, {"coop_neighbours": "explicit", "coord_graph": ring}, vehicles=4, seed=SEED,
                         duration_s=80.0)
    ports = scenario()
    sc = replace(base, can_port_base=ports.can_port_base,
                 mavlink_port_base=ports.can_port_base - MAVLINK_BELOW_CAN_PORTS, gcs_port=0).validate()
    report = run_fleet(sc, tmp_path, quiet=True)
    assert report["coop_neighbours"] == "explicit"
    graph = (tmp_path / "missions" / "coord_graph.txt").read_text()
    for vid in range(1, 5):
        # the ground's FTP upload, byte for byte
        assert (tmp_path / f"vehicle_{vid}_fs" / "upload" / "coord_graph.txt").read_text() == graph
        assert _most_neighbours(tmp_path, vid) == 2  # its two ring neighbours; it hears all three others
    assert report["fleet"]["converged_s"] is not None
