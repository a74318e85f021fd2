"""Geodesy: WGS-84 latitude/longitude <-> local north/east on the tangent plane at an origin.

Reads: geodetic coordinates (degrees) or local coordinates (metres).
Writes: the other one.  Pure functions of a frozen :class:`GeodeticOrigin`; no IO, no clock.
One definition for the whole stack: the autopilot (mission items, telemetry), the ground
tool (planning, --origin) and the launcher all convert with it, so they agree to the bit.

The local frame is the tangent plane (local NED without the down axis) touching the WGS-84
ellipsoid at the origin, all points taken at the origin's altitude ``alt_m``:
``to_local_ne`` is the exact geodetic -> ECEF -> north/east rotation; ``to_geodetic`` inverts
it by Newton iteration whose Jacobian is the WGS-84 meridional radius R_M and prime-vertical
radius R_N at the origin (north_m ~ R_M dlat, east_m ~ R_N cos(lat0) dlon).

Error bound.  The round trip to_geodetic(to_local_ne(p)) is exact to better than
INVERSE_TOLERANCE_M (1e-7 m) anywhere within MAX_LOCAL_RANGE_M.  As a map of the curved
surface, the tangent plane shortens a surface distance d from the origin by about
d^3 / (6 R^2): 0.1 mm at 3 km, 4 mm at 10 km, 0.5 m at 50 km; a plain equirectangular
"radii at the origin" map would instead be off by about d^2 tan(lat0) / R (0.5 m at 2 km
off both axes at Lisbon), which is why only the Jacobian uses the radii.

Parameters: DEFAULT_ORIGIN = GeodeticOrigin(38.6936, -9.2232), the Lisbon docks where MEDUSA
vehicles trial (used when a scenario gives no origin); WGS-84 constants; MAX_LOCAL_RANGE_M;
MAX_ORIGIN_ABS_LAT_DEG (north is undefined at the poles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

#: Furthest a point may be from the origin for the local frame to be used at all.
MAX_LOCAL_RANGE_M = 100_000.0
#: Origins closer to a pole than this have no usable north direction.
MAX_ORIGIN_ABS_LAT_DEG = 89.0
#: Newton iteration of to_geodetic stops once the correction is below this.
INVERSE_TOLERANCE_M = 1e-7
_MAX_INVERSE_ITERATIONS = 8
_FULL_TURN_DEG = 360.0


def _check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    if not (-90.0 <= lat_deg <= 90.0):
        raise ValueError(f"latitude must be in [-90, 90] deg, got {lat_deg}")
    if not (-180.0 <= lon_deg <= 180.0):
        raise ValueError(f"longitude must be in [-180, 180] deg, got {lon_deg}")


def _ecef_m(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    sin_lat, cos_lat = math.sin(lat_rad), math.cos(lat_rad)
    r_n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    return ((r_n + alt_m) * cos_lat * math.cos(lon_rad),
            (r_n + alt_m) * cos_lat * math.sin(lon_rad),
            (r_n * (1.0 - WGS84_E2) + alt_m) * sin_lat)


@dataclass(frozen=True)
class GeodeticOrigin:
    """Origin of a local tangent-plane frame: WGS-84 latitude, longitude (deg), altitude (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    _cache: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            raise ValueError(f"origin must be finite, got {self.lat_deg}, {self.lon_deg}, "
                             f"{self.alt_m}")
        _check_lat_lon(self.lat_deg, self.lon_deg)
        if abs(self.lat_deg) > MAX_ORIGIN_ABS_LAT_DEG:
            raise ValueError(f"origin latitude {self.lat_deg} deg is too close to a pole "
                             f"(limit {MAX_ORIGIN_ABS_LAT_DEG} deg): north is undefined")
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        w = 1.0 - WGS84_E2 * sin_lat * sin_lat
        r_m = WGS84_A_M * (1.0 - WGS84_E2) / (w * math.sqrt(w)) + self.alt_m
        r_n = WGS84_A_M / math.sqrt(w) + self.alt_m
        x0, y0, z0 = _ecef_m(lat, lon, self.alt_m)
        object.__setattr__(self, "_cache", (
            lat, lon, sin_lat, cos_lat, math.sin(lon), math.cos(lon), x0, y0, z0,
            r_m, r_n * cos_lat))

    @property
    def meridional_radius_m(self) -> float:
        """WGS-84 radius of curvature in the meridian at the origin (plus alt_m)."""
        return self._cache[9]

    @property
    def prime_vertical_radius_m(self) -> float:
        """WGS-84 radius of curvature in the prime vertical at the origin (plus alt_m)."""
        return self._cache[10] / self._cache[3]

    def _project(self, lat_rad: float, lon_rad: float) -> tuple[float, float, float]:
        """(north_m, east_m, chord_m): tangent-plane coordinates and straight-line range."""
        _, _, sin_lat0, cos_lat0, sin_lon0, cos_lon0, x0, y0, z0, _, _ = self._cache
        x, y, z = _ecef_m(lat_rad, lon_rad, self.alt_m)
        dx, dy, dz = x - x0, y - y0, z - z0
        north = -sin_lat0 * cos_lon0 * dx - sin_lat0 * sin_lon0 * dy + cos_lat0 * dz
        east = -sin_lon0 * dx + cos_lon0 * dy
        return north, east, math.sqrt(dx * dx + dy * dy + dz * dz)

    def to_local_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north_m, east_m) of a geodetic point on the tangent plane at this origin."""
        _check_lat_lon(lat_deg, lon_deg)
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        north, east, chord_m = self._project(lat, lon)
        # The far side of the earth also projects onto the plane; reject it by the true range.
        if chord_m > MAX_LOCAL_RANGE_M:
            raise ValueError(f"({lat_deg}, {lon_deg}) is more than {MAX_LOCAL_RANGE_M} m from "
                             f"the origin ({self.lat_deg}, {self.lon_deg})")
        return north, east

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) of the point at (north_m, east_m) on the tangent plane."""
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            raise ValueError(f"local position must be finite, got ({north_m}, {east_m})")
        if math.hypot(north_m, east_m) > MAX_LOCAL_RANGE_M:
            raise ValueError(f"({north_m}, {east_m}) m is beyond the {MAX_LOCAL_RANGE_M} m "
                             "range of the local frame")
        lat0, lon0, *_, r_m, r_e = self._cache
        lat, lon = lat0 + north_m / r_m, lon0 + east_m / r_e
        for _ in range(_MAX_INVERSE_ITERATIONS):
            n, e, _ = self._project(lat, lon)
            dn, de = north_m - n, east_m - e
            lat += dn / r_m
            lon += de / r_e
            if abs(dn) < INVERSE_TOLERANCE_M and abs(de) < INVERSE_TOLERANCE_M:
                break
        lon_deg = math.degrees(lon)
        lon_deg -= _FULL_TURN_DEG * round(lon_deg / _FULL_TURN_DEG)
        return math.degrees(lat), lon_deg


DEFAULT_ORIGIN = GeodeticOrigin(38.6936, -9.2232)
