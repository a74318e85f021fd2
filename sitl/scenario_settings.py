"""``NAME=VALUE`` settings on top of a scenario file, for the command line and for sweeps.

    python -m sitl.fleet --set lawnmower.legs=2 --set ETC_THETA=0.5 --set current.north_m_s=0.05

A NAME is one of:

- a top-level scenario key (``duration_s``, ``formation_spacing_m``, ``comms``...);
- ``TABLE.KEY`` for a key of one of the scenario's tables (``lawnmower.legs``,
  ``acoustic.extra_loss``, ``modem.bit_rate_bps``...);
- an autopilot parameter by its name (``ETC_THETA``), which lands in ``[autopilot_params]``.

A VALUE is read as a TOML value (``2``, ``0.5``, ``true``, ``"text"``, ``[-1.2, 0.0, 1.2]``);
anything that is not valid TOML is taken as a bare string (``comms=periodic:2``). The
settings become one more TOML layer, merged after the user's file, so they pass through
exactly the checks a key written in the file does, and count as set by the user.

Reads and writes nothing; parsing only.
"""

from __future__ import annotations

import tomllib
from dataclasses import fields
from typing import Any

from autopilot.params import PARAMETERS

#: Names that go to ``[autopilot_params]``: the autopilot's registry.
PARAM_NAMES = frozenset(p.name for p in PARAMETERS)
AUTOPILOT_PARAMS_TABLE = "autopilot_params"


class SettingError(ValueError):
    """A NAME=VALUE the scenario cannot take (the message says which part and why)."""


def parse_value(text: str) -> Any:
    """A TOML value, or the text itself when it is not one (a bare word such as ``state``)."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def split_values(text: str) -> list[str]:
    """``1,2,[3,4]`` -> ``["1", "2", "[3,4]"]``: commas inside brackets or quotes stay."""
    parts: list[str] = []
    depth = 0
    quote = ""
    current = ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(current)
            current = ""
            continue
        current += ch
    parts.append(current)
    if any(not p.strip() for p in parts):
        raise SettingError(f"empty value in {text!r}")
    return [p.strip() for p in parts]


def split_setting(text: str) -> tuple[str, str]:
    """``NAME=VALUE`` -> (NAME, VALUE text); SettingError without a name or an '='."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name or not value.strip():
        raise SettingError(f"expected NAME=VALUE, got {text!r}")
    return name, value.strip()


def settings_table(settings: dict[str, Any], scenario_cls: type, tables: dict[str, type]) -> dict[str, Any]:
    """The settings as a TOML-shaped table for the scenario loader. SettingError for a NAME
    that is no scenario key, table key or autopilot parameter (with what the names may be)."""
    top_keys = {f.name for f in fields(scenario_cls)}
    table: dict[str, Any] = {}
    for name, value in settings.items():
        head, dot, key = name.partition(".")
        if dot:
            if head not in tables:
                raise SettingError(f"{name}: no scenario table [{head}]; tables: {sorted(tables)}")
            known = {f.name for f in fields(tables[head])}
            if key not in known:
                raise SettingError(f"{name}: [{head}] has no key {key!r}; known: {sorted(known)}")
            table.setdefault(head, {})[key] = value
        elif name in PARAM_NAMES:
            table.setdefault(AUTOPILOT_PARAMS_TABLE, {})[name] = value
        elif name in top_keys and name not in tables:
            table[name] = value
        else:
            raise SettingError(f"{name}: not a scenario key (e.g. duration_s), a TABLE.KEY (e.g. "
                               f"lawnmower.legs) or an autopilot parameter (e.g. ETC_THETA)")
    return table
