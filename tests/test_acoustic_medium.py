"""Acoustic medium (sitl.acoustic.medium): delays, half duplex, collisions, losses, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.acoustic import link_budget as lb
from sitl.acoustic.medium import AcousticMedium, AcousticParams, Delivery

FRAME = bytes(range(20))                     # a ~20-byte MAVLink 2 frame
AIRTIME_20B_US = 470_000                     # 0.1 s preamble + 0.05 s guard + 160 bits / 500 bps
S_US = 1_000_000


def _medium(positions: list[tuple[float, float]], seed: int = 0,
            **overrides) -> tuple[AcousticMedium, np.ndarray]:
    return (AcousticMedium(len(positions), AcousticParams(**overrides),
                           np.random.default_rng(seed)),
            np.array(positions, dtype=float))


def _run_frames(medium: AcousticMedium, pos: np.ndarray, sender: int, n_frames: int,
                spacing_us: int) -> list[Delivery]:
    """Send ``n_frames`` from ``sender``, one per spacing, deciding each before the next."""
    out: list[Delivery] = []
    for k in range(n_frames):
        t_us = k * spacing_us
        medium.start_transmission(sender, FRAME, t_us, pos)
        out += medium.advance(t_us + spacing_us - 1, pos)
    return out


def test_airtime_arithmetic() -> None:
    medium, _ = _medium([(0, 0), (1, 0)])
    assert medium.airtime_us(20) == AIRTIME_20B_US
    assert medium.airtime_us(64) == 100_000 + 50_000 + 64 * 8 * 2_000
    other, _ = _medium([(0, 0), (1, 0)], preamble_s=0.2, guard_s=0.0, bit_rate_bps=400.0)
    assert other.airtime_us(10) == 200_000 + 80 * 2_500


def test_propagation_delay_is_exact_and_reception_decided_at_its_end() -> None:
    medium, pos = _medium([(0.0, 0.0), (1500.0, 0.0)])
    t0_us = 123_000
    end_us = medium.start_transmission(0, FRAME, t0_us, pos)
    assert end_us == t0_us + AIRTIME_20B_US
    rx_end_us = t0_us + S_US + AIRTIME_20B_US           # 1500 m at 1500 m/s: 1 s
    assert medium.advance(rx_end_us - 1, pos) == []
    [got] = medium.advance(rx_end_us, pos)
    assert (got.receiver, got.sender, got.payload) == (1, 0, FRAME)
    assert (got.rx_start_us, got.rx_end_us) == (t0_us + S_US, rx_end_us)
    assert got.snr_db == pytest.approx(lb.snr_db(1500.0, medium.params))
    assert medium.advance(rx_end_us + S_US, pos) == []  # decided once


def test_broadcast_reaches_every_other_node_with_its_own_delay() -> None:
    medium, pos = _medium([(0.0, 0.0), (300.0, 0.0), (0.0, -750.0)])
    medium.start_transmission(0, FRAME, 0, pos)
    got = medium.advance(5 * S_US, pos)
    assert [(d.receiver, d.rx_start_us) for d in got] == [(1, 200_000), (2, 500_000)]
    stats = medium.stats
    assert (stats[0].sent, stats[0].airtime_us) == (1, AIRTIME_20B_US)
    assert (stats[1].received, stats[2].received, stats[0].received) == (1, 1, 0)


def test_half_duplex_receiver_transmitting_loses_the_frame() -> None:
    medium, pos = _medium([(0.0, 0.0), (1500.0, 0.0), (0.0, 1500.0)])
    medium.start_transmission(0, FRAME, 0, pos)
    # Node 1 transmits during the last instants of the arrival [1.0 s, 1.47 s).
    medium.start_transmission(1, FRAME, 1_469_000, pos)
    got = medium.advance(10 * S_US, pos)
    assert (0, 1) not in {(d.sender, d.receiver) for d in got}
    assert (0, 2) in {(d.sender, d.receiver) for d in got}
    assert medium.stats[1].lost_half_duplex == 1


def test_frame_ending_exactly_when_receiver_starts_is_not_lost() -> None:
    medium, pos = _medium([(0.0, 0.0), (1500.0, 0.0)])
    medium.start_transmission(0, FRAME, 0, pos)
    got = medium.advance(S_US + AIRTIME_20B_US, pos)
    medium.start_transmission(1, FRAME, S_US + AIRTIME_20B_US, pos)
    assert [d.receiver for d in got] == [1]
    assert medium.stats[1].lost_half_duplex == 0


# Nodes 0 and 1 are 1000 m apart (they hear each other after their own frames end);
# node 2 is equidistant from both, so simultaneous frames overlap there completely.
COLLISION_LAYOUT = [(0.0, -500.0), (0.0, 500.0), (300.0, 0.0)]


def test_two_simultaneous_broadcasts_collide_at_a_third_node() -> None:
    medium, pos = _medium(COLLISION_LAYOUT)
    medium.start_transmission(0, FRAME, 0, pos)
    medium.start_transmission(1, FRAME[::-1], 0, pos)
    got = medium.advance(10 * S_US, pos)
    assert sorted((d.sender, d.receiver) for d in got) == [(0, 1), (1, 0)]
    assert medium.stats[2].lost_collision == 2


def test_partial_overlap_still_collides_but_back_to_back_does_not() -> None:
    medium, pos = _medium(COLLISION_LAYOUT)
    medium.start_transmission(0, FRAME, 0, pos)
    medium.start_transmission(1, FRAME, AIRTIME_20B_US - 1_000, pos)   # 1 ms overlap
    medium.advance(10 * S_US, pos)
    assert medium.stats[2].lost_collision == 2
    t1_us = 20 * S_US
    medium.start_transmission(0, FRAME, t1_us, pos)
    medium.start_transmission(1, FRAME, t1_us + AIRTIME_20B_US, pos)   # touching only
    got = medium.advance(30 * S_US, pos)
    assert sorted(d.sender for d in got if d.receiver == 2) == [0, 1]


def test_capture_lets_the_much_stronger_frame_survive() -> None:
    # Node 2 is 50 m from node 0 and ~1000 m from node 1: ~20 dB stronger from node 0.
    layout = [(0.0, 0.0), (0.0, 1000.0), (50.0, 0.0)]
    for margin_db, expected in ((None, []), (6.0, [0]), (60.0, [])):
        medium, pos = _medium(layout, capture_margin_db=margin_db)
        # Node 0 starts so that both frames reach node 2 at the same instant.
        lead_us = (medium.propagation_delay_us(math.hypot(50.0, 1000.0))
                   - medium.propagation_delay_us(50.0))
        medium.start_transmission(1, FRAME, 0, pos)
        medium.start_transmission(0, FRAME, lead_us, pos)
        got = medium.advance(10 * S_US, pos)
        assert [d.sender for d in got if d.receiver == 2] == expected, margin_db
        assert medium.stats[2].lost_collision == 2 - len(expected)


def test_frames_below_the_interference_threshold_do_not_collide() -> None:
    # Node 1 is 4 km from node 2 (SNR below the 1 dB interference threshold).
    layout = [(0.0, 0.0), (0.0, 4100.0), (100.0, 0.0)]
    medium, pos = _medium(layout)
    assert lb.snr_db(4000.0, medium.params) < medium.params.interference_threshold_db
    medium.start_transmission(1, FRAME, 0, pos)
    far_arrival_us = medium.propagation_delay_us(math.hypot(100.0, 4100.0))
    medium.start_transmission(0, FRAME, far_arrival_us, pos)   # overlaps it at node 2
    got = medium.advance(20 * S_US, pos)
    assert [(d.sender, d.receiver) for d in got] == [(0, 2)]
    # The weak frame is spoilt by the strong one (which does interfere with it).
    assert medium.stats[2].lost_collision == 1


@pytest.mark.parametrize("n_bytes", [0, 65, 200])
def test_frames_empty_or_longer_than_64_bytes_are_refused(n_bytes: int) -> None:
    medium, pos = _medium([(0, 0), (100, 0)])
    with pytest.raises(ValueError):
        medium.start_transmission(0, bytes(n_bytes), 0, pos)
    assert medium.stats[0].sent == 0
    medium.start_transmission(0, bytes(64), 0, pos)
    assert medium.stats[0].sent == 1


def test_node_already_transmitting_is_refused() -> None:
    medium, pos = _medium([(0, 0), (100, 0)])
    end_us = medium.start_transmission(0, FRAME, 0, pos)
    assert medium.is_transmitting(0, end_us - 1)
    with pytest.raises(ValueError):
        medium.start_transmission(0, FRAME, end_us - 1, pos)
    assert not medium.is_transmitting(0, end_us)
    medium.start_transmission(0, FRAME, end_us, pos)
    assert medium.stats[0].sent == 2


def test_bad_calls_raise_value_error() -> None:
    medium, pos = _medium([(0, 0), (100, 0)])
    medium.advance(S_US, pos)
    with pytest.raises(ValueError):
        medium.start_transmission(0, FRAME, S_US - 1, pos)       # time went backwards
    with pytest.raises(ValueError):
        medium.advance(S_US - 1, pos)
    with pytest.raises(ValueError):
        medium.start_transmission(0, FRAME, S_US, pos[:1])       # wrong shape
    with pytest.raises(ValueError):
        medium.start_transmission(2, FRAME, S_US, pos)           # no such node
    with pytest.raises(ValueError):
        medium.start_transmission(0, "text", S_US, pos)
    with pytest.raises(ValueError):
        medium.start_transmission(0, FRAME, 1.5, pos)
    with pytest.raises(ValueError):
        AcousticParams(interference_threshold_db=6.0, detection_threshold_db=5.0)
    with pytest.raises(ValueError):
        AcousticParams(extra_loss_rate=1.5)


def test_range_loss_near_zero_at_100_m_and_near_one_at_5_km() -> None:
    n_frames = 400
    medium, pos = _medium([(0.0, 0.0), (100.0, 0.0), (0.0, 5000.0)], seed=7)
    got = _run_frames(medium, pos, 0, n_frames, spacing_us=4 * S_US)
    received = [d.receiver for d in got]
    assert received.count(1) >= n_frames - 2
    assert received.count(2) == 0
    assert medium.stats[2].lost_range == n_frames


def test_range_loss_at_mid_range_matches_the_frame_error_rate() -> None:
    n_frames = 600
    range_m = 2300.0
    medium, pos = _medium([(0.0, 0.0), (range_m, 0.0)], seed=3)
    expected_fer = lb.frame_error_rate(lb.snr_db(range_m, medium.params), len(FRAME) * 8,
                                       medium.params)
    assert 0.2 < expected_fer < 0.8
    _run_frames(medium, pos, 0, n_frames, spacing_us=3 * S_US)
    sigma = math.sqrt(expected_fer * (1 - expected_fer) / n_frames)
    assert medium.stats[1].lost_range / n_frames == pytest.approx(expected_fer,
                                                                  abs=4 * sigma)


def test_extra_loss_rate_30_percent() -> None:
    n_frames = 2000
    medium, pos = _medium([(0.0, 0.0), (100.0, 0.0)], seed=11, extra_loss_rate=0.3)
    got = _run_frames(medium, pos, 0, n_frames, spacing_us=AIRTIME_20B_US + 100_000)
    rate = medium.stats[1].lost_extra / n_frames
    assert rate == pytest.approx(0.3, abs=0.04)
    assert len(got) + medium.stats[1].lost_total == n_frames


def test_outages_hit_all_receivers_at_once() -> None:
    n_frames = 600
    # Outages start at 0.1 / s of clear time and last 5 s on average: ~1/3 of the time.
    medium, pos = _medium([(0.0, 0.0), (100.0, 0.0), (-100.0, 0.0)], seed=5,
                          outage_rate_per_s=0.1, outage_mean_s=5.0)
    spacing_us = S_US
    got = _run_frames(medium, pos, 0, n_frames, spacing_us)
    by_receiver = {r: {d.rx_start_us for d in got if d.receiver == r} for r in (1, 2)}
    assert by_receiver[1] == by_receiver[2]
    stats = medium.stats
    assert stats[1].lost_outage == stats[2].lost_outage
    assert 0.2 < stats[1].lost_outage / n_frames < 0.55
    assert stats[1].lost_total == stats[1].lost_outage
    no_outage, pos = _medium([(0.0, 0.0), (100.0, 0.0)], seed=5)
    _run_frames(no_outage, pos, 0, 50, spacing_us)
    assert no_outage.stats[1].lost_outage == 0


def test_channel_busy_is_own_transmission_or_a_detectable_arrival() -> None:
    medium, pos = _medium([(0.0, 0.0), (1500.0, 0.0), (0.0, 5000.0)])
    medium.start_transmission(0, FRAME, 0, pos)
    assert medium.channel_busy(0, 0) and medium.channel_busy(0, AIRTIME_20B_US - 1)
    assert not medium.channel_busy(0, AIRTIME_20B_US)
    assert not medium.channel_busy(1, S_US - 1)           # not arrived yet
    assert medium.channel_busy(1, S_US)
    assert medium.channel_busy(1, S_US + AIRTIME_20B_US - 1)
    assert not medium.channel_busy(1, S_US + AIRTIME_20B_US)
    # At 5 km the SNR is far below the detection threshold: never sensed.
    assert not any(medium.channel_busy(2, t_us) for t_us in range(0, 5 * S_US, 10_000))


def test_detection_threshold_infinite_means_no_sensing_of_others() -> None:
    medium, pos = _medium([(0.0, 0.0), (100.0, 0.0)], detection_threshold_db=math.inf)
    medium.start_transmission(0, FRAME, 0, pos)
    assert not medium.channel_busy(1, 100_000)
    assert medium.channel_busy(0, 100_000)


def _random_traffic(seed: int) -> list[Delivery]:
    medium, pos = _medium([(0.0, 0.0), (900.0, 0.0), (0.0, 2200.0)], seed=seed,
                          extra_loss_rate=0.1, outage_rate_per_s=0.05, outage_mean_s=2.0)
    traffic = np.random.default_rng(99)
    got: list[Delivery] = []
    for t_us in range(0, 120 * S_US, 10_000):
        for node in range(3):
            if traffic.random() < 0.01 and not medium.is_transmitting(node, t_us):
                medium.start_transmission(node, FRAME, t_us, pos)
        got += medium.advance(t_us, pos)
    return got


def test_same_seed_gives_identical_deliveries() -> None:
    first = _random_traffic(seed=42)
    assert len(first) > 50
    assert _random_traffic(seed=42) == first
    assert _random_traffic(seed=43) != first


def test_deliveries_come_in_end_time_order() -> None:
    got = _random_traffic(seed=1)
    keys = [(d.rx_end_us, d.receiver) for d in got]
    assert keys == sorted(keys)


def test_scheduled_outage_silences_the_whole_channel_in_its_window_only() -> None:
    medium, pos = _medium([(0.0, 0.0), (100.0, 0.0), (0.0, 100.0)], outage_windows_s=[[2.0, 4.0]])
    spacing_us = S_US
    _run_frames(medium, pos, 0, 8, spacing_us)           # frames start at 0, 1, ..., 7 s
    stats = medium.stats
    # 0.47 s frames, 67 ms on the way: the one sent at 1 s is over before the window, the one
    # of 4 s arrives after it; those of 2 and 3 s are lost at every receiver
    assert stats[1].lost_outage == stats[2].lost_outage == 2
    assert stats[1].received == stats[2].received == 6
    late, pos = _medium([(0.0, 0.0), (100.0, 0.0)], outage_windows_s=[[1.8, 4.0]])
    late.start_transmission(0, FRAME, round(1.5 * S_US), pos)  # its tail reaches into the window
    late.advance(3 * S_US, pos)
    assert late.stats[1].lost_outage == 1


@pytest.mark.parametrize("windows", [[[4.0, 2.0]], [[-1.0, 2.0]], [[1.0]], [[1.0, float("nan")]], "1-2",
                                     [[True, 2.0]]])
def test_bad_outage_windows_are_refused(windows) -> None:
    with pytest.raises(ValueError, match="outage_windows_s must be a list of"):
        AcousticParams(outage_windows_s=windows)
