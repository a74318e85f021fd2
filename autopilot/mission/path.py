"""Mission path geometry: straight lines and circular arcs, parameterised by arc length.

Reads: a list of waypoints (north_m, east_m) in local NED and one turn radius per waypoint.
Writes: a :class:`Path` that answers, for an arc length ``s`` in metres, the point, the
heading, the signed curvature and the segment, and, for a position, the closest ``s`` and
the signed cross-track distance.

Frames and signs: local NED, north is x and east is y; headings are measured from north,
clockwise positive, wrapped to (-pi, pi]; curvature is positive for a right (clockwise)
turn; cross-track is positive to the right of the path direction.

Construction (:func:`build_path`): straight legs join consecutive waypoints; each interior
corner ``i`` is replaced by the circular fillet of radius ``turn_radii_m[i]`` tangent to both
legs (radius 0 keeps a sharp corner).  A fillet that does not fit on its legs raises
ValueError naming the waypoint.  Segments shorter than :data:`DEGENERATE_LENGTH_M` are
dropped, so a lawnmower turn made of two 90-degree corners of radius R across a lane
spacing of 2R becomes one semicircle.

Parameters (module constants): DEGENERATE_LENGTH_M, COLLINEAR_ANGLE_RAD,
DEFAULT_SEARCH_WINDOW_M.  This module is pure: no IO, no globals that change, no clock.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

from messages.angles import wrap_angle_rad

#: Segments (and fillet overhangs) shorter than this are treated as zero length.
DEGENERATE_LENGTH_M = 1e-6
#: Fillets may overlap on a leg by this much and are then shrunk to fit: MAVLink carries
#: waypoints as degE7 integers (1.1 cm of latitude), so two fillets planned to touch
#: (a lawnmower U-turn of diameter = lane spacing) can overlap by about a centimetre.
FILLET_FIT_TOLERANCE_M = 0.05
#: Corners that turn by less than this are collinear: no fillet is inserted.
COLLINEAR_ANGLE_RAD = 1e-9
#: Half-width of the local closest-point search when a hint is given without a window.
#: It must stay below the path length between neighbouring lanes of a survey (half a
#: U-turn plus a lane) so that the search cannot jump across lanes.
DEFAULT_SEARCH_WINDOW_M = 10.0

_MAX_MERGED_SWEEP_RAD = math.pi + 1e-9


@dataclass(frozen=True, slots=True)
class Line:
    """A straight segment: starts at ``start_ne_m`` with constant heading."""

    start_s_m: float
    length_m: float
    start_ne_m: tuple[float, float]
    heading_rad: float

    @property
    def end_ne_m(self) -> tuple[float, float]:
        return self.sample(self.length_m)[:2]

    def sample(self, d_m: float) -> tuple[float, float, float, float]:
        """(north_m, east_m, heading_rad, curvature_1_m) at distance d_m into the segment."""
        h = self.heading_rad
        return (self.start_ne_m[0] + d_m * math.cos(h),
                self.start_ne_m[1] + d_m * math.sin(h), h, 0.0)

    def closest(self, n: float, e: float, lo_m: float, hi_m: float) -> tuple[float, float]:
        """(d_m, squared distance) of the point of [lo_m, hi_m] closest to (n, e)."""
        h = self.heading_rad
        c, s = math.cos(h), math.sin(h)
        dn, de = n - self.start_ne_m[0], e - self.start_ne_m[1]
        d = dn * c + de * s
        d = lo_m if d < lo_m else (hi_m if d > hi_m else d)
        rn, re = dn - d * c, de - d * s
        return d, rn * rn + re * re


@dataclass(frozen=True, slots=True)
class Arc:
    """A circular arc of signed curvature (positive = right/clockwise turn).

    The heading at distance d into the arc is ``start_heading_rad + curvature_1_m * d``.
    """

    start_s_m: float
    length_m: float
    center_ne_m: tuple[float, float]
    radius_m: float
    start_heading_rad: float
    curvature_1_m: float

    @property
    def end_ne_m(self) -> tuple[float, float]:
        return self.sample(self.length_m)[:2]

    @property
    def sweep_rad(self) -> float:
        """Signed turning angle of the arc (positive clockwise)."""
        return self.curvature_1_m * self.length_m

    def sample(self, d_m: float) -> tuple[float, float, float, float]:
        """(north_m, east_m, heading_rad, curvature_1_m) at distance d_m into the segment."""
        k = self.curvature_1_m
        h = self.start_heading_rad + k * d_m
        # The centre lies 1/k along the right normal (-sin h, cos h) of every arc point.
        return (self.center_ne_m[0] + math.sin(h) / k,
                self.center_ne_m[1] - math.cos(h) / k,
                wrap_angle_rad(h), k)

    def closest(self, n: float, e: float, lo_m: float, hi_m: float) -> tuple[float, float]:
        """(d_m, squared distance) of the point of [lo_m, hi_m] closest to (n, e)."""
        k = self.curvature_1_m
        qn, qe = n - self.center_ne_m[0], e - self.center_ne_m[1]
        # Heading of the arc point whose radius points at q, then the distance travelled to
        # it, unwrapped about the middle of the arc (valid for any sweep below 2 pi).
        h = math.atan2(qn, -qe) if k > 0.0 else math.atan2(-qn, qe)
        abs_k = abs(k)
        mid_rad = 0.5 * abs_k * self.length_m
        travelled_rad = (h - self.start_heading_rad) * (1.0 if k > 0.0 else -1.0)
        travelled_rad = mid_rad + wrap_angle_rad(travelled_rad - mid_rad)
        candidates = [lo_m, hi_m]
        d_proj = travelled_rad / abs_k
        if lo_m < d_proj < hi_m:
            candidates.append(d_proj)
        best_d, best_q = lo_m, math.inf
        for d in candidates:
            pn, pe, _, _ = self.sample(d)
            q = (n - pn) ** 2 + (e - pe) ** 2
            if q < best_q:
                best_d, best_q = d, q
        return best_d, best_q


Segment = Line | Arc


class Path:
    """A G1-continuous chain of :class:`Line` and :class:`Arc` segments.

    ``length_m`` is the total arc length; ``segments`` the segment list in order.
    Every ``s`` outside [0, length_m] is clamped for point/heading/curvature look-ups.
    """

    __slots__ = ("segments", "length_m", "_starts")

    def __init__(self, segments: Sequence[Segment]) -> None:
        if not segments:
            raise ValueError("a Path needs at least one segment")
        s = 0.0
        for i, seg in enumerate(segments):
            if not isinstance(seg, (Line, Arc)):
                raise ValueError(f"segment {i} is {type(seg).__name__}, not Line or Arc")
            if abs(seg.start_s_m - s) > DEGENERATE_LENGTH_M:
                raise ValueError(f"segment {i} starts at s={seg.start_s_m} m, expected {s} m")
            if not seg.length_m > 0.0:
                raise ValueError(f"segment {i} has non-positive length {seg.length_m} m")
            s = seg.start_s_m + seg.length_m
        self.segments: list[Segment] = list(segments)
        self.length_m: float = s
        self._starts: list[float] = [seg.start_s_m for seg in self.segments]

    def __repr__(self) -> str:
        return f"Path({len(self.segments)} segments, length_m={self.length_m:.3f})"

    def segment_index(self, s_m: float) -> int:
        """Index of the segment holding s_m (a segment owns its start, the last one owns L)."""
        i = bisect_right(self._starts, s_m) - 1
        if i < 0:
            return 0
        last = len(self._starts) - 1
        return last if i > last else i

    def sample(self, s_m: float) -> tuple[float, float, float, float]:
        """(north_m, east_m, heading_rad, curvature_1_m) at s_m, clamped to [0, L].

        One look-up for all four: the path-following law calls this once per tick.
        """
        if s_m < 0.0:
            s_m = 0.0
        elif s_m > self.length_m:
            s_m = self.length_m
        seg = self.segments[self.segment_index(s_m)]
        return seg.sample(s_m - seg.start_s_m)

    def point(self, s_m: float) -> tuple[float, float]:
        """(north_m, east_m) at s_m (clamped)."""
        n, e, _, _ = self.sample(s_m)
        return n, e

    def heading_rad(self, s_m: float) -> float:
        """Path tangent heading at s_m (clamped), from north, clockwise positive."""
        return self.sample(s_m)[2]

    def curvature_1_m(self, s_m: float) -> float:
        """Signed curvature at s_m (clamped); positive for a right turn, 0 on lines."""
        return self.sample(s_m)[3]

    def is_straight(self, s_m: float) -> bool:
        """True if s_m (clamped) lies on a straight segment."""
        return isinstance(self.segments[self.segment_index(s_m)], Line)

    def closest_s(self, north_m: float, east_m: float, s_hint: float | None = None,
                  window_m: float | None = None) -> float:
        """Arc length of the path point closest to (north_m, east_m).

        Without ``s_hint`` the whole path is searched.  With a hint only
        [s_hint - window_m, s_hint + window_m] is searched (``window_m`` defaults to
        DEFAULT_SEARCH_WINDOW_M), so a vehicle on one survey lane is never matched to the
        neighbouring lane.  Ties go to the smallest s.
        """
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            raise ValueError(f"position must be finite, got ({north_m}, {east_m})")
        if s_hint is None:
            lo_s, hi_s = 0.0, self.length_m
            i_lo, i_hi = 0, len(self.segments) - 1
        else:
            if window_m is None:
                window_m = DEFAULT_SEARCH_WINDOW_M
            if not (math.isfinite(s_hint) and window_m >= 0.0 and math.isfinite(window_m)):
                raise ValueError(f"bad search hint s={s_hint} m / window {window_m} m")
            lo_s = min(max(s_hint - window_m, 0.0), self.length_m)
            hi_s = min(max(s_hint + window_m, 0.0), self.length_m)
            i_lo, i_hi = self.segment_index(lo_s), self.segment_index(hi_s)
        best_s, best_q = lo_s, math.inf
        for i in range(i_lo, i_hi + 1):
            seg = self.segments[i]
            start = seg.start_s_m
            a = max(lo_s - start, 0.0)
            b = min(hi_s - start, seg.length_m)
            if b < a:
                continue
            d, q = seg.closest(north_m, east_m, a, b)
            if q < best_q:
                best_s, best_q = start + d, q
        return best_s

    def cross_track_m(self, north_m: float, east_m: float, s_hint: float | None = None,
                      window_m: float | None = None) -> float:
        """Signed distance from the path, positive to the right of the path direction.

        Measured along the path normal at the closest point (see :meth:`closest_s`); beyond
        the ends of the path only the normal component of the offset counts.
        """
        s = self.closest_s(north_m, east_m, s_hint, window_m)
        pn, pe, h, _ = self.sample(s)
        return -(north_m - pn) * math.sin(h) + (east_m - pe) * math.cos(h)


def build_path(waypoints_ne_m: Sequence[tuple[float, float]],
               turn_radii_m: Sequence[float]) -> Path:
    """Lines between waypoints with tangent circular fillets at interior corners.

    ``turn_radii_m[i]`` is the fillet radius at waypoint i (0 = sharp corner); the radii of
    the first and last waypoints are not used but must be valid.  Raises ValueError for fewer
    than two waypoints, mismatched lengths, non-finite values, negative radii, repeated
    consecutive waypoints, a fillet on a reversing (180-degree) corner, or a fillet whose
    tangent points fall beyond its legs.
    """
    wps = [(float(p[0]), float(p[1])) for p in waypoints_ne_m]
    radii = [float(r) for r in turn_radii_m]
    n_wp = len(wps)
    if n_wp < 2:
        raise ValueError(f"a path needs at least 2 waypoints, got {n_wp}")
    if len(radii) != n_wp:
        raise ValueError(f"{n_wp} waypoints but {len(radii)} turn radii")
    for i, ((pn, pe), r) in enumerate(zip(wps, radii, strict=True)):
        if not (math.isfinite(pn) and math.isfinite(pe)):
            raise ValueError(f"waypoint {i} is not finite: ({pn}, {pe})")
        if not (math.isfinite(r) and r >= 0.0):
            raise ValueError(f"waypoint {i}: turn radius must be finite and >= 0, got {r}")

    legs: list[tuple[float, float]] = []  # (length_m, heading_rad) per leg
    for i in range(n_wp - 1):
        dn, de = wps[i + 1][0] - wps[i][0], wps[i + 1][1] - wps[i][1]
        length = math.hypot(dn, de)
        if length <= DEGENERATE_LENGTH_M:
            raise ValueError(f"waypoints {i} and {i + 1} coincide: the leg has no direction")
        legs.append((length, math.atan2(de, dn)))

    # Fillet at each waypoint: (tangent distance from the corner, signed turn angle).
    tangent_m = [0.0] * n_wp
    turn_rad = [0.0] * n_wp
    for i in range(1, n_wp - 1):
        delta = wrap_angle_rad(legs[i][1] - legs[i - 1][1])
        turn_rad[i] = delta
        if radii[i] == 0.0 or abs(delta) < COLLINEAR_ANGLE_RAD:
            continue
        if abs(delta) > math.pi - COLLINEAR_ANGLE_RAD:
            raise ValueError(f"waypoint {i}: the path reverses there, no fillet of radius "
                             f"{radii[i]} m can turn through 180 degrees")
        tangent_m[i] = radii[i] * math.tan(0.5 * abs(delta))

    radii = list(radii)
    for j, (length, _) in enumerate(legs):
        need = tangent_m[j] + tangent_m[j + 1]
        if need <= length + DEGENERATE_LENGTH_M:
            continue
        if need <= length + FILLET_FIT_TOLERANCE_M:
            # Fillets that just touch when planned overlap by the waypoints' rounding on the
            # wire: shrink both to fit the leg exactly (a change of at most the tolerance).
            scale = length / need
            for i in (j, j + 1):
                tangent_m[i] *= scale
                radii[i] *= scale
            continue
        for i in (j + 1, j):
            if tangent_m[i] > length + DEGENERATE_LENGTH_M:
                raise ValueError(
                    f"waypoint {i}: fillet of radius {radii[i]} m needs {tangent_m[i]:.3f} m "
                    f"of leg {j}->{j + 1}, which is only {length:.3f} m long")
        raise ValueError(
            f"waypoints {j} and {j + 1}: fillets of radii {radii[j]} m and {radii[j + 1]} m "
            f"need {need:.3f} m of leg {j}->{j + 1}, which is only {length:.3f} m long")

    segments: list[Segment] = []
    s = 0.0
    for j, (length, heading) in enumerate(legs):
        c, sn = math.cos(heading), math.sin(heading)
        t0, t1 = tangent_m[j], tangent_m[j + 1]
        line_len = length - t0 - t1
        if line_len > DEGENERATE_LENGTH_M:
            start = (wps[j][0] + t0 * c, wps[j][1] + t0 * sn)
            segments.append(Line(s, line_len, start, heading))
            s += line_len
        if t1 > 0.0:
            i = j + 1
            r = radii[i]
            k = math.copysign(1.0 / r, turn_rad[i])
            pn, pe = wps[i][0] - t1 * c, wps[i][1] - t1 * sn
            center = (pn - sn / k, pe + c / k)
            arc_len = r * abs(turn_rad[i])
            prev = segments[-1] if segments else None
            if (isinstance(prev, Arc) and prev.curvature_1_m == k
                    and abs(prev.sweep_rad) + abs(turn_rad[i]) <= _MAX_MERGED_SWEEP_RAD
                    and math.hypot(prev.center_ne_m[0] - center[0],
                                   prev.center_ne_m[1] - center[1]) <= DEGENERATE_LENGTH_M):
                # Two fillets on one circle with no line between (a U-turn across a lane
                # spacing of 2R): one arc, so that a semicircle is one segment.  Capped at a
                # half turn so that closest-point unwrapping stays unambiguous.
                segments[-1] = Arc(prev.start_s_m, prev.length_m + arc_len, prev.center_ne_m,
                                   r, prev.start_heading_rad, k)
            else:
                segments.append(Arc(s, arc_len, center, r, heading, k))
            s += arc_len
    if not segments:
        raise ValueError("the path has zero length")
    return Path(segments)
