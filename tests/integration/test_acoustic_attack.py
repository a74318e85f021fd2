"""An attacker in the water forges vehicle 2's coordination frames; signing stops it.

Full multi-process fleet runs (the default scenario, seed 1), shortened to a spoof window of
100 s and a run of 260 s: the attacker's modem (``[[spoof]]``) sends MEDUSA_COORD_STATE in
vehicle 2's name claiming gamma = 0.9 every 5 s. The claim is judged from the coordination
error over time in fleet.csv over the attack window from_s .. to_s + 60 s: without signing
the forgeries pull vehicles 1 and 3 (vehicle 2's neighbours) out of formation; with the
fleet's acoustic key they are refused, counted, and the formation holds.
"""

from __future__ import annotations

import csv

import pytest

from sitl.acoustic.spoofer import SpoofSpec, mav
from sitl.fleet import run_fleet

from .fleet_helpers import read_csv, scenario

DURATION_S = 260.0
SPOOF = SpoofSpec(as_vehicle=2, from_s=60.0, to_s=160.0, gamma=0.9, interval_s=5.0)
#: The window after the attack in which its effect is judged.
AFTERMATH_S = 60.0
DISTURBED_ABOVE_M = 2.0
HELD_BELOW_M = 1.0
ACOUSTIC_KEY_HEX = "5a" * 32
UNSIGNED_FRAME_BYTES = 20
SIGNED_FRAME_BYTES = 33
INCOMPAT_FLAGS_OFFSET = 2
VICTIMS_NEIGHBOURS = ("1", "3")    # vehicle 2's neighbours on the default line graph 1-2-3


def _run(tmp_path_factory, name, **overrides):
    sc = scenario(duration_s=DURATION_S, spoof=(SPOOF,), **overrides)
    out = tmp_path_factory.mktemp(name)
    return run_fleet(sc, out, quiet=True), out


@pytest.fixture(scope="module")
def unsigned_run(tmp_path_factory):
    return _run(tmp_path_factory, "spoof_unsigned")


@pytest.fixture(scope="module")
def signed_run(tmp_path_factory):
    return _run(tmp_path_factory, "spoof_signed", acoustic_signing_key_hex=ACOUSTIC_KEY_HEX)


def window_errors_m(out) -> list[float]:
    """The coordination error (fleet.csv) over the attack window and its aftermath."""
    rows = read_csv(out / "fleet.csv")
    errors = [float(r["coordination_error_m"]) for r in rows
              if r["coordination_error_m"] and SPOOF.from_s <= float(r["t_s"]) <= SPOOF.to_s + AFTERMATH_S]
    assert len(errors) > (SPOOF.to_s - SPOOF.from_s)  # the window is covered (10 Hz rows)
    return errors


def _frames_sent(out, sender: str) -> list[bytes]:
    return [bytes.fromhex(r["frame_hex"]) for r in csv.DictReader(open(out / "acoustic.csv"))
            if r["event"] == "tx" and r["vehicle"] == sender]


def _signed(frame: bytes) -> bool:
    return bool(frame[INCOMPAT_FLAGS_OFFSET] & mav.MAVLINK_IFLAG_SIGNED)


def test_without_signing_the_forgeries_disturb_the_formation(unsigned_run):
    report, out = unsigned_run
    assert max(window_errors_m(out)) > DISTURBED_ABOVE_M
    assert report["spoof"][0]["transmitted"] > 0
    assert all(sum(report["vehicles"][v]["coord_rejected"].values()) == 0 for v in VICTIMS_NEIGHBOURS)


def test_with_the_fleet_key_the_forgeries_are_refused_and_the_formation_holds(signed_run):
    report, out = signed_run
    assert max(window_errors_m(out)) < HELD_BELOW_M
    transmitted = report["spoof"][0]["transmitted"]
    for v in VICTIMS_NEIGHBOURS:
        rejected = report["vehicles"][v]["coord_rejected"]
        # every forgery that reached the vehicle was refused as unsigned; none was acted on
        assert 0 < rejected["unsigned"] <= transmitted
        assert rejected["bad_signature"] == rejected["replayed"] == 0
        assert report["vehicles"][v]["frames_received"] >= rejected["unsigned"]
    assert report["fleet"]["converged_s"] is not None
    for vid in ("1", "2", "3"):
        # (MAVLink 2 trims a payload's trailing zeros: gamma = 0 at the start makes one shorter)
        frames = _frames_sent(out, vid)
        assert all(_signed(f) for f in frames) and max(len(f) for f in frames) == SIGNED_FRAME_BYTES
    assert {len(f) for f in _frames_sent(out, "spoof1")} == {UNSIGNED_FRAME_BYTES}
