"""The cooperative communication modes by name, and the parser of their text form, declared once.

Reads and writes nothing. The dialect's MEDUSA_COMMS_MODE enum (messages/medusa.xml) is the
wire definition; this module gives each entry the short name that scenarios
(``comms = "state"``), the launcher and the ground tool (``--comms periodic:2``) write, and
parses ``NAME`` or ``periodic:HZ`` into the name and the broadcast rate. Only ``periodic``
takes a rate, and it must be a finite number of Hz above zero. A bad text is a ValueError
that lists the accepted forms; callers turn it into their own usage error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from messages.dialect import load

_mav = load()

#: Short name of each MEDUSA_COMMS_MODE: "continuous" (every control step, ideal exchange),
#: "periodic" (fixed rate), "time" (eq. 14's time trigger), "state" (eq. 15's state trigger).
COMMS_MODE_IDS: dict[str, int] = {
    "continuous": _mav.MEDUSA_COMMS_MODE_CONTINUOUS,
    "periodic": _mav.MEDUSA_COMMS_MODE_PERIODIC,
    "time": _mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED,
    "state": _mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
}
COMMS_MODE_NAMES: tuple[str, ...] = tuple(COMMS_MODE_IDS)
#: The one mode that takes a rate, and the separator of its text form ("periodic:0.25").
RATED_MODE = "periodic"
RATE_SEPARATOR = ":"
#: The accepted forms, for error and help texts.
COMMS_SYNTAX = "continuous, periodic:HZ, time or state"


class CommsSetting(NamedTuple):
    """A parsed communication mode: its short name and its rate (Hz; 0.0 unless periodic)."""

    mode: str
    rate_hz: float

    @property
    def mode_id(self) -> int:
        """The MEDUSA_COMMS_MODE value (param3 of MAV_CMD_MEDUSA_COOP_START)."""
        return COMMS_MODE_IDS[self.mode]


def parse_comms(text: str) -> CommsSetting:
    """'state' -> ('state', 0.0); 'periodic:2' -> ('periodic', 2.0). ValueError otherwise."""
    mode, separator, rate = str(text).partition(RATE_SEPARATOR)
    if mode not in COMMS_MODE_IDS:
        raise ValueError(f"comms must be one of {COMMS_SYNTAX}; got {text!r}")
    if mode != RATED_MODE:
        if separator:
            raise ValueError(f"only periodic comms takes a rate; got {text!r}")
        return CommsSetting(mode, 0.0)
    try:
        rate_hz = float(rate)
    except ValueError:
        raise ValueError(f"periodic comms needs a rate, e.g. periodic:0.25; got {text!r}") from None
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ValueError(f"periodic rate must be a positive number of Hz, got {rate!r}")
    return CommsSetting(mode, rate_hz)

