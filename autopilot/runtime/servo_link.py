"""The autopilot's side of the fin-servo CAN link: command out, status in.

What the runtime calls (times are the runtime's clock: simulation time in lockstep,
``time.monotonic()`` in real time; nothing here sleeps or reads a clock):

    bus = open_bus()                                   # python-can's way: socketcan vcan0 default
    link = ServoLink(bus, lockstep=True)
    every control step k at time t:
        link.poll(t)                                   # drain FIN_STATUS / FIN_HEARTBEAT, never blocks
        link.send_command(delta_c_rad, t, step=k)      # FIN_CMD, counter rolling, CRC
        # lockstep only, when the next plant step needs the servo's angle:
        st = link.wait_step(k + 1, t, wall_timeout_s=0.5) # blocks on the socket, bounded
    link.close()

``link.status`` / ``link.t_status`` are the last valid FIN_STATUS and the time it was received,
``link.fin_angle_rad`` the last measured fin angle, ``link.stats()`` the counters (sent,
clipped, refused frames by reason, lost frames, conflicts, authentication) for summary.json /
SYS_STATUS. Watching the servo (silent, not following, fault bits) is the failsafe supervisor's
job (:mod:`autopilot.supervisor`), fed from these.

``link.conflict`` (latched; the supervisor's SERVO_CONFLICT) says a second sender of one of the
link's frame ids was seen (docs/can-security.md), counted by reason in ``stats()``:

* ``conflict_foreign_cmd``: a FIN_CMD or FIN_CMD_AUTH frame this link did not send (one of
  its last 16 frames coming back byte for byte is its own, echoed by an interface that loops
  frames back, counted in ``echoes``) once the link has sent a command
  (a reader that never commands, as the plant's link, owns no command id);
* ``conflict_status_counter``: a FIN_STATUS / FIN_HEARTBEAT / FIN_ALERT with the counter of the
  last accepted frame of its id but other bytes (two sources with one counter; a byte-identical
  repeat is a retransmission);
* ``conflict_status_stale``: a frame of those ids with a stale counter (behind, or more than
  7 ahead) less than ``live_s`` after the last accepted one (the servo's own stream cannot jump
  so: a second source interleaved with it; a servo that restarts is silent for longer);
* ``conflict_servo_reported``: the servo's FIN_ALERT says it saw conflicting commands or a
  foreign status source (``servo_conflicts``, ``servo_auth_fails``: its counts);
* ``conflict_auth_replay``: with a key, a validly authenticated but replayed frame.

A 3-D vehicle's link (``rudder=True``, issue 24) also sends RUD_CMD (after the FIN_CMD of the
same step: :meth:`ServoLink.send_pair`) and reads RUD_STATUS (:meth:`ServoLink.rudder_report`):
its own counter, its conflicts (``rudder_conflict_*``; they latch ``conflict`` too: a second
sender on the bus). A one-pair link knows neither id (a RUD_* frame is ``rx_unknown_id``).

Authentication (``key``, off by default): every FIN_CMD is followed by its FIN_CMD_AUTH;
servo frames are acted upon only once their FIN_SRV_AUTH verifies (``auth_*`` in stats();
refused frames are counted and dropped). :func:`load_can_key` reads the key file.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import can

from . import servo_codec as sc
from .can_bus import drain, load_can_key, open_bus, wait_for  # re-exported: their old home
from .canlog import log_frame, rx_time, stamp_of
from .fin_report import FinReport

__all__ = ["open_bus", "ServoLink", "load_can_key", "drain", "wait_for"]


class ServoLink:
    """Command sender and status reader of one fin servo on a python-can bus (the DBC
    profile; a :class:`autopilot.runtime.fin_servo.FinServo`).

    Args:
        bus: a python-can Bus (``open_bus()``, or any :class:`can.BusABC`), or None to only
            encode (``last_frame``).
        lockstep: set the LOCKSTEP bit and expect one status per command (step k -> k + 1).
        log: an optional python-can Listener (e.g. ``can.Logger("x.log")``) given every frame
            sent and received.
        key: the authentication key (:func:`load_can_key`), or None: no authentication.
        live_s: a stale status counter within this long [s, of the ``now`` clock] after the
            last accepted frame of its id is a second source (module docstring).
        log_epoch_s: lockstep: the CAN log's stamps are this epoch [s] + simulated time (the
            tlogs'; :mod:`.canlog`); real time logs on the wall clock.
        rudder: a 3-D vehicle's link: the rudder pair on RUD_CMD / RUD_STATUS too.
    """

    def __init__(self, bus: can.BusABC | None, *, lockstep: bool = False,
                 log: can.Listener | None = None, key: bytes | None = None,
                 live_s: float = 0.05, log_epoch_s: float | None = None,
                 rudder: bool = False) -> None:
        self.bus = bus
        self.lockstep = lockstep
        self.log = log
        self.log_epoch_s = log_epoch_s
        self.live_s = float(live_s)
        self.rudder = bool(rudder)
        self.decoder = sc.Decoder(accept=(sc.STATUS_ID, sc.HEARTBEAT_ID, sc.ALERT_ID)
                                  + ((sc.RUD_STATUS_ID,) if rudder else ()))
        self._cmd_ids = (sc.CMD_ID, sc.CMD_AUTH_ID) + ((sc.RUD_CMD_ID,) if rudder else ())
        #: the rudder pair's side: its counter, last angle sent [deg], frames, status, conflicts
        self.rudder_counter = 0
        self.rudder_last_cmd_deg = 0.0
        self.rudder_unsent = 0  # send_pair on a one-pair link: rudder commands not sent
        self.last_rudder_frame: can.Message | None = None
        self.last_rudder_auth_frame: can.Message | None = None
        self.rudder_status: sc.RudderStatus | None = None
        self.rudder_t_status: float | None = None
        self.rudder_conflicts: dict[str, int] = {k: 0 for k in (
            "foreign_cmd", "status_counter", "status_stale")}
        self.signer = sc.Signer(key, sc.CMD_AUTH_ID) if key is not None else None
        self.verifier = sc.Verifier(key) if key is not None else None
        self.next_step = 0
        self.alert: sc.Alert | None = None
        self.conflicts: dict[str, int] = {k: 0 for k in (
            "foreign_cmd", "status_counter", "status_stale", "servo_reported", "auth_replay")}
        self._last_ok: dict[int, tuple[bytes, float]] = {}
        self._replays = 0
        self.counter = 0
        self.sent = 0
        self.clipped = 0
        self.nonfinite = 0
        self.send_errors = 0
        self.last_cmd_deg = 0.0
        self.last_frame: can.Message | None = None
        self.status: sc.Status | None = None
        self.heartbeat: sc.Heartbeat | None = None
        self.t_status: float | None = None
        #: a second sender of one frame id was seen (latched; the supervisor's SERVO_CONFLICT)
        self.conflict = False
        #: the last frames sent: one coming back byte for byte is our own, echoed by the
        #: interface (python-can's udp_multicast, receive_own_messages), not a second sender
        self._echo: deque[tuple[int, bytes]] = deque(maxlen=16)
        self.echoes = 0

    @property
    def fault(self) -> bool:
        """The last valid FIN_STATUS carries a fault bit (the supervisor's SERVO_FAULT)."""
        return self.status is not None and bool(self.status.faults)

    @property
    def fin_angle_rad(self) -> float | None:
        """The last measured fin angle [rad] (None before the first status)."""
        return None if self.status is None else math.radians(self.status.meas_deg)

    def send_command(self, angle_rad: float, now: float, *, step: int | None = None,
                     enable: bool = True) -> sc.Command:
        """Send FIN_CMD for the control step ``step`` at time ``now`` (with a key, then its
        FIN_CMD_AUTH).

        ``step`` None: one more than the last step sent (the servo accepts steps that go up,
        in both clocks: sim_plant.processes.servo_guard.CommandGuard). The angle is clipped to the
        protocol range (+-180 deg, counted in ``clipped``); a non-finite angle is replaced by
        the last one sent (counted in ``nonfinite``).
        """
        if step is None:
            step = self.next_step
        self.next_step = (int(step) + 1) & 0xFFFFFFFF
        return self._command(sc.CMD_ID, angle_rad, now, int(step), enable)

    def send_pair(self, elev_rad: float, rudder_rad: float, now: float, *,
                  step: int | None = None,
                  enable: bool = True) -> tuple[sc.Command, sc.RudderCommand | None]:
        """A 3-D vehicle's step: FIN_CMD (the elevator pair, ``elev_rad``), then RUD_CMD (the
        rudder pair, ``rudder_rad`` [rad]), both of control step ``step`` (as
        :meth:`send_command`: clipped, a non-finite angle that pair's last one). On a one-pair
        link the rudder is not sent (``rudder_unsent``; its command None)."""
        cmd = self.send_command(elev_rad, now, step=step, enable=enable)
        if not self.rudder:
            self.rudder_unsent += 1
            return cmd, None
        return cmd, self._command(sc.RUD_CMD_ID, rudder_rad, now, cmd.step, enable)

    def _command(self, fid: int, angle_rad: float, now: float, step: int, enable: bool):
        """One command frame (FIN_CMD or RUD_CMD) of ``step`` and, with a key, its
        authenticator; the pair's counter and last angle move on."""
        rud = fid == sc.RUD_CMD_ID
        last = self.rudder_last_cmd_deg if rud else self.last_cmd_deg
        if isinstance(angle_rad, (int, float)) and math.isfinite(angle_rad):
            deg = math.degrees(angle_rad)
            if abs(deg) > sc.ANGLE_MAX_DEG:
                deg = math.copysign(sc.ANGLE_MAX_DEG, deg)
                self.clipped += 1
        else:
            deg = last
            self.nonfinite += 1
        cmd = (sc.RudderCommand if rud else sc.Command)(
            round(deg, 2), enable, self.rudder_counter if rud else self.counter,
            step & 0xFFFFFFFF, self.lockstep)
        data = sc.encode_command(cmd, fid)
        msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False, timestamp=now)
        self._send(msg, now)
        auth = None
        if self.signer is not None:
            auth = can.Message(arbitration_id=sc.CMD_AUTH_ID, data=self.signer.sign(fid, data),
                               is_extended_id=False, timestamp=now)
            self._send(auth, now)
        if rud:
            self.last_rudder_frame, self.last_rudder_auth_frame = msg, auth
            self.rudder_counter = (self.rudder_counter + 1) & 0x0F
            self.rudder_last_cmd_deg = cmd.angle_deg
        else:
            self.last_frame = msg
            if auth is not None:
                self.last_auth_frame = auth
            self.counter = (self.counter + 1) & 0x0F
            self.sent += 1
            self.last_cmd_deg = cmd.angle_deg
        return cmd

    last_auth_frame: can.Message | None = None

    def rudder_report(self) -> FinReport | None:
        """The rudder pair's servo (RUD_STATUS; None on a one-pair link)."""
        if not self.rudder:
            return None
        st = self.rudder_status
        return FinReport(self.rudder_t_status,
                         None if st is None else math.radians(st.meas_deg),
                         st is not None and bool(st.faults), any(self.rudder_conflicts.values()))

    def _send(self, msg: can.Message, now: float | None = None) -> None:
        if now is None:  # the time the frame was made for
            now = float(msg.timestamp)
        self._echo.append((int(msg.arbitration_id), bytes(msg.data)))
        if self.bus is not None:
            try:
                self.bus.send(msg)
            except can.CanError:
                self.send_errors += 1
        log_frame(self.log, msg, rx=False, stamp=stamp_of(self.lockstep, now, self.log_epoch_s))

    def _conflict(self, reason: str, fid: int = 0) -> None:
        if fid in (sc.RUD_CMD_ID, sc.RUD_STATUS_ID):
            self.rudder_conflicts[reason] += 1
        else:
            self.conflicts[reason] += 1
        self.conflict = True

    def handle(self, msg: can.Message, now: float) -> sc.Status | sc.Heartbeat | sc.Alert | None:
        """Decode one received frame (for a caller that reads the bus); ``now`` is the time
        of reception [s] (``t_status`` of a valid status, the log's timestamp in lockstep).
        The frame object acted upon, or None (refused, counted; or held for its
        authenticator)."""
        log_frame(self.log, msg, rx=True,
                  stamp=stamp_of(self.lockstep, now, self.log_epoch_s, msg))
        fid = int(msg.arbitration_id)
        plain = not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame)
        if plain and fid in self._cmd_ids and self.sent > 0:
            key = (fid, bytes(msg.data))
            if key in self._echo:  # our own frame looped back (an interface that echoes)
                self._echo.remove(key)
                self.echoes += 1
                return None
            self._conflict("foreign_cmd", fid)  # our command ids: someone else sends them
            return None
        if plain and fid == sc.SRV_AUTH_ID:
            if self.verifier is None:
                self.decoder.counters["auth_unused"] += 1
                return None
            got = self.verifier.check(bytes(msg.data))
            if self.verifier.counts["auth_replay"] > self._replays:
                self._replays = self.verifier.counts["auth_replay"]
                self._conflict("auth_replay")
            if got is None:
                return None
            fid, data, obj = got
            return self._finish(fid, data, obj, now, rx_time(self.lockstep, now, msg))
        obj = self.decoder.validate(msg)
        if obj is None:
            return None
        if self.verifier is not None:
            self.verifier.hold(fid, bytes(msg.data), obj)
            return None
        return self._finish(fid, bytes(msg.data), obj, now,
                            rx_time(self.lockstep, now, msg))

    def _finish(self, fid: int, data: bytes, obj, now: float, t_rx: float):
        """The counter check of a validated (and authenticated) frame; the conflict checks.
        ``t_rx`` [s]: when the frame came off the bus (:func:`~.canlog.rx_time`), to judge a
        stale counter's distance from the last frame (a gap the interface's full queue left
        is the servo's stream going on, not a second source)."""
        last = self._last_ok.get(fid)
        dec = self.decoder
        got = dec.finish(fid, obj)
        if got is None:
            reason = dec.last_reason
            if reason == "repeated_counter" and last is not None and last[0] != data:
                self._conflict("status_counter", fid)
            elif reason == "stale_counter" and last is not None and t_rx - last[1] < self.live_s:
                self._conflict("status_stale", fid)
            else:
                return None
            # a second source: the frame that continues the stream followed before the last
            # accepted one (the interleaved forged frame took the counter) is the servo's own
            # stream going on: follow it, so one forged frame costs no genuine status
            tracker = dec.trackers[fid]
            if not tracker.continues_prev(int(obj.counter)):
                return None
            tracker.follow(int(obj.counter))
            dec.counters[reason] -= 1
            dec.counters["ok"] += 1
            dec.last_reason = "ok"
            got = obj
        self._last_ok[fid] = (data, t_rx)
        if isinstance(got, sc.RudderStatus):
            self.rudder_status = got
            self.rudder_t_status = now
        elif isinstance(got, sc.Status):
            self.status = got
            self.t_status = now
        elif isinstance(got, sc.Heartbeat):
            self.heartbeat = got
        elif isinstance(got, sc.Alert):
            self.alert = got
            if got.conflict and not self.conflicts["servo_reported"]:
                self._conflict("servo_reported")
        return got

    def poll(self, now: float) -> list[sc.Status]:
        """Drain every frame waiting on the bus without blocking; the valid statuses in order."""
        return drain(self.bus, self.handle, now, sc.Status)

    def wait_step(self, step: int, now: float, wall_timeout_s: float) -> sc.Status | None:
        """Lockstep: read until the status of ``step`` (STEP_LSB = step mod 256) arrives.

        Blocks on the socket only, at most ``wall_timeout_s`` of wall time in all; None if it
        did not come. ``now`` is the (simulation) time of reception of these frames.
        """
        want = step & 0xFF
        return wait_for(self.bus, self.handle, now, wall_timeout_s,
                        lambda o: type(o) is sc.Status and o.step_lsb == want)

    def wait_pair(self, step: int, now: float, wall_timeout_s: float
                  ) -> tuple[sc.Status | None, sc.RudderStatus | None]:
        """Lockstep: read until FIN_STATUS and (a 3-D link) RUD_STATUS of ``step`` arrive, at
        most ``wall_timeout_s`` of wall time in all; (elevator's, rudder's), None for one that
        did not come."""
        want = step & 0xFF
        got: dict[type, sc.Status] = {}

        def take(o: object) -> bool:
            if isinstance(o, sc.Status) and o.step_lsb == want:
                got[type(o)] = o
            return sc.Status in got and (not self.rudder or sc.RudderStatus in got)

        wait_for(self.bus, self.handle, now, wall_timeout_s, take)
        return got.get(sc.Status), got.get(sc.RudderStatus)  # type: ignore[return-value]

    def stats(self) -> dict[str, Any]:
        d: dict[str, Any] = {"sent": self.sent, "clipped": self.clipped,
                             "nonfinite": self.nonfinite, "send_errors": self.send_errors}
        d.update({f"rx_{k}": v for k, v in self.decoder.counters.items()})
        d["conflict"] = self.conflict
        d["echoes"] = self.echoes
        d.update({f"conflict_{k}": v for k, v in self.conflicts.items()})
        a = self.alert
        d["servo_conflicts"] = a.conflicts if a is not None else 0
        d["servo_auth_fails"] = a.auth_fails if a is not None else 0
        if self.verifier is not None:
            d.update(self.verifier.counts)
        if self.rudder:  # a 3-D link's rudder pair (a 2-D link's summary is as it was)
            d.update({f"rudder_conflict_{k}": v for k, v in self.rudder_conflicts.items()})
            d["rudder_counter"] = self.rudder_counter
        if self.rudder_unsent:
            d["rudder_unsent"] = self.rudder_unsent
        return d

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
