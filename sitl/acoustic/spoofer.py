"""An attacker in the water: a modem that forges MEDUSA_COORD_STATE in a vehicle's name.

For tests and demonstrations of authenticated coordination (scenario table ``[[spoof]]``).
The attacker has a modem of its own, fixed at a point near the fleet, on the same medium as
the vehicles (sitl/acoustic/network.py adds it as an extra node): its frames take airtime,
propagate, collide and get lost like everyone else's. From ``from_s`` until ``to_s`` (both
included), every ``interval_s``, it hands its modem one forged frame: system id
``as_vehicle``, the autopilot's component id, the ``gamma`` it claims, and the current
simulated time as the sampling time (so that a receiver that compensates the delay believes
the forgery is fresh). It does not know the fleet's acoustic key, so its frames are unsigned.

Reads: the simulated time. Writes: forged frames for its modem (``due``).
Parameters: SpoofSpec (as_vehicle, from_s, to_s, gamma, interval_s, north_m, east_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from messages.dialect import load
from messages.units import US_PER_S

mav = load()

US_PER_MS = 1000
UINT32_MODULUS = 1 << 32
SYSTEM_ID_MIN, SYSTEM_ID_MAX = 1, 255
GAMMA_MIN, GAMMA_MAX = 0.0, 1.0


@dataclass(frozen=True)
class SpoofSpec:
    """One attacker of the scenario's ``[[spoof]]`` table."""

    as_vehicle: int                  # the system id it forges
    from_s: float                    # first forged frame (simulated s)
    to_s: float                      # no forged frame after this (simulated s)
    gamma: float                     # the normalised progress it claims, in [0, 1]
    interval_s: float                # between two forged frames
    # Where its modem is (local frame, m); None: where the fleet starts (the middle of the
    # vehicles' start positions), well within acoustic range for the whole survey.
    north_m: float | None = None
    east_m: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.as_vehicle, bool) or not isinstance(self.as_vehicle, int) \
                or not SYSTEM_ID_MIN <= self.as_vehicle <= SYSTEM_ID_MAX:
            raise ValueError(f"as_vehicle must be a vehicle id (an integer {SYSTEM_ID_MIN}..{SYSTEM_ID_MAX}), "
                             f"got {self.as_vehicle!r}")
        for name in ("from_s", "to_s", "gamma", "interval_s", "north_m", "east_m"):
            value = getattr(self, name)
            if value is None and name in ("north_m", "east_m"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.from_s < 0:
            raise ValueError(f"from_s must be a time >= 0 s, got {self.from_s!r}")
        if not self.to_s >= self.from_s:
            raise ValueError(f"to_s ({self.to_s!r} s) must not be before from_s ({self.from_s!r} s)")
        if not self.interval_s > 0:
            raise ValueError(f"interval_s must be a positive time, got {self.interval_s!r}")
        if not GAMMA_MIN <= self.gamma <= GAMMA_MAX:
            raise ValueError(f"gamma must be a normalised progress in [{GAMMA_MIN:g}, {GAMMA_MAX:g}], "
                             f"got {self.gamma!r}")


class Spoofer:
    """The forged-frame schedule of one ``SpoofSpec``."""

    def __init__(self, spec: SpoofSpec) -> None:
        self.spec = spec
        self._packer = mav.MAVLink(None, srcSystem=spec.as_vehicle, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._next = 0            # index of the next forged frame on the schedule
        self.forged = 0

    def _time_us(self, k: int) -> int:
        return round((self.spec.from_s + k * self.spec.interval_s) * US_PER_S)

    def due(self, t_us: int) -> list[bytes]:
        """The forged frames whose time has come by ``t_us`` (at most once each)."""
        frames = []
        end_us = round(self.spec.to_s * US_PER_S)
        while (at_us := self._time_us(self._next)) <= t_us and at_us <= end_us:
            time_boot_ms = (t_us // US_PER_MS) % UINT32_MODULUS
            msg = mav.MAVLink_medusa_coord_state_message(time_boot_ms, self.spec.gamma)
            frames.append(bytes(msg.pack(self._packer)))
            self._next += 1
            self.forged += 1
        return frames
