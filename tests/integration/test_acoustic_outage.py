"""Recovery from the acoustic channel's faults: 30 % extra loss and a 60 s outage of the channel.

A full multi-process fleet run (the default scenario, seed 1). The outage covers the first
minute of the cooperative mission, when the formation starts up to 6 m out of step and
needs the channel to close the gap; in mid-mission, in steady formation, the same outage
changes nothing (the vehicles' predictions of each other carry them through it and no
trigger fires, see the README). After the outage the formation must be back within
coord_converged_m within a bound, as report.json's fleet.reconverged_after_outage_s says.
"""

from __future__ import annotations

from dataclasses import replace

from sitl.fleet import run_fleet

from .fleet_helpers import read_csv, scenario

EXTRA_LOSS_RATE = 0.30
OUTAGE_S = 60.0
DURATION_S = 180.0
#: Measured 35.8 s (seed 1); without the outage the fleet converges 28 s after the start
#: with this loss. The bound leaves room for another seed's frames.
RECONVERGED_WITHIN_S = 60.0


def test_the_formation_reconverges_after_an_outage_within_a_bound(tmp_path):
    sc = scenario(duration_s=DURATION_S)
    window = (sc.coop_start_s, sc.coop_start_s + OUTAGE_S)
    sc = replace(sc, acoustic=replace(sc.acoustic, extra_loss_rate=EXTRA_LOSS_RATE,
                                      outage_windows_s=(window,))).validate()
    report = run_fleet(sc, tmp_path, quiet=True)
    fleet = report["fleet"]
    vehicles = report["vehicles"].values()
    assert sum(v["lost_outage"] for v in vehicles) > 0 and sum(v["lost_extra"] for v in vehicles) > 0
    # The outage mattered: when it ended the formation was still out of step.
    rows = [(float(r["t_s"]), float(r["coordination_error_m"])) for r in read_csv(tmp_path / "fleet.csv")
            if r["coordination_error_m"]]
    at_end_m = next(e for t, e in rows if t >= window[1])
    assert at_end_m > sc.coord_converged_m
    assert fleet["outage_ended_s"] == window[1]
    assert fleet["reconverged_after_outage_s"] is not None
    assert 0 < fleet["reconverged_after_outage_s"] < RECONVERGED_WITHIN_S
    # and from then on it stays within the threshold (the definition, checked on the series)
    back_s = window[1] + fleet["reconverged_after_outage_s"]
    assert max(e for t, e in rows if t >= back_s) <= sc.coord_converged_m
