"""The upload transaction of the MAVLink mission protocol, vehicle side
(https://mavlink.io/en/services/mission.html): how :class:`.MissionServer` takes a mission.

:class:`Uploader` changes the mission's items and judges changes (:meth:`~Uploader.allowed`,
:meth:`~Uploader.check`: the server's clear and start-up load use them too). It owns no
mission, socket or clock: its :class:`UploadHost` (the server) holds the items, sends, tells the
time, counts, tells the operator and stores. It answers what the server dispatches to it:
MISSION_COUNT n (n > ``max_items``: ACK NO_SPACE; ``allow_upload()`` false: ACK DENIED, its
reason in a STATUSTEXT; n = 0: cleared, ACK ACCEPTED; else items 0..n-1 uploaded),
MISSION_WRITE_PARTIAL_LIST (items start..end, -1: to the last, uploaded in place; a range not
within the mission: ACK ERROR), the items (MISSION_ITEM_INT; legacy MISSION_ITEM: x, y made
MISSION_ITEM_INT's ints), MISSION_ACK (an error type from the uploading peer cancels its upload:
the spec's GCS-side cancel). An upload is a transaction with one peer (system, component,
address): meanwhile another peer's MISSION_COUNT, partial write, clear, item or download gets ACK
DENIED (busy, as ArduPilot: :meth:`~Uploader.busy`); the same peer's MISSION_COUNT restarts it.

* Each item in sequence gets the next one requested (MISSION_REQUEST_INT; MISSION_REQUEST after
  a legacy item). Another seq: the expected one re-requested (``wrong_seq``); the previous one
  again (``duplicates``, no error): re-requested too, unless our request went out less than
  :data:`DUPLICATE_HOLDOFF_S` ago (the repeat answers an earlier re-request of ours; answering
  it would double every later item).
* No item :data:`REQUEST_TIMEOUT_S` after a request (:meth:`Uploader.update`): sent again,
  :data:`MAX_RETRIES` times; then ACK OPERATION_CANCELLED and a STATUSTEXT. Re-requests for
  wrong items do not move that deadline: no peer holds the transaction for more than 6 s
  without progress.
* A field beyond its wire type (a float beyond float32 or +-inf, NaN x / y in a legacy item)
  aborts the upload with that field's ACK (INVALID_PARAM1..7, INVALID, UNSUPPORTED_FRAME:
  :func:`parse_item`). NaN in param1..4 and z is kept: MAVLink's "unused / default"
  (QGroundControl's yaw); ``check_mission`` judges it. Each item's ``current`` is ignored.
* All in: ``allow_upload()`` again, ``check_mission(items)`` (refused: its result, and "mission
  item K: reason" in a STATUSTEXT), ``store.save`` (False: ACK ERROR); only then is the mission
  replaced (a whole upload: current 0, no resume pending), ACK ACCEPTED. A refusal leaves the
  mission as it was, in memory and on disk.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from ..mission import MissionItem
from .mavlink_codec import mavlink as M
from .mission_store import INT_RANGES, ITEM_FIELDS, as_float32, as_int, short_repr

__all__ = ["Uploader", "UploadHost", "parse_item", "scale", "REQUEST_TIMEOUT_S", "MAX_RETRIES",
           "DUPLICATE_HOLDOFF_S", "GLOBAL_FRAMES", "LOCAL_FRAMES"]

log = logging.getLogger(__name__)

#: an upload's request is sent again when no item came this long after it [s]
REQUEST_TIMEOUT_S = 1.0
#: a request is sent again at most this often before the upload is abandoned
MAX_RETRIES = 5
#: a repeat of the previous item this soon after our request is not answered [s]
DUPLICATE_HOLDOFF_S = 0.1

MISSION, ACCEPTED, ERROR = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_ERROR
DENIED, WARNING = M.MAV_MISSION_DENIED, M.MAV_SEVERITY_WARNING
#: frames whose x, y are latitude, longitude (MISSION_ITEM_INT: degrees * 1e7)
GLOBAL_FRAMES = frozenset((0, 3, 5, 6, 10, 11))  # GLOBAL(_INT), ..._RELATIVE_ALT, ..._TERRAIN
#: frames whose x, y are positions (MISSION_ITEM_INT: metres * 1e4): LOCAL_*, BODY_*
LOCAL_FRAMES = frozenset((1, 4, 7, 8, 9, 12, 20, 21))
_FLOAT_RESULTS = (("param1", M.MAV_MISSION_INVALID_PARAM1),
                  ("param2", M.MAV_MISSION_INVALID_PARAM2),
                  ("param3", M.MAV_MISSION_INVALID_PARAM3),
                  ("param4", M.MAV_MISSION_INVALID_PARAM4), ("z", M.MAV_MISSION_INVALID_PARAM7))

assert MissionItem._fields == ITEM_FIELDS  # the store's file holds exactly these


def scale(frame: int) -> float:
    """MISSION_ITEM_INT's x, y per MISSION_ITEM's x, y in ``frame``."""
    return 1e7 if frame in GLOBAL_FRAMES else 1e4 if frame in LOCAL_FRAMES else 1.0


def parse_item(m: Any, legacy: bool) -> tuple[MissionItem | None, int, str]:
    """The item a MISSION_ITEM_INT (``legacy``: MISSION_ITEM) carries, or None, the
    MAV_MISSION_RESULT and why (module docstring). Its ``current`` is 0."""
    got: dict[str, Any] = {}
    for name in ("seq", "frame", "command", "autocontinue", "mission_type"):
        got[name] = as_int(v := getattr(m, name, None), *INT_RANGES[name])
        if got[name] is None:
            result = (M.MAV_MISSION_UNSUPPORTED_FRAME if name == "frame"
                      else M.MAV_MISSION_INVALID)
            return None, result, f"{name} {short_repr(v)} is not a valid {name}"
    for name, result in _FLOAT_RESULTS:
        got[name] = as_float32(v := getattr(m, name, None))
        if got[name] is None:
            return None, result, f"{name} {short_repr(v)} is not a float32 (nor NaN)"
    for name, result in (("x", M.MAV_MISSION_INVALID_PARAM5_X),
                         ("y", M.MAV_MISSION_INVALID_PARAM6_Y)):
        v = getattr(m, name, None)
        if legacy:
            f = as_float32(v)
            f = math.nan if f is None else f * scale(got["frame"])
            got[name] = as_int(round(f), *INT_RANGES[name]) if math.isfinite(f) else None
        else:
            got[name] = as_int(v, *INT_RANGES[name])
        if got[name] is None:
            return None, result, f"{name} {short_repr(v)} does not fit MISSION_ITEM_INT"
    return MissionItem(**got, current=0), ACCEPTED, ""


class UploadHost(Protocol):
    """What an :class:`Uploader` uses of its server (:class:`.MissionServer`): the held mission
    (read only), the injected callables, and the server's means of answering and storing."""

    max_items: int
    items: tuple[MissionItem, ...]
    current: int
    resume_pending: bool
    version: int
    _now: Callable[[], float]
    _send: Callable[[Any, list], None]
    _allow_upload: Callable[[], tuple[bool, str]]
    _check_mission: Callable[[list], tuple[int, str, int]]

    def _count(self, name: str) -> None: ...
    def _internal_error(self, where: str) -> None: ...
    def _ack(self, src: tuple[int, int], addr: Any, result: int, mtype: int) -> None: ...
    def _say(self, severity: int, text: str, key: str | None = None) -> None: ...
    def _clear(self, src: tuple[int, int], addr: Any, mtype: int) -> None: ...
    def _save(self, items: Sequence[MissionItem], current: int, resume: bool) -> bool: ...
    def _hold(self, items: Sequence[MissionItem], current: int, resume: bool) -> None: ...


@dataclass(slots=True)
class _Upload:
    """An upload under way: items ``first``..``last`` from ``peer`` (system, component, addr)."""

    peer: tuple[int, int, Any]
    first: int
    last: int
    partial: bool
    t_request: float  # the expected seq's request for progress or a timeout [s]
    t_sent: float  # its last request for any reason [s]
    expected: int = 0
    retries: int = 0
    legacy: bool = False  # the peer sends MISSION_ITEM: MISSION_REQUEST it is
    items: list[MissionItem] = field(default_factory=list)


class Uploader:
    """``host``'s upload transaction (module docstring). The ``on_*`` handlers take what
    :meth:`.MissionServer.handle` dispatches: ``(msg, addr, (system, component), mission_type)``;
    :meth:`update` is the transaction's clock. Exceptions are left to the server's handlers."""

    def __init__(self, host: UploadHost) -> None:
        self._host = host
        self._up: _Upload | None = None

    @property
    def active(self) -> bool:
        """An upload is under way."""
        return self._up is not None

    def busy(self, src: tuple[int, int], addr: Any, mtype: int) -> bool:
        """True (ACK DENIED sent) if another peer's upload is under way; the same peer's is
        dropped (it starts over)."""
        up, h = self._up, self._host
        if up is not None and up.peer == (*src, addr):
            self._up = None
            h._count("restarts")
        elif up is not None:
            h._count("busy_denied")
            h._ack(src, addr, DENIED, mtype)
            h._say(WARNING, f"mission busy: an upload from system {up.peer[0]} component "
                   f"{up.peer[1]} is under way", "busy")
            return True
        return False

    def allowed(self, src: tuple[int, int], addr: Any, mtype: int) -> bool:
        """``allow_upload()`` (may the mission change now?); when False: ACK DENIED and its
        reason in a STATUSTEXT."""
        h = self._host
        try:
            ok, reason = h._allow_upload()
        except Exception:  # noqa: BLE001
            h._internal_error("allow_upload")
            ok, reason = False, "the vehicle could not tell whether it may change"
        if not ok:
            h._count("uploads_refused")
            h._ack(src, addr, DENIED, mtype)
            h._say(WARNING, f"mission change denied: {reason}", "denied")
        return bool(ok)

    def check(self, items: list[MissionItem]) -> tuple[int, str, int]:
        """``check_mission(items)``; a broken check (raising, or returning something else)
        refuses with MAV_MISSION_ERROR."""
        try:
            result, reason, k = self._host._check_mission(list(items))
        except Exception as exc:  # noqa: BLE001
            self._host._internal_error("check_mission")
            return ERROR, f"mission check failed ({type(exc).__name__})", -1
        if as_int(result, 0, 0xFF) is None:
            return ERROR, f"mission check gave {short_repr(result)}", -1
        reason = str(reason)
        if isinstance(k, int) and reason.startswith(f"item {k}: "):  # autopilot.mission's
            reason = reason[len(f"item {k}: "):]
        return result, reason[:160], k

    def update(self) -> None:
        """A request unanswered for :data:`REQUEST_TIMEOUT_S`: sent again, or the upload
        abandoned after :data:`MAX_RETRIES`."""
        if (up := self._up) is None:
            return
        h = self._host
        now = h._now()
        if now < up.t_request:  # the clock stepped back: wait from now
            up.t_request = now
        elif now - up.t_request < REQUEST_TIMEOUT_S:
            pass
        elif up.retries < MAX_RETRIES:
            up.retries += 1
            h._count("re_requests")
            self._request(up, progress=True)
        else:
            self._up = None
            h._count("timeouts")
            self._ack_peer(up, M.MAV_MISSION_OPERATION_CANCELLED)
            h._say(WARNING, f"mission upload timed out at item {up.expected} ("
                   f"{MAX_RETRIES} requests unanswered): mission unchanged")

    # --- the messages ------------------------------------------------------------------------
    def on_count(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        h = self._host
        count = as_int(getattr(m, "count", None), 0, 0xFFFF)
        if count is None:
            h._count("malformed")
            h._ack(src, addr, ERROR, MISSION)
        elif self.busy(src, addr, MISSION):
            pass
        elif count > h.max_items:
            h._count("uploads_refused")
            h._ack(src, addr, M.MAV_MISSION_NO_SPACE, MISSION)
            h._say(WARNING, f"mission of {count} items refused: only {h.max_items} are "
                   "supported", "no_space")
        elif self.allowed(src, addr, MISSION):
            if count == 0:
                h._clear(src, addr, MISSION)
            else:
                self._start(src, addr, 0, count - 1, partial=False)

    def on_write_partial(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        h = self._host
        start = as_int(getattr(m, "start_index", None), -0x8000, 0x7FFF)
        end = as_int(getattr(m, "end_index", None), -0x8000, 0x7FFF)
        n = len(h.items)
        if start is None or end is None:
            h._count("malformed")
            h._ack(src, addr, ERROR, MISSION)
        elif self.busy(src, addr, MISSION):
            pass
        elif not 0 <= start <= (last := n - 1 if end == -1 else end) < n:
            h._count("uploads_refused")
            h._ack(src, addr, ERROR, MISSION)
            h._say(WARNING, f"partial mission write {start}..{end} refused: the mission has"
                   f" {n} items", "partial_range")
        elif self.allowed(src, addr, MISSION):
            self._start(src, addr, start, last, partial=True)

    def on_item(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        up, h = self._up, self._host
        if up is None:  # late (an upload abandoned), or a peer out of step
            h._count("unexpected")
            return
        if up.peer != (*src, addr):
            h._count("busy_denied")
            h._ack(src, addr, DENIED, mtype)
            return
        seq = as_int(getattr(m, "seq", None), 0, 0xFFFF)
        if mtype != MISSION or seq is None:
            h._count("malformed")
            self._re_request(up)
        elif seq == up.expected - 1 and seq >= up.first:
            h._count("duplicates")
            if h._now() - up.t_sent >= DUPLICATE_HOLDOFF_S:
                self._re_request(up)
        elif seq != up.expected:
            h._count("wrong_seq")
            self._re_request(up)
        else:
            legacy = m.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM
            item, result, why = parse_item(m, legacy)
            if item is None:
                self._up = None
                h._count("bad_items")
                h._count("uploads_refused")
                self._ack_peer(up, result)
                h._say(WARNING, f"mission item {seq}: {why}")
                return
            up.legacy, up.retries = legacy, 0
            up.items.append(item)
            up.expected += 1
            if up.expected <= up.last:
                self._request(up, progress=True)
            else:
                self._up = None
                self._complete(up)

    def on_ack(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        up = self._up
        if (up is not None and up.peer == (*src, addr) and mtype == MISSION
                and getattr(m, "type", None) != ACCEPTED):
            self._up = None  # the spec: either side may cancel with a MISSION_ACK
            self._host._count("uploads_cancelled")
            log.info("mission upload cancelled by the ground station (MISSION_ACK %s)",
                     short_repr(getattr(m, "type", None)))
        # else: the end of a download (no download state is kept)

    # --- the transaction ---------------------------------------------------------------------
    def _start(self, src: tuple[int, int], addr: Any, first: int, last: int,
               partial: bool) -> None:
        now = self._host._now()
        self._up = up = _Upload((*src, addr), first, last, partial, now, now, first)
        log.info("mission upload from %s (system %d component %d): items %d..%d", addr, *src,
                 first, last)
        self._request(up, progress=True)

    def _request(self, up: _Upload, progress: bool) -> None:
        """Request item ``up.expected``; ``progress`` (a new request, a timeout's) restarts the
        deadline."""
        up.t_sent = now = self._host._now()
        if progress:
            up.t_request = now
        make = (M.MAVLink_mission_request_message if up.legacy
                else M.MAVLink_mission_request_int_message)
        self._host._send(make(up.peer[0], up.peer[1], up.expected, MISSION), [up.peer[2]])

    def _re_request(self, up: _Upload) -> None:
        self._host._count("re_requests")
        self._request(up, progress=False)

    def _complete(self, up: _Upload) -> None:
        """All items are in: check, store, hold (module docstring); the ACK to the peer."""
        h = self._host
        if up.partial:
            new = [*h.items[:up.first], *up.items, *h.items[up.last + 1:]]
            current, resume = h.current, h.resume_pending
        else:
            new, current, resume = list(up.items), 0, False
        src, addr = (up.peer[0], up.peer[1]), up.peer[2]
        if not self.allowed(src, addr, MISSION):
            return
        result, reason, k = self.check(new)
        if result != ACCEPTED:
            h._count("uploads_refused")
            self._ack_peer(up, result)
            where = "mission" if as_int(k, 0, len(new) - 1) is None else f"mission item {k}"
            h._say(WARNING, f"{where}: {reason}")
        elif not h._save(new, current, resume):
            h._count("uploads_refused")
            self._ack_peer(up, ERROR)
            h._say(M.MAV_SEVERITY_ERROR, "mission not saved (storage error): the previous "
                   "mission is kept")
        else:
            h._hold(new, current, resume)
            h._count("uploads_accepted")
            self._ack_peer(up, ACCEPTED)
            log.info("mission of %d items accepted (version %d)", len(new), h.version)

    def _ack_peer(self, up: _Upload, result: int) -> None:
        self._host._ack((up.peer[0], up.peer[1]), up.peer[2], result, MISSION)
