"""What the ground-station port reads per control tick (a part of :mod:`.gcs_port`): the
receive budget, the inbox of decoded messages waiting for it, the paced parameter stream.

Flooding (docs/gcs.md, "Flooding and limits"): the port's work per control tick is bounded. The
loop calls :meth:`GcsPort.tick` once per tick: it sends at most a few PARAM_VALUE of the
parameter stream (:mod:`.param_stream`: one stream per requester, repeated requests coalesce)
and opens a new receive budget: :data:`RX_PACKETS_PER_TICK` MAVLink packets (a datagram counts
at least one) and :data:`RX_BYTES_PER_TICK` bytes (the part of a datagram beyond it is dropped
and counted), of which at most :data:`HEAVY_PER_TICK` are handled messages other than the cheap
ones of :data:`LIGHT_IDS` (a PARAM_SET re-configures the core: about 0.4 ms); decoded messages
over that wait for the next tick, and no datagram is read meanwhile (it waits in the socket).
"""

from __future__ import annotations

from .mavlink_codec import BadInput, mavlink

__all__ = ["GcsReceive", "RX_PACKETS_PER_TICK", "RX_BYTES_PER_TICK", "HEAVY_PER_TICK",
           "LIGHT_IDS", "LIMIT_TEXT_S", "source_of"]

#: the receive budget of one control tick: MAVLink packets (a datagram counts at least one) ...
RX_PACKETS_PER_TICK = 16
#: ... and bytes (the rest of a datagram beyond it is dropped and counted)
RX_BYTES_PER_TICK = 4096
#: messages other than LIGHT_IDS handled per tick (PARAM_SET, COMMAND_*, SET_MODE, ...)
HEAVY_PER_TICK = 2
#: cheap messages: handled without a reply, or queued (the parameter stream)
LIGHT_IDS = frozenset((
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
    mavlink.MAVLINK_MSG_ID_TIMESYNC))
#: a STATUSTEXT on over-budget input / unsigned commands refused at most this often [s]
LIMIT_TEXT_S = 1.0


def source_of(addr, m=None) -> str:
    """``HOST:PORT`` of a UDP address, with the MAVLink header's ``sys S comp C`` of ``m``."""
    host = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
    if m is None:
        return host
    return f"{host} sys {m.get_srcSystem()} comp {m.get_srcComponent()}"


class GcsReceive:
    """The receive side of the ground-station port within its per-tick budget
    (a part of :class:`.gcs_port.GcsPort`, which holds the state these methods use: the
    endpoint ``ep``, the callbacks ``cmd``, ``status``, and the counters it sets up)."""

    def tick(self) -> None:
        """Once per control tick (the loop): send this tick's share of the parameter stream (at
        most ``params_out.per_tick`` PARAM_VALUE, one datagram per requester) and open a new
        receive budget for :meth:`poll`."""
        if self.params_out.pending:
            by_addr: dict = {}
            for addr, name in self.params_out.take():
                by_addr.setdefault(addr, []).append(self.param_value(name))
            for addr, msgs in by_addr.items():
                self.send(msgs, [addr])
        self._rx_packets = self._rx_bytes = self._rx_heavy = 0
        self._rx_limited = False
        if self._inbox:  # deferred last tick: handled now, not when the next datagram comes
            self._drain()

    @property
    def rx_open(self) -> bool:
        """This tick's receive budget is not spent: :meth:`poll` would read the socket (the
        loop leaves the socket out of its wait otherwise, so a flood cannot make it spin)."""
        if self._inbox:
            return self._rx_heavy < HEAVY_PER_TICK
        return self._rx_packets < RX_PACKETS_PER_TICK and self._rx_bytes < RX_BYTES_PER_TICK

    def _at_limit(self) -> None:
        if not self._rx_limited:
            self._rx_limited = True
            self.rx_limit["ticks_at_limit"] += 1

    def poll(self) -> None:
        """Handle what waits on the GCS port (non-blocking) within this tick's budget (module
        doc, "Flooding"): each datagram's messages, the bad input (a rate-limited STATUSTEXT)
        and, with signing, the refused packets by source. What is over the budget waits in the
        socket (whole datagrams) or in the inbox (decoded messages), or, the rest of a datagram
        beyond the byte or packet budget, is dropped and counted (``rx_limit``)."""
        self._drain()
        ep = self.ep
        dec = ep.decoder
        while not self._inbox:
            if self._rx_packets >= RX_PACKETS_PER_TICK or self._rx_bytes >= RX_BYTES_PER_TICK:
                self._at_limit()
                return
            got = ep.recv_limited(RX_PACKETS_PER_TICK - self._rx_packets,
                                  RX_BYTES_PER_TICK - self._rx_bytes)
            if got is None:
                return
            msgs, addr, used, dropped = got
            self._rx_packets += max(1, len(msgs))
            self._rx_bytes += used
            if dropped:
                self._at_limit()
                self.rx_limit["datagrams_cut"] += 1
                self.rx_limit["bytes_dropped"] += dropped
                self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                f"GCS link: over the per-tick budget, {dropped} bytes of a "
                                f"datagram from {source_of(addr)} dropped", key="rx_limit",
                                min_interval=LIMIT_TEXT_S)
            if addr is None:
                continue
            refused = dec.counts[BadInput.BAD_SIGNATURE]
            if msgs:
                self.handle(msgs, addr)
            if self.signing and refused != self._refused_seen:
                self._refused(refused - self._refused_seen, addr, dec.refused_src)
                self._refused_seen = refused
            elif not msgs and dec.last_error:
                self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                f"GCS link: {dec.last_error}"[:100], key="gcs", min_interval=1.0)

    def _drain(self) -> None:
        """Handle the decoded messages waiting, until the tick's heavy budget is spent."""
        inbox = self._inbox
        while inbox:
            m, addr = inbox[0]
            if m.get_msgId() not in LIGHT_IDS:
                if self._rx_heavy >= HEAVY_PER_TICK:
                    self._at_limit()
                    self.rx_limit["messages_deferred"] += 1
                    return
                self._rx_heavy += 1
            inbox.popleft()
            self.received += 1
            try:
                self._handle(m, addr)
            except Exception as exc:  # noqa: BLE001 - never let a GCS message kill the loop
                self.ep.decoder.bad(BadInput.INVALID, f"{m.get_type()}: {exc!r}")
