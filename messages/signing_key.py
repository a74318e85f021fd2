"""The MAVLink 2 signing key as the vehicle and the ground tools accept it, parsed once.

Reads: the key file, when the text given is a path rather than the key itself.
Writes: nothing. Parameters: none; SIGNING_KEY_BYTES is MAVLink's key length.

One text form serves the autopilot's ``--signing-key``, the ground tool's ``--signing-key``
and the scenario's ``signing_key_hex``: 64 hex digits (either case, surrounding whitespace
ignored), or the path of a file that holds either those 64 hex digits (a trailing newline is
fine) or the 32 key bytes themselves. A text that is 64 hex digits is always read as the key,
never as a file name. Anything else is a ``SigningKeyError`` (a ValueError) that says what
was expected; the caller turns it into its own usage error.
"""

from __future__ import annotations

import string
from pathlib import Path

#: MAVLink 2 signing keys are 32 bytes (SHA-256 secret), written as 64 hex digits.
SIGNING_KEY_BYTES = 32
SIGNING_KEY_HEX_DIGITS = 2 * SIGNING_KEY_BYTES
_HEX_DIGITS = frozenset(string.hexdigits)


class SigningKeyError(ValueError):
    """The text is neither a signing key nor the path of a file that holds one."""


def _text(text: object) -> str:
    if not isinstance(text, str):
        raise SigningKeyError(f"a signing key is given as text, got {type(text).__name__}")
    return text


def _all_hex(text: str) -> bool:
    return all(c in _HEX_DIGITS for c in text)


def _is_hex_key(text: str) -> bool:
    return len(text) == SIGNING_KEY_HEX_DIGITS and _all_hex(text)


def _shown(text: str) -> str:
    # A run of hex digits is most likely a mistyped key: say how long it is, never echo it.
    return f"{len(text)} hex digits" if _all_hex(text) else repr(text)


def signing_key_from_hex(text: str) -> bytes:
    """The key written as 64 hex digits (no file lookup). SigningKeyError otherwise."""
    candidate = _text(text).strip()
    if not _is_hex_key(candidate):
        raise SigningKeyError(f"a signing key is {SIGNING_KEY_HEX_DIGITS} hex digits, got {_shown(candidate)}")
    return bytes.fromhex(candidate)


def parse_signing_key(text: str) -> bytes:
    """The 32-byte key from 64 hex digits, or from a file holding them or the 32 raw bytes."""
    candidate = _text(text).strip()
    if _is_hex_key(candidate):
        return bytes.fromhex(candidate)
    if not candidate:
        raise SigningKeyError(f"a signing key is {SIGNING_KEY_HEX_DIGITS} hex digits or a file, got nothing")
    try:
        data = Path(text).read_bytes()
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        reason = getattr(exc, "strerror", None) or str(exc)
        raise SigningKeyError(f"signing key {_shown(candidate)} is neither {SIGNING_KEY_HEX_DIGITS} hex digits "
                              f"nor a readable file ({reason})") from None
    if len(data) == SIGNING_KEY_BYTES:
        return data
    stripped = data.strip().decode("ascii", "replace")
    if _is_hex_key(stripped):
        return bytes.fromhex(stripped)
    raise SigningKeyError(f"signing key file {text!r} must hold {SIGNING_KEY_HEX_DIGITS} hex digits "
                          f"or {SIGNING_KEY_BYTES} raw bytes, it holds {len(data)} bytes")
