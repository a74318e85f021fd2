"""Why a vehicle refused an acoustic coordination reception: the one list of reasons.

The acoustic driver (autopilot/links/acoustic_link.py) counts every refused reception under
one of these names; the lockstep DONE carries the counts in this order (messages/lockstep.py)
and the run's report.json gives them per vehicle under ``coord_rejected``
(sitl/fleet_report.py). Declared once here so that the three never drift apart.

Reads: nothing. Writes: nothing. Parameters: none.
"""

from __future__ import annotations

#: With an acoustic signing key: a frame without a signature, one whose signature does not
#: match the fleet key, and a validly signed frame whose timestamp is not newer than the last
#: one accepted from its stream (a replay).
SIGNING_REASONS = ("unsigned", "bad_signature", "replayed")
#: Anything that is not exactly one valid MEDUSA_COORD_STATE frame from another vehicle.
FRAME_REASONS = ("not_mavlink2", "malformed", "wrong_length", "foreign_dialect", "bad_crc",
                 "other_message", "own_frame", "bad_value")
COORD_REJECT_REASONS = SIGNING_REASONS + FRAME_REASONS



def counts_by_reason(counts: tuple[int, ...]) -> dict[str, int]:
    """The lockstep record's counts (one per reason, in order) as {reason: count}."""
    return dict(zip(COORD_REJECT_REASONS, counts, strict=True))
