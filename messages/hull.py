"""The MEDUSA hull footprint and the separation rules, declared once for the whole stack.

Reads and writes nothing. Used by the world (sitl.separation: hull contacts from the truth),
the launcher (sitl.scenario: formations and start poses it refuses) and the ground tools
(gcs_tools.survey: formations it refuses to plan), so that all three apply one rule to one
set of numbers.

Footprint.  A vehicle's footprint is a rectangle ``length_m`` along its heading by ``beam_m``
across, centred on its position (the centre of gravity, the origin of the body frame of
sitl.dynamics.medusa). Where the numbers come from: facts.md has no public figure for the
hull; the issue that asked for this (issue 13) says "about 1 m in each", and the MEDUSA-class
papers describe a twin-hull vehicle about 1 m long, its two hulls side by side about 1 m
across. So 1.0 m by 1.0 m, a rectangle that holds both hulls.

Margin.  ``margin_m`` is the clearance a plan must keep between two footprints on top of
touching: lateral offsets in a formation at least ``beam_m + margin_m`` apart, start poses
whose footprints, each grown by half the margin on every side, do not overlap. The default
0.15 m keeps the paper's formation (1.2 m abreast) legal: 1.0 + 0.15 <= 1.2. A contact in
the world is a true overlap of the footprints, without the margin.

Geometry.  Two rectangles overlap when no separating axis exists (the separating axis
theorem): for a rectangle pair the candidate axes are the two body axes of each, and the
pair overlaps when, on all four, the distance of the centres projected on the axis is
below the sum of the rectangles' projected half-extents. Touching (equal) is not overlap.
Frames: (north, east) positions, headings from north, clockwise positive, as in NED.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Default hull length, m (see the module docstring for where it comes from).
HULL_LENGTH_M = 1.0
#: Default hull beam (overall width of the twin hull), m.
HULL_BEAM_M = 1.0
#: Default planning margin between two footprints, m.
HULL_MARGIN_M = 0.15


@dataclass(frozen=True)
class HullParams:
    """The footprint of one MEDUSA and the margin plans keep around it."""

    length_m: float = HULL_LENGTH_M
    beam_m: float = HULL_BEAM_M
    margin_m: float = HULL_MARGIN_M

    def __post_init__(self) -> None:
        for name in ("length_m", "beam_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite length > 0 m, got {value!r}")
        m = self.margin_m
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (math.isfinite(m) and m >= 0.0):
            raise ValueError(f"margin_m must be a finite length >= 0 m, got {m!r}")

    @property
    def half_diagonal_m(self) -> float:
        """Radius of the circle around the footprint: farther apart, two hulls cannot touch."""
        return 0.5 * math.hypot(self.length_m, self.beam_m)

    @property
    def min_lateral_spacing_m(self) -> float:
        """Least lateral distance between two vehicles of a formation: beam + margin."""
        return self.beam_m + self.margin_m


#: The MEDUSA hull with the default numbers, for callers that take a hull argument.
DEFAULT_HULL = HullParams()


def footprints_overlap(d_north_m: np.ndarray, d_east_m: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray,
                       cos_b: np.ndarray, sin_b: np.ndarray, half_length_m: float,
                       half_beam_m: float) -> np.ndarray:
    """Whether rectangle pairs overlap (separating axis theorem), elementwise.

    Rectangle b's centre is (d_north_m, d_east_m) from rectangle a's; cos_a, sin_a and
    cos_b, sin_b are the cosines and sines of their headings; both have the half extents
    half_length_m (along the heading) and half_beam_m (across). Arrays of one shape, one
    entry per pair. ``footprint_overlaps`` is the same arithmetic on floats.
    """
    # |cos| and |sin| of the relative heading psi_b - psi_a
    c_rel = np.abs(cos_a * cos_b + sin_a * sin_b)
    s_rel = np.abs(sin_b * cos_a - cos_b * sin_a)
    # half extent of the pair on a body axis: along (forward) and across (starboard)
    reach_fwd_m = half_length_m + (half_length_m * c_rel + half_beam_m * s_rel)
    reach_stbd_m = half_beam_m + (half_length_m * s_rel + half_beam_m * c_rel)
    # forward axis (cos psi, sin psi) and starboard axis (-sin psi, cos psi) of each
    return ((np.abs(d_north_m * cos_a + d_east_m * sin_a) < reach_fwd_m)
            & (np.abs(d_east_m * cos_a - d_north_m * sin_a) < reach_stbd_m)
            & (np.abs(d_north_m * cos_b + d_east_m * sin_b) < reach_fwd_m)
            & (np.abs(d_east_m * cos_b - d_north_m * sin_b) < reach_stbd_m))


def footprint_overlaps(d_north_m: float, d_east_m: float, cos_a: float, sin_a: float, cos_b: float,
                       sin_b: float, half_length_m: float, half_beam_m: float) -> bool:
    """``footprints_overlap`` for one pair, on floats, in the same operation order."""
    c_rel = abs(cos_a * cos_b + sin_a * sin_b)
    s_rel = abs(sin_b * cos_a - cos_b * sin_a)
    reach_fwd_m = half_length_m + (half_length_m * c_rel + half_beam_m * s_rel)
    reach_stbd_m = half_beam_m + (half_length_m * s_rel + half_beam_m * c_rel)
    return (abs(d_north_m * cos_a + d_east_m * sin_a) < reach_fwd_m
            and abs(d_east_m * cos_a - d_north_m * sin_a) < reach_stbd_m
            and abs(d_north_m * cos_b + d_east_m * sin_b) < reach_fwd_m
            and abs(d_east_m * cos_b - d_north_m * sin_b) < reach_stbd_m)


def check_lateral_offsets(offsets_m: Sequence[float], hull: HullParams, key: str) -> None:
    """ValueError naming ``key`` when two lateral offsets are closer than beam + margin.

    offsets_m[k] is vehicle k + 1's offset; the message names the closest pair (the first
    such pair by id on a tie).
    """
    order = sorted(range(len(offsets_m)), key=lambda k: (float(offsets_m[k]), k))
    worst: tuple[float, int, int] | None = None
    for a, b in zip(order, order[1:], strict=False):
        gap_m = abs(float(offsets_m[b]) - float(offsets_m[a]))
        pair = (min(a, b), max(a, b))
        if worst is None or (gap_m, pair) < (worst[0], (worst[1], worst[2])):
            worst = (gap_m, *pair)
    if worst is not None and worst[0] < hull.min_lateral_spacing_m:
        gap_m, i, j = worst
        raise ValueError(
            f"{key}: vehicles {i + 1} and {j + 1} are {gap_m:.3g} m apart, closer than the hull "
            f"beam {hull.beam_m:g} m + margin {hull.margin_m:g} m; widen {key}")


def check_start_poses(poses: Sequence[tuple[float, float, float]], hull: HullParams, key: str,
                      remedy: str) -> None:
    """ValueError naming ``key`` when two start footprints, grown by half the margin, overlap.

    poses[k] is vehicle k + 1's (north_m, east_m, heading_rad) in any one right-handed
    (north, east)-like frame; ``remedy`` says what to change.
    """
    n = len(poses)
    if n < 2:
        return
    i_idx, j_idx = np.triu_indices(n, k=1)
    p = np.asarray(poses, dtype=float).reshape(n, 3)
    grow_m = 0.5 * hull.margin_m
    cos_psi, sin_psi = np.cos(p[:, 2]), np.sin(p[:, 2])
    hit = footprints_overlap(p[j_idx, 0] - p[i_idx, 0], p[j_idx, 1] - p[i_idx, 1], cos_psi[i_idx], sin_psi[i_idx],
                             cos_psi[j_idx], sin_psi[j_idx], 0.5 * hull.length_m + grow_m,
                             0.5 * hull.beam_m + grow_m)
    if hit.any():
        k = int(np.flatnonzero(hit)[0])
        i, j = int(i_idx[k]), int(j_idx[k])
        centre_m = math.hypot(p[j, 0] - p[i, 0], p[j, 1] - p[i, 1])
        raise ValueError(
            f"{key}: vehicles {i + 1} and {j + 1} start with their hulls closer than the margin "
            f"{hull.margin_m:g} m (centres {centre_m:.3g} m apart, hull {hull.length_m:g} m x "
            f"{hull.beam_m:g} m); {remedy}")
