"""Vehicle side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

A pure state machine: :meth:`MissionServer.handle` takes one received MAVLink message and the
simulated time and returns the replies; :meth:`MissionServer.poll` returns the re-requests
and give-ups that are due at the simulated time.  No sockets, no clock, no IO.

Reads: MISSION_COUNT, MISSION_ITEM_INT, MISSION_ITEM (legacy, float lat/lon),
MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_REQUEST (legacy), MISSION_ACK,
MISSION_CLEAR_ALL, MISSION_SET_CURRENT.  Every other message is ignored.
Writes (returned, not sent): MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ITEM, MISSION_COUNT,
MISSION_ACK, MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT; replies of a transaction are
addressed to the system/component that started it.

Parameters: MAX_MISSION_ITEMS, MAX_MISSION_RANGE_M, RETRY_TIMEOUT_S, MAX_RETRIES (constructor
arguments override the first and the last two); the wire scale DEG_E7_PER_DEG.

Behaviour and the decisions behind it:

* Addressing.  Writes (COUNT, ITEM(_INT), CLEAR_ALL, SET_CURRENT) must name our system id;
  reads (REQUEST_LIST, REQUEST(_INT)) and the GCS's MISSION_ACK may also be broadcast
  (target_system 0).  target_component must be ours or 0 (MAV_COMP_ID_ALL).
* One transaction (upload or download) at a time, as in PX4.  While one runs, a transaction
  message from another system/component gets MISSION_ACK MAV_MISSION_DENIED; a new
  MISSION_COUNT, MISSION_REQUEST_LIST or MISSION_CLEAR_ALL from the same partner supersedes
  the running one (it evidently gave up on it).
* Upload: MISSION_COUNT -> MISSION_REQUEST_INT 0..n-1 -> MISSION_ACK.  Items are requested with
  MISSION_REQUEST_INT even when the GCS answers with legacy MISSION_ITEM (PX4 does the same; the
  spec asks implementations to accept both).  Each item is checked as it arrives; the first bad
  one ends the upload with its MAV_MISSION_RESULT code (and a STATUSTEXT saying why).  After
  the last item ``validate(items)`` runs; an error string gives MAV_MISSION_ERROR.  Only an
  accepted upload replaces :attr:`items` (the spec's "robust update"); every failure keeps the
  old mission.  count 0 clears; count > max_items gives MAV_MISSION_NO_SPACE.
* Item sequence.  A re-sent item already received is ignored (the request for the next one
  is already out, and the timer re-requests it if that was lost).  An item ahead of the
  expected one is dropped and the expected item re-requested, as the spec says
  (out-of-sequence is recoverable); this counts as a retry, so a GCS that keeps sending the
  wrong item ends with MAV_MISSION_INVALID_SEQUENCE.
* Timeouts (simulated time): a request unanswered for ``retry_timeout_s`` is re-sent, at most
  ``max_retries`` times; then the upload ends with MAV_MISSION_OPERATION_CANCELLED.  If the
  final ACK of an upload is lost and the GCS re-sends the item it answered, the same ACK is
  sent again, so a finished upload is never reported as failed.  A stray item with no upload
  running gets MAV_MISSION_ERROR ("not accepting mission commands now").
* A MISSION_ACK from the uploading GCS (it cancelled) ends the upload, old mission kept.
* Download: MISSION_REQUEST_LIST -> MISSION_COUNT, resent while no request arrives within the
  timeout (up to max_retries).  MISSION_REQUEST_INT is answered with MISSION_ITEM_INT and legacy
  MISSION_REQUEST with MISSION_ITEM: the spec now recommends MISSION_ITEM_INT for both, but a GCS
  that asks in the legacy form may only decode the legacy item, so the form is mirrored.
  Requests may come in any order (MAVProxy asks for several at once).  The GCS's MISSION_ACK
  ends the download; after ``max_retries + 1`` timeouts of silence it is dropped (with
  MAV_MISSION_OPERATION_CANCELLED unless the last item had been sent).  A request from the
  partner while idle is served too and reopens the download (e.g. after our timer ran out).
* Mission types.  Only MAV_MISSION_TYPE_MISSION is stored.  Geofence and rally plans are
  presented as always empty: a download answers count 0 (as PX4 does for rally points, so
  GCSs that fetch every plan type on connect see no error), a clear or a count-0 upload is
  accepted, an upload of any FENCE/RALLY item gets MAV_MISSION_UNSUPPORTED.  Any other type
  (e.g. MAV_MISSION_TYPE_ALL outside a clear) gets MAV_MISSION_UNSUPPORTED.
* Items (messages.wpl.MissionItem, x/y in DEGREES, seq 0 = home as MAVProxy and
  ArduPilot send it): MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL, _GLOBAL_RELATIVE_ALT and their
  _INT variants (param3 = turn radius, >= 0 and finite, else MAV_MISSION_INVALID_PARAM3);
  MAV_CMD_DO_CHANGE_SPEED in those frames or MAV_FRAME_MISSION (param2 = speed m/s, > 0, or -1
  "no change" / -2 "default", else MAV_MISSION_INVALID_PARAM2).  Other commands give
  MAV_MISSION_UNSUPPORTED, other frames MAV_MISSION_UNSUPPORTED_FRAME, current/autocontinue
  other than 0/1 MAV_MISSION_INVALID.  Latitude (longitude) non-finite or beyond +-90 (+-180)
  deg gives MAV_MISSION_INVALID_PARAM5_X (..._PARAM6_Y); so does a waypoint farther than
  MAX_MISSION_RANGE_M from the origin, blamed on x if the latitude alone is too far, else on y.
  The home item gets only the command/frame/coordinate validity checks: its position is not
  on the path (mission_from_items ignores it) and GCSs without a fix send (0, 0).
* Wire encoding: for a command that has a location (the dialect's MAV_CMD metadata, as
  MAVProxy decides it) MISSION_ITEM_INT x/y are degE7 and are converted exactly (x = x_e7 /
  1e7 on upload, round(x * 1e7) on download, which gives the same integer back); otherwise x/y
  are sent as-is.  Downloads return the items exactly as uploaded, ``current`` flag included
  (the live current item is MISSION_CURRENT's job), so WPL -> upload -> download is lossless
  for values a float32 field can hold.
* MISSION_CURRENT: seq, and where the dialect has them total (items excluding home, as
  common.xml defines it: on the last item seq == total; UINT16_MAX with no mission),
  mission_state (:attr:`mission_state`) and mission_mode (:attr:`mission_mode`, 0 = unknown
  until the vehicle sets it).  MISSION_SET_CURRENT in range -> MISSION_CURRENT; out of range ->
  STATUSTEXT, nothing changes.  :meth:`set_current` serves MAV_CMD_DO_SET_MISSION_CURRENT.
* Bad input never raises out of :meth:`handle`/:meth:`poll`; it gets the protocol's error
  answer (or is ignored) and the state stays as it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from messages.dialect import MAVLINK_ID_MAX, MAVLINK_ID_MIN, SOURCE_SYSTEM_MIN, load
from messages.geodesy import GeodeticOrigin
from messages.units import DEG_E7_PER_DEG  # MISSION_ITEM_INT carries degrees * 1e7
from messages.wpl import MissionItem

mav = load()

#: MISSION_CURRENT's fields we fill, in the order of common.xml (a dialect may lack the later
#: ones, never an earlier one: fields are only ever added at the end).
_CURRENT_FIELDS = ("seq", "total", "mission_state", "mission_mode")
_CURRENT_DIALECT_FIELDS = tuple(mav.MAVLink_mission_current_message.fieldnames)
_CURRENT_FIELD_COUNT = sum(name in _CURRENT_DIALECT_FIELDS for name in _CURRENT_FIELDS)
if _CURRENT_DIALECT_FIELDS[:_CURRENT_FIELD_COUNT] != _CURRENT_FIELDS[:_CURRENT_FIELD_COUNT]:
    raise ImportError("the dialect's MISSION_CURRENT fields are not in common.xml's order")

#: Largest mission accepted (home included); a lawnmower survey needs a few dozen items.
MAX_MISSION_ITEMS = 1000
#: Waypoints farther than this from the origin are refused: the vehicle's local frame and
#: its battery are good for a harbour-sized area, and a typo in a coordinate lands far away.
MAX_MISSION_RANGE_M = 20_000.0
#: Time without the expected answer after which a request is re-sent (spec default 1500 ms).
RETRY_TIMEOUT_S = 1.5
#: Re-sends before a transaction is given up (spec maximum 5).
MAX_RETRIES = 5
_MAX_ABS_LAT_DEG = 90.0
_MAX_ABS_LON_DEG = 180.0
_INT32_MIN = -(2 ** 31)
_INT32_MAX = 2 ** 31 - 1
_UINT16_MAX = 2 ** 16 - 1
#: common.xml: MISSION_CURRENT.total is UINT16_MAX when there is no mission.
MISSION_TOTAL_NO_MISSION = _UINT16_MAX
#: common.xml: MISSION_CURRENT.mission_mode 0 = unknown (1 in mission mode, 2 suspended).
MISSION_MODE_UNKNOWN = 0
#: STATUSTEXT.text is char[50].
STATUSTEXT_MAX_CHARS = 50

_SPEED_NO_CHANGE = -1.0
_SPEED_DEFAULT = -2.0

_GLOBAL_FRAMES = frozenset((
    mav.MAV_FRAME_GLOBAL,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
))
#: Supported commands and the frames each may use.
_COMMAND_FRAMES = {
    mav.MAV_CMD_NAV_WAYPOINT: _GLOBAL_FRAMES,
    mav.MAV_CMD_DO_CHANGE_SPEED: _GLOBAL_FRAMES | {mav.MAV_FRAME_MISSION},
}
#: Plan types we do not store but present as empty (see module docstring).
_EMPTY_PLAN_TYPES = frozenset((mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY))
_CLEARABLE_TYPES = frozenset((mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_ALL))

Partner = tuple[int, int]
MissionMessage = Any  # a generated MAVLink_*_message of the dialect
Validator = Callable[[list[MissionItem]], "str | None"]


def _has_location(command: int) -> bool:
    """Whether MISSION_ITEM_INT x/y of this command are degE7 coordinates (dialect metadata)."""
    entry = mav.enums["MAV_CMD"].get(command)
    return bool(getattr(entry, "has_location", False))


def _to_int32(value: float) -> int:
    """Nearest int32 of a non-positional x/y (a legacy float upload may hold NaN or huge)."""
    if not math.isfinite(value):
        return 0
    return max(_INT32_MIN, min(_INT32_MAX, round(value)))


class _ItemError(Exception):
    """An uploaded item was refused with ``result`` (a MAV_MISSION_RESULT)."""

    def __init__(self, result: int, text: str) -> None:
        super().__init__(text)
        self.result = result
        self.text = text


@dataclass
class _Upload:
    partner: Partner
    count: int
    deadline_s: float
    items: list[MissionItem] = field(default_factory=list)
    retries: int = 0


@dataclass
class _Download:
    partner: Partner
    count: int
    deadline_s: float
    requested: bool = False
    last_sent: bool = False
    retries: int = 0


@dataclass(frozen=True)
class _FinalAck:
    """The ACK that ended an upload at an item, repeated if the GCS re-sends that item."""

    partner: Partner
    seq: int
    result: int


class MissionServer:
    """The vehicle's mission store and its MAVLink mission protocol (see module docstring)."""

    def __init__(self, system_id: int, component_id: int, origin: GeodeticOrigin,
                 validate: Validator, max_items: int = MAX_MISSION_ITEMS,
                 retry_timeout_s: float = RETRY_TIMEOUT_S, max_retries: int = MAX_RETRIES) -> None:
        for name, value, lowest, highest in (
                ("system_id", system_id, SOURCE_SYSTEM_MIN, MAVLINK_ID_MAX),
                ("component_id", component_id, MAVLINK_ID_MIN, MAVLINK_ID_MAX),
                ("max_items", max_items, 1, _UINT16_MAX),
                ("max_retries", max_retries, 0, _UINT16_MAX)):
            if isinstance(value, bool) or not isinstance(value, int) \
                    or not lowest <= value <= highest:
                raise ValueError(f"{name} must be an int in {lowest}..{highest}, got {value!r}")
        if not (math.isfinite(retry_timeout_s) and retry_timeout_s > 0.0):
            raise ValueError(f"retry_timeout_s must be > 0 s, got {retry_timeout_s!r}")
        self.system_id = system_id
        self.component_id = component_id
        self.origin = origin
        self.validate = validate
        self.max_items = max_items
        self.retry_timeout_s = float(retry_timeout_s)
        self.max_retries = max_retries
        #: The accepted mission, seq 0 = home.
        self.items: list[MissionItem] = []
        self.current_seq = 0
        #: Incremented by every accepted write of the mission (upload or clear).
        self.generation = 0
        #: MISSION_STATE reported in MISSION_CURRENT; the vehicle may set it (e.g. ACTIVE).
        self.mission_state = mav.MISSION_STATE_NO_MISSION
        #: MISSION_CURRENT.mission_mode; the vehicle sets it when it knows its mode.
        self.mission_mode = MISSION_MODE_UNKNOWN
        self._tx: _Upload | _Download | None = None
        self._final_ack: _FinalAck | None = None
        self._handlers: dict[str, tuple[bool, Callable[[Any, Partner, float], list]]] = {
            # type: (broadcast target_system accepted, handler)
            "MISSION_COUNT": (False, self._on_count),
            "MISSION_ITEM_INT": (False, self._on_item),
            "MISSION_ITEM": (False, self._on_item),
            "MISSION_REQUEST_LIST": (True, self._on_request_list),
            "MISSION_REQUEST_INT": (True, self._on_request),
            "MISSION_REQUEST": (True, self._on_request),
            "MISSION_ACK": (True, self._on_ack),
            "MISSION_CLEAR_ALL": (False, self._on_clear_all),
            "MISSION_SET_CURRENT": (False, self._on_set_current),
        }

    # ------------------------------------------------------------------ public API
    def handle(self, msg: Any, now_s: float) -> list[MissionMessage]:
        """Replies to one received message (empty if it is not ours or needs none)."""
        entry = self._handlers.get(msg.get_type())
        if entry is None:
            return []
        broadcast_ok, handler = entry
        target_system = getattr(msg, "target_system", None)
        target_component = getattr(msg, "target_component", None)
        if not (target_system == self.system_id or (broadcast_ok and target_system == 0)):
            return []
        if target_component not in (mav.MAV_COMP_ID_ALL, self.component_id):
            return []
        return handler(msg, (msg.get_srcSystem(), msg.get_srcComponent()), now_s)

    def poll(self, now_s: float) -> list[MissionMessage]:
        """Re-sends and give-ups due at ``now_s``."""
        tx = self._tx
        # "not >=" so that a NaN time never fires a timer.
        if tx is None or not now_s >= tx.deadline_s:
            return []
        if tx.retries >= self.max_retries:
            self._tx = None
            if isinstance(tx, _Upload):
                return [self._ack(tx.partner, mav.MAV_MISSION_OPERATION_CANCELLED)]
            if tx.last_sent:
                return []
            return [self._ack(tx.partner, mav.MAV_MISSION_OPERATION_CANCELLED)]
        tx.retries += 1
        tx.deadline_s = now_s + self.retry_timeout_s
        if isinstance(tx, _Upload):
            return [self._request(tx.partner, len(tx.items))]
        if not tx.requested:
            return [self._count(tx.partner, tx.count, mav.MAV_MISSION_TYPE_MISSION)]
        return []  # the GCS drives a started download; we only wait for it

    def load(self, items: list[MissionItem]) -> None:
        """Install a mission that did not come over MAVLink (a file given at boot).

        Raises ValueError with the vehicle's reason if ``validate`` refuses it.
        """
        error = self.validate(list(items))
        if error is not None:
            raise ValueError(error)
        self._write_mission(list(items))

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item if it is in the mission; False (no change) if not."""
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < len(self.items):
            return False
        self.current_seq = seq
        return True

    def reached(self, seq: int) -> list[MissionMessage]:
        """MISSION_ITEM_REACHED and the new MISSION_CURRENT for the item just reached.

        The next item becomes current; reaching the last one completes the mission.
        An out-of-range ``seq`` changes nothing and returns [].
        """
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < len(self.items):
            return []
        last = len(self.items) - 1
        self.current_seq = min(seq + 1, last)
        self.mission_state = mav.MISSION_STATE_COMPLETE if seq == last else mav.MISSION_STATE_ACTIVE
        return [mav.MAVLink_mission_item_reached_message(seq), self.current_message()]

    def current_message(self) -> MissionMessage:
        """MISSION_CURRENT for the present state, with the fields this dialect has."""
        return mav.MAVLink_mission_current_message(*self.current_fields())

    def current_fields(self) -> tuple[int, ...]:
        """MISSION_CURRENT's field values for the present state (the message's arguments)."""
        total = len(self.items) - 1 if self.items else MISSION_TOTAL_NO_MISSION
        return (self.current_seq, total, self.mission_state, self.mission_mode)[:_CURRENT_FIELD_COUNT]

    # ------------------------------------------------------------------ builders
    def _ack(self, partner: Partner, result: int,
             mission_type: int = mav.MAV_MISSION_TYPE_MISSION) -> MissionMessage:
        return mav.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type)

    def _request(self, partner: Partner, seq: int) -> MissionMessage:
        return mav.MAVLink_mission_request_int_message(
            partner[0], partner[1], seq, mav.MAV_MISSION_TYPE_MISSION)

    def _count(self, partner: Partner, count: int, mission_type: int) -> MissionMessage:
        return mav.MAVLink_mission_count_message(partner[0], partner[1], count, mission_type)

    @staticmethod
    def _statustext(severity: int, text: str) -> MissionMessage:
        raw = text.encode("ascii", errors="replace")[:STATUSTEXT_MAX_CHARS]
        return mav.MAVLink_statustext_message(severity, raw)

    def _item_message(self, partner: Partner, item: MissionItem, as_int: bool) -> MissionMessage:
        if as_int:
            cls = mav.MAVLink_mission_item_int_message
            if _has_location(item.command):
                x, y = round(item.x * DEG_E7_PER_DEG), round(item.y * DEG_E7_PER_DEG)
            else:
                x, y = _to_int32(item.x), _to_int32(item.y)
        else:
            cls = mav.MAVLink_mission_item_message
            x, y = item.x, item.y
        return cls(partner[0], partner[1], item.seq, item.frame, item.command, item.current,
                   item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                   x, y, item.z, mav.MAV_MISSION_TYPE_MISSION)

    # ------------------------------------------------------------------ helpers
    def _busy_with_other(self, partner: Partner) -> bool:
        return self._tx is not None and self._tx.partner != partner

    def _write_mission(self, items: list[MissionItem]) -> None:
        self.items = items
        self.current_seq = 0
        self.generation += 1
        self.mission_state = (mav.MISSION_STATE_NOT_STARTED if items
                              else mav.MISSION_STATE_NO_MISSION)

    def _range_m(self, lat_deg: float, lon_deg: float) -> float:
        try:
            north_m, east_m = self.origin.to_local_ne(lat_deg, lon_deg)
        except ValueError:  # beyond the local frame altogether
            return math.inf
        return math.hypot(north_m, east_m)

    def _item_from_message(self, msg: Any) -> MissionItem:
        """The MissionItem carried by an in-sequence item message; _ItemError if refused."""
        seq = msg.seq
        if msg.mission_type != mav.MAV_MISSION_TYPE_MISSION:
            raise _ItemError(mav.MAV_MISSION_UNSUPPORTED,
                             f"item {seq}: mission type {msg.mission_type} unsupported")
        frames = _COMMAND_FRAMES.get(msg.command)
        if frames is None:
            raise _ItemError(mav.MAV_MISSION_UNSUPPORTED,
                             f"item {seq}: command {msg.command} unsupported")
        if msg.frame not in frames:
            raise _ItemError(mav.MAV_MISSION_UNSUPPORTED_FRAME,
                             f"item {seq}: frame {msg.frame} unsupported")
        if msg.current not in (0, 1) or msg.autocontinue not in (0, 1):
            raise _ItemError(mav.MAV_MISSION_INVALID,
                             f"item {seq}: current/autocontinue not 0/1")
        if msg.get_type() == "MISSION_ITEM_INT" and _has_location(msg.command):
            x, y = msg.x / DEG_E7_PER_DEG, msg.y / DEG_E7_PER_DEG
        else:
            x, y = float(msg.x), float(msg.y)
        is_home = seq == 0
        if msg.command == mav.MAV_CMD_NAV_WAYPOINT:
            self._check_position(seq, x, y, check_range=not is_home)
            radius = msg.param3
            if not is_home and not (math.isfinite(radius) and radius >= 0.0):
                raise _ItemError(mav.MAV_MISSION_INVALID_PARAM3,
                                 f"item {seq}: turn radius {radius} m invalid")
        elif msg.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            speed = msg.param2
            if speed not in (_SPEED_NO_CHANGE, _SPEED_DEFAULT) and not (
                    math.isfinite(speed) and speed > 0.0):
                raise _ItemError(mav.MAV_MISSION_INVALID_PARAM2,
                                 f"item {seq}: speed {speed} m/s invalid")
        return MissionItem(seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                           float(msg.param1), float(msg.param2), float(msg.param3),
                           float(msg.param4), x, y, float(msg.z))

    def _check_position(self, seq: int, lat_deg: float, lon_deg: float, check_range: bool) -> None:
        if not (math.isfinite(lat_deg) and abs(lat_deg) <= _MAX_ABS_LAT_DEG):
            raise _ItemError(mav.MAV_MISSION_INVALID_PARAM5_X, f"item {seq}: latitude invalid")
        if not (math.isfinite(lon_deg) and abs(lon_deg) <= _MAX_ABS_LON_DEG):
            raise _ItemError(mav.MAV_MISSION_INVALID_PARAM6_Y, f"item {seq}: longitude invalid")
        if not check_range:
            return
        # Blame the latitude if it alone is too far, else the longitude.
        if self._range_m(lat_deg, self.origin.lon_deg) > MAX_MISSION_RANGE_M:
            raise _ItemError(mav.MAV_MISSION_INVALID_PARAM5_X,
                             f"item {seq}: latitude beyond {MAX_MISSION_RANGE_M:.0f} m")
        if self._range_m(lat_deg, lon_deg) > MAX_MISSION_RANGE_M:
            raise _ItemError(mav.MAV_MISSION_INVALID_PARAM6_Y,
                             f"item {seq}: longitude beyond {MAX_MISSION_RANGE_M:.0f} m")

    # ------------------------------------------------------------------ upload
    def _on_count(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        mission_type = msg.mission_type
        if self._busy_with_other(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mission_type)]
        self._tx = None  # a new upload from the same partner restarts/supersedes
        self._final_ack = None
        if mission_type in _EMPTY_PLAN_TYPES:
            result = mav.MAV_MISSION_ACCEPTED if msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED
            return [self._ack(partner, result, mission_type)]
        if mission_type != mav.MAV_MISSION_TYPE_MISSION:
            return [self._ack(partner, mav.MAV_MISSION_UNSUPPORTED, mission_type)]
        if msg.count == 0:  # the spec: an empty upload is a clear
            self._write_mission([])
            return [self._ack(partner, mav.MAV_MISSION_ACCEPTED)]
        if msg.count > self.max_items:
            return [self._ack(partner, mav.MAV_MISSION_NO_SPACE)]
        self._tx = _Upload(partner, msg.count, now_s + self.retry_timeout_s)
        return [self._request(partner, 0)]

    def _end_upload(self, partner: Partner, seq: int, result: int) -> MissionMessage:
        self._tx = None
        self._final_ack = _FinalAck(partner, seq, result)
        return self._ack(partner, result)

    def _on_item(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        tx = self._tx
        if self._busy_with_other(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, msg.mission_type)]
        if not isinstance(tx, _Upload):
            last = self._final_ack
            if last is not None and last.partner == partner and last.seq == msg.seq:
                return [self._ack(partner, last.result)]  # our final ACK was lost
            return [self._ack(partner, mav.MAV_MISSION_ERROR, msg.mission_type)]
        expected = len(tx.items)
        if msg.seq < expected:
            return []  # duplicate of an item already stored
        if msg.seq > expected:
            # The spec: drop it and re-request the expected item (recoverable), a bounded
            # number of times.
            if tx.retries >= self.max_retries:
                return [self._end_upload(partner, msg.seq, mav.MAV_MISSION_INVALID_SEQUENCE)]
            tx.retries += 1
            tx.deadline_s = now_s + self.retry_timeout_s
            return [self._request(partner, expected)]
        try:
            item = self._item_from_message(msg)
        except _ItemError as err:
            return [self._statustext(mav.MAV_SEVERITY_ERROR, err.text),
                    self._end_upload(partner, msg.seq, err.result)]
        tx.items.append(item)
        tx.retries = 0
        if len(tx.items) < tx.count:
            tx.deadline_s = now_s + self.retry_timeout_s
            return [self._request(partner, len(tx.items))]
        items = tx.items
        try:
            problem = self.validate(list(items))
        except Exception as exc:  # a validator bug must not take the link handler down
            problem = f"validation failed: {exc}"
        if problem:
            return [self._statustext(mav.MAV_SEVERITY_ERROR, f"Mission rejected: {problem}"),
                    self._end_upload(partner, msg.seq, mav.MAV_MISSION_ERROR)]
        self._write_mission(items)
        return [self._end_upload(partner, msg.seq, mav.MAV_MISSION_ACCEPTED)]

    # ------------------------------------------------------------------ download
    def _on_request_list(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        mission_type = msg.mission_type
        if self._busy_with_other(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mission_type)]
        if mission_type in _EMPTY_PLAN_TYPES:
            return [self._count(partner, 0, mission_type)]
        if mission_type != mav.MAV_MISSION_TYPE_MISSION:
            return [self._ack(partner, mav.MAV_MISSION_UNSUPPORTED, mission_type)]
        self._tx = None  # supersedes anything this partner had running
        count = len(self.items)
        if count:
            self._tx = _Download(partner, count, now_s + self.retry_timeout_s)
        return [self._count(partner, count, mission_type)]

    def _on_request(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        mission_type = msg.mission_type
        if self._busy_with_other(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mission_type)]
        tx = self._tx
        if mission_type == mav.MAV_MISSION_TYPE_MISSION:
            count = len(self.items)
        elif mission_type in _EMPTY_PLAN_TYPES:
            count = 0
        else:
            return [self._ack(partner, mav.MAV_MISSION_UNSUPPORTED, mission_type)]
        if not 0 <= msg.seq < count:
            if isinstance(tx, _Download):
                self._tx = None  # an error ends the operation
            return [self._ack(partner, mav.MAV_MISSION_INVALID_SEQUENCE, mission_type)]
        if isinstance(tx, _Upload):
            # The uploading GCS asked for an item: answer from the accepted mission, which
            # the upload has not touched; the upload carries on.
            return [self._item_message(partner, self.items[msg.seq],
                                       msg.get_type() == "MISSION_REQUEST_INT")]
        if tx is None:
            tx = self._tx = _Download(partner, len(self.items), now_s)
        tx.requested = True
        tx.retries = 0
        tx.deadline_s = now_s + self.retry_timeout_s
        if msg.seq == tx.count - 1:
            tx.last_sent = True
        return [self._item_message(partner, self.items[msg.seq],
                                   msg.get_type() == "MISSION_REQUEST_INT")]

    def _on_ack(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        tx = self._tx
        if tx is not None and tx.partner == partner \
                and msg.mission_type == mav.MAV_MISSION_TYPE_MISSION:
            # Ends a download (any result); during an upload the GCS cancelled it, and the
            # old mission stays.
            self._tx = None
        return []

    # ------------------------------------------------------------------ clear / current
    def _on_clear_all(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        mission_type = msg.mission_type
        if self._busy_with_other(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mission_type)]
        if mission_type in _EMPTY_PLAN_TYPES:
            return [self._ack(partner, mav.MAV_MISSION_ACCEPTED, mission_type)]
        if mission_type not in _CLEARABLE_TYPES:
            return [self._ack(partner, mav.MAV_MISSION_UNSUPPORTED, mission_type)]
        self._tx = None
        self._final_ack = None
        self._write_mission([])
        return [self._ack(partner, mav.MAV_MISSION_ACCEPTED, mission_type)]

    def _on_set_current(self, msg: Any, partner: Partner, now_s: float) -> list[MissionMessage]:
        if not self.set_current(msg.seq):
            return [self._statustext(
                mav.MAV_SEVERITY_WARNING,
                f"Set current {msg.seq}: not in mission of {len(self.items)} items")]
        return [self.current_message()]
