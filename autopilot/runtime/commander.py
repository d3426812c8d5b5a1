"""The commander: arming, the parameters at run time and the mode changes (as PX4's Commander
beside its thin modules).

:class:`Commander` holds whether the vehicle is armed and the parameters it flies with; the
loop (:class:`autopilot.runtime.loop.Autopilot`) delegates to it and hands its methods to the
ground-station port (:class:`autopilot.runtime.gcs_port.GcsCommands`). A mode change of the
ground station is a parameter change (ALT_HOLD <-> SURFTRAK sets SB_ENABLE,
:meth:`autopilot.runtime.gcs_port.GcsPort.set_mode`), so it goes through :meth:`set_param` and
its rules too. The commander knows nothing of the ports or the cycle: what it needs of them
comes as callbacks.

Arming (docs/gcs.md): refused without fresh navigation data unless forced; arming clears the
latched failsafes (the operator's explicit recovery, the loop's ``on_arm``). Parameters
(docs/gcs.md, "Parameters"): :meth:`set_param` refuses an unknown name, a value the table
refuses, CTRL_RATE_HZ (set at start only), a ``reset`` row while armed, an ``armed_lock`` row
while armed unless GCS_ARMED_EDIT = 1, or a refusal the port gives (``deny``); every change,
accepted or refused, is recorded (summary.json ``param_changes``: the first and the last
MAX_PARAM_CHANGES / 2, and the totals; at most MAX_PARAM_EVENTS of them as events).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from autopilot import core
from autopilot.params import PARAM_TABLE, ParamError, Params

from .mavlink_codec import mavlink

__all__ = ["Commander", "MAX_PARAM_CHANGES", "MAX_PARAM_EVENTS"]

#: parameter changes kept for summary.json (the first half and the last half of them)
MAX_PARAM_CHANGES = 200
#: parameter changes logged as events, at most (all are counted)
MAX_PARAM_EVENTS = 1000


class Commander:
    """Arming and the run-time parameters of one autopilot.

    Args:
        params: the parameters at start.
        now: the control clock [s] (the records' ``t``).
        say: ``say(severity, text)``: a STATUSTEXT to the ground stations (and the events).
        event: ``event(severity, text)``: an event of the process's log only.
        nav_fresh: whether fresh navigation data is in (arming needs it unless forced).
        on_arm: called once the vehicle is armed (the loop clears the latched failsafes).
        apply: ``apply(params, reset)``: fly ``params`` from now on; ``reset`` True: re-initialise
            the adaptive state (a ``reset`` row changed).
    """

    def __init__(self, params: Params, *, now: Callable[[], float],
                 say: Callable[[int, str], None], event: Callable[[int, str], None],
                 nav_fresh: Callable[[], bool], on_arm: Callable[[], None],
                 apply: Callable[[Params, bool], None]) -> None:
        self.params = params
        self.armed = False
        self._now = now
        self._say = say
        self._event = event
        self._nav_fresh = nav_fresh
        self._on_arm = on_arm
        self._apply = apply
        #: the parameter changes asked at run time (:meth:`set_param`)
        self.param_changes: dict = {"accepted": 0, "refused": 0, "first": [],
                                    "last": deque(maxlen=MAX_PARAM_CHANGES // 2)}

    # --- arming -----------------------------------------------------------------------------
    def arm_at_start(self) -> None:
        """Arm before anything flies (``auv-autopilot --arm``, the SIL)."""
        self.armed = True
        self._event(mavlink.MAV_SEVERITY_INFO, "armed at start (--arm)")

    def arm(self, force: bool = False) -> tuple[bool, str]:
        """Arm (a ground station's command). Returns (accepted, reason): refused without fresh
        navigation data unless ``force``."""
        if self.armed:
            return True, ""
        if not force and not self._nav_fresh():
            return False, "no fresh sensor data"
        self.armed = True
        self._say(mavlink.MAV_SEVERITY_NOTICE, "armed")
        self._on_arm()
        return True, ""

    def disarm(self, why: str) -> None:
        """Disarm (the fin goes to neutral); ``why`` is said with it."""
        if self.armed:
            self.armed = False
            self._say(mavlink.MAV_SEVERITY_NOTICE, f"disarmed ({why}): fin neutral")

    # --- parameters -------------------------------------------------------------------------
    def set_param(self, name: str, value: float, source: str = "",
                  deny: str | None = None) -> tuple[bool, str]:
        """A parameter change asked at run time (a ground station: ``source`` its address and
        MAVLink ids; a mode change: the mode). Returns (accepted, text). Refused: an unknown
        name, a value the table refuses, CTRL_RATE_HZ, a ``reset`` row while armed, an
        ``armed_lock`` row while armed unless GCS_ARMED_EDIT = 1 (docs/gcs.md, "Parameters"),
        or ``deny`` (a reason given by the port, e.g. an unsigned PARAM_SET under
        GCS_REQ_SIGN). Every change, accepted or refused, is recorded (:meth:`_param_change`)."""
        d = PARAM_TABLE.get(name)
        if d is None:
            return False, f"unknown parameter {name!r}"
        old = self.params[name]
        ok, text = self._try_set(d, name, value, old, deny)
        self._param_change(name, old, value, source, ok, "" if ok else text)
        return ok, text

    def _param_change(self, name: str, old: float, new: float, source: str, ok: bool,
                      why: str) -> None:
        """Record one parameter change (the event log and summary.json ``param_changes``:
        the first and the last MAX_PARAM_CHANGES / 2 of them, and the totals)."""
        try:
            new_v = float(new)
        except (TypeError, ValueError):
            new_v = math.nan
        if old == new_v and ok:
            return  # setting the value it has (a GCS re-sending its table): no change
        rec = {"t": self._now(), "name": name, "old": old,
               "new": new_v if math.isfinite(new_v) else repr(new_v),
               "source": source or "runtime", "accepted": ok}
        if not ok:
            rec["reason"] = why
        pc = self.param_changes
        pc["accepted" if ok else "refused"] += 1
        if len(pc["first"]) < MAX_PARAM_CHANGES // 2:
            pc["first"].append(rec)
        else:
            pc["last"].append(rec)
        if pc["accepted"] + pc["refused"] <= MAX_PARAM_EVENTS:
            verdict = "set" if ok else f"refused ({why})"
            self._event(mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING,
                        f"param {name} {old:g} -> {new_v:g} {verdict} from "
                        f"{rec['source']}"[:200])

    def param_change_list(self) -> list[dict]:
        """The recorded parameter changes, in order (summary.json ``param_changes``)."""
        return self.param_changes["first"] + list(self.param_changes["last"])

    def _try_set(self, d, name: str, value: float, old: float,
                 deny: str | None) -> tuple[bool, str]:
        """Check and apply one change of the row ``d``; (accepted, text): the refusal, or what
        the change did (an estimates reset)."""
        try:
            v = d.check(value)
            if deny:
                return False, f"{name}: {deny}"
            if name == "CTRL_RATE_HZ" and v != old:
                return False, "CTRL_RATE_HZ is set at start only (the plant shares the period)"
            if d.reset and v != old and self.armed:  # a mid-flight re-initialisation: no
                return False, f"{name} re-initialises the adaptive state: disarm first"
            if d.armed_lock and v != old and self.armed and not self.params.gcs_armed_edit:
                return False, (f"{name} is a safety parameter: disarm first "
                               f"(or GCS_ARMED_EDIT = 1 before arming)")
            new = self.params.replace(**{name: v})
        except ParamError as exc:
            return False, str(exc)
        text = ""
        self.params = new
        reset = bool(d.reset and v != old)
        self._apply(new, reset)
        if reset:
            text = f"{name} = {v:g}: adaptive estimates reset"
            if name == "CTRL_TYPE":
                text = f"controller {core.CONTROLLERS[int(v)]}: estimates reset"
        return True, text
