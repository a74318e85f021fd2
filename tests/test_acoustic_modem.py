"""Acoustic modem firmware (sitl.devices.acoustic_modem): queue, CSMA back-off, TDMA, rx."""

from __future__ import annotations

import numpy as np
import pytest

from messages.dialect import load
from sitl.acoustic.medium import AcousticMedium, AcousticParams, Delivery
from sitl.devices.acoustic_modem import AcousticModem, ModemParams, route_deliveries

STEP_US = 10_000                     # the world's 100 Hz physics step
S_US = 1_000_000
FRAME = bytes(range(20))
LAYOUT = [(0.0, 0.0), (400.0, 0.0), (0.0, 700.0)]


class Fleet:
    """A medium and one modem per node, stepped in the world's order."""

    def __init__(self, positions=LAYOUT, seed: int = 0, medium_params=AcousticParams(),
                 modem_params=ModemParams()) -> None:
        self.pos = np.array(positions, dtype=float)
        n = len(positions)
        self.medium = AcousticMedium(n, medium_params, np.random.default_rng(seed))
        rngs = np.random.default_rng(seed + 1000).spawn(n)
        self.modems = [AcousticModem(k, self.medium, modem_params, rngs[k])
                       for k in range(n)]
        self.t_us = 0
        self.busy_at_start: list[bool] = []   # channel state the MAC saw at each start

    def step(self) -> None:
        for modem in self.modems:
            busy = self.medium.channel_busy(modem.node, self.t_us)
            sent_before = modem.status.sent
            modem.step(self.t_us, self.pos)
            if modem.status.sent != sent_before:
                self.busy_at_start.append(busy)
        route_deliveries(self.medium.advance(self.t_us, self.pos), self.modems)
        self.t_us += STEP_US

    def run(self, duration_us: int, offer_every_us: int | None = None) -> None:
        end_us = self.t_us + duration_us
        while self.t_us < end_us:
            if offer_every_us and self.t_us % offer_every_us == 0:
                for modem in self.modems:
                    modem.submit(FRAME, self.t_us)
            self.step()


def test_frames_longer_than_64_bytes_empty_or_not_bytes_are_refused() -> None:
    fleet = Fleet()
    modem = fleet.modems[0]
    assert not modem.submit(bytes(65), 0)
    assert not modem.submit(b"", 0)
    assert not modem.submit("text", 0)
    assert modem.submit(bytes(64), 0)
    status = modem.status
    assert (status.drops_too_long, status.drops_invalid, status.queue_len) == (1, 2, 1)


def test_queue_overflow_is_counted() -> None:
    modem = Fleet().modems[0]
    accepted = [modem.submit(FRAME, 0) for _ in range(11)]
    assert accepted == [True] * 8 + [False] * 3
    assert (modem.status.queue_len, modem.status.drops_queue_full) == (8, 3)


def test_frames_arrive_in_order_with_the_reception_timestamp() -> None:
    fleet = Fleet()
    mav = load()
    packer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, 0, k, mav.MAV_STATE_ACTIVE, 3
    ).pack(packer) for k in range(3)]
    for frame in frames:
        assert fleet.modems[0].submit(frame, 0)
    fleet.run(10 * S_US)
    got = fleet.modems[1].take_received()
    assert [payload for payload, _ in got] == frames
    tx_times = fleet.modems[0].status.tx_times_us
    delay_us = fleet.medium.propagation_delay_us(400.0)
    assert [t for _, t in got] == [t + fleet.medium.airtime_us(len(f)) + delay_us
                                   for t, f in zip(tx_times, frames, strict=True)]
    parser = mav.MAVLink(None)
    assert [m.custom_mode for m in parser.parse_buffer(b"".join(p for p, _ in got))] == [
        0, 1, 2]
    assert fleet.modems[1].take_received() == []          # emptied by the first call
    assert fleet.modems[1].status.received == 3


def test_backoff_is_within_its_range_and_seeded() -> None:
    params = ModemParams(backoff_min_s=0.2, backoff_max_s=0.6)

    def first_starts(seed: int) -> list[int]:
        starts = []
        for trial in range(20):
            fleet = Fleet(seed=seed + trial, modem_params=params)
            fleet.modems[0].submit(FRAME, 0)
            fleet.run(S_US)
            starts += fleet.modems[0].status.tx_times_us
        return starts

    starts = first_starts(seed=5)
    assert len(starts) == 20
    # Drawn at the first step (t = 0), started at the first step at or after its end.
    assert all(200_000 <= t <= 600_000 for t in starts)
    assert len(set(starts)) > 5
    assert first_starts(seed=5) == starts


def test_mac_never_starts_while_the_channel_is_busy() -> None:
    fleet = Fleet(seed=3, modem_params=ModemParams(backoff_min_s=0.0, backoff_max_s=0.3))
    fleet.run(120 * S_US, offer_every_us=700_000)   # more than the channel can carry
    assert len(fleet.busy_at_start) > 100
    assert not any(fleet.busy_at_start)
    assert sum(m.status.drops_queue_full for m in fleet.modems) > 0


def test_busy_channel_defers_a_ready_frame_until_the_arrival_ends() -> None:
    fleet = Fleet(positions=[(0.0, 0.0), (1500.0, 0.0)],
                  modem_params=ModemParams(backoff_min_s=0.0, backoff_max_s=0.0))
    airtime_us = fleet.medium.airtime_us(len(FRAME))
    fleet.modems[0].submit(FRAME, 0)
    fleet.step()                                      # node 0 starts at t = 0
    fleet.run(S_US - STEP_US)                         # node 1's channel busy from 1 s
    fleet.modems[1].submit(FRAME, fleet.t_us)
    fleet.run(2 * S_US)
    [start_us] = fleet.modems[1].status.tx_times_us
    assert start_us == S_US + airtime_us              # first idle step
    assert fleet.modems[1].take_received() != []      # and the frame it waited for arrived


def test_same_seed_same_transmissions_and_receptions() -> None:
    def run(seed: int) -> tuple:
        fleet = Fleet(seed=seed)
        fleet.run(60 * S_US, offer_every_us=1_500_000)
        return (tuple(m.status.tx_times_us for m in fleet.modems),
                tuple(tuple(m.take_received()) for m in fleet.modems))

    first = run(8)
    assert run(8) == first
    assert run(9)[0] != first[0]


def test_tdma_slots_are_respected() -> None:
    slot_s, n_slots = 1.0, 3
    fleet = Fleet(seed=2, modem_params=ModemParams(tdma_slot_s=slot_s, tdma_slots=n_slots,
                                                   backoff_min_s=0.0, backoff_max_s=0.2))
    fleet.run(60 * S_US, offer_every_us=S_US)
    slot_us = round(slot_s * S_US)
    airtime_us = fleet.medium.airtime_us(len(FRAME))
    for modem in fleet.modems:
        starts = modem.status.tx_times_us
        assert len(starts) > 10
        offset_us = [t % (n_slots * slot_us) - modem.node * slot_us for t in starts]
        assert all(0 <= o <= slot_us - airtime_us for o in offset_us), modem.node
    # Slots longer than the largest delay plus airtime: no collisions at all.
    assert sum(s.lost_collision for s in fleet.medium.stats) == 0


def test_tdma_refuses_frames_longer_than_a_slot() -> None:
    modem = Fleet(modem_params=ModemParams(tdma_slot_s=0.5)).modems[0]
    assert modem.submit(FRAME, 0)                     # 0.47 s airtime fits in 0.5 s
    assert not modem.submit(bytes(30), 0)             # 0.58 s does not
    assert modem.status.drops_too_long == 1


def test_tdma_slot_index_is_node_mod_slots() -> None:
    fleet = Fleet(positions=[(0.0, 0.0), (100.0, 0.0), (200.0, 0.0), (300.0, 0.0)],
                  modem_params=ModemParams(tdma_slot_s=1.0, tdma_slots=3,
                                           backoff_min_s=0.0, backoff_max_s=0.0))
    fleet.modems[3].submit(FRAME, 0)
    fleet.run(3 * S_US)
    assert fleet.modems[3].status.tx_times_us == (0,)  # node 3 owns slot 0


def test_receive_buffer_overflow_is_counted_and_misrouting_refused() -> None:
    fleet = Fleet(modem_params=ModemParams(rx_buffer_limit_frames=2))
    modem = fleet.modems[1]
    for k in range(3):
        modem.deliver(Delivery(receiver=1, sender=0, payload=FRAME, rx_start_us=k,
                               rx_end_us=k + 1, snr_db=20.0))
    assert [t for _, t in modem.take_received()] == [1, 2]
    assert modem.status.drops_rx_overflow == 1
    with pytest.raises(ValueError):
        modem.deliver(Delivery(receiver=2, sender=0, payload=FRAME, rx_start_us=0,
                               rx_end_us=1, snr_db=20.0))


def test_bad_modem_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        ModemParams(backoff_min_s=1.0, backoff_max_s=0.5)
    with pytest.raises(ValueError):
        ModemParams(queue_limit_frames=0)
    with pytest.raises(ValueError):
        ModemParams(tdma_slot_s=-1.0)
    medium = AcousticMedium(2, AcousticParams(), np.random.default_rng(0))
    with pytest.raises(ValueError):
        AcousticModem(2, medium, ModemParams(), np.random.default_rng(0))
