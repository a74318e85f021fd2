"""Tests of sitl.path_geometry, the referee's own path, and its cross-check against the
autopilot's (autopilot.mission.path): two implementations of one mission meaning must
agree on lawnmowers, random missions and positions near corners."""

import ast
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from autopilot.mission.path import build_path
from gcs_tools.survey import plan_lawnmower
from sitl.path_geometry import Bend, Straight, reference_path

R_M = 10.0
#: The two implementations use different formulas: they agree to rounding, not to the bit.
AGREE_M = 1e-9
#: Windowed searches as the run log does them.
WINDOW_M = 20.0
ROOT = FsPath(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- on its own


def test_corner_with_fillet_has_the_lengths_and_offsets_of_the_drawing():
    # East 40 m, then north 30 m (a left turn of 90 degrees) with a 10 m fillet.
    path = reference_path([(0.0, 0.0), (0.0, 40.0), (30.0, 40.0)], [0.0, R_M, 0.0])
    kinds = [type(p) for p in path.pieces]
    assert kinds == [Straight, Bend, Straight]
    assert path.length_m == pytest.approx(30.0 + R_M * math.pi / 2 + 20.0)
    bend = path.pieces[1]
    assert bend.centre_ne_m == pytest.approx((R_M, 30.0)) and bend.turn == -1
    mid_s = 30.0 + R_M * math.pi / 4
    n, e, h = path.pose(mid_s)
    assert math.hypot(n - R_M, e - 30.0) == pytest.approx(R_M)
    assert h == pytest.approx(math.pi / 4)  # half way from east (pi/2) to north (0)
    # 2 m outside the bend is to the right of travel (a left turn's outside is its right).
    out_n, out_e = R_M + (R_M + 2.0) * (n - R_M) / R_M, 30.0 + (R_M + 2.0) * (e - 30.0) / R_M
    s = path.closest_s(out_n, out_e)
    assert s == pytest.approx(mid_s) and path.cross_track_m(out_n, out_e, s) == pytest.approx(2.0)
    assert path.on_straight(10.0) and not path.on_straight(mid_s) and path.on_straight(path.length_m)
    # Beside the last leg, which runs north: east is the right, west the left.
    for east_m, cross_m in ((41.5, 1.5), (38.0, -2.0)):
        s = path.closest_s(20.0, east_m)
        assert s == pytest.approx(path.length_m - 10.0)
        assert path.cross_track_m(20.0, east_m, s) == pytest.approx(cross_m)


def test_u_turn_across_twice_the_radius_is_a_semicircle():
    path = reference_path([(0.0, 0.0), (50.0, 0.0), (50.0, 2 * R_M), (0.0, 2 * R_M)],
                          [0.0, R_M, R_M, 0.0])
    assert path.length_m == pytest.approx(2 * (50.0 - R_M) + math.pi * R_M)
    assert not any(isinstance(p, Straight) and p.length_m < 1.0 for p in path.pieces)
    assert path.pose(path.length_m) == pytest.approx((0.0, 2 * R_M, math.pi))


def test_fillets_rounded_apart_by_a_centimetre_shrink_to_fit():
    spacing_m = 2 * R_M - 0.01  # waypoints rounded 1 cm closer than the fillets need
    path = reference_path([(0.0, 0.0), (50.0, 0.0), (50.0, spacing_m), (0.0, spacing_m)],
                          [0.0, R_M, R_M, 0.0])
    bends = [p for p in path.pieces if isinstance(p, Bend)]
    assert [b.radius_m for b in bends] == pytest.approx([spacing_m / 2] * 2)
    assert path.pose(path.length_m)[:2] == pytest.approx((0.0, spacing_m))


@pytest.mark.parametrize("waypoints, radii, match", [
    ([(0.0, 0.0)], [0.0], "at least 2"),
    ([(0.0, 0.0), (0.0, 0.0)], [0.0, 0.0], "coincide"),
    ([(0.0, 0.0), (10.0, 0.0), (0.0, 0.0)], [0.0, 5.0, 0.0], "turns back"),
    ([(0.0, 0.0), (10.0, 0.0), (10.0, 5.0), (0.0, 5.0)], [0.0, R_M, R_M, 0.0], "only 5.000 m"),
    ([(0.0, 0.0), (10.0, 0.0)], [0.0, -1.0], "turn radius"),
    ([(0.0, 0.0), (math.nan, 0.0)], [0.0, 0.0], "not finite"),
])
def test_missions_that_describe_no_path_are_refused(waypoints, radii, match):
    with pytest.raises(ValueError, match=match):
        reference_path(waypoints, radii)


def test_the_referee_does_not_use_the_autopilot_to_measure():
    for module in ("sitl/path_geometry.py", "sitl/run_log.py"):
        tree = ast.parse((ROOT / module).read_text())
        imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not [m for m in imported if m and m.split(".")[0] == "autopilot"], module


# --------------------------------------------------------------------------- cross-check


def _both(waypoints, radii):
    return reference_path(waypoints, radii), build_path(waypoints, radii)


def _assert_same_ruler(ref, ap, points, rng):
    """Both give the same length, poses, closest points and cross-tracks at ``points``."""
    assert ref.length_m == pytest.approx(ap.length_m, abs=AGREE_M)
    for s in np.linspace(0.0, ref.length_m, 997):
        n, e, h = ref.pose(s)
        an, ae, ah, _ = ap.sample(s)
        assert (n, e) == pytest.approx((an, ae), abs=AGREE_M)
        assert math.remainder(h - ah, 2 * math.pi) == pytest.approx(0.0, abs=AGREE_M)
    for n, e in points:
        s_ref = ref.closest_s(n, e)
        s_ap = ap.closest_s(n, e)
        _assert_same_answer(ref, ap, n, e, s_ref, s_ap)
        hint = s_ap + rng.uniform(-5.0, 5.0)  # the run log's hint: the last sample's answer
        s_ref = ref.closest_s(n, e, near_s_m=hint, window_m=WINDOW_M)
        s_ap = ap.closest_s(n, e, s_hint=hint, window_m=WINDOW_M)
        _assert_same_answer(ref, ap, n, e, s_ref, s_ap)


def _assert_same_answer(ref, ap, n, e, s_ref, s_ap):
    d_ref = math.dist((n, e), ref.pose(s_ref)[:2])
    d_ap = math.dist((n, e), ap.point(s_ap))
    assert d_ref == pytest.approx(d_ap, abs=AGREE_M)
    if abs(s_ref - s_ap) > 1e-6:
        return  # equidistant from two parts of the path: either answer is the closest
    assert ref.cross_track_m(n, e, s_ref) == pytest.approx(
        ap.cross_track_m(n, e, s_hint=s_ap), abs=AGREE_M)
    if min(abs(s_ap - seg.start_s_m) for seg in ap.segments) > 1e-6:
        assert ref.on_straight(s_ref) == ap.is_straight(s_ap)


def _near(ref, rng, count, spread_m):
    """Positions scattered around points of the path."""
    out = []
    for s in rng.uniform(0.0, ref.length_m, count):
        n, e, _ = ref.pose(s)
        out.append((n + rng.normal(0.0, spread_m), e + rng.normal(0.0, spread_m)))
    return out


@pytest.mark.parametrize("offset_m", [-3.0, 0.0, 3.0, 7.5])
@pytest.mark.parametrize("spacing_m, heading_rad, first_turn", [
    (2 * R_M, 0.0, "right"), (2 * R_M, 0.4, "left"), (32.0, -2.0, "right"), (32.0, 3.0, "left"),
])
def test_lawnmowers_measure_the_same(offset_m, spacing_m, heading_rad, first_turn):
    rng = np.random.default_rng(7)
    wps, radii = plan_lawnmower(4, 100.0, spacing_m, R_M, (12.0, -7.0), heading_rad,
                                offset_m, first_turn)
    ref, ap = _both(wps, radii)
    points = _near(ref, rng, 300, 0.5) + _near(ref, rng, 100, 4.0)
    _assert_same_ruler(ref, ap, points, rng)


def test_lawnmower_from_degE7_rounded_waypoints_measures_the_same():
    # What a vehicle holds after an upload: every waypoint on the ~1 cm degE7 grid, so the
    # fillets of a U-turn overlap or miss each other by a few millimetres.
    rng = np.random.default_rng(3)
    step_m = 0.0111
    wps, radii = plan_lawnmower(4, 100.0, 2 * R_M, R_M, (0.0, 0.0), 0.3, 3.0, "right")
    rounded = [(round(n / step_m) * step_m, round(e / step_m) * step_m) for n, e in wps]
    ref, ap = _both(rounded, radii)
    _assert_same_ruler(ref, ap, _near(ref, rng, 300, 0.5), rng)


def test_positions_near_corners_measure_the_same():
    rng = np.random.default_rng(11)
    wps = [(0.0, 0.0), (40.0, 0.0), (40.0, 30.0), (75.0, 55.0), (10.0, 60.0), (10.0, 90.0)]
    for radii in ([0.0, 8.0, 5.0, 12.0, 6.0, 0.0], [0.0, 0.0, 5.0, 0.0, 6.0, 0.0]):
        ref, ap = _both(wps, radii)
        points = [(n + dn, e + de) for n, e in wps for dn, de in rng.normal(0.0, 3.0, (40, 2))]
        _assert_same_ruler(ref, ap, points, rng)


def test_random_missions_measure_the_same_or_are_refused_by_both():
    rng = np.random.default_rng(2024)
    checked = refused = 0
    for _ in range(60):
        count = int(rng.integers(2, 8))
        wps = [tuple(p) for p in rng.uniform(-100.0, 100.0, (count, 2))]
        radii = [0.0] + list(rng.uniform(0.0, 25.0, count - 2)) + [0.0] if count > 2 else [0.0, 0.0]
        try:
            ap = build_path(wps, radii)
        except ValueError:
            with pytest.raises(ValueError):
                reference_path(wps, radii)
            refused += 1
            continue
        ref = reference_path(wps, radii)
        _assert_same_ruler(ref, ap, _near(ref, rng, 60, 2.0) + [tuple(p) for p in
                                                               rng.uniform(-120.0, 120.0, (20, 2))], rng)
        checked += 1
    assert checked >= 20 and refused >= 5  # both branches were exercised
