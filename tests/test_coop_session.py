"""The per-vehicle cooperative session: graph from parameters, broadcasts, receptions, log."""

from __future__ import annotations

import csv
import io

import pytest

from autopilot.coop.session import CoopCommand, CoopSession, neighbours_from_mask
from autopilot.links.acoustic_link import AcousticLink, mav
from autopilot.params import ParamStore
from messages import lockstep as ls

PATH_LENGTH_M = 500.0
CRUISE_M_S = 0.5
START_S = 20.0
CONTROL_DT_S = 0.1
US_PER_S = 1_000_000


def test_default_graph_is_the_line_and_a_mask_names_neighbours():
    assert neighbours_from_mask(1, 0) == [2]
    assert neighbours_from_mask(2, 0) == [1, 3]
    assert neighbours_from_mask(3, 0, fleet_size_hint=3) == [2]
    assert neighbours_from_mask(2, 0b101) == [1, 3]
    assert neighbours_from_mask(1, 0b111) == [2, 3]  # never itself


def session(mode, rate_hz=0.0, vehicle_id=2, u_L=0.001, log=None, **params):
    store = ParamStore(None, {"SYSID_THISMAV": vehicle_id, **params})
    cmd = CoopCommand(START_S, u_L, mode, rate_hz)
    link = AcousticLink(vehicle_id)
    return CoopSession(vehicle_id, store, cmd, PATH_LENGTH_M, CRUISE_M_S, link, log), link


def run(s, until_s, speed_scale=1.0):
    """Advance the session at the control rate with the vehicle following its speed reference."""
    t, s_m = START_S, 0.0
    while t < until_s:
        u = s.step(t, s_m)
        s_m += u * speed_scale * CONTROL_DT_S
        t = round(t + CONTROL_DT_S, 6)
    return s_m


def test_periodic_mode_broadcasts_at_its_rate_with_sample_times():
    s, link = session(mav.MEDUSA_COMMS_MODE_PERIODIC, rate_hz=0.5)
    run(s, START_S + 10.0)
    frames = link.take_outbox()
    stamps = [mav.MAVLink(None).parse_buffer(f)[0].time_boot_ms for f in frames]
    assert stamps == [round((START_S + 2.0 * k) * 1000) for k in range(5)]


def test_formation_speed_zero_is_derived_from_cruise_over_own_path():
    s, _ = session(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, u_L=0.0)
    assert s.u_L_per_s == pytest.approx(CRUISE_M_S / PATH_LENGTH_M)


def test_a_neighbour_ahead_slows_the_vehicle_and_strangers_are_ignored():
    s, _ = session(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED)
    alone = s.step(START_S, 0.0)
    assert alone == pytest.approx(0.001 * PATH_LENGTH_M)  # u = L u_L with nobody heard
    peer = AcousticLink(3)  # vehicle 3 is a neighbour of 2 on the default line
    ahead = AcousticLink(2).receive(ls.ModemRx(round((START_S + 0.5) * US_PER_S),
                                               peer.send_coord_state(0.02, round(START_S * US_PER_S))))
    s.on_sample(ahead)
    stranger = AcousticLink(2).receive(ls.ModemRx(round((START_S + 0.5) * US_PER_S),
                                                  AcousticLink(7).send_coord_state(0.5, round(START_S * US_PER_S))))
    s.on_sample(stranger)
    assert (s.received, s.ignored) == (1, 1)
    faster = s.step(START_S + 1.0, 0.0)
    assert alone < faster < 2 * alone  # behind its neighbour: speeds up, within the tanh bound


def test_every_step_is_logged_and_sent_rows_have_non_negative_trigger():
    log = io.StringIO()
    s, link = session(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, log=log)
    run(s, START_S + 60.0, speed_scale=0.9)  # the vehicle lags its own prediction: it must report
    rows = list(csv.DictReader(io.StringIO(log.getvalue())))
    assert len(rows) == 600
    sent = [r for r in rows if r["sent"] == "1"]
    assert len(sent) == len(link.take_outbox()) >= 2
    assert all(float(r["trigger_h"]) >= 0 for r in sent)


def test_a_later_session_on_the_same_log_appends_rows_under_the_one_header(tmp_path):
    path = tmp_path / "coord.csv"
    for _ in range(2):  # the first boot's session, then the restarted process's
        with open(path, "a", newline="") as log:
            s, _link = session(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, log=log)
            run(s, START_S + 1.0)
    lines = path.read_text().splitlines()
    assert sum(line.startswith("t_s,") for line in lines) == 1
    assert len(list(csv.DictReader(io.StringIO(path.read_text())))) == 20


SHORT_PATH_M, LONG_PATH_M = 231.4, 1019.9   # the demo's lawnmower with 2 and with 8 legs
NEIGHBOUR_AHEAD_M = 1.5


def speed_behind_a_neighbour_m_s(path_length_m, **params):
    """Vehicle 2, at the start of its path, hears vehicle 3 NEIGHBOUR_AHEAD_M metres ahead."""
    store = ParamStore(None, {"SYSID_THISMAV": 2, **params})
    cmd = CoopCommand(START_S, CRUISE_M_S / path_length_m, mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, 0.0)
    s = CoopSession(2, store, cmd, path_length_m, CRUISE_M_S, AcousticLink(2))
    s.step(START_S, 0.0)
    frame = AcousticLink(3).send_coord_state(NEIGHBOUR_AHEAD_M / path_length_m, round(START_S * US_PER_S))
    s.on_sample(AcousticLink(2).receive(ls.ModemRx(round((START_S + 0.5) * US_PER_S), frame)))
    assert s.received == 1
    return s.step(START_S + 1.0, 0.0)


def test_one_gain_asks_the_same_speed_for_the_same_metres_on_short_and_long_paths():
    short, long = speed_behind_a_neighbour_m_s(SHORT_PATH_M), speed_behind_a_neighbour_m_s(LONG_PATH_M)
    assert short == pytest.approx(long, rel=1e-6)  # gamma travels as a float32
    assert short > 1.2 * CRUISE_M_S  # 2 m behind (1.5 m plus what the neighbour made since): a real push
    # eq. 11 as printed reads the same metres as a smaller disagreement on the longer path
    paper_short = speed_behind_a_neighbour_m_s(SHORT_PATH_M, COOP_PAPER_LAW=1)
    paper_long = speed_behind_a_neighbour_m_s(LONG_PATH_M, COOP_PAPER_LAW=1)
    assert CRUISE_M_S < paper_long < paper_short < short


def test_gamma_hat_is_the_neighbour_estimate_or_a_stranger_propagated_at_u_L():
    from autopilot.links.acoustic_link import CoordSample
    u_L = 0.001
    s, _ = session(mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED, vehicle_id=2, u_L=u_L, COOP_DELAY_COMP=1)
    assert s.gamma_hat(1, START_S) is None and s.gamma_hat(5, START_S) is None   # never heard
    s.on_sample(CoordSample(1, 0.10, START_S, START_S + 1.0))    # a neighbour
    s.on_sample(CoordSample(5, 0.20, START_S, START_S + 1.0))    # not in the graph
    t_s = START_S + 11.0
    assert s.gamma_hat(1, t_s) == pytest.approx(s.coordinator.neighbour_estimates(t_s)[1])
    assert s.gamma_hat(1, t_s) == pytest.approx(0.10 + u_L * 11.0)
    assert s.gamma_hat(5, t_s) == pytest.approx(0.20 + u_L * 11.0)
    assert 5 not in s.coordinator.neighbour_estimates(t_s)   # the stranger never reaches the law
    s.on_sample(CoordSample(5, 0.05, START_S - 5.0, START_S + 2.0))   # older than the last: ignored
    assert s.gamma_hat(5, t_s) == pytest.approx(0.20 + u_L * 11.0)
