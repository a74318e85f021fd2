"""Optical medium (sitl.optical.medium): queues, airtime, losses at the current geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.optical import link_budget as lb
from sitl.optical.link_budget import OpticalLinkParams
from sitl.optical.medium import OpticalMedium, OpticalParams, pointing_errors_rad, power_matrix_W

PARAMS = OpticalParams()
LINK = PARAMS.link
STEP_US = 20_000


def facing(range_m: float, err0_rad: float = 0.0, err1_rad: float = 0.0):
    """Two heads on the north axis, range_m apart, each off its partner by the errors."""
    positions = np.array([[0.0, 0.0], [range_m, 0.0]])
    axes = np.array([0.0 + err0_rad, math.pi + err1_rad])
    return positions, axes


def make(n: int = 2, seed: int = 1, params: OpticalParams = PARAMS) -> OpticalMedium:
    return OpticalMedium(n, params, np.random.default_rng(seed))


def test_airtime_is_bits_over_rate_plus_overhead() -> None:
    medium = make()
    bits = PARAMS.frame_overhead_bits + 8 * 280
    assert medium.airtime_us(280) == round(bits / LINK.bit_rate_bps * 1e6)
    slow = make(params=OpticalParams(link=OpticalLinkParams(bit_rate_bps=250e3)))
    assert slow.airtime_us(100) == round((PARAMS.frame_overhead_bits + 800) / 250e3 * 1e6)


def test_pointing_errors_and_power_matrix_match_the_link_budget() -> None:
    positions = np.array([[0.0, 0.0], [1.0, 1.0], [-1.5, 0.0]])
    axes = np.array([math.radians(50.0), math.radians(-130.0), 0.1])
    err = pointing_errors_rad(positions, axes)
    assert err[0, 1] == pytest.approx(math.radians(5.0))       # bearing 45 deg
    assert err[1, 0] == pytest.approx(math.radians(5.0))       # bearing -135 deg
    assert err[2, 0] == pytest.approx(0.1)
    assert err[0, 2] == pytest.approx(math.radians(50.0) - math.pi)
    power = power_matrix_W(positions, axes, LINK)
    assert power[1, 0] == pytest.approx(lb.received_power_W(math.sqrt(2), err[0, 1], err[1, 0], LINK))
    assert power[0, 2] == lb.received_power_W(1.5, err[2, 0], err[0, 2], LINK) == 0.0  # outside FOV
    assert np.all(np.diag(power) == 0.0)


def test_the_pairwise_arrays_equal_the_scalar_link_equation_everywhere() -> None:
    """The medium's array form against link_budget's scalar reference: random geometries of
    six heads, some near, some beyond range, in and out of each other's fields of view."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        positions = rng.uniform(-2.0, 2.0, size=(6, 2))
        axes = rng.uniform(-math.pi, math.pi, size=6)
        axes[1] = math.atan2(*(positions[0] - positions[1])[::-1])   # one pair aimed on purpose
        axes[0] = axes[1] + math.pi
        err = pointing_errors_rad(positions, axes)
        power = power_matrix_W(positions, axes, LINK)
        for i in range(6):
            for j in range(6):
                if i == j:
                    assert err[i, j] == 0.0 and power[i, j] == 0.0
                    continue
                bearing = math.atan2(*(positions[j] - positions[i])[::-1])
                expected = math.remainder(axes[i] - bearing, 2 * math.pi)
                assert -math.pi < err[i, j] <= math.pi
                assert math.remainder(err[i, j] - expected, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
                reference = lb.received_power_W(float(np.hypot(*(positions[i] - positions[j]))),
                                                float(err[j, i]), float(err[i, j]), LINK)
                assert power[i, j] == pytest.approx(reference, rel=1e-12, abs=0.0)
        assert power[0, 1] > 0.0 and power[1, 0] > 0.0 or np.hypot(*(positions[0] - positions[1])) > 2.5


def test_frames_are_delivered_at_their_end_time_when_aligned() -> None:
    medium = make()
    positions, axes = facing(1.0)
    end_us = medium.send(0, b"x" * 200, 1_000)
    assert end_us == 1_000 + medium.airtime_us(200)
    assert medium.advance(end_us - 1, positions, axes) == []
    deliveries = medium.advance(end_us, positions, axes)
    assert len(deliveries) == 1
    d = deliveries[0]
    assert (d.receiver, d.sender, d.payload, d.tx_start_us, d.rx_end_us) == (
        1, 0, b"x" * 200, 1_000, end_us)
    assert d.power_W == pytest.approx(lb.received_power_W(1.0, 0.0, 0.0, LINK))
    assert medium.stats[1].received == 1 and medium.stats[0].sent == 1


def test_queue_sends_back_to_back_and_refuses_when_full() -> None:
    params = OpticalParams(tx_queue_frames=3)
    medium = make(params=params)
    airtime = medium.airtime_us(100)
    ends = [medium.send(0, bytes(100), 0) for _ in range(4)]
    assert ends[:3] == [airtime, 2 * airtime, 3 * airtime]
    assert ends[3] is None and medium.stats[0].dropped_queue_full == 1
    assert medium.backlog(0) == 3
    positions, axes = facing(1.0)
    medium.advance(airtime, positions, axes)
    assert medium.backlog(0) == 2
    assert medium.send(0, bytes(100), airtime) == 4 * airtime


def test_full_duplex_both_directions_at_once() -> None:
    medium = make()
    positions, axes = facing(1.0)
    e0 = medium.send(0, b"a" * 50, 0)
    e1 = medium.send(1, b"b" * 50, 0)
    got = medium.advance(max(e0, e1), positions, axes)
    assert sorted((d.sender, d.receiver) for d in got) == [(0, 1), (1, 0)]


def test_no_link_beyond_range_or_outside_fov() -> None:
    for positions, axes in (facing(LINK.max_range_m + 0.1),
                            facing(1.0, err1_rad=LINK.rx_fov_half_angle_rad * 1.1),
                            facing(1.0, err0_rad=math.pi)):
        medium = make()
        end_us = medium.send(0, b"hello", 0)
        assert medium.advance(end_us, positions, axes) == []
        assert medium.stats[1].lost_no_light == 1
        assert medium.power_from_W(1, 0) == 0.0


def test_loss_rate_follows_the_fer_at_the_current_geometry() -> None:
    n_frames = 4000
    n_bytes = 280
    for range_m in (2.2, 2.35):
        medium = make(seed=7)
        positions, axes = facing(range_m)
        t_us = 0
        received = 0
        for _ in range(n_frames):
            end_us = medium.send(0, bytes(n_bytes), t_us)
            received += len(medium.advance(end_us, positions, axes))
            t_us = end_us
        ber = lb.bit_error_rate(lb.snr(lb.received_power_W(range_m, 0.0, 0.0, LINK), LINK))
        fer = lb.frame_error_rate(ber, PARAMS.frame_overhead_bits + 8 * n_bytes)
        assert 0.05 < fer < 0.95
        sigma = math.sqrt(fer * (1 - fer) / n_frames)
        assert received / n_frames == pytest.approx(1 - fer, abs=5 * sigma)
        assert medium.stats[1].lost_errors == n_frames - received


def test_geometry_of_the_deciding_step_is_used() -> None:
    medium = make()
    end_us = medium.send(0, bytes(100), 0)
    # Aligned while the frame is in the air, misaligned when it is decided: lost.
    medium.advance(end_us - 1, *facing(1.0))
    assert medium.advance(end_us, *facing(1.0, err0_rad=math.radians(60))) == []
    assert medium.stats[1].lost_errors + medium.stats[1].lost_no_light == 1


def test_received_power_reports_the_partner_and_sums_all_light() -> None:
    medium = make(n=3)
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.05]])
    axes = np.array([0.0, math.pi, math.pi])
    medium.advance(0, positions, axes)
    from_1 = medium.power_from_W(0, 1)
    from_2 = medium.power_from_W(0, 2)
    assert from_1 > 0.0 and from_2 > 0.0
    assert medium.received_power_W(0) == pytest.approx(from_1 + from_2)
    assert medium.pointing_error_rad(0, 1) == pytest.approx(0.0)


def test_interference_from_a_third_head_costs_frames() -> None:
    n_frames = 2000
    positions = np.array([[0.0, 0.0], [1.9, 0.0], [1.9, 0.05]])
    alone_axes = np.array([0.0, math.pi, math.pi / 2])      # head 2 looks away
    jam_axes = np.array([0.0, math.pi, math.pi])            # head 2 shines at head 0
    losses = []
    for axes in (alone_axes, jam_axes):
        medium = make(n=3, seed=3)
        t_us = 0
        for _ in range(n_frames):
            t_us = medium.send(1, bytes(280), t_us)
            medium.advance(t_us, positions, axes)
        losses.append(medium.stats[0].lost_errors)
    assert losses[1] > losses[0] + 50


def test_same_seed_same_deliveries_and_different_seed_differs() -> None:
    def run(seed: int) -> list[tuple[int, int]]:
        medium = make(seed=seed)
        positions, axes = facing(2.3)
        out = []
        t_us = 0
        for k in range(500):
            t_us = medium.send(k % 2, bytes(200), t_us)
            out += [(d.rx_end_us, d.receiver) for d in medium.advance(t_us, positions, axes)]
        return out

    assert run(11) == run(11)
    assert run(11) != run(12)


def test_bad_calls_are_rejected() -> None:
    medium = make()
    positions, axes = facing(1.0)
    with pytest.raises(ValueError):
        medium.send(0, b"", 0)
    with pytest.raises(ValueError):
        medium.send(0, bytes(LINK.max_frame_bytes + 1), 0)
    with pytest.raises(ValueError):
        medium.send(2, b"x", 0)
    with pytest.raises(ValueError):
        medium.send(0, "text", 0)
    medium.advance(STEP_US, positions, axes)
    with pytest.raises(ValueError):
        medium.send(0, b"x", STEP_US - 1)
    with pytest.raises(ValueError):
        medium.advance(STEP_US - 1, positions, axes)
    with pytest.raises(ValueError):
        medium.advance(2 * STEP_US, positions[:1], axes)
    with pytest.raises(ValueError):
        medium.advance(2 * STEP_US, positions, np.array([0.0, math.nan]))
    with pytest.raises(ValueError):
        OpticalParams(tx_queue_frames=0)
    with pytest.raises(ValueError):
        OpticalMedium(2, PARAMS, rng=None)  # type: ignore[arg-type]
