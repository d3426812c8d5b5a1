"""``auv-servo``: the simulated fin servo as a CAN node (protocol: autopilot/data/fin_servo.dbc,
or DroneCAN with ``--protocol dronecan``: sim_plant/processes/servo_dronecan.py, docs/dronecan.md).

    auv-servo [--interface socketcan] [--channel vcan0] [--clock realtime|lockstep]
              [--period 0.005] [--lambda 0.1] [--limit 30] [--rate-limit DEG_PER_S]
              [--timeout 0.2] [--safe-angle 0] [--fault KIND[=VALUE][@T]]... [--report-faults]
              [--log FILE.log] [--summary FILE.json] [--ready-file FILE] [--duration S]
              [--stall-timeout 5] [--can-key FILE] [--step-window 16]
              [--protocol|--servo-protocol dbc|dronecan] [--node-id 20] [--actuator-id 1]
              [--pairs 1|2] [--rudder-actuator-id 2]

The fin: delta_dot = clip((c - delta) / lambda, -R, R), c the command clipped to +-limit, R the
rate limit (none by default, as the plant's fin), integrated exactly (a linear ramp at R, then the
exponential). States (FIN_STATUS.STATE): DISABLED until the first command with ENABLE = 1 and
after ENABLE = 0 (drive off: the fin stays where it is); ENABLED (tracking); TIMEOUT when no
valid command came for ``--timeout`` s while enabled: the fin goes to ``--safe-angle``, and the
next valid command resumes tracking; SAFE (only with ``--report-faults``): an overcurrent (the fin
stuck while driven more than 1 deg away) lasting 0.5 s latches the drive off until a command with
ENABLE = 0 and then 1.

Faults (``--fault``, repeatable; T is the servo's time, default 0):
``stuck`` the fin freezes; ``offset=DEG`` (default 5) it settles at command + DEG (a slipped
coupling: the sensor reads the fin); ``slow=DEG_PER_S`` (default 5) the rate limit drops to that;
``silent`` it stops transmitting (status and heartbeat) but still acts on commands. Without
``--report-faults`` a fault is hidden (a servo without diagnostics: the autopilot's monitor has
to find it); with it the FAULT_* bits say which.

Fin pairs (``--pairs``, issue 24): 1 (default) the elevator pair alone (a 2-D vehicle); 2 a 3-D
vehicle's elevator and rudder pairs on this one node, each with its own model of the same
configuration (lag, limit, rate limit, timeout, safe angle): the DBC profile answers RUD_CMD
with RUD_STATUS, the DroneCAN one takes the ArrayCommand's second entry (actuator
``--rudder-actuator-id``, default 2: the autopilot's DC_ACT_ID_R) and answers its Status. A
fault names its pair, ``--fault rudder:jam=20@30`` (``elevator:`` is the default; a rudder fault
needs ``--pairs 2``).

Clocks:

* ``realtime``: a monotonic-clock loop; FIN_STATUS every ``--period`` s, FIN_HEARTBEAT at 1 Hz;
  the model is advanced to the arrival time of each command. The servo's time T counts from the
  first valid command (so ``--fault stuck@1`` means one second into the commanding).
* ``lockstep``: the servo has no clock of its own; it steps on the simulation time carried by the
  command: FIN_CMD with LOCKSTEP = 1 and STEP = k means "the command of control step k, at
  t_k = k * period". The servo advances its model to t_k with the command it held (a gap in the
  steps is integrated too, with the command timeout applied in simulated time), takes the new
  command, integrates over [t_k, t_k + period] and answers one FIN_STATUS with STEP_LSB =
  (k + 1) mod 256 and the angle at t_{k+1}; FIN_HEARTBEAT when a simulated second is crossed. The
  output is a function of the command sequence only, whatever the wall-clock timing, so the chain
  plant -> MAVLink -> autopilot -> CAN -> servo -> CAN -> plant is deterministic when the
  autopilot sends the command of step k and the plant waits for the status of step k + 1 before
  integrating [t_k, t_{k+1}] (ServoLink.wait_step). A repeated frame (same counter, same bytes)
  is a retransmission and re-sends the last status.

Command acceptance, both clocks (:class:`CommandGuard`, docs/can-security.md): a FIN_CMD is
acted upon when its STEP is 1..``--step-window`` (16) ahead of the last accepted one; a STEP
farther ahead or behind (a forged or replayed frame) is refused and counted as a conflict unless
the sender was quiet for the command timeout (a restart) or a consistent run of 4 such frames
came with no accepted command in between. Conflicts and foreign FIN_STATUS frames (a second
servo) go to the autopilot in FIN_ALERT. A conflicting command once armed (a command with
ENABLE = 1 taken) latches SAFE (``--on-conflict safe``, the default): every command ignored, the
fin driven to ``--conflict-angle`` (+5 deg), STATE = SAFE, until a power cycle; in lockstep the
frames still clock the model (:class:`SafeClock`), so the plant keeps its status per step. ``--can-key FILE``: commands are acted upon only once
their FIN_CMD_AUTH verifies, and every frame sent is followed by its FIN_SRV_AUTH. Before the first command frame it waits
  without a timeout (its peers may still be starting). With no frame for ``--stall-timeout`` s of
  wall time the node exits with status 3 instead of hanging. Fault times T are simulated times.

``--log FILE`` records every frame sent (``T``) and received (``R``) (python-can Logger; ``.log``
is candump's format through can.CanutilsLogWriter; lockstep stamps frames with ``--tlog-epoch``
(the tlogs' epoch: default SOURCE_DATE_EPOCH, else the start time) + the simulated time, so a
run with one epoch gives the same log every time; real time with the wall clock). The bus is chosen the python-can way: ``--interface`` /
``--channel`` / ``--bitrate``, else python-can's environment variables (CAN_INTERFACE,
CAN_CHANNEL, ...) and configuration files, else socketcan on vcan0. Exit status: 0 done
(``--duration`` reached or SIGTERM/SIGINT), 2 bad usage, 3 stalled (lockstep), 1 other.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import time
from collections import Counter, deque
from collections.abc import Sequence

from ..models.servo_model import (  # noqa: F401 (re-exported: the servo model lives there)
    _BITS,
    FAULT_KINDS,
    OVERCURRENT_BIT,
    PROTECT_TIME_S,
    STATE_DISABLED,
    STATE_ENABLED,
    STATE_SAFE,
    STATE_TIMEOUT,
    Fault,
    ServoConfig,
    ServoModel,
    _move,
    faults_of,
    parse_fault,
)
from .servo_base import (  # noqa: F401 (re-exported: the names both nodes share live there)
    HEARTBEAT_PERIOD_S,
    SafeClock,
    log_stamp,
    put,
    run_lockstep_loop,
    run_realtime_loop,
    safe_summary,
)
from .servo_guard import CommandGuard

__all__ = ["Fault", "ServoConfig", "ServoModel", "parse_fault", "main", "build_parser", "status_of"]

#: the command guard's verdicts that say a second command stream is on the bus (SAFE latch)
_STREAM_CONFLICTS = frozenset(("same_seq", "far_step", "old_step"))
_log = logging.getLogger(__name__)


def status_of(m: ServoModel, counter: int, step_lsb: int):
    """The FIN_STATUS the servo reports for its model state (angles on the 0.01 deg grid)."""
    from autopilot.runtime import servo_codec as sc

    return sc.Status(round(max(-180.0, min(180.0, m.x)), 2), round(m.tracked(), 2),
                     m.state, m.fault_bits(), counter & 0x0F, step_lsb & 0xFF)


# --- the node --------------------------------------------------------------------------------


class _Stop(Exception):
    pass


def _on_signal(signum, _frame):
    raise _Stop(signal.Signals(signum).name)


class ServoNode:
    """The servo model on a python-can bus (see the module docstring for both clocks).

    Args:
        bus: a python-can bus (anything with ``send(msg)``, ``recv(timeout)``).
        model: the servo model it drives.
        period_s: the status period in real time, the control period h in lockstep [s].
        lockstep: step on the commands' STEP (module docstring) instead of a clock.
        log: an optional python-can Listener given every frame sent and received.
        key: the authentication key file's bytes (docs/can-security.md), or None (off).
        step_window: the acceptance window of :class:`CommandGuard` (None: its default).
        rudder_model: a 3-D vehicle's servo (issue 24): the rudder pair's model too, answering
            RUD_CMD with RUD_STATUS (its own guard, counters and SAFE latch: :attr:`rudder`, a
            channel of this node; the node's FIN_HEARTBEAT, FIN_ALERT and authenticators
            cover both). None: the elevator pair alone, as before.
    """

    def __init__(self, bus, model: ServoModel, *, period_s: float, lockstep: bool,
                 log=None, key: bytes | None = None, step_window: int | None = None,
                 rudder_model: ServoModel | None = None, _ids: tuple[int, int] | None = None
                 ) -> None:
        from autopilot.runtime import servo_codec as sc

        self.sc = sc
        self.cmd_id, self.status_id = _ids if _ids is not None else (sc.CMD_ID, sc.STATUS_ID)
        self.parent: ServoNode | None = None
        self._route: ServoNode = self  # the channel the frame being handled is for
        self.bus = bus
        self.model = model
        self.period = period_s
        self.lockstep = lockstep
        self.log = log
        self.log_epoch_s: float | None = None  # lockstep: the CAN log's epoch (log_stamp)
        # the counter is checked by the guard (which commits it only for accepted frames)
        self.decoder = sc.Decoder(accept=(self.cmd_id,), check_counter=False)
        self.guard = CommandGuard(window=step_window, quiet_s=model.cfg.cmd_timeout_s)
        self.signer = sc.Signer(key, sc.SRV_AUTH_ID) if key is not None else None
        self.verifier = sc.Verifier(key) if key is not None else None
        self.status_counter = 0
        self.hb_counter = 0
        self.alert_counter = 0
        self.alert_sent: tuple | None = None
        self.stats: Counter[str] = Counter()
        self.last_cmd_data: bytes | None = None
        self.last_status: bytes | None = None
        self.t_hb_next = 0.0
        self.t_first: float | None = None  # real time: monotonic of the first valid command
        self.t_origin = time.monotonic()
        self.step_offset = 0  # lockstep: model time of step s is (s + step_offset) * h
        self.safe_clock: SafeClock | None = None  # lockstep in SAFE (a second commander)
        self.seq_cadence: int | None = None  # the last STEP accepted in cadence (d = 1)
        # our latest frames: one coming back byte for byte is an echo of the interface
        # (udp_multicast, receive_own_messages), not a second servo
        self._echo: deque[tuple[int, bytes]] = deque(maxlen=16)
        self.rudder: ServoNode | None = None
        self.rudder_model = rudder_model
        if rudder_model is not None:
            r = ServoNode(bus, rudder_model, period_s=period_s, lockstep=lockstep, log=log,
                          step_window=step_window, _ids=(sc.RUD_CMD_ID, sc.RUD_STATUS_ID))
            r.parent, r.signer, r.verifier, r._echo = self, self.signer, self.verifier, self._echo
            r.stats = self.stats  # one node: its frame counts are the node's
            r.t_hb_next = math.inf  # the node's heartbeat is the elevator channel's
            self.rudder = r

    # frames
    def _send(self, fid: int, data: bytes, stamp: float) -> None:
        import can

        put(self, can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                              timestamp=stamp))
        if self.signer is not None and fid != self.sc.SRV_AUTH_ID:
            self._send(self.sc.SRV_AUTH_ID, self.signer.sign(fid, data), stamp)

    def _publish_status(self, stamp: float, step_lsb: int = 0) -> None:
        m = self.model
        data = self.sc.encode_status(status_of(m, self.status_counter, step_lsb), self.status_id)
        self.last_status = data
        if m.fault("silent") is not None:
            self.stats["tx_suppressed"] += 1
            return
        self._publish_alert(stamp)
        self.status_counter = (self.status_counter + 1) & 0x0F
        self._send(self.status_id, data, stamp)

    def alert(self):
        """The FIN_ALERT content now (a servo_codec.Alert, counter excluded)."""
        gs = [self.guard] + ([self.rudder.guard] if self.rudder is not None else [])
        fails = self.verifier.refused() if self.verifier is not None else 0
        return self.sc.Alert(sum(g.counts["conflicts"] for g in gs), fails,
                             any(g.cmd_conflict for g in gs), any(g.status_conflict for g in gs),
                             self.verifier is not None, sum(g.counts["adopted"] for g in gs), 0)

    def _publish_alert(self, stamp: float, again: bool = False) -> None:
        """FIN_ALERT when its content changed (``again``: also when unchanged but non-zero,
        with the heartbeat); never on a link without conflicts or refusals. (The rudder
        channel's: its node's.)"""
        if self.parent is not None:
            return self.parent._publish_alert(stamp, again)
        a = self.alert()
        key = (a.conflicts, a.auth_fails, a.cmd_conflict, a.status_conflict, a.adoptions)
        if key == self.alert_sent or (self.alert_sent is None and not any(key)):
            if not (again and any(key)):
                return
        self.alert_sent = key
        data = self.sc.encode_alert(self.sc.Alert(*key[:4], a.auth_on, key[4],
                                                  self.alert_counter))
        self.alert_counter = (self.alert_counter + 1) & 0x0F
        self.stats["alerts"] += 1
        self._send(self.sc.ALERT_ID, data, stamp)

    def _publish_heartbeat(self, stamp: float) -> None:
        m = self.model
        if m.fault("silent") is not None:
            return
        hb = self.sc.Heartbeat(min(65535, int(m.t)), round(m.current_a(), 2), 25, 24.0, 1,
                               self.hb_counter)
        self.hb_counter = (self.hb_counter + 1) & 0x0F
        self._send(self.sc.HEARTBEAT_ID, self.sc.encode_heartbeat(hb), stamp)
        self._publish_alert(stamp, again=True)

    def _receive(self, msg, stamp: float, now: float):
        """Decode a received frame, log it; the accepted (Command, data, verdict) or None.

        ``now`` is the guard's clock [s] (wall time: its quiet period). Refusals are counted:
        by reason in ``decoder.counters`` (the codec's checks; and ``repeated_counter`` for a
        repeated step, ``stale_counter`` for a real-time frame out of the window), by verdict in ``guard.counts``, ``verifier.counts`` with a key.
        """
        sc = self.sc
        self._route = self
        fid = int(getattr(msg, "arbitration_id", -1))
        plain = not (getattr(msg, "is_extended_id", False) or getattr(msg, "is_error_frame", False)
                     or getattr(msg, "is_remote_frame", False))
        if plain and fid == sc.RUD_CMD_ID and self.rudder is not None:
            self._route = self.rudder  # the rudder channel's command (it logs and counts it)
            return self.rudder._receive(msg, stamp, now)
        if self.log is not None:
            from autopilot.runtime.canlog import log_frame

            log_frame(self.log, msg, rx=True, stamp=log_stamp(self, stamp))
        self.stats["rx"] += 1
        if plain and (fid in (sc.STATUS_ID, sc.HEARTBEAT_ID, sc.ALERT_ID, sc.SRV_AUTH_ID) or (
                fid == sc.RUD_STATUS_ID and self.rudder is not None)):
            key = (fid, bytes(msg.data))
            if key in self._echo:  # our own frame looped back by the interface
                self._echo.remove(key)
                self.stats["echo"] += 1
                return None
            self.guard.foreign_status()
            return None
        if plain and fid == sc.CMD_AUTH_ID:
            if self.verifier is None:
                self.stats["auth_unused"] += 1
                return None
            got = self.verifier.check(bytes(msg.data))
            if got is None:
                if self.verifier.counts["auth_replay"] > self.stats["auth_replay_seen"]:
                    self.stats["auth_replay_seen"] = self.verifier.counts["auth_replay"]
                    self.guard._conflict()  # a recorded command sent again: a second sender
                return None
            _fid, data, cmd = got
            if _fid == sc.RUD_CMD_ID and self.rudder is not None:
                self._route = self.rudder
                return self.rudder._judge(cmd, data, now)
            return self._judge(cmd, data, now)
        cmd = self.decoder.validate(msg)
        if cmd is None:
            return None
        if self.verifier is not None:
            self.verifier.hold(fid, bytes(msg.data), cmd)
            return None
        return self._judge(cmd, bytes(msg.data), now)

    def _judge(self, cmd, data: bytes, now: float):
        if self.lockstep and not cmd.lockstep:
            self.stats["not_lockstep"] += 1
            return None
        before = self.guard.last
        verdict = self.guard.check(cmd, data, now)
        if verdict == "adopted" or (verdict == "ok" and (
                before is None or (int(cmd.step) - before) % self.guard.mod == 1)):
            self.seq_cadence = int(cmd.step)  # the last step that came in cadence (d = 1)
        if verdict in _STREAM_CONFLICTS and self.model.latch_conflict(self.model.t, verdict):
            self._latched_safe(verdict)
        if self.model.conflict_safe is not None and verdict not in ("retransmission", "resent"):
            # SAFE: no command is acted upon; in lockstep the frame may still clock the model
            if verdict in ("ok", "adopted"):
                self.decoder.finish(self.cmd_id, cmd)
            self.stats["safe_ignored"] += 1
            return cmd, data, "safe"
        if verdict in ("ok", "adopted"):
            self.decoder.finish(self.cmd_id, cmd)
            return cmd, data, verdict
        if verdict in ("retransmission", "resent", "same_seq"):
            self.decoder.counters["repeated_counter"] += 1
        elif not self.lockstep:
            self.decoder.counters["stale_counter"] += 1
        else:
            self.stats[verdict] += 1  # old_step / far_step
        self.decoder.last_reason = verdict
        if verdict == "retransmission" and self.lockstep and self.last_status is not None \
                and self.model.fault("silent") is None:
            self.stats["retransmissions"] += 1
            self._send(self.status_id, self.last_status, self.model.t)
        return None

    def _latched_safe(self, reason: str) -> None:
        """SAFE was latched now (a second commander): the lockstep clock of the SAFE state
        starts at the last step accepted in cadence (d = 1: a forged frame a few steps ahead
        does not move it); FIN_ALERT reports the conflict before the next FIN_STATUS (which
        says STATE SAFE)."""
        last = self.seq_cadence if self.seq_cadence is not None else (self.guard.last or 0)
        self.safe_clock = SafeClock(self.guard.mod, self.guard.window, last)
        _log.warning("second commander on the bus (%s): SAFE latched at t = %.3f s, fin to "
                     "%.1f deg", reason, self.model.t, self.model.cfg.conflict_angle_deg)

    def _answer(self, s: int) -> None:
        """Lockstep: after the model reached t_{k+1}: the heartbeat when a second was crossed,
        then FIN_STATUS with STEP_LSB = s + 1."""
        # heartbeat first: when a peer has the status of step k + 1 it has this frame too,
        # so every node sees the same frames at the same step (deterministic logs)
        if self.model.t >= self.t_hb_next - 1e-9:
            self._publish_heartbeat(self.model.t)
            self.t_hb_next = (math.floor(self.model.t / HEARTBEAT_PERIOD_S + 1e-9) + 1) \
                * HEARTBEAT_PERIOD_S
        self._publish_status(self.model.t, s + 1)

    def handle_lockstep(self, msg, now: float) -> bool:
        """One received frame in lockstep (``now``: the guard's clock [s]); True when a
        command was accepted and answered (heartbeat, alert, FIN_STATUS of step + 1). In SAFE
        the frames that :class:`SafeClock` takes advance the model (the fin to the conflict
        angle) and are answered the same way."""
        got = self._receive(msg, self.model.t, now)
        if got is None:
            self._publish_alert_between(self.model.t)
            return False
        return self._route._take_lockstep(got)

    def _take_lockstep(self, got) -> bool:
        """Lockstep: an accepted (Command, data, verdict) of this channel acted upon."""
        h = self.period
        cmd, data, verdict = got
        s = cmd.step
        if verdict == "safe":
            n = self.safe_clock.take(s)
            if n is None:
                self._publish_alert_between(self.model.t)
                return False
            self.model.advance(self.model.t + n * h)
            self.stats["steps"] += 1
            self.stats["safe_steps"] += 1
            self._answer(s)
            return True
        if verdict == "adopted":
            # a new stream: its steps map to the model time now (forward after a quiet
            # period: the gap is integrated as any gap; a confirmed run makes up no time)
            t_new = (s + self.step_offset) * h
            if t_new < self.model.t - 1e-9 or self.guard.last_adoption == "run":
                self.step_offset = int(round(self.model.t / h)) - s
        t_k = (s + self.step_offset) * h
        self.last_cmd_data = data
        self.model.command(t_k, cmd.angle_deg, cmd.enable)
        self.model.advance(t_k + h)
        self.stats["steps"] += 1
        self._answer(s)
        return True

    def _publish_alert_between(self, stamp: float) -> None:
        """A refusal between commands: tell the autopilot at once (it may be waiting)."""
        if self.model.fault("silent") is None:
            self._publish_alert(stamp)

    # clocks
    def run_lockstep(self, duration: float | None, stall_timeout: float) -> int:
        return run_lockstep_loop(self, duration, stall_timeout)

    def run_realtime(self, duration: float | None) -> int:
        return run_realtime_loop(self, duration)

    def publish_period(self, stamp: float, heartbeat: bool) -> None:
        """Real time, each period: FIN_STATUS (and RUD_STATUS), and FIN_HEARTBEAT when one is
        due."""
        self._publish_status(stamp)
        if self.rudder is not None:
            self.rudder.model.advance(max(self.model.t, self.rudder.model.t))
            self.rudder._publish_status(stamp)
        if heartbeat:
            self._publish_heartbeat(stamp)

    def take_command(self, got, t: float) -> None:
        """Real time: an accepted (Command, data, verdict) acted upon at model time t [s]."""
        cmd = got[0]
        if cmd.lockstep:
            self.stats["lockstep_in_realtime"] += 1
        self._route.model.command(t, cmd.angle_deg, cmd.enable)

    def summary(self) -> dict:
        m = self.model
        out = {
            "state": m.state, "angle_deg": m.x, "t": m.t,
            "rx_counters": dict(self.decoder.counters), "stats": dict(self.stats),
            "guard": dict(self.guard.counts),
            "conflict": {"cmd": self.guard.cmd_conflict, "status": self.guard.status_conflict},
            "safe": safe_summary(m),
        }
        if self.verifier is not None:
            out["auth"] = dict(self.verifier.counts)
        if self.rudder is not None:
            r = self.rudder
            out["rudder"] = {"state": r.model.state, "angle_deg": r.model.x,
                             "rx_counters": dict(r.decoder.counters), "guard": dict(r.guard.counts),
                             "safe": safe_summary(r.model)}
        return out


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line (``auv-servo: error: ...``) and status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="auv-servo", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--interface", default=None, help="python-can interface (default socketcan)")
    p.add_argument("--channel", default=None, help="python-can channel (default vcan0)")
    p.add_argument("--bitrate", type=int, default=None)
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime")
    p.add_argument("--period", type=float, default=0.005,
                   help="status period in real time; the control period h in lockstep [s]")
    p.add_argument("--lambda", dest="lambda_s", type=float, default=0.1, help="fin lag [s]")
    p.add_argument("--limit", type=float, default=30.0, help="mechanical limit [deg]")
    p.add_argument("--rate-limit", type=float, default=math.inf, help="[deg/s] (default none)")
    p.add_argument("--timeout", type=float, default=0.2, help="command timeout [s]")
    p.add_argument("--safe-angle", type=float, default=0.0,
                   help="the fin on a command timeout [deg]")
    p.add_argument("--conflict-angle", type=float, default=5.0, metavar="DEG",
                   help="the fin of the SAFE state latched on a second commander [deg] "
                        "(default +5: the vehicle climbs without looping; docs/can-security.md)")
    p.add_argument("--on-conflict", choices=("safe", "refuse"), default="safe",
                   help="a second commander: latch SAFE (default) or only refuse its frames")
    p.add_argument("--fault", action="append", default=[], metavar="KIND[=VALUE][@T]",
                   help="stuck, offset[=DEG], slow[=DEG_PER_S], silent; repeatable")
    p.add_argument("--report-faults", action="store_true",
                   help="set the FAULT_* bits (and allow the SAFE self-protection)")
    p.add_argument("--log", default=None, help="log every frame (.log: candump format)")
    p.add_argument("--summary", default=None, help="write counters as JSON on exit")
    p.add_argument("--ready-file", default=None, help="written with {pid} once on the bus")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this time [s] (simulated in lockstep)")
    p.add_argument("--can-key", default=None, metavar="FILE",
                   help="authenticate the CAN frames with this key (32 bytes, 64 hex digits or "
                        "a passphrase; docs/can-security.md); off by default")
    p.add_argument("--step-window", type=int, default=None, metavar="N",
                   help="accept a FIN_CMD STEP at most N ahead of the last accepted (default "
                        "16; farther only after a quiet period or a confirmed run)")
    p.add_argument("--protocol", "--servo-protocol", dest="protocol", choices=("dbc", "dronecan"),
                   default="dbc",
                   help="dbc: the project's own frames (fin_servo.dbc); dronecan: ArrayCommand / "
                        "Status / NodeStatus (docs/dronecan.md)")
    p.add_argument("--node-id", type=int, default=20,
                   help="dronecan: this servo's node id (1-125, default 20)")
    p.add_argument("--actuator-id", type=int, default=1,
                   help="dronecan: the actuator id it answers for (default 1: ids are 1-based, "
                        "as ArduPilot's)")
    p.add_argument("--command-type", choices=("position", "unitless"), default="position",
                   help="dronecan: the ArrayCommand command type this servo takes, as a real "
                        "servo is configured (another type is refused and counted): position "
                        "[rad] (default) or unitless [-1, 1]; the autopilot's DC_CMD_TYPE")
    p.add_argument("--unitless-deg", type=float, default=30.0,
                   help="dronecan, unitless: the fin angle +1 means [deg] (DC_CMD_SCALE_DEG)")
    p.add_argument("--pairs", type=int, choices=(1, 2), default=1,
                   help="fin pairs the node drives: 1 the elevator (default), 2 the elevator "
                        "and the rudder (a 3-D vehicle; DBC RUD_CMD / RUD_STATUS, DroneCAN "
                        "--rudder-actuator-id)")
    p.add_argument("--rudder-actuator-id", type=int, default=2,
                   help="dronecan, --pairs 2: the rudder pair's actuator id (default 2: "
                        "DC_ACT_ID_R; not --actuator-id)")
    p.add_argument("--tlog-epoch", default=None, metavar="SECONDS|now",
                   help="lockstep: the CAN log's stamps are this epoch (whole s since 1970) + "
                        "simulated time, the tlogs' (default: $SOURCE_DATE_EPOCH if set, else "
                        "the start time)")
    p.add_argument("--stall-timeout", type=float, default=5.0,
                   help="lockstep: exit 3 after this long without a frame [s, wall]")
    return p


def _open_log(path: str, channel: str | None):
    import can

    if path.endswith(".log"):
        return can.CanutilsLogWriter(path, channel=channel or "vcan0")
    return can.Logger(path)


def _check_writable(what: str, path: str) -> None:
    """Raise ValueError (one line) unless a file can be written at ``path`` (tried at start,
    so a bad --log / --summary / --ready-file path fails before the node joins the bus; the
    file is left as it was, or removed when the test created it)."""
    if os.path.isdir(path):
        raise ValueError(f"{what} {path}: is a directory")
    existed = os.path.exists(path)
    try:
        with open(path, "a"):
            pass
    except OSError as exc:
        raise ValueError(f"{what} {path}: {exc.strerror or exc}") from None
    if not existed:
        try:
            os.unlink(path)
        except OSError:
            pass


def _positive(name: str, v: float | None, allow_inf: bool = False) -> None:
    if v is None:
        return
    if not (v > 0 and (allow_inf or math.isfinite(v))):
        raise ValueError(f"{name} must be a positive number of seconds, got {v}")


def main(argv: Sequence[str] | None = None) -> int:
    """auv-servo's entry point; the exit status (module docstring). Bad usage (an unknown
    option, a NaN, negative or out-of-range number, a path that cannot be written, a bus that
    cannot be opened, an unreadable key file) gives one line ``auv-servo: error: ...`` on
    stderr and 2."""
    from autopilot.runtime.safe_io import set_prog

    set_prog("auv-servo")
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    key = None
    try:
        faults = tuple(parse_fault(f) for f in args.fault)
        if args.pairs == 1 and any(f.pair == "rudder" for f in faults):
            raise ValueError("--fault rudder:...: the node drives the elevator pair alone "
                             "(--pairs 2 for the rudder)")
        cfg = ServoConfig(args.lambda_s, args.limit, args.rate_limit, args.timeout,
                          args.safe_angle, args.report_faults, args.conflict_angle,
                          args.on_conflict)
        if not (math.isfinite(args.period) and 1e-4 <= args.period <= 1.0):
            raise ValueError("period must be in [0.0001, 1] s")
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError("duration must be positive")
        _positive("--stall-timeout", args.stall_timeout)
        if args.bitrate is not None and not 0 < args.bitrate <= 10_000_000:
            raise ValueError(f"--bitrate must be in (0, 10000000] bit/s, got {args.bitrate}")
        CommandGuard(window=args.step_window)  # range check
        for what, path in (("--log", args.log), ("--summary", args.summary)):
            if path is not None:
                _check_writable(what, path)
        if args.ready_file is not None:
            # never the ready file itself: its existence says "on the bus" to whoever waits
            if os.path.isdir(args.ready_file):
                raise ValueError(f"--ready-file {args.ready_file}: is a directory")
            _check_writable("--ready-file", args.ready_file + ".tmp")
        if args.log is not None and not args.log.endswith(".log"):
            from can.io.logger import MESSAGE_WRITERS

            if pathlib_suffix(args.log) not in MESSAGE_WRITERS:
                raise ValueError(f"--log {args.log}: unknown log format (use one of "
                                 f"{', '.join(sorted(MESSAGE_WRITERS))})")
        if args.protocol == "dronecan":
            if args.can_key is not None:
                raise ValueError("--can-key is the dbc profile's: DroneCAN v0 has no "
                                 "authentication (docs/dronecan.md)")
            if not 1 <= args.node_id <= 125:
                raise ValueError(f"--node-id must be in [1, 125], got {args.node_id}")
            if not 0 <= args.actuator_id <= 255:
                raise ValueError(f"--actuator-id must be in [0, 255], got {args.actuator_id}")
            if not (math.isfinite(args.unitless_deg) and 0 < args.unitless_deg <= 180):
                raise ValueError(f"--unitless-deg must be in (0, 180] deg, got {args.unitless_deg}")
            if args.pairs == 2 and not 0 <= args.rudder_actuator_id <= 255:
                raise ValueError(f"--rudder-actuator-id must be in [0, 255], got "
                                 f"{args.rudder_actuator_id}")
            if args.pairs == 2 and args.rudder_actuator_id == args.actuator_id:
                raise ValueError(f"--rudder-actuator-id {args.rudder_actuator_id}: the "
                                 "elevator and the rudder cannot share an actuator id")
        from autopilot.runtime.tlog import resolve_epoch

        # checked on either clock (a bad value is bad input), used in lockstep only
        epoch = resolve_epoch(args.tlog_epoch) \
            if args.tlog_epoch is not None or args.clock == "lockstep" else None
        log_epoch = epoch if args.clock == "lockstep" else None
        if args.can_key is not None:
            from autopilot.runtime.servo_link import load_can_key

            try:
                key = load_can_key(args.can_key)
            except OSError as exc:
                raise ValueError(f"--can-key {args.can_key}: {exc.strerror or exc}") from None
    except ValueError as exc:
        print(f"auv-servo: error: {exc}", file=sys.stderr)
        return 2

    from autopilot.runtime.servo_link import open_bus

    try:
        bus = open_bus(args.interface, args.channel, bitrate=args.bitrate)
    except Exception as exc:  # python-can raises many kinds (OSError, CanError, ImportError)
        text = " ".join(str(exc).split()) or type(exc).__name__
        print(f"auv-servo: error: cannot open the CAN bus: {text}", file=sys.stderr)
        return 2
    from autopilot.runtime.safe_io import safe_listener  # a full disk: frames counted

    try:
        log = safe_listener(lambda f: _open_log(f, args.channel), args.log) if args.log else None
    except (OSError, ValueError) as exc:
        bus.shutdown()
        print(f"auv-servo: error: --log {args.log}: {exc}", file=sys.stderr)
        return 2
    elev, rud = _models(cfg, faults, args.pairs)
    if args.protocol == "dronecan":
        from .servo_dronecan import DronecanServoNode

        node: ServoNode | DronecanServoNode = DronecanServoNode(
            bus, elev, period_s=args.period,
            lockstep=args.clock == "lockstep", node_id=args.node_id,
            actuator_id=args.actuator_id, log=log,
            command_type=0 if args.command_type == "unitless" else 1,
            unitless_deg=args.unitless_deg,
            rudder_actuator_id=args.rudder_actuator_id if rud is not None else None,
            rudder_model=rud)
    else:
        node = ServoNode(bus, elev, period_s=args.period,
                         lockstep=args.clock == "lockstep", log=log, key=key,
                         step_window=args.step_window, rudder_model=rud)
    node.log_epoch_s = log_epoch  # lockstep: the CAN log's epoch (the tlogs')
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    rc = 1
    try:
        if args.ready_file:
            tmp = args.ready_file + ".tmp"
            try:
                with open(tmp, "w") as f:
                    json.dump({"pid": os.getpid(), "clock": args.clock,
                               "protocol": args.protocol,
                               **({"pairs": 2} if args.pairs == 2 else {})}, f)
                os.replace(tmp, args.ready_file)
            except OSError as exc:
                print(f"auv-servo: error: --ready-file {args.ready_file}: {exc}",
                      file=sys.stderr)
                rc = 2
                raise _Stop("ready file") from None
        if node.lockstep:
            rc = node.run_lockstep(args.duration, args.stall_timeout)
        else:
            rc = node.run_realtime(args.duration)
    except _Stop:
        rc = 0 if rc != 2 else 2
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if log is not None:
            log.stop()
        if args.summary:
            try:
                with open(args.summary, "w") as f:
                    json.dump(node.summary(), f, indent=2, sort_keys=True)
            except OSError as exc:
                print(f"auv-servo: error: --summary {args.summary}: {exc}", file=sys.stderr)
                rc = rc or 1
        bus.shutdown()
    return rc


def _models(cfg: ServoConfig, faults: tuple, pairs: int
            ) -> tuple[ServoModel, ServoModel | None]:
    """The node's servo models: the elevator pair's (every fault of a one-pair node: they are
    all the elevator's) and, with ``pairs`` 2, the rudder pair's (the same configuration, the
    faults naming the rudder); None for a one-pair node."""
    if pairs == 1:
        return ServoModel(cfg, faults), None
    return (ServoModel(cfg, faults_of(faults, "elevator")),
            ServoModel(cfg, faults_of(faults, "rudder")))


def pathlib_suffix(path: str) -> str:
    """The suffix python-can's Logger picks the format by (``.gz`` looks at the one before)."""
    import pathlib

    suf = pathlib.Path(path).suffixes
    if suf and suf[-1].lower() == ".gz":
        suf = suf[:-1]
    return suf[-1].lower() if suf else ""


if __name__ == "__main__":
    sys.exit(main())
