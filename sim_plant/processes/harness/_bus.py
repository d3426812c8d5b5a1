""":class:`FaultyBus`, a python-can bus around a bus (importable as
``sim_plant.processes.harness.faults.FaultyBus``; a module of its own so that importing the fault options
does not import python-can)."""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import TYPE_CHECKING

import can

if TYPE_CHECKING:
    from .faults import CanFaultConfig

__all__ = ["FaultyBus"]


class FaultyBus(can.BusABC):
    """The frames sent on ``inner`` suffer faults; what is received is the inner bus's.

    python-can's pattern for a bus in front of a bus: ``send`` and ``_recv_internal`` are the
    two methods a :class:`can.BusABC` implements; filters set on this bus are applied by
    ``BusABC.recv`` (the inner bus's own filters stay as they are).

    Per frame sent inside the window ([t0, t1] of ``clock()`` [s], or of the frame's timestamp
    when ``clock`` is None: the control time the runtime stamps each FIN_CMD with), three draws
    and one bit index from ``random.Random(cfg.seed + 7919)`` (not the UDP stream of the same
    seed), in this order: drop; else corrupt (one bit flipped, refused by the servo's CRC-8);
    then duplicate (sent twice). Counted in ``counts``.

    ``cfg.spoof_at`` (not None): a second sender, once: just before the first FIN_CMD sent at
    or after that time [s], a forged FIN_CMD with the same counter, STEP 10**6 ahead and
    +30 deg (the hostile-user probe's frame; docs/can-security.md), counted ``spoofed``.
    The forged frame goes out on this process's socket, so the servo gets it but this
    process's own link does not (no echo): the autopilot learns of it from the servo's
    FIN_ALERT; the servo, a second commander seen, latches SAFE (docs/can-security.md).
    (``spoofed`` is in ``counts`` only when ``spoof_at`` is set.)
    """

    def __init__(self, inner: can.BusABC, cfg: CanFaultConfig,
                 clock: Callable[[], float] | None = None, **kwargs) -> None:
        self.inner = inner
        self.cfg = cfg
        self.clock = clock
        self.rng = random.Random(cfg.seed + 7919)
        self.counts = {"seen": 0, "dropped": 0, "corrupted": 0, "duplicated": 0}
        if cfg.spoof_at is not None:
            self.counts["spoofed"] = 0  # only then: the counts of other runs stay as they were
        self._spoofed = cfg.spoof_at is None
        self._can_protocol = getattr(inner, "protocol", can.CanProtocol.CAN_20)
        channel = getattr(inner, "channel", None)
        if channel is None:
            channel = getattr(inner, "channel_info", "unknown")
        super().__init__(channel=channel, **kwargs)

    # --- the two methods of a BusABC -------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        c = self.cfg
        t = self.clock() if self.clock is not None else float(msg.timestamp)
        raw = self.inner.send
        if not self._spoofed and t >= c.spoof_at - 1e-12:  # type: ignore[operator]
            self._spoof(msg, timeout)
        if not (c.window[0] <= t <= c.window[1]):
            raw(msg, timeout)
            return
        counts = self.counts
        counts["seen"] += 1
        r = self.rng
        u_drop, u_cor, u_dup = r.random(), r.random(), r.random()
        bit = r.randrange(max(1, len(msg.data) * 8))
        if u_drop < c.drop:
            counts["dropped"] += 1
            return
        if u_cor < c.corrupt and len(msg.data):
            d = bytearray(msg.data)
            d[bit // 8] ^= 1 << (bit % 8)
            msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(d),
                              is_extended_id=msg.is_extended_id, timestamp=msg.timestamp)
            counts["corrupted"] += 1
        raw(msg, timeout)
        if u_dup < c.dup:
            counts["duplicated"] += 1
            raw(msg, timeout)

    def _spoof(self, msg: can.Message, timeout: float | None) -> None:
        from autopilot.runtime import servo_codec as sc

        if msg.arbitration_id != sc.CMD_ID or msg.is_extended_id or len(msg.data) != 8:
            return
        cmd = sc.Decoder(accept=(sc.CMD_ID,), check_counter=False).decode(msg)
        if cmd is None:
            return
        forged = sc.Command(30.0, True, cmd.counter, (cmd.step + 10**6) % (1 << 32),
                            cmd.lockstep)
        self.inner.send(can.Message(arbitration_id=sc.CMD_ID, data=sc.encode_command(forged),
                                    is_extended_id=False, timestamp=msg.timestamp), timeout)
        self._spoofed = True
        self.counts["spoofed"] += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout=timeout), False

    # --- the rest: the inner bus's ---------------------------------------------------------
    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        self.inner.shutdown()

    def fileno(self) -> int:
        fileno = getattr(self.inner, "fileno", None)
        if fileno is None:
            return super().fileno()  # raises NotImplementedError
        return fileno()

    def flush_tx_buffer(self) -> None:
        self.inner.flush_tx_buffer()

    @property
    def state(self) -> can.BusState:
        return getattr(self.inner, "state", can.BusState.ACTIVE)

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        self.inner.state = new_state

    @property
    def channel_info(self) -> str:  # type: ignore[override]
        return getattr(self.inner, "channel_info", "unknown")

    def __repr__(self) -> str:
        return f"FaultyBus({self.inner!r}, {self.cfg!r})"
