"""Autopilots forked from the launcher's fork server behave as `python -m autopilot.main`."""

from __future__ import annotations

import multiprocessing
import subprocess
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from autopilot import law_config
from autopilot.control import inner_loops
from autopilot.control.vehicle_model import VehicleModel
from autopilot.params import ParamStore
from messages import lockstep_address
from sitl import autopilot_process

#: Bound on a forked autopilot's exit, wall s (it fails on its arguments at once).
EXIT_TIMEOUT_S = 30.0
#: A lockstep server nobody listens on (a free abstract socket name).
NO_SERVER = "unix:@medusa-lockstep-test-nobody-listens"


def test_a_forked_autopilot_exits_as_the_command_line_would(tmp_path):
    argv = ["--vehicle-id", "3", "--lockstep", NO_SERVER, "--can-interface", "virtual", "--can-channel", "t",
            "--no-mavlink"]
    forked = autopilot_process.spawn(argv, tmp_path / "forked.log")
    direct = autopilot_process.spawn(argv, tmp_path / "direct.log", direct=True)
    try:
        assert forked.wait(EXIT_TIMEOUT_S) == direct.wait(EXIT_TIMEOUT_S) == 2
    finally:
        autopilot_process.stop_server()
    forked_log, direct_log = (tmp_path / "forked.log").read_text(), (tmp_path / "direct.log").read_text()
    assert f"autopilot 3: lockstep {NO_SERVER}:" in forked_log
    assert forked_log == direct_log


def test_wait_times_out_and_kill_ends_a_forked_autopilot(tmp_path):
    # --lockstep to a server that accepts and never answers: the autopilot waits for its tick
    server, address = lockstep_address.listen_unix()
    argv = ["--vehicle-id", "4", "--lockstep", address, "--can-interface", "virtual", "--can-channel", "u",
            "--no-mavlink"]
    p = autopilot_process.spawn(argv, tmp_path / "a.log")
    try:
        server.settimeout(EXIT_TIMEOUT_S)
        conn, _ = server.accept()  # it got as far as connecting: alive
        assert p.poll() is None
        with pytest.raises(subprocess.TimeoutExpired):
            p.wait(timeout=0.01)
        # another fleet's close while this autopilot runs leaves the fork server alone
        autopilot_process.stop_server()
        assert autopilot_process.server_pid() is not None and p.poll() is None
        p.kill()
        assert p.wait(EXIT_TIMEOUT_S) == -9
        autopilot_process.stop_server()
        assert autopilot_process.server_pid() is None  # stopped and reaped once none runs
        conn.close()
    finally:
        server.close()
        autopilot_process.stop_server()


def test_the_yaw_schedule_is_designed_once_per_input():
    weights = law_config.yaw_lqr_weights(ParamStore())
    speeds = inner_loops.schedule_speeds_m_s(2.0, 0.25)
    first = inner_loops.design_yaw_rate_schedule(VehicleModel(), speeds, weights)
    assert inner_loops.design_yaw_rate_schedule(VehicleModel(), list(speeds), weights) is first  # kept
    inner_loops._design_schedule.cache_clear()
    fresh = inner_loops.design_yaw_rate_schedule(VehicleModel(), speeds, weights)
    assert fresh == first and fresh is not first  # the same design, made again
    heavier = VehicleModel(yaw_inertia_kg_m2=2.0 * VehicleModel().yaw_inertia_kg_m2)
    other = inner_loops.design_yaw_rate_schedule(heavier, speeds, weights)
    assert other != first


def _fork_one_and_stop(log_path: str) -> int:
    """In a pool worker: fork an autopilot that fails on its arguments, then stop the server."""
    argv = ["--vehicle-id", "5", "--lockstep", NO_SERVER, "--can-interface", "virtual", "--can-channel", "w",
            "--no-mavlink"]
    p = autopilot_process.spawn(argv, Path(log_path))
    code = p.wait(EXIT_TIMEOUT_S)
    autopilot_process.stop_server()
    return code


def test_a_fleet_in_a_pool_worker_forks_and_stops_cleanly(tmp_path):
    # compare_comms (and a sweep) run fleets in spawned pool workers, which share their
    # parent's multiprocessing resource tracker: stopping must leave that one alone.
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        assert pool.submit(_fork_one_and_stop, str(tmp_path / "w.log")).result(timeout=EXIT_TIMEOUT_S) == 2
        assert pool.submit(_fork_one_and_stop, str(tmp_path / "w2.log")).result(timeout=EXIT_TIMEOUT_S) == 2
