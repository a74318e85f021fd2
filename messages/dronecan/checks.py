"""Argument checks shared by the DroneCAN message constructors and the framing.

Reads and writes nothing; each function returns the checked value or raises ``ValueError``
with the field's name, so a caller's bad argument is rejected before anything is sent.
"""

from __future__ import annotations

import operator
import struct
from typing import Any

__all__ = ["FLOAT16_MAX", "check_int", "check_float16"]

#: Largest finite float16 (bit pattern 0x7BFF), in the unit of whatever field holds it.
FLOAT16_MAX: float = struct.unpack("<e", (0x7BFF).to_bytes(2, "little"))[0]


def check_int(name: str, value: Any, low: int, high: int) -> int:
    """``value`` as an int in [low, high]; bools and non-integers are refused."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        number = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not low <= number <= high:
        raise ValueError(f"{name} = {number} outside [{low}, {high}]")
    return number


def check_float16(name: str, value: Any, allow_nan: bool = True) -> float:
    """``value`` as a float that fits a float16 field; NaN (DroneCAN's "unknown") if allowed."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if x != x:
        if allow_nan:
            return x
        raise ValueError(f"{name} must be a number, got NaN")
    if not -FLOAT16_MAX <= x <= FLOAT16_MAX:
        raise ValueError(f"{name} = {x} does not fit a float16 (|x| <= {FLOAT16_MAX})")
    return x
