"""The MAVLink mission protocol, vehicle side (https://mavlink.io/en/services/mission.html).

:class:`MissionServer` is the protocol's state machine only: it is handed decoded pymavlink
messages (:meth:`~MissionServer.handle`) and the time (:meth:`~MissionServer.update`) and
answers through injected callables; it owns no socket and reads no clock. It holds the mission
(MAV_MISSION_TYPE_MISSION, :class:`~autopilot.mission.MissionItem` s) the flight code flies:
``items``, ``current``, ``version`` (+1 at every change of the items: the flight code rebuilds
its path), kept on disk by a :class:`.MissionStore`.

Here: dispatch, downloads, clearing, the current item, the answers for the types not held, the
flight code's side. Taking a mission (MISSION_COUNT, MISSION_WRITE_PARTIAL_LIST, the items,
MISSION_ACK's cancel) is the server's :class:`.mission_upload.Uploader`'s (its constants are
re-exported here). Every answer goes to the sender only:

==========================  ===================================================================
MISSION_REQUEST_LIST        MISSION_COUNT n (FENCE, RALLY: 0, none is held)
MISSION_REQUEST_INT seq     MISSION_ITEM_INT seq (``current`` 1 on the current item); beyond the
                            mission, FENCE, RALLY: ACK INVALID_SEQUENCE
MISSION_REQUEST seq         the same as a legacy MISSION_ITEM (x, y: degrees, or metres in a
                            local frame)
MISSION_CLEAR_ALL           cleared (MISSION or ALL), ACK ACCEPTED of that type
MISSION_SET_CURRENT seq     within the mission: made current; MISSION_CURRENT either way
                            (beyond: current unchanged, and a STATUSTEXT)
==========================  ===================================================================

FENCE, RALLY: MISSION_COUNT 0 ACCEPTED, else UNSUPPORTED; any other mission_type: ACK
UNSUPPORTED. During an upload another peer's clear or download gets ACK DENIED (busy). Nothing a
peer sends raises: a bad field gets its ACK, or is counted (``malformed``) and dropped.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

from ..mission import MissionItem
from .mavlink_codec import mavlink as M
from .mission_store import MissionStore, as_int, check_item, short_repr
from .mission_upload import DUPLICATE_HOLDOFF_S, MAX_RETRIES, REQUEST_TIMEOUT_S, Uploader, scale
from .mission_upload import GLOBAL_FRAMES as GLOBAL_FRAMES  # re-exported
from .mission_upload import LOCAL_FRAMES as LOCAL_FRAMES  # re-exported

__all__ = ["MissionServer", "REQUEST_TIMEOUT_S", "MAX_RETRIES", "DUPLICATE_HOLDOFF_S",
           "TEXT_MIN_INTERVAL_S", "UINT16_MAX", "CURRENT_SAVE_INTERVAL_S"]

log = logging.getLogger(__name__)

#: one STATUSTEXT of a kind of complaint (busy, out of range, ...) at most this often [s]
TEXT_MIN_INTERVAL_S = 1.0
#: a changed current item is stored at most this often [s] (the latest by :meth:`update`)
CURRENT_SAVE_INTERVAL_S = 1.0
#: MISSION_CURRENT total when no mission is held
UINT16_MAX = 0xFFFF

MISSION, FENCE, RALLY, ALL = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                              M.MAV_MISSION_TYPE_RALLY, M.MAV_MISSION_TYPE_ALL)
ACCEPTED, ERROR, DENIED = M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_ERROR, M.MAV_MISSION_DENIED
UNSUPPORTED, BAD_SEQ = M.MAV_MISSION_UNSUPPORTED, M.MAV_MISSION_INVALID_SEQUENCE
WARNING = M.MAV_SEVERITY_WARNING
#: the messages handled alike whatever their mission_type (the rest: :meth:`_other_type`)
_ANY_TYPE = frozenset((M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM,
                       M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_SET_CURRENT))
_COUNTERS = ("uploads_accepted", "uploads_refused", "uploads_cancelled", "restarts",
             "re_requests", "timeouts", "wrong_seq", "duplicates", "bad_items", "busy_denied",
             "downloads", "items_sent", "malformed", "unexpected", "not_for_us",
             "internal_errors")


class MissionServer:
    """The mission protocol over injected callables (module docstring).

    ``send(msg, [addr])``: a pymavlink message to a peer; ``now()``: a monotonic time [s];
    ``check_mission(items)``: ``(MAV_MISSION_RESULT, reason, index of the item at fault)`` of a
    whole new mission (ACCEPTED to take it); ``store``: the mission kept on disk (what it holds
    at start, if ``check_mission`` accepts it, is held); ``statustext(severity, text)``: to the
    operator (None: logged only); ``sysid``, ``compid``: ours; ``max_items``: the longest
    mission taken; ``allow_upload()``: ``(False, reason)`` while the mission must not change
    (armed in AUTO); ``for_us(msg)``: whether a message is ours (default: target system 0 or
    ``sysid``, component 0 or ``compid``, as ``GcsPort._for_us``). Raises ValueError for a
    ``max_items`` beyond MISSION_COUNT's uint16."""

    IDS = frozenset((
        M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_COUNT,
        M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST,
        M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
        M.MAVLINK_MSG_ID_MISSION_SET_CURRENT, M.MAVLINK_MSG_ID_MISSION_WRITE_PARTIAL_LIST))

    def __init__(self, send: Callable[[Any, list], None], now: Callable[[], float],
                 check_mission: Callable[[list], tuple[int, str, int]],
                 store: MissionStore | None = None,
                 statustext: Callable[[int, str], None] | None = None, sysid: int = 1,
                 compid: int = 1, max_items: int = 100,
                 allow_upload: Callable[[], tuple[bool, str]] = lambda: (True, ""),
                 for_us: Callable[[Any], bool] | None = None) -> None:
        if not 0 <= max_items <= 0xFFFF:
            raise ValueError(f"max_items {max_items} beyond 0..65535")
        self._send, self._now, self._check_mission = send, now, check_mission
        self.store, self._statustext, self.max_items = store, statustext, max_items
        self.sysid, self.compid, self._allow_upload = sysid, compid, allow_upload
        self._for_us = for_us or (lambda m: getattr(m, "target_system", 0) in (0, sysid)
                                  and getattr(m, "target_component", 0) in (0, compid))
        self._items: tuple[MissionItem, ...] = ()
        self._current, self._resume_pending, self._version = 0, False, 0
        self._state: int | None = None  # the flight code's last MISSION_CURRENT state, mode
        self._mode = 0
        self._uploader = Uploader(self)  # the upload transaction (mission_upload)
        self._current_dirty, self._t_current = False, -math.inf  # current not yet stored
        self._text_t: dict[str, float] = {}
        self._counters = dict.fromkeys(_COUNTERS, 0)
        self._handlers: dict[int, Callable[[Any, Any, tuple[int, int], int], None]] = {
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_request_list,
            M.MAVLINK_MSG_ID_MISSION_COUNT: self._uploader.on_count,
            M.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._uploader.on_item,
            M.MAVLINK_MSG_ID_MISSION_ITEM: self._uploader.on_item,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self._on_request,
            M.MAVLINK_MSG_ID_MISSION_REQUEST: self._on_request,
            M.MAVLINK_MSG_ID_MISSION_ACK: self._uploader.on_ack,
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_clear_all,
            M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_set_current,
            M.MAVLINK_MSG_ID_MISSION_WRITE_PARTIAL_LIST: self._uploader.on_write_partial}
        if store is not None:
            self._adopt_stored(store)

    # --- what the flight code reads and does -------------------------------------------------
    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The held mission, item seq at index seq (every item's ``current`` 0)."""
        return self._items

    @property
    def current(self) -> int:
        """The current item's seq (0 when no mission is held)."""
        return self._current

    @property
    def version(self) -> int:
        """+1 whenever :attr:`items` change (an upload, a partial write, a clear)."""
        return self._version

    @property
    def resume_pending(self) -> bool:
        """The flag stored with the mission (False after a whole new mission)."""
        return self._resume_pending

    @property
    def uploading(self) -> bool:
        return self._uploader.active

    @property
    def counters(self) -> dict[str, int]:
        """A copy of the counts (module docstring's names, and ``internal_errors``)."""
        return dict(self._counters)

    def set_current(self, seq: int) -> bool:
        """Make item ``seq`` current; False (nothing changed) if ``seq`` is not within the
        mission. It is stored at once, or by :meth:`update` within
        :data:`CURRENT_SAVE_INTERVAL_S` of the last time (a peer's flood of
        MISSION_SET_CURRENT is not a flood of fsyncs); a failing store keeps it in memory."""
        if as_int(seq, 0, len(self._items) - 1) is None:
            return False
        self._current_dirty |= seq != self._current
        self._current = seq
        self._save_current()
        return True

    def _save_current(self) -> None:
        now = self._now()
        if self._current_dirty and not 0 <= now - self._t_current < CURRENT_SAVE_INTERVAL_S:
            self._current_dirty, self._t_current = False, now
            self._save(self._items, self._current, self._resume_pending)

    def set_resume_pending(self, flag: bool) -> bool:
        """Set and store the resume-pending flag kept with the mission; the store's result."""
        self._resume_pending = bool(flag)
        return self._save(self._items, self._current, self._resume_pending)

    def mission_current(self, mission_state: int | None = None,
                        mission_mode: int | None = None) -> Any:
        """MISSION_CURRENT: seq = :attr:`current`, total = the number of items (UINT16_MAX
        when none is held), ``mission_state`` (MISSION_STATE; None: the last given, which a
        new mission resets to NOT_STARTED; NO_MISSION without items), ``mission_mode`` (0
        unknown, 1 in mission mode, 2 suspended; None: the last given)."""
        if mission_state is not None:
            self._state = int(mission_state)
        if mission_mode is not None:
            self._mode = int(mission_mode)
        n = len(self._items)
        state = (int(mission_state) if mission_state is not None
                 else M.MISSION_STATE_NO_MISSION if n == 0
                 else self._state if self._state is not None else M.MISSION_STATE_NOT_STARTED)
        return M.MAVLink_mission_current_message(seq=self._current if n else 0,
                                                 total=n or UINT16_MAX, mission_state=state,
                                                 mission_mode=self._mode)

    def item_reached(self, seq: int) -> Any:
        """MISSION_ITEM_REACHED of item ``seq``; ValueError if ``seq`` is not in the mission."""
        if as_int(seq, 0, len(self._items) - 1) is None:
            raise ValueError(f"item {seq!r} is not within the {len(self._items)} items")
        return M.MAVLink_mission_item_reached_message(seq)

    # --- input -------------------------------------------------------------------------------
    def handle(self, msg: Any, addr: Any) -> bool:
        """Answer ``msg`` (decoded, from ``addr``) if it is a mission message (:attr:`IDS`):
        True if it was, addressed to us or not (then ignored). Never raises."""
        try:
            if msg.get_msgId() not in self.IDS:
                return False
            mid = msg.get_msgId()
        except Exception:  # noqa: BLE001 - not a message at all
            return False
        try:
            if not self._for_us(msg):
                self._count("not_for_us")
                return True
            mtype = as_int(getattr(msg, "mission_type", MISSION), 0, 0xFF)  # MAVLink 1: none
            if mtype is None:  # no ACK can carry it
                self._count("malformed")
                return True
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if (mtype == MISSION or mid in _ANY_TYPE
                    or (mtype == ALL and mid == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL)):
                self._handlers[mid](msg, addr, src, mtype)
            else:
                self._other_type(mid, msg, addr, src, mtype)
        except Exception:  # noqa: BLE001 - a peer's message must not stop the vehicle
            self._internal_error(f"handling {type(msg).__name__}")
        return True

    def update(self) -> None:
        """The clock (the upload's timeouts, the current item's deferred store): call it every
        control cycle, 10 Hz at least. Never raises."""
        try:
            self._save_current()
            self._uploader.update()
        except Exception:  # noqa: BLE001
            self._internal_error("update")

    def _other_type(self, mid: int, m: Any, addr: Any, src: tuple[int, int],
                    mtype: int) -> None:
        """A FENCE or RALLY message (none is held, none is taken) or another type's."""
        known = mtype in (FENCE, RALLY)
        if known and mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            self._send(M.MAVLink_mission_count_message(*src, 0, mtype), [addr])
        elif known and (mid == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL or (
                mid == M.MAVLINK_MSG_ID_MISSION_COUNT and getattr(m, "count", None) == 0)):
            self._ack(src, addr, ACCEPTED, mtype)  # nothing to clear
        elif known and mid in (M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
                               M.MAVLINK_MSG_ID_MISSION_REQUEST):
            self._ack(src, addr, BAD_SEQ, mtype)
        else:
            self._ack(src, addr, UNSUPPORTED, mtype)
            if known and mid == M.MAVLINK_MSG_ID_MISSION_COUNT:
                self._say(WARNING, "geofence and rally points are not supported", "unsupported")

    # --- downloads ---------------------------------------------------------------------------
    def _on_request_list(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        if not self._denied_download(src, addr):
            self._count("downloads")
            self._send(M.MAVLink_mission_count_message(*src, len(self._items), MISSION), [addr])

    def _on_request(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        if self._denied_download(src, addr):
            return
        seq = as_int(getattr(m, "seq", None), 0, len(self._items) - 1)
        if seq is None:
            self._ack(src, addr, BAD_SEQ, MISSION)
            return
        it = self._items[seq]._replace(current=int(seq == self._current))
        if m.get_msgId() == M.MAVLINK_MSG_ID_MISSION_REQUEST:  # legacy: x, y as floats
            s = scale(it.frame)
            out = M.MAVLink_mission_item_message(*src, *it._replace(x=it.x / s, y=it.y / s))
        else:
            out = M.MAVLink_mission_item_int_message(*src, *it)
        self._count("items_sent")
        self._send(out, [addr])

    def _denied_download(self, src: tuple[int, int], addr: Any) -> bool:
        if not self._uploader.active:
            return False
        self._count("busy_denied")
        self._ack(src, addr, DENIED, MISSION)
        return True

    # --- clearing, the current item ----------------------------------------------------------
    def _on_clear_all(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        if not self._uploader.busy(src, addr, mtype) and self._uploader.allowed(src, addr, mtype):
            self._clear(src, addr, mtype)

    def _clear(self, src: tuple[int, int], addr: Any, mtype: int) -> None:
        """Clear the mission, the store too (a mission refused at start-up goes); ACK."""
        if not self._save([], 0, False):
            self._ack(src, addr, ERROR, mtype)
            self._say(M.MAV_SEVERITY_ERROR, "mission not cleared (storage error): the "
                      "previous mission is kept")
            return
        if self._items:
            self._hold([], 0, False)
        self._resume_pending = False
        self._ack(src, addr, ACCEPTED, mtype)

    def _on_set_current(self, m: Any, addr: Any, src: tuple[int, int], mtype: int) -> None:
        seq = getattr(m, "seq", None)
        if not self.set_current(seq):
            self._say(WARNING, f"MISSION_SET_CURRENT {short_repr(seq)}: no such item ("
                      f"{len(self._items)} items): current unchanged", "set_current")
        self._send(self.mission_current(), [addr])

    # --- helpers, the upload's too (mission_upload.UploadHost) ------------------------------
    def _save(self, items: Sequence[MissionItem], current: int, resume: bool) -> bool:
        if self.store is None:
            return True
        self._current_dirty = self._current_dirty and current != self._current
        try:
            return bool(self.store.save(items, current, resume))
        except Exception:  # noqa: BLE001 - a store error must not stop the vehicle
            self._internal_error("store.save")
            return False

    def _hold(self, items: Sequence[MissionItem], current: int, resume: bool) -> None:
        """Make ``items`` the held mission (a new :attr:`version`)."""
        self._items, self._current, self._resume_pending = tuple(items), current, resume
        self._version += 1
        self._state = None

    def _adopt_stored(self, store: MissionStore) -> None:
        """Hold the store's mission if this server would have accepted it."""
        try:
            got = store.load()
        except Exception:  # noqa: BLE001
            self._internal_error("store.load")
            return
        if got is None:
            return
        bad = next((i for i, t in enumerate(got.items)
                    if check_item(t, i) is not None or t[12] != MISSION), None)
        items = [] if bad is not None else [MissionItem(*t)._replace(current=0) for t in got.items]
        why = (f"item {bad} is not a mission item" if bad is not None
               else f"{len(items)} items, over {self.max_items}" if len(items) > self.max_items
               else None)
        if why is None and (r := self._uploader.check(items))[0] != ACCEPTED:
            why = f"item {r[2]}: {r[1]}"
        if why is not None:
            log.warning("%s: %s: the stored mission is not held", store.path, why)
            return
        self._items, self._resume_pending = tuple(items), got.resume_pending
        self._current = got.current if got.current < len(items) else 0
        log.info("%s: mission of %d items held (current %d)", store.path, len(items),
                 self._current)

    def _ack(self, src: tuple[int, int], addr: Any, result: int, mtype: int) -> None:
        self._send(M.MAVLink_mission_ack_message(src[0], src[1], result, mtype), [addr])

    def _say(self, severity: int, text: str, key: str | None = None) -> None:
        """A STATUSTEXT and a log line; with ``key``, one of that kind a
        :data:`TEXT_MIN_INTERVAL_S` at most."""
        if key is not None:
            now, last = self._now(), self._text_t.get(key)
            if last is not None and 0 <= now - last < TEXT_MIN_INTERVAL_S:
                return
            self._text_t[key] = now
        log.warning("%s", text)
        if self._statustext is not None:
            self._statustext(severity, text)

    def _count(self, name: str) -> None:
        self._counters[name] += 1

    def _internal_error(self, where: str) -> None:
        self._counters["internal_errors"] += 1
        if self._counters["internal_errors"] <= 10:  # a bug: logged, but not a flood of it
            log.exception("mission server: internal error in %s", where)
