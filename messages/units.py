"""Unit conversion factors, declared once for the whole stack.

Reads and writes nothing; constants only. Time factors are integers so that the microsecond
clocks of the lockstep world, the scheduler and the devices stay in exact integer arithmetic
(``t_us = round(t_s * US_PER_S)``); the others are the factors that turn the unit after
``_PER_`` into the unit before it.
"""

from __future__ import annotations

#: Microseconds per second: the lockstep world and the autopilot count time in integer us.
US_PER_S = 1_000_000
#: Microseconds per millisecond (MAVLink ``time_boot_ms``).
US_PER_MS = 1_000
#: Milliseconds per second.
MS_PER_S = 1_000
#: Metres per kilometre (absorption and ranges quoted per km).
M_PER_KM = 1000.0
#: Hertz per kilohertz (acoustic frequencies are quoted in kHz).
HZ_PER_KHZ = 1000.0
#: Bits per byte (frame air time from a bit rate).
BITS_PER_BYTE = 8
#: MAVLink's integer latitude and longitude (``_INT`` messages, degE7) per degree.
DEG_E7_PER_DEG = 10_000_000
