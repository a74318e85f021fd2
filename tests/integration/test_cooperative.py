"""Cooperative path following over the emulated acoustic network.

Full multi-process fleet runs in simulated time (three vehicles, a two-leg lawnmower to keep
the suite short). What left each vehicle is read back from the run's acoustic.csv (every
transmission, with its bytes) and decoded with pymavlink and the project's dialect; what
each vehicle decided is read from its coordination log (trigger value at every step).
"""

from __future__ import annotations

import csv
import itertools
from dataclasses import replace

import pytest

from messages.dialect import load
from sitl.acoustic.medium import AcousticParams
from sitl.fleet import run_fleet

from .fleet_helpers import read_csv, scenario

mav = load()
LEGS = 2  # shorter missions where the claim does not depend on the path length
MS_PER_S = 1000
STEADY_ERROR_LIMIT_M = 0.5
FEWER_FRAMES_FRACTION = 0.90
EXTRA_LOSS_RATE = 0.30


def run(tmp_path_factory, name, comms, legs=LEGS, **overrides):
    sc = scenario(comms=comms, **overrides)
    if legs is not None:
        sc = replace(sc, lawnmower=replace(sc.lawnmower, legs=legs)).validate()
    out = tmp_path_factory.mktemp(name)
    return sc, run_fleet(sc, out, quiet=True), out


# The performance claim is about the default scenario (the demo's four 100 m legs), the
# mission the README's figures and the parameters' defaults were chosen on.
@pytest.fixture(scope="module")
def state_run(tmp_path_factory):
    return run(tmp_path_factory, "state", "state", legs=None)


@pytest.fixture(scope="module")
def periodic_2hz_run(tmp_path_factory):
    return run(tmp_path_factory, "p2", "periodic:2", legs=None)


@pytest.fixture(scope="module")
def periodic_slow_run(tmp_path_factory):
    return run(tmp_path_factory, "p025", "periodic:0.25")


def transmissions(out):
    """(tx start s, sender id, decoded MEDUSA_COORD_STATE) for every frame that went in the water."""
    rows = []
    for r in csv.DictReader(open(out / "acoustic.csv")):
        if r["event"] != "tx":
            continue
        (msg,) = mav.MAVLink(None).parse_buffer(bytes.fromhex(r["frame_hex"]))
        assert msg.get_type() == "MEDUSA_COORD_STATE"
        assert msg.get_srcSystem() == int(r["vehicle"])
        rows.append((float(r["t_s"]), int(r["vehicle"]), msg))
    return rows


def test_periodic_frames_are_sampled_at_exactly_the_set_period(periodic_slow_run):
    sc, report, out = periodic_slow_run
    period_ms = 4000
    tx = transmissions(out)
    for vid in (1, 2, 3):
        stamps = [m.time_boot_ms for _, v, m in tx if v == vid]
        assert len(stamps) > 50
        assert {b - a for a, b in itertools.pairwise(stamps)} == {period_ms}
        assert stamps[0] == sc.coop_start_s * MS_PER_S
        # The three vehicles sample at the same instants, so their modems contend for the
        # channel (carrier sense and back-off): each frame still leaves before the next sample.
        starts = [t for t, v, _ in tx if v == vid]
        waits = [t - s / MS_PER_S for t, s in zip(starts, stamps, strict=True)]
        assert 0 < min(waits) and max(waits) < period_ms / MS_PER_S


def test_event_triggered_frames_leave_only_when_the_trigger_says_so(state_run):
    sc, report, out = state_run
    tx = transmissions(out)
    medium_airtime_s = None
    for vid in (1, 2, 3):
        log = {round(float(r["t_s"]) * MS_PER_S): r for r in read_csv(out / f"vehicle_{vid}_coord.csv")}
        mine = [(t, m) for t, v, m in tx if v == vid]
        assert mine, vid
        for _, m in mine:
            row = log[m.time_boot_ms]
            assert row["sent"] == "1"
            assert float(row["trigger_h"]) >= 0.0  # h(t) >= 0 when it was sent (eqs. 14/15)
        # never more often than the modem can carry: one frame's airtime apart at least
        starts = [t for t, _ in mine]
        frame_len = len(bytes.fromhex(next(r["frame_hex"] for r in csv.DictReader(open(out / "acoustic.csv"))
                                           if r["event"] == "tx")))
        params = sc.acoustic
        medium_airtime_s = params.preamble_s + params.guard_s + 8 * frame_len / params.bit_rate_bps
        assert all(b - a >= medium_airtime_s for a, b in itertools.pairwise(starts))


def test_state_triggered_keeps_formation_with_far_fewer_frames(state_run, periodic_2hz_run):
    _, state, _ = state_run
    _, periodic, _ = periodic_2hz_run
    assert state["fleet"]["converged_s"] is not None
    assert state["fleet"]["coordination_error_rms_m"] < STEADY_ERROR_LIMIT_M
    state_frames = sum(v["broadcasts"] for v in state["vehicles"].values())
    periodic_frames = sum(v["broadcasts"] for v in periodic["vehicles"].values())
    assert state_frames <= (1 - FEWER_FRAMES_FRACTION) * periodic_frames, (state_frames, periodic_frames)
    assert all(v["mission_complete"] for v in state["vehicles"].values())


def test_periodic_at_2_hz_saturates_the_acoustic_channel(periodic_2hz_run):
    _, report, _ = periodic_2hz_run
    vehicles = report["vehicles"].values()
    assert sum(v["refused_by_modem"] for v in vehicles) > 0   # the modem queue overflows
    assert sum(v["lost_collision"] for v in vehicles) > 0


def test_formation_converges_with_30_percent_extra_loss(tmp_path_factory):
    sc, report, _ = run(tmp_path_factory, "lossy", "state",
                        acoustic=AcousticParams(extra_loss_rate=EXTRA_LOSS_RATE))
    vehicles = report["vehicles"].values()
    received = sum(v["frames_received"] for v in vehicles)
    lost = sum(v["lost_extra"] for v in vehicles)
    assert lost / (lost + received) == pytest.approx(EXTRA_LOSS_RATE, abs=0.15)
    assert report["fleet"]["converged_s"] is not None
    assert report["fleet"]["coordination_error_rms_m"] < 2 * STEADY_ERROR_LIMIT_M
