"""The attacker in the water (sitl.acoustic.spoofer) and its [[spoof]] scenario table."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from autopilot.links.acoustic_link import AcousticLink
from messages import lockstep as ls
from sitl.acoustic.medium import AcousticParams
from sitl.acoustic.network import AcousticNetwork
from sitl.acoustic.spoofer import Spoofer, SpoofSpec, mav
from sitl.devices.acoustic_modem import ModemParams
from sitl.scenario import Scenario, load_scenario

S_US = 1_000_000
PHYSICS_STEP_US = 10_000
SPEC = SpoofSpec(as_vehicle=2, from_s=10.0, to_s=20.0, gamma=0.9, interval_s=5.0)


def test_forged_frames_follow_the_schedule_in_the_victims_name():
    spoofer = Spoofer(SPEC)
    times = [t for t in range(0, 30 * S_US, PHYSICS_STEP_US) for _ in spoofer.due(t)]
    assert times == [10 * S_US, 15 * S_US, 20 * S_US]
    (frame,) = Spoofer(SPEC).due(12 * S_US)
    (msg,) = mav.MAVLink(None).parse_buffer(frame)
    assert (msg.get_srcSystem(), msg.time_boot_ms) == (2, 12_000) and msg.gamma == pytest.approx(0.9)
    sample = AcousticLink(1).receive(ls.ModemRx(13 * S_US, frame))
    assert sample.sender_id == 2                            # without a key, the forgery passes
    keyed = AcousticLink(1, bytes(32))
    assert keyed.receive(ls.ModemRx(13 * S_US, frame)) is None and keyed.rx_rejected == {"unsigned": 1}


def _network(spoof: list[SpoofSpec], ideal: bool = False) -> AcousticNetwork:
    return AcousticNetwork(2, AcousticParams(), ModemParams(), np.random.default_rng(1), ideal=ideal,
                           spoofers=[(Spoofer(sp), (0.0, 50.0)) for sp in spoof])


def _heard(net: AcousticNetwork, until_s: float) -> list[list[ls.ModemRx]]:
    positions = np.array([[0.0, 0.0], [0.0, 10.0]])
    heard: list[list[ls.ModemRx]] = [[], []]
    for t_us in range(0, round(until_s * S_US), PHYSICS_STEP_US):
        net.step(t_us, positions)
        for i in range(2):
            heard[i] += net.take_received(i)
    return heard


@pytest.mark.parametrize("ideal", [False, True])
def test_the_attackers_modem_is_heard_by_every_vehicle_through_the_channel(ideal):
    net = _network([replace(SPEC, as_vehicle=1)], ideal=ideal)
    heard = _heard(net, 25.0)
    assert [len(h) for h in heard] == [3, 3]
    if not ideal:  # through the medium: after the airtime of the frame, never at once
        assert all(rx.rx_t_us > 10 * S_US for rx in heard[0])
        assert net.medium.stats[2].sent == 3 and net.medium.stats[2].airtime_us > 0
    assert net.spoof_metrics() == [{"as_vehicle": 1, "forged": 3, "transmitted": 3}]
    assert all(net.vehicle_metrics(i, 25.0)["broadcasts"] == 0 for i in range(2))


def test_forged_frames_collide_with_a_vehicles_frame_like_any_other():
    # No back-off: the vehicle's frame and the forgery start together, and overlap at vehicle 2.
    net = AcousticNetwork(2, AcousticParams(), ModemParams(backoff_min_s=0.0, backoff_max_s=0.0),
                          np.random.default_rng(1),
                          spoofers=[(Spoofer(replace(SPEC, from_s=1.0, to_s=1.0)), (0.0, 50.0))])
    positions = np.array([[0.0, 0.0], [0.0, 10.0]])
    for t_us in range(0, 5 * S_US, PHYSICS_STEP_US):
        if t_us == S_US:
            net.submit(0, (AcousticLink(1).send_coord_state(0.1, t_us),), t_us)
        net.step(t_us, positions)
    assert net.take_received(1) == ()
    assert net.medium.stats[1].lost_collision == 2
    assert net.spoof_metrics()[0]["transmitted"] == 1


@pytest.mark.parametrize("change, message", [
    (dict(as_vehicle=0), "as_vehicle must be a vehicle id"),
    (dict(as_vehicle=True), "as_vehicle must be a vehicle id"),
    (dict(as_vehicle=2.0), "as_vehicle must be a vehicle id"),
    (dict(from_s=-1.0), "from_s must be a time >= 0 s"),
    (dict(to_s=5.0), "to_s .* must not be before from_s"),
    (dict(interval_s=0.0), "interval_s must be a positive time"),
    (dict(gamma=1.5), r"gamma must be a normalised progress in \[0, 1\]"),
    (dict(gamma="high"), "gamma must be a finite number"),
    (dict(gamma=float("nan")), "gamma must be a finite number"),
    (dict(north_m=float("inf")), "north_m must be a finite number"),
])
def test_a_bad_spoof_entry_is_refused_with_its_reason(change, message):
    with pytest.raises(ValueError, match=message):
        replace(SPEC, **change)


def _load(tmp_path, text: str) -> Scenario:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return load_scenario(path)


GOOD_TABLE = "[[spoof]]\nas_vehicle = 2\nfrom_s = 200\nto_s = 500\ngamma = 0.9\ninterval_s = 5\n"


def test_the_spoof_table_loads_with_the_position_left_to_the_default(tmp_path):
    sc = _load(tmp_path, GOOD_TABLE)
    assert sc.spoof == (SpoofSpec(2, 200.0, 500.0, 0.9, 5.0),) and sc.spoof[0].north_m is None
    placed = _load(tmp_path, GOOD_TABLE + "north_m = 10.0\neast_m = -40\n").spoof[0]
    assert (placed.north_m, placed.east_m) == (10.0, -40)


@pytest.mark.parametrize("text, message", [
    (GOOD_TABLE + "speed = 3\n", r"\[\[spoof\]\] #1: unknown key\(s\) \['speed'\]"),
    (GOOD_TABLE.replace("gamma = 0.9\n", ""), r"\[\[spoof\]\] #1: missing key\(s\) \['gamma'\]"),
    (GOOD_TABLE + GOOD_TABLE.replace("to_s = 500", "to_s = 100"), r"\[\[spoof\]\] #2 to_s"),
    (GOOD_TABLE.replace("as_vehicle = 2", "as_vehicle = 4"), "as_vehicle = 4 is not a vehicle of this fleet"),
    ("spoof = 3\n", "spoof must be an array of tables"),
])
def test_a_bad_spoof_table_is_refused_naming_the_entry(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        _load(tmp_path, text)
