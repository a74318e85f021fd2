"""Hull footprints and separation (messages.hull, sitl.separation): contacts at the hand-computed
instant, the closest approach, and the rules the planners apply."""

from __future__ import annotations

import math

import numpy as np
import pytest

from messages.hull import (
    DEFAULT_HULL,
    HULL_BEAM_M,
    HULL_LENGTH_M,
    HULL_MARGIN_M,
    HullParams,
    check_lateral_offsets,
    check_start_poses,
    footprint_overlaps,
    footprints_overlap,
)
from messages.units import US_PER_S
from sitl.dynamics import medusa
from sitl.separation import CONTACT_CSV_COLUMNS, FLOAT_PATH_MAX_VEHICLES, SeparationMonitor

DT_US = 10_000                      # the world's default physics step, 100 Hz
HALF_LENGTH_M = 0.5 * HULL_LENGTH_M
HALF_BEAM_M = 0.5 * HULL_BEAM_M
#: vehicles parked this far from everything, to make a fleet big enough for the numpy path
FAR_M = 1000.0


def state_row(north_m: float, east_m: float, psi_rad: float = 0.0, u_m_s: float = 0.0,
              v_m_s: float = 0.0) -> list[float]:
    row = [0.0] * medusa.STATE_DIM
    row[medusa.X_M], row[medusa.Y_M], row[medusa.PSI_RAD] = north_m, east_m, psi_rad
    row[medusa.U_M_S], row[medusa.V_M_S] = u_m_s, v_m_s
    return row


def run(trajectory, n: int, steps: int, extra: int = 0) -> SeparationMonitor:
    """Feed ``trajectory(t_s) -> rows`` to a monitor every physics step; ``extra`` far vehicles."""
    monitor = SeparationMonitor(n + extra, DEFAULT_HULL)
    parked = [state_row(FAR_M * (k + 1), FAR_M * (k + 1)) for k in range(extra)]
    for k in range(steps + 1):
        t_us = k * DT_US
        monitor.update(t_us, np.array(trajectory(t_us / US_PER_S) + parked))
    return monitor


# --------------------------------------------------------------------------- hand-computed crossings

HEAD_ON_START_M = 5.003
HEAD_ON_SPEED_M_S = 0.5


def head_on(t_s: float) -> list[list[float]]:
    """Vehicle 1 at rest at the origin heading north; vehicle 2 coming south at it, bow first."""
    return [state_row(0.0, 0.0),
            state_row(HEAD_ON_START_M - HEAD_ON_SPEED_M_S * t_s, 0.0, math.pi, HEAD_ON_SPEED_M_S)]


@pytest.mark.parametrize("extra", [0, FLOAT_PATH_MAX_VEHICLES])   # float path, numpy path
def test_head_on_contact_starts_at_the_hand_computed_step(extra):
    # The bows touch when the centres are one hull length apart:
    # 5.003 - 0.5 t = 1.0  ->  t = 8.006 s, so the first step with an overlap is t = 8.01 s.
    touch_s = (HEAD_ON_START_M - HULL_LENGTH_M) / HEAD_ON_SPEED_M_S
    assert touch_s == pytest.approx(8.006)
    monitor = run(head_on, 2, steps=900, extra=extra)
    assert len(monitor.events) == 1                  # one event for the whole overlap
    ev = monitor.events[0]
    assert ev.t_us == math.ceil(touch_s * US_PER_S / DT_US) * DT_US == 8_010_000
    assert (ev.vehicle_i, ev.vehicle_j, ev.pair) == (1, 2, "1-2")
    assert ev.closing_speed_m_s == pytest.approx(HEAD_ON_SPEED_M_S)
    assert ev.separation_m == pytest.approx(HEAD_ON_START_M - HEAD_ON_SPEED_M_S * 8.01)
    assert monitor.contacts_per_vehicle[:2] == [1, 1]
    assert sum(monitor.contacts_per_vehicle) == 2
    # no contact forces: it sails on into the other hull, closest at the last step, 0.503 m
    assert monitor.min_separation_m == pytest.approx(abs(HEAD_ON_START_M - HEAD_ON_SPEED_M_S * 9.0), abs=1e-9)
    assert monitor.min_separation_pair == (1, 2)


OBLIQUE_START_M = 3.0
OBLIQUE_SPEED_M_S = 0.25


def oblique(t_s: float) -> list[list[float]]:
    """Vehicle 2 turned 45 degrees, drifting west at 0.25 m/s (sway and surge together) onto
    vehicle 1, which lies at rest heading north."""
    u = v = -OBLIQUE_SPEED_M_S / (2.0 * math.cos(math.pi / 4.0))
    return [state_row(0.0, 0.0),
            state_row(0.0, OBLIQUE_START_M - OBLIQUE_SPEED_M_S * t_s, math.pi / 4.0, u, v)]


def test_a_turned_hull_touches_corner_first_at_the_hand_computed_step():
    # Vehicle 2's corner reaches half a diagonal, 0.5 sqrt 2, towards vehicle 1's flat side at
    # 0.5: contact when 3 - 0.25 t = 0.5 + 0.5 sqrt 2, t = 7.1716 s: the step at 7.18 s.
    touch_s = (OBLIQUE_START_M - HALF_BEAM_M - 0.5 * math.sqrt(2.0)) / OBLIQUE_SPEED_M_S
    assert touch_s == pytest.approx(7.17157, abs=1e-5)
    monitor = run(oblique, 2, steps=800)
    assert [ev.t_us for ev in monitor.events] == [7_180_000]
    assert monitor.events[0].closing_speed_m_s == pytest.approx(OBLIQUE_SPEED_M_S)


def test_abreast_formation_has_no_contact_and_its_min_separation():
    # The paper's formation: 1.2 m abreast, both sailing north at 0.5 m/s, the gap narrowest at t = 3 s.
    def abreast(t_s):
        gap_m = 1.2 + 0.01 * abs(t_s - 3.0)
        return [state_row(0.5 * t_s, 0.0, 0.0, 0.5), state_row(0.5 * t_s, gap_m, 0.0, 0.5),
                state_row(0.5 * t_s, 10.0, 0.0, 0.5)]

    monitor = run(abreast, 3, steps=600)
    assert monitor.events == []
    assert monitor.min_separation_m == pytest.approx(1.2)
    assert monitor.min_separation_t_us == 3 * US_PER_S
    assert monitor.min_separation_pair == (1, 2)
    assert monitor.summary() == {"min_separation_m": pytest.approx(1.2), "min_separation_t_s": 3.0,
                                 "min_separation_pair": "1-2", "contacts": 0, "first_contact": None}


def test_touching_again_after_parting_is_a_second_event():
    def swing(t_s):   # vehicle 2 swings through vehicle 1 twice, laterally
        return [state_row(0.0, 0.0), state_row(0.3, 2.0 * math.cos(0.5 * t_s), 0.0)]

    monitor = run(swing, 2, steps=1300)   # cos(0.5 t) passes +-0.5 ... every 2 pi s
    times_s = [ev.t_s for ev in monitor.events]
    # |2 cos(0.5 t)| < 1 first at t = 2 acos(0.5) = 2.094 s, again at 2 acos(-0.5) + ... = 8.38 s
    assert len(times_s) == 2
    assert times_s[0] == pytest.approx(2.0 * math.acos(0.5), abs=0.01)
    assert times_s[1] == pytest.approx(2.0 * (math.pi + math.acos(0.5)), abs=0.01)
    assert monitor.summary()["first_contact"]["pair"] == "1-2"


def test_float_and_numpy_paths_find_the_same_contacts_in_a_random_melee():
    rng = np.random.default_rng(4)
    n = 6
    start = rng.uniform(-3.0, 3.0, (n, 2))
    vel = rng.uniform(-0.5, 0.5, (n, 2))
    turn = rng.uniform(-0.5, 0.5, n)

    def melee(t_s):
        return [state_row(*(start[k] + vel[k] * t_s), turn[k] * t_s) for k in range(n)]

    small = run(melee, n, steps=1500)
    big = run(melee, n, steps=1500, extra=FLOAT_PATH_MAX_VEHICLES)   # same vehicles, numpy path
    assert small.events and [(e.t_us, e.pair) for e in small.events] == [(e.t_us, e.pair) for e in big.events]
    assert small.min_separation_m == pytest.approx(big.min_separation_m)
    assert small.contacts_per_vehicle == big.contacts_per_vehicle[:n]


def test_one_vehicle_has_no_pairs():
    monitor = SeparationMonitor(1, DEFAULT_HULL)
    assert monitor.update(0, np.array([state_row(0.0, 0.0)])) == []
    assert monitor.summary()["min_separation_m"] is None and monitor.summary()["contacts"] == 0


def test_contact_row_has_the_csv_columns():
    monitor = run(head_on, 2, steps=820)
    row = monitor.events[0].csv_row()
    assert len(row) == len(CONTACT_CSV_COLUMNS)
    assert dict(zip(CONTACT_CSV_COLUMNS, row, strict=True)) == {
        "t_s": "8.01", "pair": "1-2", "vehicle_i": "1", "vehicle_j": "2",
        "closing_speed_m_s": "0.5000", "separation_m": "0.9980"}


# --------------------------------------------------------------------------- the rectangle test


def _corners(n, e, psi, hl, hb):
    f = np.array([math.cos(psi), math.sin(psi)])
    s = np.array([-math.sin(psi), math.cos(psi)])
    c = np.array([n, e])
    return [c + a * hl * f + b * hb * s for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _inside(p, poly):
    signs = [_cross(poly[(k + 1) % 4] - poly[k], p - poly[k]) for k in range(4)]
    return all(x > 0 for x in signs) or all(x < 0 for x in signs)


def _segments_cross(a, b, c, d):
    def orient(p, q, r):
        return _cross(q - p, r - p)
    return (orient(a, b, c) * orient(a, b, d) < 0) and (orient(c, d, a) * orient(c, d, b) < 0)


def reference_overlap(dn, de, psi_a, psi_b, hl, hb) -> bool:
    """Polygons overlap: an edge of one crosses an edge of the other, or one holds the other."""
    pa = _corners(0.0, 0.0, psi_a, hl, hb)
    pb = _corners(dn, de, psi_b, hl, hb)
    if any(_segments_cross(pa[k], pa[(k + 1) % 4], pb[m], pb[(m + 1) % 4]) for k in range(4) for m in range(4)):
        return True
    return _inside(pb[0], pa) or _inside(pa[0], pb)


def test_rectangle_test_agrees_with_a_polygon_reference_on_random_pairs():
    rng = np.random.default_rng(11)
    count = 3000
    dn, de = rng.uniform(-1.6, 1.6, count), rng.uniform(-1.6, 1.6, count)
    psi_a, psi_b = rng.uniform(-math.pi, math.pi, count), rng.uniform(-math.pi, math.pi, count)
    hl, hb = 0.6, 0.35   # a hull longer than wide, so that the axes matter
    got = footprints_overlap(dn, de, np.cos(psi_a), np.sin(psi_a), np.cos(psi_b), np.sin(psi_b), hl, hb)
    want = [reference_overlap(dn[k], de[k], psi_a[k], psi_b[k], hl, hb) for k in range(count)]
    assert 0.2 * count < sum(want) < 0.8 * count
    assert got.tolist() == want
    floats = [footprint_overlaps(dn[k], de[k], math.cos(psi_a[k]), math.sin(psi_a[k]), math.cos(psi_b[k]),
                                 math.sin(psi_b[k]), hl, hb) for k in range(count)]
    assert floats == want


@pytest.mark.parametrize("d_north_m, d_east_m, psi_b_deg, touching", [
    (1.05, 0.3, 0.0, False),    # inside the broad phase, apart on the rectangle test
    (0.9, 0.9, 0.0, True),      # aligned, overlapping at the corners
    (1.2, 0.0, 45.0, True),     # a corner of the turned hull reaches 0.5 + 0.707 = 1.207
    (1.21, 0.0, 45.0, False),
    (1.0, 0.0, 0.0, False),     # stern to bow exactly touching is not an overlap
])
def test_rectangle_test_at_hand_placed_poses(d_north_m, d_east_m, psi_b_deg, touching):
    psi_b = math.radians(psi_b_deg)
    got = footprint_overlaps(d_north_m, d_east_m, 1.0, 0.0, math.cos(psi_b), math.sin(psi_b),
                             HALF_LENGTH_M, HALF_BEAM_M)
    assert got is touching


# --------------------------------------------------------------------------- rules of the plans


def test_hull_defaults_and_the_paper_formation_is_legal():
    assert (DEFAULT_HULL.length_m, DEFAULT_HULL.beam_m, DEFAULT_HULL.margin_m) == (1.0, 1.0, 0.15)
    assert (HULL_LENGTH_M, HULL_BEAM_M, HULL_MARGIN_M) == (1.0, 1.0, 0.15)
    check_lateral_offsets([-1.2, 0.0, 1.2], DEFAULT_HULL, "formation_offsets_m")
    check_lateral_offsets([0.0, DEFAULT_HULL.beam_m + DEFAULT_HULL.margin_m], DEFAULT_HULL, "k")   # exactly: legal


@pytest.mark.parametrize("key, value", [("length_m", 0.0), ("beam_m", -1.0), ("beam_m", math.nan),
                                        ("margin_m", -0.1), ("margin_m", "wide")])
def test_bad_hull_numbers_are_refused_naming_the_key(key, value):
    with pytest.raises(ValueError, match=key):
        HullParams(**{key: value})


def test_offsets_closer_than_beam_and_margin_name_the_pair_and_the_key():
    with pytest.raises(ValueError) as exc:
        check_lateral_offsets([3.0, -1.2, 0.0, -0.4], DEFAULT_HULL, "formation_offsets_m")
    text = str(exc.value)
    assert text.startswith("formation_offsets_m: vehicles 3 and 4 are 0.4 m apart")
    assert "hull beam 1 m + margin 0.15 m" in text and text.endswith("widen formation_offsets_m")


def test_overlapping_start_poses_are_refused_and_apart_ones_pass():
    check_start_poses([(0.0, 0.0, 0.0), (0.0, 1.2, 0.0), (1.2, 0.0, 0.0)], DEFAULT_HULL, "[[starts]]", "fix")
    with pytest.raises(ValueError, match=r"\[\[starts\]\]: vehicles 1 and 3 start .* move them"):
        check_start_poses([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (0.5, 1.1, 0.0)], DEFAULT_HULL, "[[starts]]",
                          "move them")
    # 1.2 m abreast but one turned 30 degrees: its corner comes within the margin
    with pytest.raises(ValueError, match="vehicles 1 and 2"):
        check_start_poses([(0.0, 0.0, 0.0), (0.0, 1.2, math.radians(30.0))], DEFAULT_HULL, "[[starts]]", "x")
