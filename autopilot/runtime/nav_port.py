"""The navigation port: navigation samples in, fin commands out, on MAVLink/UDP.

On a vehicle the navigation source is the INS/DVL (its navigation computer); in the SIL it is
the simulated plant (``auv-plant``), which is why the messages, the command-line options
(``--plant-port``, ``--plant-sysid``, ...) and the summary keys still say "plant".

Samples are checked in this order: signed (with a plant signing key: else counted as
bad_signature by the decoder), decodable (else counted as garbage / truncated / bad_crc /
unknown_id), from the plant's MAVLink ids (else foreign), an ODOMETRY or
ACTUATOR_OUTPUT_STATUS (else unexpected), fields finite and in range (else invalid), from the
bound plant's address (else foreign), on the plant's timeline (else a time jump or a stale
sample, below; a repeat is re-answered with the same command, lockstep's retransmission). Only
then is a sample handed to the loop (``on_sample``).

**Binding.** The plant is the sender with the expected system and component ids
(``sysid``, ``compid``: by default :data:`NAV_SYSID` / :data:`NAV_COMPID`, what
``auv-plant`` sends; ``auv-autopilot --plant-sysid/--plant-compid``) and, once its first valid
sample is in, its address. A sample, fin status or heartbeat with other ids is refused whatever
its address, and so is one with the right ids from another address while the plant is bound.
:meth:`NavPort.release` (the loop's sensor failsafe) frees the address only: a restarted plant
on a new port locks on again, a sender with other ids never does. Each refusal is counted
(``foreign``, and as ``unexpected``); each refused sender (address, sysid, compid) is reported
once (STATUSTEXT), at most :data:`MAX_FOREIGN_REPORTS` of them, then one line every 10 s. Ids are
not authentication: a sender that forges the plant's ids is stopped by signing only.

**Time.** The timeline is the time_usec of the plant's last sample (valid, or invalid but on the
timeline: a NaN sample still carries the plant's time). A new sample is on it when
it is later, by at most TIME_JUMP_S beyond the time elapsed on the autopilot's own monotonic
clock since that sample (a plant restart, a lossy link: the gap matches the silence). Otherwise
it is **stale** when it is behind the timeline by at most TIME_JUMP_S (reordered or replayed:
dropped, counted as time and ``time_jumps.stale_dropped``, no event, answered in lockstep with
the held command; it never counts towards a resynchronisation, so the time base never moves
backwards by less than the bound), else a *candidate*: a **time jump**, ahead beyond that bound
or behind by more than TIME_JUMP_S (an event at once: STATUSTEXT, summary events,
``time_jumps.detected``). Candidates are dropped (counted as
time); a genuine sample on the timeline ends the run (``outliers_dropped``). A run of
:data:`TIME_RESYNC_N` consecutive consistent candidates (each later than the one before, by at
most TIME_JUMP_S beyond the autopilot's clock between them) is a confirmed clock change: its last
sample becomes the new time base (``on_resync(old, new)``, an event, ``time_jumps.resyncs``) and
is flown. In lockstep a candidate is answered with the held command (``on_repeat``) from the
second of its run on, or when re-sent (the plant waits for it), so a plant whose clock jumped can
go on until the jump is confirmed; a lone outlier is not answered.

**Range readings** (bottom following): DISTANCE_SENSOR from the plant, checked and kept until a
sample takes them (:mod:`.nav_ranges`, :meth:`NavPort.take_ranges`; the forward-looking
sonar's, id 6 orientation 0, kept apart as the core's ``fwd_r``, ``fwd_age``); the DVL beams' geometry
is SB_DVL_TILT_DEG (``dvl_tilt_rad``: the parameters' ``derived.sb_dvl_tilt_rad``,
:meth:`NavPort.set_beam_tilt`).

In lockstep an invalid sample from the plant itself, on the timeline, is handed to
``on_invalid`` (the loop answers it with the held command, so the protocol does not deadlock),
but the core never sees it. The port knows nothing of the core, the supervisor or the ground
station.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from autopilot.params import Params

from .mavlink_codec import (
    PLANT_COMPID,
    PLANT_SYSID,
    BadInput,
    Sample,
    mavlink,
    sample3_from_fields,
    sample3_from_odometry,
    sample_from_fields,
    sample_from_odometry,
    second_actuator,
)
from .nav_ranges import MAX_RANGES, RANGE_DIR_TOL_DEG, RANGE_KINDS, RangeInput
from .udp import UdpEndpoint

__all__ = ["NavPort", "NAV_SYSID", "NAV_COMPID", "TIME_JUMP_S", "TIME_RESYNC_N",
           "MAX_FOREIGN_REPORTS", "MAX_RANGES", "RANGE_DIR_TOL_DEG", "RANGE_KINDS"]

#: the navigation source's MAVLink ids by default: what ``auv-plant`` sends (the codec's
#: PLANT_SYSID / PLANT_COMPID; ``auv-autopilot --plant-sysid/--plant-compid``)
NAV_SYSID = PLANT_SYSID
NAV_COMPID = PLANT_COMPID

_ODOMETRY = mavlink.MAVLINK_MSG_ID_ODOMETRY
_DISTANCE_SENSOR = mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR
_FIN_STATUS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT

#: s: a sample ahead of the timeline by more than this beyond the autopilot's elapsed time, or
#: behind it by more than this, is a time jump
TIME_JUMP_S = 1.0
#: consecutive consistent samples off the timeline that confirm a clock change (resync)
TIME_RESYNC_N = 5
#: refused senders reported one by one (then one line every 10 s); senders remembered
MAX_FOREIGN_REPORTS = 8
MAX_FOREIGN_SENDERS = 256
#: s: after MAX_FOREIGN_REPORTS refused senders, one line about the others at most this often
FOREIGN_REPORT_S = 10.0


class NavPort(RangeInput):
    """One UDP endpoint towards the navigation source: the vehicle's INS/DVL (in the SIL, the
    simulated plant, ``auv-plant``).

    Callbacks: ``on_sample(sample)`` a valid new sample; ``on_invalid(time_usec, addr)`` an
    invalid sample from the plant itself (lockstep answers it); ``on_repeat(time_usec, addr)``
    the same time again, or a time-jump candidate to keep lockstep going (answered with the
    held command); ``on_resync(old_usec, new_usec)`` a confirmed time jump, just before the
    ``on_sample`` of its sample; ``warn(key, text)`` a dropped input (rate-limited STATUSTEXT by
    the loop, per key). ``h`` [s] the configured control period (1 / CTRL_RATE_HZ: the time
    gaps); ``sysid``, ``compid`` the source's MAVLink ids (the binding); ``dvl_tilt_rad`` [rad]
    the DVL beams' tilt (``Params.derived.sb_dvl_tilt_rad``; None: the default parameters', until
    :meth:`set_beam_tilt`); ``clock()`` the autopilot's monotonic clock [s]. ``three_d``: a
    6-DOF source (:mod:`.mavlink3d`: samples are :class:`Sample3`, the fin status has the
    rudder pair's angle in ``actuator[1]``, the answer both commands, the rudder's
    :attr:`rudder_cmd`).

    Raises ValueError when ``h`` is not a positive finite period."""

    def __init__(self, ep: UdpEndpoint, *, lockstep: bool,
                 on_sample: Callable[[Sample], None],
                 on_invalid: Callable[[int, tuple], None],
                 on_repeat: Callable[[int, tuple], None],
                 warn: Callable[[str, str], None],
                 on_resync: Callable[[int, int], None] | None = None,
                 h: float, sysid: int = NAV_SYSID, compid: int = NAV_COMPID,
                 dvl_tilt_rad: float | None = None,
                 clock: Callable[[], float] = time.monotonic, three_d: bool = False) -> None:
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"the control period h must be a positive number of s, got {h!r}")
        self.ep = ep
        self.lockstep = lockstep
        self.on_sample = on_sample
        self.on_invalid = on_invalid
        self.on_repeat = on_repeat
        self.on_resync = on_resync
        self.warn = warn
        self.sysid, self.compid = int(sysid), int(compid)
        self.clock = clock
        self._gap_us = 1.5 * h * 1e6
        self._jump_us = TIME_JUMP_S * 1e6
        self.plant_addr: tuple | None = None  # the bound plant (None: not bound)
        self.last_plant_addr: tuple | None = None  # the last plant bound (kept after release)
        self.last_time_usec = -1  # the timeline: time of the last sample accepted
        self._line_usec = -1  # the timeline: the last time of the plant, valid sample or not
        self._line_wall = 0.0  # the autopilot's clock when it was set [s]
        self.fin_angle = 0.0  # rad, the fin angle the plant reports
        self.fin_usec = -1
        self.three_d = three_d
        self._fields = sample3_from_fields if three_d else sample_from_fields
        self._odometry = sample3_from_odometry if three_d else sample_from_odometry
        self.rudder_angle = 0.0  # rad, the rudder pair's angle the plant reports (3-D)
        self.rudder_cmd = 0.0  # rad, the rudder command every answer carries (3-D)
        self.dropped = 0
        self.repeats = 0
        self.time_gaps = 0  # lockstep: accepted samples more than 1.5 h after the previous one
        self.foreign = 0  # refused for their ids or address
        self.foreign_senders: dict[tuple, int] = {}  # (host, port, sysid, compid) -> refusals
        self._foreign_more_at = -1e9
        self.tj = {"detected": 0, "resyncs": 0, "outliers_dropped": 0, "candidates_dropped": 0,
                   "stale_dropped": 0}
        self._cand_n = 0  # candidates in the current run
        self._cand_tu = -1
        self._cand_wall = 0.0
        self._cand_event = False  # the run was reported as a jump at its start
        if dvl_tilt_rad is None:
            dvl_tilt_rad = Params().derived.sb_dvl_tilt_rad
        self._init_ranges(dvl_tilt_rad)
        self.done = False  # the plant said it finished the scenario (HEARTBEAT POWEROFF)
        self.heard = False  # anything at all arrived from a plant (the start-up handshake)

    @property
    def decoder(self):
        return self.ep.decoder

    def release(self) -> None:
        """Release the lock on the plant's address (a restarted plant may lock on again; the
        ids are kept)."""
        self.plant_addr = None

    def _drop(self, kind: str, why: str) -> None:
        self.ep.decoder.bad(kind, why)
        self.dropped += 1
        self.warn(kind, f"plant link: {kind} ({why})")

    def _foreign(self, addr, sysid: int, compid: int, what: str) -> None:
        """Refuse input from a sender that is not the plant: counted, reported once."""
        self.ep.decoder.bad(BadInput.UNEXPECTED, f"{what} from foreign sender")
        self.dropped += 1
        self.foreign += 1
        host, port = (addr[0], addr[1]) if addr else ("?", 0)
        key = (host, port, sysid, compid)
        n = self.foreign_senders.get(key)
        if n is not None:
            self.foreign_senders[key] = n + 1
            return
        if len(self.foreign_senders) < MAX_FOREIGN_SENDERS:
            self.foreign_senders[key] = 1
        who = f"{host}:{port} sysid {sysid} compid {compid}"
        if len(self.foreign_senders) <= MAX_FOREIGN_REPORTS:
            self.warn(f"foreign {who}",
                      f"plant link: foreign sender {who} refused (plant is sysid {self.sysid} "
                      f"compid {self.compid})"[:100])
        else:
            now = self.clock()
            if now - self._foreign_more_at >= FOREIGN_REPORT_S:
                self._foreign_more_at = now
                self.warn("foreign+", f"plant link: {self.foreign} inputs refused from "
                          f"{len(self.foreign_senders)}+ foreign senders")

    # --- input ------------------------------------------------------------------------------
    def datagram(self, data: bytes, addr) -> None:
        """Decode, log and handle one datagram: the sample datagram by the decoder's fast path
        (no message objects), anything else through pymavlink's messages."""
        ep = self.ep
        self.heard = True
        dec = ep.decoder
        hot = dec.decode_sample(data) if dec.signing is None else dec.decode_sample_signed(data)
        if hot is None:
            self.messages(ep.decode_logged(data), addr)
            return
        fin_frame, ftu, v, odo_frame, o = hot
        t = ep.now_usec()
        w = ep.tlog.write
        w(t, fin_frame)
        w(t, odo_frame)
        sysid, compid = self.sysid, self.compid
        if odo_frame[5] != sysid or odo_frame[6] != compid:
            self._foreign(addr, odo_frame[5], odo_frame[6], "sample")
            return
        if fin_frame[5] != sysid or fin_frame[6] != compid:
            self._foreign(addr, fin_frame[5], fin_frame[6], "fin status")
        else:
            self._fin_status(v, ftu, addr, second_actuator(fin_frame) if self.three_d else None)
        smp, why = self._fields(*o)
        self._sample(smp, why, o[0], addr)

    def messages(self, msgs, addr) -> None:
        """Handle decoded messages of one datagram (an empty list: it did not decode)."""
        self.heard = True  # (real time receives here, not through datagram())
        dec = self.ep.decoder
        before = dec.bad_total
        sysid, compid = self.sysid, self.compid
        for m in msgs:
            mid = m.get_msgId()
            if m.get_srcSystem() != sysid or m.get_srcComponent() != compid:
                self._foreign(addr, m.get_srcSystem(), m.get_srcComponent(), m.get_type())
                if mid == _DISTANCE_SENSOR:
                    self.range_counts["foreign"] += 1
            elif mid == _DISTANCE_SENSOR:
                self._range(m, addr)
            elif mid == _ODOMETRY:
                smp, why = self._odometry(m)
                self._sample(smp, why, m.time_usec, addr)
                if self.lockstep and self.range_msgs:  # this datagram's: its sample not flown
                    self.range_counts["with_sample_not_flown"] += len(self.range_msgs)
                    self.range_msgs.clear()
            elif mid == _FIN_STATUS:
                self._fin_status(m.actuator[0], m.time_usec, addr,
                                 m.actuator[1] if self.three_d else None)
            elif mid == _HEARTBEAT:
                if m.system_status == mavlink.MAV_STATE_POWEROFF and addr == self.last_plant_addr:
                    self.done = True
            else:
                self._drop(BadInput.UNEXPECTED, m.get_type())
        if not msgs and dec.bad_total > before:
            self.dropped += 1
            self.warn("decode", f"plant link: {dec.last_error}"[:100])
        if self.lockstep and self.range_msgs:  # after the ODOMETRY, or no sample at all
            n = len(self.range_msgs)
            self.range_msgs.clear()
            self.range_counts["orphan"] += n
            self._range_bad(BadInput.UNEXPECTED, "orphan",
                            f"{n} DISTANCE_SENSOR without a sample after them in the datagram",
                            count=False)

    # --- fin status, samples and the timeline (range readings: nav_ranges) -----------------
    def _fin_status(self, v: float, time_usec: int, addr, rudder: float | None = None) -> None:
        """The fin angles [rad] reported (``rudder``: the 3-D rudder pair's, or None)."""
        if addr != self.plant_addr and self.plant_addr is not None:
            self._foreign(addr, self.sysid, self.compid, "fin status (another address)")
        elif not math.isfinite(v) or abs(v) > math.pi or (
                rudder is not None and not (math.isfinite(rudder) and abs(rudder) <= math.pi)):
            self._drop(BadInput.INVALID, "fin angle non-finite or out of range")
        elif time_usec >= self.fin_usec:
            self.fin_angle, self.fin_usec = v, int(time_usec)
            if rudder is not None:
                self.rudder_angle = rudder

    def _sample(self, smp: Sample | None, why: str, tu: int, addr) -> None:
        tu = int(tu)
        if self.plant_addr is not None and addr != self.plant_addr:
            self._foreign(addr, self.sysid, self.compid, "sample (another address)")
            return
        last = self.last_time_usec
        line = self._line_usec  # the timeline: the last time of the plant, valid or not
        now = self.clock()
        allowed = (now - self._line_wall) * 1e6 + self._jump_us
        if smp is None:
            self._drop(BadInput.INVALID, why)
            # the plant itself sent it (bound, or the one bound before a release), later than
            # the last valid sample and not a jump ahead of the timeline
            plant = self.plant_addr is not None or addr == self.last_plant_addr
            if self.lockstep and plant and tu > last and tu - line <= allowed:
                if tu > line:
                    self._line_usec, self._line_wall = tu, now
                self.on_invalid(tu, addr)
            return
        if tu == last:
            self.repeats += 1
            self._drop(BadInput.TIME, f"repeated time {tu} us")
            if self.lockstep:  # (also after a release: the same plant)
                self.on_repeat(tu, addr if addr == self.last_plant_addr else None)
            return
        if line >= 0 and not 0 < tu - line <= allowed:
            if self._candidate(tu, addr, now):
                return
            if self.on_resync is not None:
                self.on_resync(last, tu)
        else:
            if self._cand_n:
                self.tj["outliers_dropped"] += 1
                self._cand_n = 0
            if self.lockstep and last >= 0 and tu - last > self._gap_us:
                self.time_gaps += 1
        self.last_time_usec = self._line_usec = tu
        self._line_wall = now
        if self.plant_addr is None:
            self.plant_addr = self.last_plant_addr = addr
        self.on_sample(smp)

    def _candidate(self, tu: int, addr, now: float) -> bool:
        """A valid sample off the timeline: True when it is dropped, False when it confirms a
        clock change (the caller resynchronises and flies it)."""
        d_s = (tu - self._line_usec) * 1e-6
        if -self._jump_us <= tu - self._line_usec <= 0:
            # behind by at most TIME_JUMP_S: stale (reordered, replayed), never a candidate, so
            # the time base never moves backwards by less than the bound (issue #22 item 10)
            self.tj["stale_dropped"] += 1
            self.ep.decoder.bad(BadInput.TIME, f"stale sample {d_s:+.3f} s behind the timeline")
            self.dropped += 1
            if self.lockstep:  # the held command, so a plant behind by a little is not stuck
                self.on_repeat(tu, addr)
            return True
        if self._cand_n and tu == self._cand_tu:  # the candidate re-sent: the plant waits on it
            self._drop(BadInput.TIME, f"time jump candidate {tu} us re-sent")
            if self.lockstep:
                self.on_repeat(tu, addr)
            return True
        run = (self._cand_n > 0 and tu > self._cand_tu and
               tu - self._cand_tu <= (now - self._cand_wall) * 1e6 + self._jump_us)
        if not run:
            if self._cand_n:
                self.tj["outliers_dropped"] += 1
            self._cand_n = 0
            self._cand_event = d_s > 0 or d_s < -TIME_JUMP_S
            if self._cand_event:
                self.tj["detected"] += 1
                self.warn("time_jump", f"plant link: time jump {d_s:+.3f} s (sample {tu} us); "
                          f"dropped unless {TIME_RESYNC_N} consistent samples confirm it")
        self._cand_n += 1
        self._cand_tu, self._cand_wall = tu, now
        if self._cand_n >= TIME_RESYNC_N:
            self._cand_n = 0
            self.tj["resyncs"] += 1
            if not self._cand_event:
                self.tj["detected"] += 1
            self.warn("time_resync", f"plant link: time base resynchronised: jump of "
                      f"{d_s:+.3f} s confirmed by {TIME_RESYNC_N} samples")
            return False
        self.tj["candidates_dropped"] += 1
        self.ep.decoder.bad(BadInput.TIME, f"time {d_s:+.3f} s off the timeline")
        self.dropped += 1
        if self.lockstep and self._cand_n >= 2:
            self.on_repeat(tu, addr)
        return True

    # --- output -----------------------------------------------------------------------------
    def answer(self, time_usec: int, cmd: float, armed: bool, addr=None) -> None:
        """HIL_ACTUATOR_CONTROLS echoing ``time_usec`` with the command [rad] (3-D: and
        :attr:`rudder_cmd`), to the bound plant (or ``addr`` when none is bound)."""
        to = self.plant_addr if self.plant_addr is not None else addr
        if to is not None:
            ep = self.ep
            if self.three_d:
                ep.sendto(ep.pack_actuator2(time_usec, cmd, self.rudder_cmd, armed,
                                            self.lockstep), to)
            else:
                ep.sendto(ep.pack_actuator(time_usec, cmd, armed, self.lockstep), to)

    def stats(self) -> dict:
        dp = self.ep.decoder
        out = {"datagrams": dp.datagrams, "packets": dp.packets, "bad": dict(dp.counts),
               "bad_total": dp.bad_total, "dropped_datagrams_or_samples": self.dropped,
               "repeated_samples": self.repeats, "sent": self.ep.sent,
               "send_errors": self.ep.send_errors, "last_error": dp.last_error,
               "plant_ids": [self.sysid, self.compid], "foreign": self.foreign,
               "foreign_senders": len(self.foreign_senders),
               "time_jumps": dict(self.tj), "time_gaps": self.time_gaps}
        if self.range_counts["received"] or self.range_counts["foreign"]:
            out["ranges"] = dict(self.range_counts)
        if dp.signing is not None:
            out["signing"] = dict(dp.signing.counts)
        return out
