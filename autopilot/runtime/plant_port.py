"""The plant port: navigation samples in, fin commands out, on MAVLink/UDP.

Samples are checked in this order: decodable (else counted as garbage / truncated / bad_crc /
unknown_id by the decoder), an ODOMETRY or ACTUATOR_OUTPUT_STATUS (else unexpected), fields
finite and in range (else invalid), from the plant (else unexpected), time strictly increasing
(a repeat is re-answered with the same command, lockstep's retransmission; a repeat or a step
back is counted as time). Only then is a sample handed to the loop (``on_sample``).

The plant is the source of the first valid sample; it is bound by its address (a foreign
sender on the same port is refused). The lock is released by :meth:`PlantPort.release` (the loop does that when its sensor failsafe engages, so
a restarted plant may lock on again).

In lockstep an invalid sample from the plant itself is handed to ``on_invalid`` (the loop
answers it with the held command, so the protocol does not deadlock), but the core never sees
it. The port knows nothing of the core, the supervisor or the ground station.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from .mavlink_codec import BadInput, Sample, mavlink, sample_from_fields, sample_from_odometry
from .udp import UdpEndpoint

__all__ = ["PlantPort"]

_ODOMETRY = mavlink.MAVLINK_MSG_ID_ODOMETRY
_FIN_STATUS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT


class PlantPort:
    """One UDP endpoint towards the plant (or the vehicle's navigation computer).

    Callbacks: ``on_sample(sample)`` a valid new sample; ``on_invalid(time_usec, addr)`` an
    invalid sample from the plant itself (lockstep answers it); ``on_repeat(time_usec, addr)``
    the same time again (lockstep re-answers); ``warn(kind, text)`` a dropped input (rate-limited
    STATUSTEXT by the loop)."""

    def __init__(self, ep: UdpEndpoint, *, lockstep: bool,
                 on_sample: Callable[[Sample], None],
                 on_invalid: Callable[[int, tuple], None],
                 on_repeat: Callable[[int, tuple], None],
                 warn: Callable[[str, str], None]) -> None:
        self.ep = ep
        self.lockstep = lockstep
        self.on_sample = on_sample
        self.on_invalid = on_invalid
        self.on_repeat = on_repeat
        self.warn = warn
        self.plant_addr: tuple | None = None  # the bound plant (None: not bound)
        self.last_plant_addr: tuple | None = None  # the last plant bound (kept after release)
        self.last_time_usec = -1
        self.fin_angle = 0.0  # rad, the fin angle the plant reports
        self.fin_usec = -1
        self.dropped = 0
        self.repeats = 0
        self.done = False  # the plant said it finished the scenario (HEARTBEAT POWEROFF)
        self.heard = False  # anything at all arrived from a plant (the start-up handshake)

    @property
    def decoder(self):
        return self.ep.decoder

    def release(self) -> None:
        """Release the lock on the plant (a restarted plant may lock on again)."""
        self.plant_addr = None

    def _drop(self, kind: str, why: str) -> None:
        self.ep.decoder.bad(kind, why)
        self.dropped += 1
        self.warn(kind, f"plant link: {kind} ({why})")

    # --- input ------------------------------------------------------------------------------
    def datagram(self, data: bytes, addr) -> None:
        """Decode, log and handle one datagram: the sample datagram by the decoder's fast path
        (no message objects), anything else through pymavlink's messages."""
        ep = self.ep
        self.heard = True
        hot = ep.decoder.decode_sample(data)
        if hot is None:
            self.messages(ep.decode_logged(data), addr)
            return
        fin_frame, ftu, v, odo_frame, o = hot
        t = ep.now_usec()
        w = ep.tlog.write
        w(t, fin_frame)
        w(t, odo_frame)
        self._fin_status(v, ftu, addr)
        smp, why = sample_from_fields(*o)
        self._sample(smp, why, o[0], addr)

    def messages(self, msgs, addr) -> None:
        """Handle decoded messages of one datagram (an empty list: it did not decode)."""
        dec = self.ep.decoder
        before = dec.bad_total
        for m in msgs:
            mid = m.get_msgId()
            if mid == _ODOMETRY:
                smp, why = sample_from_odometry(m)
                self._sample(smp, why, m.time_usec, addr)
            elif mid == _FIN_STATUS:
                self._fin_status(m.actuator[0], m.time_usec, addr)
            elif mid == _HEARTBEAT:
                if m.system_status == mavlink.MAV_STATE_POWEROFF and addr == self.last_plant_addr:
                    self.done = True
            else:
                self._drop(BadInput.UNEXPECTED, m.get_type())
        if not msgs and dec.bad_total > before:
            self.dropped += 1
            self.warn("decode", f"plant link: {dec.last_error}"[:100])

    def _fin_status(self, v: float, time_usec: int, addr) -> None:
        if addr != self.plant_addr and self.plant_addr is not None:
            self._drop(BadInput.UNEXPECTED, "fin status from a foreign source")
        elif not math.isfinite(v) or abs(v) > math.pi:
            self._drop(BadInput.INVALID, "fin angle non-finite or out of range")
        elif time_usec >= self.fin_usec:
            self.fin_angle, self.fin_usec = v, int(time_usec)

    def _sample(self, smp: Sample | None, why: str, tu: int, addr) -> None:
        tu = int(tu)
        if self.plant_addr is not None and addr != self.plant_addr:
            self._drop(BadInput.UNEXPECTED if smp else BadInput.INVALID,
                       f"sample from foreign source {addr[0]}:{addr[1]}" if smp else why)
            return
        if smp is None:
            self._drop(BadInput.INVALID, why)
            # the plant itself sent it (bound, or the one bound before a release)
            plant = self.plant_addr is not None or addr == self.last_plant_addr
            if self.lockstep and plant and tu > self.last_time_usec:
                self.on_invalid(tu, addr)
            return
        if tu <= self.last_time_usec:
            if tu == self.last_time_usec:
                self.repeats += 1
                self._drop(BadInput.TIME, f"repeated time {tu} us")
                if self.lockstep:  # (also after a release: the same plant)
                    self.on_repeat(tu, addr if addr == self.last_plant_addr else None)
            else:
                self._drop(BadInput.TIME, f"time back to {tu} us from {self.last_time_usec} us")
            return
        if self.plant_addr is None:
            self.plant_addr = self.last_plant_addr = addr
        self.on_sample(smp)

    # --- output -----------------------------------------------------------------------------
    def answer(self, time_usec: int, cmd: float, armed: bool, addr=None) -> None:
        """HIL_ACTUATOR_CONTROLS echoing ``time_usec`` with the command [rad], to the bound
        plant (or ``addr`` when none is bound)."""
        to = self.plant_addr if self.plant_addr is not None else addr
        if to is not None:
            ep = self.ep
            ep.sendto(ep.pack_actuator(time_usec, cmd, armed, self.lockstep), to)

    def stats(self) -> dict:
        dp = self.ep.decoder
        return {"datagrams": dp.datagrams, "packets": dp.packets, "bad": dict(dp.counts),
                "bad_total": dp.bad_total, "dropped_datagrams_or_samples": self.dropped,
                "repeated_samples": self.repeats, "sent": self.ep.sent,
                "send_errors": self.ep.send_errors, "last_error": dp.last_error}
