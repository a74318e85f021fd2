"""The referee's ruler: the planned path of a mission, built and measured by the simulator.

Reads:  a mission's waypoints (north_m, east_m) in the local NED frame and the turn radius
        at each waypoint (the QGC WPL pass radius, param3).
Writes: a :class:`ReferencePath` that answers its length, the pose at an arc length, whether
        an arc length lies on a straight, the arc length of the path point closest to a
        position (over the whole path or within a window around an earlier answer) and the
        signed cross-track distance.  Pure: no IO, no clock.
Parameters: the module constants below (tolerances, in metres and radians).

Why the simulator has its own: the run log grades the autopilot's path following with
these numbers, so they must not come from the autopilot's own path code.  What the two
share is the meaning of a mission, which is part of the mission format:

* straight legs join consecutive waypoints;
* at an interior waypoint with radius R > 0, a circular fillet of radius R tangent to both
  legs replaces the corner (R = 0 keeps the corner; a corner that turns by less than
  STRAIGHT_THROUGH_RAD needs no fillet; a fillet cannot turn a leg back on itself);
* two fillets that overlap on one leg by less than FILLET_OVERLAP_TOLERANCE_M were planned
  to touch and differ only by the rounding of the waypoints (degE7 on the wire, 1.1 cm of
  latitude): both shrink, keeping their corners and turn angles, until they just fit;
* pieces shorter than NEGLIGIBLE_LENGTH_M are dropped.

Frames and signs: north is x, east is y; headings from north, clockwise positive, wrapped
to [-pi, pi]; cross-track positive to the right of the direction of travel.  An arc is
kept as its centre, radius, turn direction and the polar angle (from north, clockwise) of
its first point as seen from the centre.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

#: Pieces (and overlaps of fillets on a leg) shorter than this count as zero length, m.
NEGLIGIBLE_LENGTH_M = 1e-6
#: Fillets planned to touch may overlap on a leg by up to this much after waypoint rounding, m.
FILLET_OVERLAP_TOLERANCE_M = 0.05
#: A corner turning by less than this is straight through: no fillet, rad.
STRAIGHT_THROUGH_RAD = 1e-9

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


def _wrap_rad(angle_rad: float) -> float:
    return math.remainder(angle_rad, _TWO_PI)


@dataclass(frozen=True)
class Straight:
    """A straight piece from ``start_ne_m`` along ``heading_rad``, starting at arc length s0_m."""

    s0_m: float
    length_m: float
    start_ne_m: tuple[float, float]
    heading_rad: float

    def pose(self, d_m: float) -> tuple[float, float, float]:
        h = self.heading_rad
        return self.start_ne_m[0] + d_m * math.cos(h), self.start_ne_m[1] + d_m * math.sin(h), h

    def nearest(self, north_m: float, east_m: float, lo_m: float, hi_m: float) -> tuple[float, float]:
        """(distance into the piece, squared distance) of the point of [lo_m, hi_m] nearest."""
        un, ue = math.cos(self.heading_rad), math.sin(self.heading_rad)
        rn, re = north_m - self.start_ne_m[0], east_m - self.start_ne_m[1]
        d = min(max(rn * un + re * ue, lo_m), hi_m)
        on, oe = rn - d * un, re - d * ue
        return d, on * on + oe * oe


@dataclass(frozen=True)
class Bend:
    """A circular piece: centre, radius, ``turn`` +1 clockwise (right) or -1 (left), and the
    polar angle ``start_angle_rad`` of its first point seen from the centre."""

    s0_m: float
    length_m: float
    centre_ne_m: tuple[float, float]
    radius_m: float
    turn: int
    start_angle_rad: float

    def _angle(self, d_m: float) -> float:
        return self.start_angle_rad + self.turn * d_m / self.radius_m

    def pose(self, d_m: float) -> tuple[float, float, float]:
        a = self._angle(d_m)
        return (self.centre_ne_m[0] + self.radius_m * math.cos(a),
                self.centre_ne_m[1] + self.radius_m * math.sin(a),
                _wrap_rad(a + self.turn * _HALF_PI))

    def nearest(self, north_m: float, east_m: float, lo_m: float, hi_m: float) -> tuple[float, float]:
        """(distance into the piece, squared distance) of the point of [lo_m, hi_m] nearest."""
        rel_n, rel_e = north_m - self.centre_ne_m[0], east_m - self.centre_ne_m[1]
        # How far round the bend the position's own polar angle lies, taken within half a
        # turn of the bend's middle so that the answer is unique for any bend under a circle.
        middle_rad = 0.5 * self.length_m / self.radius_m
        round_rad = self.turn * (math.atan2(rel_e, rel_n) - self.start_angle_rad)
        round_rad = middle_rad + _wrap_rad(round_rad - middle_rad)
        inside_m = round_rad * self.radius_m
        best_d, best_q = lo_m, math.inf
        for d in (lo_m, inside_m, hi_m):  # in order of d, so ties go to the smaller
            if not lo_m <= d <= hi_m:
                continue
            pn, pe, _ = self.pose(d)
            q = (north_m - pn) ** 2 + (east_m - pe) ** 2
            if q < best_q:
                best_d, best_q = d, q
        return best_d, best_q


Piece = Straight | Bend


class ReferencePath:
    """A mission's planned path: pieces in order, ``length_m`` long."""

    def __init__(self, pieces: Sequence[Piece]) -> None:
        if not pieces:
            raise ValueError("the path has zero length")
        self.pieces: tuple[Piece, ...] = tuple(pieces)
        last = self.pieces[-1]
        self.length_m: float = last.s0_m + last.length_m

    def _piece_at(self, s_m: float) -> Piece:
        # A piece owns its start; the last piece also owns the end.
        for piece in reversed(self.pieces):
            if piece.s0_m <= s_m:
                return piece
        return self.pieces[0]

    def pose(self, s_m: float) -> tuple[float, float, float]:
        """(north_m, east_m, heading_rad) at arc length s_m, clamped to [0, length_m]."""
        s_m = min(max(s_m, 0.0), self.length_m)
        piece = self._piece_at(s_m)
        return piece.pose(s_m - piece.s0_m)

    def on_straight(self, s_m: float) -> bool:
        """True if arc length s_m (clamped) lies on a straight piece."""
        return isinstance(self._piece_at(min(max(s_m, 0.0), self.length_m)), Straight)

    def closest_s(self, north_m: float, east_m: float, near_s_m: float | None = None,
                  window_m: float = math.inf) -> float:
        """Arc length of the path point closest to (north_m, east_m); ties go to the smaller.

        With ``near_s_m`` only [near_s_m - window_m, near_s_m + window_m] is searched, so a
        vehicle on one survey lane is never matched to the next lane.
        """
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            raise ValueError(f"position must be finite, got ({north_m}, {east_m})")
        lo_s, hi_s = 0.0, self.length_m
        if near_s_m is not None:
            if not (math.isfinite(near_s_m) and window_m >= 0.0):
                raise ValueError(f"bad search window {near_s_m} m +- {window_m} m")
            lo_s = min(max(near_s_m - window_m, 0.0), self.length_m)
            hi_s = min(max(near_s_m + window_m, 0.0), self.length_m)
        best_s, best_q = lo_s, math.inf
        for piece in self.pieces:
            lo = max(lo_s - piece.s0_m, 0.0)
            hi = min(hi_s - piece.s0_m, piece.length_m)
            if hi < lo:
                continue
            d, q = piece.nearest(north_m, east_m, lo, hi)
            if q < best_q:
                best_s, best_q = piece.s0_m + d, q
        return best_s

    def cross_track_m(self, north_m: float, east_m: float, s_m: float) -> float:
        """Signed offset of the position along the path's right normal at arc length s_m."""
        pn, pe, h = self.pose(s_m)
        return (east_m - pe) * math.cos(h) - (north_m - pn) * math.sin(h)


def reference_path(waypoints_ne_m: Sequence[tuple[float, float]],
                   turn_radii_m: Sequence[float]) -> ReferencePath:
    """The path a mission describes (see the module docstring).  ValueError, naming the
    waypoint, for a mission that describes none."""
    points = [(float(n), float(e)) for n, e in waypoints_ne_m]
    radii = [float(r) for r in turn_radii_m]
    if len(points) < 2:
        raise ValueError(f"a path needs at least 2 waypoints, got {len(points)}")
    if len(radii) != len(points):
        raise ValueError(f"{len(points)} waypoints but {len(radii)} turn radii")
    for k, ((n, e), r) in enumerate(zip(points, radii, strict=True)):
        if not (math.isfinite(n) and math.isfinite(e)):
            raise ValueError(f"waypoint {k} is not finite: ({n}, {e})")
        if not (math.isfinite(r) and r >= 0.0):
            raise ValueError(f"waypoint {k}: turn radius must be finite and >= 0, got {r}")

    leg_length_m, leg_heading_rad = [], []
    for k, ((n0, e0), (n1, e1)) in enumerate(itertools.pairwise(points)):
        length = math.hypot(n1 - n0, e1 - e0)
        if length <= NEGLIGIBLE_LENGTH_M:
            raise ValueError(f"waypoints {k} and {k + 1} coincide: the leg has no direction")
        leg_length_m.append(length)
        leg_heading_rad.append(math.atan2(e1 - e0, n1 - n0))

    # Per waypoint: signed turn of the corner, and how far along each leg its fillet reaches.
    n_points = len(points)
    turn_rad = [0.0] * n_points
    reach_m = [0.0] * n_points
    for k in range(1, n_points - 1):
        turn_rad[k] = _wrap_rad(leg_heading_rad[k] - leg_heading_rad[k - 1])
        if radii[k] == 0.0 or abs(turn_rad[k]) < STRAIGHT_THROUGH_RAD:
            continue
        if math.pi - abs(turn_rad[k]) < STRAIGHT_THROUGH_RAD:
            raise ValueError(f"waypoint {k}: the mission turns back on itself there; no fillet "
                             f"of radius {radii[k]} m turns through 180 degrees")
        reach_m[k] = radii[k] * math.tan(0.5 * abs(turn_rad[k]))

    for leg, length in enumerate(leg_length_m):
        overlap_m = reach_m[leg] + reach_m[leg + 1] - length
        if overlap_m <= NEGLIGIBLE_LENGTH_M:
            continue
        if overlap_m > FILLET_OVERLAP_TOLERANCE_M:
            raise ValueError(f"waypoints {leg} and {leg + 1}: their fillets need "
                             f"{reach_m[leg] + reach_m[leg + 1]:.3f} m of the leg between them, "
                             f"which is only {length:.3f} m long")
        fit = length / (reach_m[leg] + reach_m[leg + 1])
        for k in (leg, leg + 1):
            reach_m[k] *= fit
            radii[k] *= fit

    pieces: list[Piece] = []
    s_m = 0.0
    for leg, (length, heading) in enumerate(zip(leg_length_m, leg_heading_rad, strict=True)):
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        start_n, start_e = points[leg]
        straight_m = length - reach_m[leg] - reach_m[leg + 1]
        if straight_m > NEGLIGIBLE_LENGTH_M:
            a = reach_m[leg]
            pieces.append(Straight(s_m, straight_m, (start_n + a * cos_h, start_e + a * sin_h), heading))
            s_m += straight_m
        corner = leg + 1
        if reach_m[corner] > 0.0:
            r = radii[corner]
            turn = 1 if turn_rad[corner] > 0.0 else -1
            back = reach_m[corner]
            tangent_n, tangent_e = points[corner][0] - back * cos_h, points[corner][1] - back * sin_h
            # The centre is r along the right normal (-sin h, cos h) for a right turn, along
            # the left one for a left turn; the first point is seen from it at h - turn * pi/2.
            centre = (tangent_n - turn * r * sin_h, tangent_e + turn * r * cos_h)
            arc_m = r * abs(turn_rad[corner])
            pieces.append(Bend(s_m, arc_m, centre, r, turn, heading - turn * _HALF_PI))
            s_m += arc_m
    return ReferencePath(pieces)
