"""What the two simulated servo nodes share, either profile (:class:`sim_plant.processes.servo_node.ServoNode`,
the DBC one, and :class:`sim_plant.processes.servo_dronecan.DronecanServoNode`): the SAFE state's lockstep
clock, one frame out on the bus, the SAFE latch in the summary, and the two loops (lockstep,
real time) that drive a node.

A module of its own so that the two nodes share it without importing each other (no import
circle: tests/house/test_import_graph.py); :mod:`sim_plant.processes.servo_node` re-exports every name.
"""

from __future__ import annotations

import sys
import time

from ..models.servo_model import ServoModel

__all__ = ["HEARTBEAT_PERIOD_S", "SafeClock", "log_stamp", "safe_summary", "put",
           "run_lockstep_loop", "run_realtime_loop"]

HEARTBEAT_PERIOD_S = 1.0


class SafeClock:
    """Lockstep in the SAFE state (either profile): which command frames still clock the
    servo's model, so that the plant, waiting for the Status of step k + 1 after the genuine
    command of step k, stays in lockstep while every command's *value* is ignored.

    ``seq`` is a frame's sequence number (DBC: STEP, modulus 2**32; DroneCAN: the transfer id,
    modulus 32). L is the last sequence number that advanced the model, d = (seq - L) mod M:

    * seq equal to the last answered one: nothing (a second frame for a step already answered:
      the spoofer's or the genuine one);
    * d = 1, or 2 <= d <= W as the 4th of a run of frames each one after the frame before
      it with no d = 1 frame in between (a consistent stream that lost frames; CONFIRM = 3
      as the command guard's): the model advances d steps and the frame is answered;
    * anything else (d = 0, a jump such as a forged transfer id 16 ahead, d > W): ignored
      (not answered: a Status out of the stream's order would itself look like a second
      source to the readers).

    The fin's target is constant in SAFE, so a spoofer's frames can at most stretch or freeze
    the model's time, never move the fin."""

    def __init__(self, mod: int, window: int, last: int) -> None:
        self.mod = int(mod)
        self.window = int(window)
        self.last = int(last) % self.mod
        self.prev = self.last
        self.answered = self.last
        self.run = 0  # frames in a row, each one after the one before, none in cadence

    def take(self, seq: int) -> int | None:
        """None: not answered; else the number of steps (1..W) to advance the model before
        answering."""
        seq = int(seq) % self.mod
        prev, self.prev = self.prev, seq
        if seq == self.answered:
            return None
        d = (seq - self.last) % self.mod
        if d == 0 or d > self.window:
            self.run = 0
            return None
        if d != 1:
            self.run = self.run + 1 if (seq - prev) % self.mod == 1 else 0
            if self.run < 3:
                return None
        self.run = 0
        self.last = self.answered = seq
        return d


def log_stamp(node, t: float) -> float:
    """A servo node's CAN log stamp [s] of a frame at its time ``t`` (lockstep: model time,
    real time: the wall clock): lockstep adds ``node.log_epoch_s`` (auv-servo --tlog-epoch,
    the tlogs' epoch; :mod:`autopilot.runtime.canlog`)."""
    if node.lockstep:
        return t + (getattr(node, "log_epoch_s", None) or 0)
    return t


def safe_summary(m: ServoModel) -> dict:
    """The SAFE latch in a servo's summary (either profile): ``latched``, ``t_s`` (model time
    it latched [s]) and ``reason`` (the conflict: far_step, old_step, same_seq; DroneCAN:
    foreign_cmd, same_tid, stale)."""
    cs = m.conflict_safe
    return {"latched": cs is not None, "t_s": None if cs is None else cs[0],
            "reason": None if cs is None else cs[1]}


def put(node, msg) -> None:
    """One frame out on a servo node's bus (either profile): ``tx`` / ``tx_errors`` counted in
    ``node.stats``, the frame logged (``node.log``) and kept among the node's latest frames
    (``node._echo``: an interface that loops it back is not a second sender)."""
    import can

    node._echo.append((int(msg.arbitration_id), bytes(msg.data)))
    try:
        node.bus.send(msg)
        node.stats["tx"] += 1
    except can.CanError:
        node.stats["tx_errors"] += 1
    if node.log is not None:
        from autopilot.runtime.canlog import log_frame

        log_frame(node.log, msg, rx=False, stamp=log_stamp(node, float(msg.timestamp)))


def run_lockstep_loop(node, duration: float | None, stall_timeout: float) -> int:
    """A lockstep servo node's receive loop (either profile: ``node.bus``,
    ``node.handle_lockstep(msg, now)``, ``node.model``): 0 once ``duration`` of model time is
    done, 3 after ``stall_timeout`` s of wall time without a frame (from the first frame on:
    before it the autopilot and the plant may still be starting; the harness bounds the
    start-up). A two-pair node (``node.rudder_model``) is done once both pairs' models are
    (the rudder's command of the last step comes after the elevator's; a rudder never
    commanded does not hold the node)."""
    last_frame_wall = time.monotonic()
    first = True
    while True:
        msg = node.bus.recv(timeout=0.1)
        now_w = time.monotonic()
        if msg is None:
            if not first and now_w - last_frame_wall > stall_timeout:
                print(f"auv-servo: no frame for {stall_timeout:g} s in lockstep: stalled",
                      file=sys.stderr)
                return 3
            continue
        last_frame_wall = now_w
        first = False
        if not node.handle_lockstep(msg, now_w):
            continue
        if duration is not None and node.model.t >= duration - 1e-9:
            rm = getattr(node, "rudder_model", None)
            if rm is None or rm.t_cmd is None or rm.t >= duration - 1e-9:
                return 0


def run_realtime_loop(node, duration: float | None) -> int:
    """A real-time servo node's loop (either profile): every ``node.period`` the model is
    advanced to the monotonic clock and ``node.publish_period(stamp, heartbeat_due)`` sends
    its frames (the heartbeat / NodeStatus at 1 Hz); between periods the frames received go
    through ``node._receive`` and an accepted command to ``node.take_command(got, t)``. The
    servo's time counts from its first valid command (its faults are shifted there). 0 after
    ``duration`` s."""
    h = node.period
    t_next = time.monotonic()
    hb_next = t_next
    t_end = None if duration is None else t_next + duration
    while True:
        now = time.monotonic()
        if t_end is not None and now >= t_end:
            return 0
        if now >= t_next:
            node.model.advance(now - node.t_origin)
            due = now >= hb_next
            node.publish_period(time.time(), due)
            if due:
                hb_next += HEARTBEAT_PERIOD_S
            t_next += h
            if t_next < now:  # fell behind: skip the missed periods
                node.stats["overruns"] += 1
                t_next = now + h
            continue
        msg = node.bus.recv(timeout=min(0.1, t_next - now))
        if msg is None:
            continue
        now = time.monotonic()
        got = node._receive(msg, msg.timestamp or time.time(), now)
        if got is None:
            continue
        tm = now - node.t_origin
        if node.t_first is None:
            node.t_first = now
            node.model.shift_faults(tm)
            if getattr(node, "rudder_model", None) is not None:  # a two-pair node (3-D)
                node.rudder_model.shift_faults(tm)
        node.take_command(got, tm)
