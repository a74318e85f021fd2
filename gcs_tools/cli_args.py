"""The ground tool's command-line vocabulary: argument types, the signing key, exit codes.

Reads:  the option strings; a signing-key file when --signing-key names one.
Writes: nothing.  Bad input raises argparse.ArgumentTypeError (argparse prints it) or
        UsageError (the CLI prints it and exits EXIT_BAD_INPUT).
Parameters: none; the constants below fix the formats (vehicle ids 1..255, 64 hex digits
        or 32 raw bytes for a signing key, the MEDUSA_COMMS_MODE names).
"""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from autopilot.mission.geo import GeodeticOrigin
from gcs_tools.client.core import PORT_MAX, SYSTEM_ID_MAX, SYSTEM_ID_MIN
from messages import dialect

mav = dialect.load()

PROG = "python -m gcs_tools.mission"
SIGNING_KEY_BYTES = 32
EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130
# Options whose value may start with '-' (a negative offset or latitude), which argparse
# would otherwise take for an option.
NEGATIVE_VALUE_OPTIONS = ("--offsets", "--origin")

COMMS_MODES = {
    "state": mav.MEDUSA_COMMS_MODE_STATE_TRIGGERED,
    "time": mav.MEDUSA_COMMS_MODE_TIME_TRIGGERED,
    "continuous": mav.MEDUSA_COMMS_MODE_CONTINUOUS,
    "periodic": mav.MEDUSA_COMMS_MODE_PERIODIC,
}


class UsageError(Exception):
    """Bad input from the user: a missing or malformed file, a bad option value."""


# --------------------------------------------------------------------------- argument parsing


def vehicle_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"unknown vehicle {text!r}: ids are integers {SYSTEM_ID_MIN}..{SYSTEM_ID_MAX}") from None
    if not SYSTEM_ID_MIN <= value <= SYSTEM_ID_MAX:
        raise argparse.ArgumentTypeError(f"unknown vehicle {value}: ids are {SYSTEM_ID_MIN}..{SYSTEM_ID_MAX}")
    return value


def vehicle_list(text: str) -> list[int]:
    ids = [vehicle_id(t.strip()) for t in text.split(",") if t.strip()]
    if not ids:
        raise argparse.ArgumentTypeError("expected vehicle ids like 1,2,3")
    if len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"vehicle ids repeat in {text!r}")
    return ids


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def non_negative(text: str) -> float:
    value = finite(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def positive(text: str) -> float:
    value = finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def float_list(text: str) -> list[float]:
    return [finite(t.strip()) for t in text.split(",") if t.strip()]


def origin(text: str) -> GeodeticOrigin:
    parts = float_list(text)
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}")
    try:
        return GeodeticOrigin(parts[0], parts[1])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def comms(text: str) -> tuple[int, float]:
    """'state' | 'time' | 'continuous' | 'periodic:HZ' -> (MEDUSA_COMMS_MODE, rate Hz)."""
    name, _, rate = text.partition(":")
    if name not in COMMS_MODES:
        raise argparse.ArgumentTypeError(f"--comms must be state, time, periodic:HZ or continuous, got {text!r}")
    if name == "periodic":
        if not rate:
            raise argparse.ArgumentTypeError("periodic comms need a rate: periodic:HZ")
        return COMMS_MODES[name], positive(rate)
    if rate:
        raise argparse.ArgumentTypeError(f"only periodic takes a rate, got {text!r}")
    return COMMS_MODES[name], 0.0


def source_system(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not SYSTEM_ID_MIN <= value <= SYSTEM_ID_MAX:
        raise argparse.ArgumentTypeError(f"source system must be {SYSTEM_ID_MIN}..{SYSTEM_ID_MAX}, got {value}")
    return value


def port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= PORT_MAX:
        raise argparse.ArgumentTypeError(f"port must be 0..{PORT_MAX}, got {value}")
    return value


def signing_key(text: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from 64 hex digits, or a file holding them (or 32 raw bytes)."""
    hex_key = re.compile(r"[0-9a-fA-F]{%d}" % (2 * SIGNING_KEY_BYTES))
    if hex_key.fullmatch(text.strip()):
        return bytes.fromhex(text.strip())
    try:
        data = Path(text).read_bytes()
    except OSError as exc:
        raise UsageError(f"--signing-key {text!r} is neither {2 * SIGNING_KEY_BYTES} hex digits "
                         f"nor a readable file ({exc.strerror})") from None
    if len(data) == SIGNING_KEY_BYTES:
        return data
    stripped = data.strip()
    if hex_key.fullmatch(stripped.decode("ascii", "replace")):
        return bytes.fromhex(stripped.decode("ascii"))
    raise UsageError(f"signing key file {text!r} must hold {2 * SIGNING_KEY_BYTES} hex digits "
                     f"or {SIGNING_KEY_BYTES} raw bytes")


def join_negative_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in NEGATIVE_VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out
