"""The fin servo's command acceptance, both clocks (docs/can-security.md): which FIN_CMD frames
the servo acts on (:class:`CommandGuard`), used by :class:`sim_plant.processes.servo_node.ServoNode`."""

from __future__ import annotations

import math
from collections import Counter

__all__ = ["CommandGuard"]


class CommandGuard:
    """Which FIN_CMD frames the servo acts on: one command stream, which a single forged frame
    (or a few) cannot capture or lock out (docs/can-security.md).

    The sequence number s of a frame is its STEP (both clocks: +1 per command; modulus
    M = 2**32, window W = ``window``, default 16); the 4-bit COUNTER is not used for it (16
    values: one forged frame could push it anywhere in its range). L is the sequence number
    of the last accepted frame, d = (s - L) mod M. The rule, in this order:

    * the first frame is accepted whatever s (the start-up handshake);
    * d = 0: the same sequence number again. A byte-identical frame is a retransmission
      (``retransmission``; lockstep re-sends its last status); the same command and step with
      another counter is a re-send (``resent``); anything else is a second command for the
      same step: refused, a conflict (``same_seq``);
    * 1 <= d <= W: accepted (d - 1 frames or steps skipped);
    * d > W (far ahead, or behind): refused (``far_step`` when s is ahead, d < M / 2,
      ``old_step`` when behind), and a conflict while the stream is live. Such a frame is
      *adopted* (accepted, L = s) only

      - after a quiet period: no frame accepted for ``quiet_s`` [s of the ``now`` clock; the
        servo's command timeout] (the sender restarted or re-based its steps; no conflict
        counted; ``last_adoption`` = "quiet"), or
      - as the last of a run of ``confirm`` + 1 out-of-window frames, each 1..W after the one
        before it in the run, with no frame accepted in between (the current stream has
        gone silent while a consistent new one goes on; ``last_adoption`` = "run").

    So a forged frame outside the window is never acted upon while the genuine sender is
    alive, and when forged frames did get in (inside the window, or a run of ``confirm`` + 1
    sent back to back between two genuine commands) the genuine sender's frames are accepted
    again after at most ``confirm`` + 1 of them. Frames of the servo's own ids (FIN_STATUS,
    FIN_HEARTBEAT, FIN_ALERT, FIN_SRV_AUTH: the servo never receives its own) are a second
    source of those (:meth:`foreign_status`). ``counts`` counts every verdict and
    ``conflicts`` every frame counted as conflicting; ``cmd_conflict`` / ``status_conflict``
    latch.

    Raises ValueError for a window outside [1, M / 2), ``confirm`` < 1 or a negative or
    non-finite ``quiet_s``.
    """

    def __init__(self, *, window: int | None = None, confirm: int = 3,
                 quiet_s: float = 0.2) -> None:
        self.mod = 1 << 32
        self.window = 16 if window is None else int(window)
        if not 1 <= self.window < self.mod // 2:
            raise ValueError(f"step window must be in [1, {self.mod // 2 - 1}]")
        if int(confirm) < 1:
            raise ValueError("confirm must be >= 1")
        if not (math.isfinite(quiet_s) and quiet_s >= 0):
            raise ValueError("quiet time must be finite and >= 0")
        self.confirm = int(confirm)
        self.quiet_s = float(quiet_s)
        self.last: int | None = None
        self.last_data: bytes | None = None
        self.last_cmd: tuple[float, bool] | None = None
        self.t_accept = -math.inf
        self.run_seq: int | None = None
        self.run_len = 0
        self.cmd_conflict = False
        self.status_conflict = False
        self.last_adoption: str | None = None
        self.counts: Counter[str] = Counter({k: 0 for k in (
            "accepted", "adopted", "retransmission", "resent", "same_seq", "far_step",
            "old_step", "conflicts", "foreign_status")})

    def seq(self, cmd) -> int:
        return int(cmd.step)

    def _conflict(self) -> None:
        self.counts["conflicts"] += 1
        self.cmd_conflict = True

    def foreign_status(self) -> None:
        """A frame of one of the servo's own ids came in: another node sends them."""
        self.counts["foreign_status"] += 1
        self.counts["conflicts"] += 1
        self.status_conflict = True

    def _accept(self, s: int, data: bytes, cmd, now: float, verdict: str) -> str:
        self.last = s
        self.last_data = data
        self.last_cmd = (float(cmd.angle_deg), bool(cmd.enable))
        self.t_accept = now
        self.run_seq = None
        self.run_len = 0
        self.counts["accepted"] += 1
        if verdict == "adopted":
            self.counts["adopted"] += 1
        return verdict

    def check(self, cmd, data: bytes, now: float) -> str:
        """The verdict on a valid FIN_CMD (a :class:`servo_codec.Command` and its 8 bytes)
        received at ``now`` [s]: "ok" or "adopted" (act on it); "retransmission", "resent",
        "same_seq", "far_step", "old_step" (refused)."""
        s = self.seq(cmd)
        data = bytes(data)
        if self.last is None:
            return self._accept(s, data, cmd, now, "ok")
        d = (s - self.last) % self.mod
        if d == 0:
            if data == self.last_data:
                self.counts["retransmission"] += 1
                return "retransmission"
            if self.last_cmd == (float(cmd.angle_deg), bool(cmd.enable)):
                self.counts["resent"] += 1
                return "resent"
            self.counts["same_seq"] += 1
            self._conflict()
            return "same_seq"
        if d <= self.window:
            return self._accept(s, data, cmd, now, "ok")
        if now - self.t_accept >= self.quiet_s:
            self.last_adoption = "quiet"
            return self._accept(s, data, cmd, now, "adopted")
        verdict = "far_step" if d < self.mod // 2 else "old_step"
        self.counts[verdict] += 1
        self._conflict()
        if self.run_seq is not None and 1 <= (s - self.run_seq) % self.mod <= self.window:
            self.run_len += 1
        else:
            self.run_len = 1
        self.run_seq = s
        if self.run_len >= self.confirm + 1:
            self.last_adoption = "run"
            return self._accept(s, data, cmd, now, "adopted")
        return verdict
