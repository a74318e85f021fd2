"""The ground tool's command-line vocabulary: argument types, the signing key, exit codes.

Reads:  the option strings; a signing-key file when --signing-key names one.
Writes: nothing.  Bad input raises argparse.ArgumentTypeError (argparse prints it and exits
        EXIT_BAD_INPUT) or UsageError (the CLI prints it and exits EXIT_BAD_INPUT).
Parameters: none.  The formats are the stack's own, parsed where the vehicle parses them:
        system ids (messages.dialect), ports (messages.ports), the signing key
        (messages.signing_key: 64 hex digits, or a file of them or of the 32 raw bytes), the
        communication modes (messages.comms_modes) and the origin (messages.geodesy).
"""

from __future__ import annotations

import argparse
import math

from messages.comms_modes import CommsSetting, parse_comms
from messages.dialect import MAVLINK_ID_MAX, SOURCE_SYSTEM_MIN
from messages.geodesy import GeodeticOrigin
from messages.ports import PORT_MAX
from messages.signing_key import SigningKeyError, parse_signing_key

PROG = "python -m gcs_tools.mission"
EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130
# Options whose value may start with '-' (a negative offset or latitude), which argparse
# would otherwise take for an option.
NEGATIVE_VALUE_OPTIONS = ("--offsets", "--origin")


class UsageError(Exception):
    """Bad input from the user: a missing or malformed file, a bad option value."""


# --------------------------------------------------------------------------- argument parsing


def vehicle_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"unknown vehicle {text!r}: ids are integers {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}") from None
    if not SOURCE_SYSTEM_MIN <= value <= MAVLINK_ID_MAX:
        raise argparse.ArgumentTypeError(f"unknown vehicle {value}: ids are {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}")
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


def comms(text: str) -> CommsSetting:
    """'state' | 'time' | 'continuous' | 'periodic:HZ' -> the mode and its rate (Hz)."""
    try:
        return parse_comms(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def source_system(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not SOURCE_SYSTEM_MIN <= value <= MAVLINK_ID_MAX:
        raise argparse.ArgumentTypeError(f"source system must be {SOURCE_SYSTEM_MIN}..{MAVLINK_ID_MAX}, got {value}")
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
    """The 32-byte MAVLink 2 signing key: 64 hex digits, or a file holding them or the raw bytes."""
    try:
        return parse_signing_key(text)
    except SigningKeyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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
