"""Tests of messages.geodesy: WGS-84 <-> local tangent plane."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from messages.geodesy import DEFAULT_ORIGIN, GeodeticOrigin

A_M = 6378137.0
E2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)


def ecef(lat_deg, lon_deg, h_m=0.0):
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = A_M / math.sqrt(1 - E2 * math.sin(lat) ** 2)
    return np.array([(n + h_m) * math.cos(lat) * math.cos(lon),
                     (n + h_m) * math.cos(lat) * math.sin(lon),
                     (n * (1 - E2) + h_m) * math.sin(lat)])


def test_default_origin_is_lisbon_and_maps_to_zero():
    assert (DEFAULT_ORIGIN.lat_deg, DEFAULT_ORIGIN.lon_deg) == (38.6936, -9.2232)
    assert DEFAULT_ORIGIN.to_local_ne(38.6936, -9.2232) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_round_trip_within_10_km_is_exact_to_a_micrometre():
    o = DEFAULT_ORIGIN
    for n in np.linspace(-10_000, 10_000, 9):
        for e in np.linspace(-10_000, 10_000, 9):
            lat, lon = o.to_geodetic(n, e)
            assert o.to_local_ne(lat, lon) == pytest.approx((n, e), abs=1e-6)


def test_small_offsets_scale_with_wgs84_radii():
    o = GeodeticOrigin(38.6936, -9.2232)
    lat0 = math.radians(o.lat_deg)
    w = 1 - E2 * math.sin(lat0) ** 2
    r_m = A_M * (1 - E2) / w ** 1.5
    r_n = A_M / math.sqrt(w)
    assert o.meridional_radius_m == pytest.approx(r_m, rel=1e-12)
    assert o.prime_vertical_radius_m == pytest.approx(r_n, rel=1e-12)
    lat, lon = o.to_geodetic(1.0, 1.0)
    assert math.radians(lat - o.lat_deg) * r_m == pytest.approx(1.0, rel=1e-6)
    assert math.radians(lon - o.lon_deg) * r_n * math.cos(lat0) == pytest.approx(1.0, rel=1e-6)


def test_north_along_meridian_matches_arc_length_to_a_millimetre_at_3_km():
    o = DEFAULT_ORIGIN
    dlat_deg = 0.027  # about 3 km
    arc_m, _ = quad(lambda phi: A_M * (1 - E2) / (1 - E2 * math.sin(phi) ** 2) ** 1.5,
                    math.radians(o.lat_deg), math.radians(o.lat_deg + dlat_deg))
    north, east = o.to_local_ne(o.lat_deg + dlat_deg, o.lon_deg)
    assert north == pytest.approx(arc_m, abs=1e-3)
    assert east == pytest.approx(0.0, abs=1e-9)


def test_plane_distances_match_true_3d_distances_within_a_millimetre_over_3_km():
    o = DEFAULT_ORIGIN
    rng = np.random.default_rng(3)
    for _ in range(50):
        (n1, e1), (n2, e2) = rng.uniform(-1500, 1500, size=(2, 2))
        p1, p2 = o.to_geodetic(n1, e1), o.to_geodetic(n2, e2)
        chord = np.linalg.norm(ecef(*p1) - ecef(*p2))
        assert math.hypot(n1 - n2, e1 - e2) == pytest.approx(chord, abs=1e-3)


def test_altitude_of_origin_scales_the_frame():
    low, high = GeodeticOrigin(10.0, 20.0, 0.0), GeodeticOrigin(10.0, 20.0, 1000.0)
    n_low, _ = low.to_local_ne(10.01, 20.0)
    n_high, _ = high.to_local_ne(10.01, 20.0)
    assert n_high / n_low == pytest.approx(1 + 1000 / low.meridional_radius_m, rel=1e-5)


def test_antimeridian_is_crossed_cleanly():
    o = GeodeticOrigin(-20.0, 179.995)
    lat, lon = o.to_geodetic(0.0, 2000.0)
    assert -180.0 <= lon < -179.9
    assert o.to_local_ne(lat, lon) == pytest.approx((0.0, 2000.0), abs=1e-6)


@pytest.mark.parametrize("lat, lon", [(90.5, 0.0), (-91.0, 0.0), (0.0, 180.5), (0.0, -181.0),
                                      (math.nan, 0.0)])
def test_out_of_range_coordinates_raise(lat, lon):
    with pytest.raises(ValueError):
        DEFAULT_ORIGIN.to_local_ne(lat, lon)
    with pytest.raises(ValueError):
        GeodeticOrigin(lat, lon)


def test_origin_at_a_pole_raises():
    with pytest.raises(ValueError, match="pole"):
        GeodeticOrigin(90.0, 0.0)


def test_far_points_and_non_finite_local_coordinates_raise():
    with pytest.raises(ValueError, match="m from"):
        DEFAULT_ORIGIN.to_local_ne(-38.6936, 170.7768)  # the antipode projects near (0, 0)
    with pytest.raises(ValueError, match="range"):
        DEFAULT_ORIGIN.to_geodetic(200_000.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        DEFAULT_ORIGIN.to_geodetic(math.inf, 0.0)
