"""The rudder pair's side of a 3-D vehicle's DroneCAN link (issue 24; a part of
:class:`autopilot.runtime.dronecan_link.DronecanLink`, its base class): the pair command, the
rudder's report, the attribution of the node's one health to a pair, the Status stream check
of either actuator and the lockstep wait for both Statuses. Angles in rad, times in s.
"""

from __future__ import annotations

import math

from . import dronecan_codec as dc
from .can_bus import wait_for
from .fin_report import FinReport

__all__ = ["PairSide"]


class PairSide:
    """What :class:`~autopilot.runtime.dronecan_link.DronecanLink` adds for a second fin pair
    (its attributes are the link's: ``rudder_actuator_id``, ``rudder_status``, ...)."""

    def _pair_fault(self, shift: int) -> bool:
        """The node's fault as one pair's: ``shift`` 8 the elevator's bits, 12 the rudder's."""
        if self.offline():
            return True
        n = self.node
        bad = n is not None and (n.health >= dc.HEALTH_ERROR or n.mode not in (
            dc.MODE_OPERATIONAL, dc.MODE_INITIALIZATION))
        if not bad or self.rudder_actuator_id is None:
            return bad
        mine, other = (n.vendor_code >> shift) & 0x0F, (n.vendor_code >> (20 - shift)) & 0x0F
        return bool(mine) or not other

    def rudder_report(self) -> FinReport | None:
        """The rudder pair's servo (its Status; None on a one-pair link)."""
        if self.rudder_actuator_id is None:
            return None
        st = self.rudder_status
        return FinReport(self.rudder_t_status, None if st is None else st.position,
                         self._pair_fault(12), any(self.rudder_conflicts.values()))

    def send_pair(self, elev_rad: float, rudder_rad: float, now: float, *,
                  step: int | None = None, enable: bool = True) -> float | None:
        """A 3-D vehicle's step: one ArrayCommand [elevator ``elev_rad``, rudder
        ``rudder_rad``] [rad], each as :meth:`send_command`'s angle; the elevator's value sent
        (the rudder's: ``rudder_last_cmd_rad``). A one-pair link sends the elevator alone
        (``rudder_unsent``)."""
        if self.rudder_actuator_id is None:
            self.rudder_unsent += 1
            return self._command(elev_rad, None, now, step, enable)
        return self._command(elev_rad, rudder_rad, now, step, enable)

    def _limit(self, angle_rad: float, last: float, lim: float) -> float:
        """A finite angle within +-``lim`` [rad] (``clipped``), else ``last`` (``nonfinite``)."""
        if isinstance(angle_rad, (int, float)) and math.isfinite(angle_rad):
            a = float(angle_rad)
            if abs(a) > lim:
                a = math.copysign(lim, a)
                self.clipped += 1
            return a
        self.nonfinite += 1
        return last

    def _status_conflict(self, st: dc.ActuatorStatus, now: float, rud: bool = False) -> bool:
        """A Status from the servo's node id that does not continue the servo's stream is a
        second node with the servo's id (``conflict_status_tid``): the transfer id of the last
        one with other content (two Statuses of one step: refused, True; the first is kept),
        or more than STEP_WINDOW behind within ``live_s`` [s] of it (taken: the stream goes on
        from it, so one out-of-order Status cannot make the link refuse the servo's own).
        ``now`` is when the frame came off the bus (:func:`~.canlog.rx_time`): a gap of
        frames the interface's queue dropped is the servo's stream going on, not a second
        node. ``rud``: the rudder's Status (its own stream)."""
        key = (st.position, st.force, st.speed, st.power_rating_pct)
        last = self._st_last_r if rud else self._st_last
        if last is not None:
            d = (st.transfer_id - last[0]) % 32
            if d == 0 and key != last[1]:
                self._conflict("status_tid", rud)
                return True
            if d > dc.STEP_WINDOW and now - last[2] < self.live_s:
                self._conflict("status_tid", rud)
        if rud:
            self._st_last_r = (st.transfer_id, key, now)
        else:
            self._st_last = (st.transfer_id, key, now)
        return False

    def wait_pair(self, step: int, now: float, wall_timeout_s: float
                  ) -> tuple[dc.ActuatorStatus | None, dc.ActuatorStatus | None]:
        """Lockstep: read until the Status of ``step`` of each actuator the link commands
        arrives (at most ``wall_timeout_s`` of wall time); (elevator's, rudder's), None for
        one that did not come."""
        want, got = step % 32, {}
        acts = {self.actuator_id, self.rudder_actuator_id} - {None}

        def take(o: object) -> bool:
            if isinstance(o, dc.ActuatorStatus) and o.transfer_id == want:
                got[o.actuator_id] = o
            return acts <= set(got)

        wait_for(self.bus, self.handle, now, wall_timeout_s, take)
        return got.get(self.actuator_id), got.get(self.rudder_actuator_id)
