"""Tests of autopilot.mission.path: lines and arcs parameterised by arc length."""

import math

import numpy as np
import pytest

from autopilot.mission.path import Arc, Line, Path, build_path

R = 10.0


def lawnmower(spacing_m: float = 2 * R) -> Path:
    return build_path([(0, 0), (60, 0), (60, spacing_m), (0, spacing_m)], [0, R, R, 0])


def test_straight_two_waypoints_point_heading_curvature_and_clamp():
    p = build_path([(1.0, 2.0), (4.0, 6.0)], [0.0, 0.0])
    assert p.length_m == pytest.approx(5.0)
    assert p.point(2.5) == pytest.approx((2.5, 4.0))
    assert p.heading_rad(1.0) == pytest.approx(math.atan2(4, 3))
    assert p.curvature_1_m(1.0) == 0.0
    assert p.is_straight(3.0)
    assert p.point(-3.0) == pytest.approx((1.0, 2.0))
    assert p.point(99.0) == pytest.approx((4.0, 6.0))


def test_heading_of_southbound_line_is_pi():
    p = build_path([(0, 0), (-10, 0)], [0, 0])
    assert abs(p.heading_rad(5.0)) == pytest.approx(math.pi)


@pytest.mark.parametrize("east_sign, turn_sign", [(1.0, 1.0), (-1.0, -1.0)])
def test_fillet_is_tangent_arc_with_signed_curvature(east_sign, turn_sign):
    # North then east is a right (clockwise) turn: positive curvature; north then west left.
    corner = (50.0, 0.0)
    p = build_path([(0, 0), corner, (50, 40 * east_sign)], [0, R, 0])
    kinds = [type(s) for s in p.segments]
    assert kinds == [Line, Arc, Line]
    arc = p.segments[1]
    assert arc.curvature_1_m == pytest.approx(turn_sign / R)
    assert arc.length_m == pytest.approx(R * math.pi / 2)
    # Tangent points are R tan(45 deg) = R from the corner on both legs.
    assert p.point(arc.start_s_m) == pytest.approx((50 - R, 0.0))
    assert p.point(arc.start_s_m + arc.length_m) == pytest.approx((50.0, R * east_sign))
    assert p.length_m == pytest.approx(40 + R * math.pi / 2 + 30)
    mid = arc.start_s_m + arc.length_m / 2
    assert p.curvature_1_m(mid) == pytest.approx(turn_sign / R)
    assert not p.is_straight(mid)
    c = arc.center_ne_m
    assert math.dist(p.point(mid), c) == pytest.approx(R)


def test_path_is_g1_continuous_at_every_segment_boundary():
    p = build_path([(0, 0), (40, 0), (70, 30), (70, 80), (20, 60)], [0, 8, 5, 12, 0])
    eps = 1e-9
    for seg in p.segments[1:]:
        s = seg.start_s_m
        assert p.point(s - eps) == pytest.approx(p.point(s + eps), abs=1e-6)
        dh = math.remainder(p.heading_rad(s + eps) - p.heading_rad(s - eps), 2 * math.pi)
        assert abs(dh) < 1e-6


def test_sharp_corner_with_zero_radius_keeps_two_lines():
    p = build_path([(0, 0), (10, 0), (10, 10)], [0, 0, 0])
    assert [type(s) for s in p.segments] == [Line, Line]
    assert p.length_m == pytest.approx(20.0)
    assert p.point(10.0) == pytest.approx((10.0, 0.0))


def test_collinear_waypoint_adds_no_arc():
    p = build_path([(0, 0), (10, 0), (20, 0)], [0, 5, 0])
    assert all(isinstance(s, Line) for s in p.segments)
    assert p.length_m == pytest.approx(20.0)


def test_lawnmower_turn_across_2r_is_one_semicircle():
    p = lawnmower()
    assert [type(s) for s in p.segments] == [Line, Arc, Line]
    arc = p.segments[1]
    assert arc.sweep_rad == pytest.approx(math.pi)
    assert p.length_m == pytest.approx(2 * 50 + math.pi * R)
    assert p.heading_rad(p.length_m) == pytest.approx(math.pi)


def test_lawnmower_turn_across_wider_lane_has_connecting_line():
    p = lawnmower(spacing_m=30.0)
    assert [type(s) for s in p.segments] == [Line, Arc, Line, Arc, Line]
    assert p.segments[2].length_m == pytest.approx(10.0)


def test_segment_index_owns_start_and_last_owns_end():
    p = lawnmower()
    assert p.segment_index(0.0) == 0
    assert p.segment_index(50.0) == 1
    assert p.segment_index(p.length_m) == 2
    assert p.segment_index(-5.0) == 0
    assert p.segment_index(p.length_m + 5.0) == 2


def test_fillet_too_big_for_leg_names_the_waypoint():
    with pytest.raises(ValueError, match="waypoint 1"):
        build_path([(0, 0), (5, 0), (5, 40)], [0, 10, 0])


def test_overlapping_fillets_name_both_waypoints():
    with pytest.raises(ValueError, match="waypoints 1 and 2"):
        build_path([(0, 0), (50, 0), (50, 15), (0, 15)], [0, R, R, 0])


@pytest.mark.parametrize("wps, radii, match", [
    ([(0, 0)], [0], "at least 2"),
    ([(0, 0), (1, 0)], [0], "turn radii"),
    ([(0, 0), (1, 0), (1, 1)], [0, -1, 0], "waypoint 1"),
    ([(0, 0), (0, 0), (1, 1)], [0, 0, 0], "coincide"),
    ([(0, 0), (math.nan, 0)], [0, 0], "waypoint 1"),
    ([(0, 0), (10, 0), (0, 0)], [0, 1, 0], "reverses"),
])
def test_bad_input_raises(wps, radii, match):
    with pytest.raises(ValueError, match=match):
        build_path(wps, radii)


def test_closest_s_matches_dense_brute_force():
    p = build_path([(0, 0), (40, 0), (70, 30), (70, 80), (20, 60)], [0, 8, 5, 12, 0])
    s_grid = np.linspace(0.0, p.length_m, 20001)
    pts = np.array([p.point(s) for s in s_grid])
    rng = np.random.default_rng(7)
    for n, e in rng.uniform([-10, -20], [90, 100], size=(200, 2)):
        s = p.closest_s(n, e)
        best = np.min(np.hypot(pts[:, 0] - n, pts[:, 1] - e))
        assert math.dist(p.point(s), (n, e)) <= best + 1e-9


def test_closest_s_with_hint_stays_on_its_lane():
    p = lawnmower()
    # East 8.5 m is nearer the first lane (east 0) than the return lane (east 20).
    s_global = p.closest_s(25.0, 8.5)
    assert s_global == pytest.approx(25.0)
    s_return_lane = p.segments[2].start_s_m + 35.0
    s_local = p.closest_s(25.0, 8.5, s_hint=s_return_lane, window_m=5.0)
    assert abs(s_local - s_return_lane) <= 5.0
    assert p.point(s_local)[1] == pytest.approx(20.0)


def test_cross_track_is_positive_to_the_right():
    p = lawnmower()
    assert p.cross_track_m(20.0, 3.0) == pytest.approx(3.0)    # right of northbound lane
    assert p.cross_track_m(20.0, -2.0) == pytest.approx(-2.0)
    s_back = p.segments[2].start_s_m + 20.0
    assert p.cross_track_m(30.0, 18.0, s_hint=s_back) == pytest.approx(2.0)  # southbound
    # On the right-hand semicircle the inside (towards the centre) is to the right.
    center = p.segments[1].center_ne_m
    assert p.cross_track_m(center[0] + 7.0, center[1]) == pytest.approx(3.0)
    assert p.cross_track_m(center[0] + 12.0, center[1]) == pytest.approx(-2.0)


def test_path_rejects_non_contiguous_segments():
    a = Line(0.0, 10.0, (0.0, 0.0), 0.0)
    b = Line(12.0, 10.0, (10.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="segment 1"):
        Path([a, b])


def test_fillets_overlapping_by_wire_rounding_are_shrunk_to_fit():
    # A U-turn of radius 10 m across a lane spacing of 20 m, with the lane change leg
    # 1 cm short as degE7 rounding makes it: still one continuous path.
    from autopilot.mission.path import FILLET_FIT_TOLERANCE_M, build_path
    short_m = 0.01
    wps = [(0.0, 0.0), (100.0, 0.0), (100.0, 20.0 - short_m), (0.0, 20.0 - short_m)]
    path = build_path(wps, [0.0, 10.0, 10.0, 0.0])
    radius_m = 10.0 - short_m / 2  # both fillets shrunk to half the 19.99 m leg
    assert path.length_m == pytest.approx(2 * (100.0 - radius_m) + math.pi * radius_m, abs=1e-6)
    n, e = path.point(path.length_m)
    assert (n, e) == pytest.approx((0.0, 20.0 - short_m), abs=1e-9)
    with pytest.raises(ValueError, match="need"):
        build_path([(0.0, 0.0), (100.0, 0.0), (100.0, 20.0 - 2 * FILLET_FIT_TOLERANCE_M), (0.0, 20.0)],
                   [0.0, 10.0, 10.0, 0.0])
