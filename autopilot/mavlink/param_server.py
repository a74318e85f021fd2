"""MAVLink parameter protocol server over the autopilot's ParamStore, plus QGC `.params` files.

Protocol: https://mavlink.io/en/services/parameter.html (PARAM_REQUEST_LIST,
PARAM_REQUEST_READ, PARAM_SET answered with PARAM_VALUE; refusals also get STATUSTEXT and,
since the dialect has it, PARAM_ERROR). A parameter declared ``reboot_required`` (task
rates, identities: read once at start) is stored and echoed like any other, and while its
stored value differs from the one the server started with, each accepted set also gets a
WARNING STATUSTEXT saying a reboot is needed, as ArduPilot and PX4 tell their ground stations.

Reads:  PARAM_* messages handed to ``ParamServer.handle``; the ParamStore's values and
        declarations; QGC parameter files (``load_qgc_param_file``).
Writes: reply messages returned to the caller (nothing is sent from here); the ParamStore
        (which persists its own `.param` file on every accepted set); QGC parameter files
        (``write_qgc_param_file``).
Parameters: ``stream_batch`` (PARAM_VALUE messages per ``poll`` while a list is streaming,
        default PARAM_STREAM_BATCH); the server's MAVLink system and component ids.

Encoding: integer parameters go out as MAV_PARAM_TYPE_INT32 whose float ``param_value`` is
the C cast of the integer (ArduPilot style, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST);
all others as MAV_PARAM_TYPE_REAL32. A PARAM_SET is read the same way whatever its
``param_type`` says: a bytewise-encoded integer arrives as a tiny non-integer float and is
refused, never misread.

Pure: no sockets, no clocks; every entry point takes the simulated time.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

from autopilot.params import PARAM_NAME_MAX_CHARS, ParamError, ParamStore
from messages.atomic_file import write_atomic
from messages.dialect import load
from messages.param_file import QgcParamRow, format_qgc_param_rows, read_qgc_param_file

mav = load()

# Capability bits of MAV_PROTOCOL_CAPABILITY this server implies, for AUTOPILOT_VERSION.
PARAM_PROTOCOL_CAPABILITIES = mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST

# PARAM_VALUE messages per poll() while a PARAM_REQUEST_LIST is being answered: at a 10 Hz
# poll this streams the whole table in well under a second without bursting a slow link.
PARAM_STREAM_BATCH = 5

PARAM_TYPE_INTEGER = mav.MAV_PARAM_TYPE_INT32
PARAM_TYPE_FLOAT = mav.MAV_PARAM_TYPE_REAL32

# PARAM_REQUEST_READ: this index means "look the parameter up by name".
PARAM_INDEX_BY_NAME = -1

# Width of the STATUSTEXT text field (char[50]); longer text would be cut by the packer.
STATUSTEXT_MAX_CHARS = 50

# MAVLink addresses: 0 is the broadcast system / MAV_COMP_ID_ALL.
BROADCAST_ID = 0
MAVLINK_ID_MAX = 255

# float32 keeps about 7 significant decimal digits and never needs more than 9 to round-trip.
_FLOAT32_MIN_DIGITS = 6
_FLOAT32_MAX_DIGITS = 9
_FLOAT32 = struct.Struct("<f")


def _float32_bits(value: float) -> bytes | None:
    try:
        return _FLOAT32.pack(value)
    except OverflowError:
        return None


def tidy_float32(value: float) -> float:
    """The shortest decimal that is the same float32 as ``value``.

    A GCS that sends 1.6 puts 1.60000002384 on the wire; storing the decimal the user typed
    keeps range checks at the declared limits and the `.param` file readable.
    """
    bits = _float32_bits(value)
    if bits is None or not math.isfinite(value):
        return value
    for digits in range(_FLOAT32_MIN_DIGITS, _FLOAT32_MAX_DIGITS + 1):
        candidate = float(f"{value:.{digits}g}")
        if _float32_bits(candidate) == bits:
            return candidate
    return value


def decode_param_id(raw: Any) -> str | None:
    """A parameter name from the wire (str or NUL-padded bytes); None if it cannot be a name."""
    if isinstance(raw, (bytes, bytearray)):
        try:
            raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii")
        except UnicodeDecodeError:
            return None
    if not isinstance(raw, str):
        return None
    name = raw.split("\x00", 1)[0]
    if not name or len(name) > PARAM_NAME_MAX_CHARS or not name.isascii() or not name.isprintable():
        return None
    return name


def reboot_notice(name: str) -> str:
    """The STATUSTEXT text that follows a set of a parameter read only at start."""
    return f"{name} set: reboot to apply"


def _statustext(text: str, severity: int = mav.MAV_SEVERITY_ERROR) -> Any:
    return mav.MAVLink_statustext_message(severity, text[:STATUSTEXT_MAX_CHARS].encode("ascii", "replace"))


def _check_id(label: str, value: int, lowest: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value <= MAVLINK_ID_MAX:
        raise ValueError(f"{label} must be an int in {lowest}..{MAVLINK_ID_MAX}, got {value!r}")


class ParamServer:
    """Answers the MAVLink parameter protocol for one component from a ParamStore.

    ``handle`` answers one message; ``poll`` streams the next batch of a requested list.
    ``on_change(name, value)`` is called after every accepted PARAM_SET with the stored value
    (it is vehicle code and must not raise). The values the reboot-required parameters have
    when the server is built are taken as the ones the running vehicle started with.
    """

    def __init__(self, store: ParamStore, system_id: int, component_id: int,
                 stream_batch: int = PARAM_STREAM_BATCH) -> None:
        _check_id("system_id", system_id, 1)
        _check_id("component_id", component_id, 1)
        if isinstance(stream_batch, bool) or not isinstance(stream_batch, int) or stream_batch < 1:
            raise ValueError(f"stream_batch must be a positive int, got {stream_batch!r}")
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self.stream_batch = stream_batch
        self.on_change: Callable[[str, float], None] | None = None
        self._names: list[str] = [p.name for p, _ in store]
        self._index: dict[str, int] = {name: i for i, name in enumerate(self._names)}
        self._stream_next: int | None = None  # next index to stream, None when no list is pending
        self._boot_values: dict[str, float] = {p.name: v for p, v in store if p.reboot_required}
        self._handlers: dict[str, Callable[[Any], list[Any]]] = {
            "PARAM_REQUEST_LIST": self._on_request_list,
            "PARAM_REQUEST_READ": self._on_request_read,
            "PARAM_SET": self._on_set,
        }

    @property
    def streaming(self) -> bool:
        return self._stream_next is not None

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        """Replies to ``msg`` (empty if it is not a parameter message for this component)."""
        handler = self._handlers.get(msg.get_type())
        if handler is None or not self._addressed_to_me(msg):
            return []
        return handler(msg)

    def poll(self, now_s: float) -> list[Any]:
        """The next batch of a PARAM_REQUEST_LIST answer (empty when none is pending)."""
        if self._stream_next is None:
            return []
        end = min(self._stream_next + self.stream_batch, len(self._names))
        out = [self.param_value(i) for i in range(self._stream_next, end)]
        self._stream_next = end if end < len(self._names) else None
        return out

    def param_value(self, index: int) -> Any:
        """PARAM_VALUE for the parameter at ``index`` with its current value."""
        name = self._names[index]
        value = self.store[name]
        integer = self.store.definition(name).integer
        # C cast: the integer's value as a float, not its bit pattern.
        wire_value = float(int(value)) if integer else value
        return mav.MAVLink_param_value_message(
            name.encode("ascii"), wire_value, PARAM_TYPE_INTEGER if integer else PARAM_TYPE_FLOAT,
            len(self._names), index)

    # --- handlers ---------------------------------------------------------------------

    def _addressed_to_me(self, msg: Any) -> bool:
        system = getattr(msg, "target_system", None)
        component = getattr(msg, "target_component", None)
        return system in (BROADCAST_ID, self.system_id) and component in (BROADCAST_ID, self.component_id)

    def _on_request_list(self, msg: Any) -> list[Any]:
        # A new request restarts the list: the requester wants all of it.
        self._stream_next = 0 if self._names else None
        return []

    def _on_request_read(self, msg: Any) -> list[Any]:
        index = getattr(msg, "param_index", None)
        if isinstance(index, bool) or not isinstance(index, int):
            return []
        if index == PARAM_INDEX_BY_NAME:
            name = decode_param_id(getattr(msg, "param_id", None))
            if name in self._index:
                return [self.param_value(self._index[name])]
            return self._refusal(msg, name or "?", index, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                                 f"no parameter {name or '(bad name)'}")
        if 0 <= index < len(self._names):
            return [self.param_value(index)]
        return self._refusal(msg, "", index, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                             f"no parameter index {index}")

    def _on_set(self, msg: Any) -> list[Any]:
        name = decode_param_id(getattr(msg, "param_id", None))
        if name not in self._index:
            return self._refusal(msg, name or "?", PARAM_INDEX_BY_NAME, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                                 f"no parameter {name or '(bad name)'}")
        index = self._index[name]
        raw = getattr(msg, "param_value", None)
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raw = math.nan
        try:
            stored = self.store.set(name, tidy_float32(float(raw)))
        except ParamError as exc:
            # The spec's refusal: PARAM_VALUE with the unchanged current value.
            return [self.param_value(index),
                    *self._refusal(msg, name, index, mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, str(exc))]
        except OSError as exc:
            # The value is live but the file write failed: say so, keep running.
            stored = self.store[name]
            replies = [self.param_value(index), _statustext(f"{name} not saved: {exc.strerror or exc}")]
        else:
            replies = [self.param_value(index)]
        if name in self._boot_values and stored != self._boot_values[name]:
            replies.append(_statustext(reboot_notice(name), mav.MAV_SEVERITY_WARNING))
        if self.on_change is not None:
            self.on_change(name, stored)
        return replies

    def _refusal(self, msg: Any, name: str, index: int, error: int, why: str) -> list[Any]:
        param_id = name.encode("ascii", "replace")[:PARAM_NAME_MAX_CHARS]
        return [
            _statustext(why),
            mav.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), param_id, index, error),
        ]


# --- QGC parameter files --------------------------------------------------------------
# The format (QGroundControl's "Save to file") is messages.param_file's; here, the store's rows.


def format_qgc_param_file(store: ParamStore, system_id: int, component_id: int) -> str:
    """The QGC parameter file of ``store``, as component ``component_id`` of vehicle ``system_id``."""
    rows = [QgcParamRow(system_id, component_id, p.name, value,
                        PARAM_TYPE_INTEGER if p.integer else PARAM_TYPE_FLOAT) for p, value in store]
    return format_qgc_param_rows(rows, system_id)


def write_qgc_param_file(store: ParamStore, path: Path, system_id: int, component_id: int) -> None:
    """Write ``store`` as a QGC parameter file (QGC "Load from file" and MAVProxy read it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, format_qgc_param_file(store, system_id, component_id))  # never a half-written file


def load_qgc_param_file(store: ParamStore, path: Path, system_id: int, component_id: int) -> list[str]:
    """Set ``store`` from the rows of a QGC file meant for this component.

    Returns one message per refused row (unknown name, out of range); rows for other
    vehicles or components are skipped. The store's own `.param` file is written once at the end.
    """
    refused: list[str] = []
    for row in read_qgc_param_file(path):
        if row.system_id != system_id or row.component_id != component_id:
            continue
        try:
            store.set(row.name, row.value, persist=False)
        except ParamError as exc:
            refused.append(str(exc))
    if store.path is not None:
        store.save(store.path)
    return refused
