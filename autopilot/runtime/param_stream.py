"""The parameter stream of the ground-station link: PARAM_VALUE replies paced within the loop's
budget, as ArduPilot's ``GCS_MAVLINK::queued_param_send`` (docs/gcs.md, "Flooding and limits").

A PARAM_REQUEST_LIST is not answered inside the message handler: it starts the **one** stream
of its requester's address (from index 0), or, if that stream is running, extends it to one
whole turn of the table from where it is (every parameter goes out at least once after the
latest request, and a request per tick can neither multiply the stream nor keep it from ever
completing a turn), and :meth:`ParamStream.take` hands the
loop at most ``per_tick`` PARAM_VALUE names per control tick, round-robin over the streams.
PARAM_REQUEST_READ replies go through a short queue served before the streams (a repeated read
of the same name by the same requester is kept once). So whatever a datagram holds (300
PARAM_REQUEST_LIST in 3.9 KB, or a read of every index), the work per tick is at most
``per_tick`` packed PARAM_VALUE, and repeated requests coalesce instead of multiplying.

Bounds: at most :data:`MAX_STREAMS` requesters stream at once (a new requester replaces the one
that started longest ago: ``evicted``), at most :data:`MAX_READS` queued reads (more are
dropped: ``reads_dropped``). Pure bookkeeping: no socket, no clock; the port packs and sends.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable, Sequence

__all__ = ["ParamStream", "MAX_STREAMS", "MAX_READS", "PER_TICK", "FULL_TABLE_S", "per_tick_for"]

#: requesters streaming the whole table at once
MAX_STREAMS = 4
#: PARAM_REQUEST_READ replies waiting, at most
MAX_READS = 32
#: PARAM_VALUE sent per control tick, at least (8 x 37 B = 296 B a tick: the 80-row table in
#: 10 ticks, 50 ms at 200 Hz); :func:`per_tick_for` raises it at slow control rates
PER_TICK = 8
#: the whole table is streamed within this time [s] at any control rate (:func:`per_tick_for`)
FULL_TABLE_S = 0.25


def per_tick_for(n_names: int, ctrl_rate_hz: float) -> int:
    """PARAM_VALUE per tick so that ``n_names`` go out within FULL_TABLE_S at ``ctrl_rate_hz``
    [Hz], and never fewer than PER_TICK."""
    ticks = max(1.0, FULL_TABLE_S * float(ctrl_rate_hz))
    return max(PER_TICK, -(-n_names // int(ticks)))


class ParamStream:
    """Pending PARAM_VALUE replies per requester (module doc). ``names`` is the table's order
    (the PARAM_VALUE index); a requester is any hashable (the UDP address)."""

    def __init__(self, names: Sequence[str], per_tick: int = PER_TICK,
                 max_streams: int = MAX_STREAMS, max_reads: int = MAX_READS) -> None:
        if per_tick < 1 or max_streams < 1 or max_reads < 1:
            raise ValueError("per_tick, max_streams and max_reads must be >= 1")
        self.names = list(names)
        self.per_tick = per_tick
        self.max_streams = max_streams
        self.max_reads = max_reads
        #: requester -> [next index, names left to send] of its list stream (insertion order =
        #: start order)
        self.streams: OrderedDict[Hashable, list[int]] = OrderedDict()
        #: (requester, name) waiting for a PARAM_REQUEST_READ reply, in arrival order
        self.reads: OrderedDict[tuple[Hashable, str], None] = OrderedDict()
        self.lists_requested = 0  # PARAM_REQUEST_LIST received
        self.lists_coalesced = 0  # ... of them a requester whose stream was running
        self.reads_requested = 0
        self.reads_coalesced = 0  # a read already queued for the same requester and name
        self.reads_dropped = 0  # the read queue was full
        self.evicted = 0  # streams replaced by a new requester (MAX_STREAMS)
        self.sent = 0  # PARAM_VALUE handed out
        self.ticks_at_limit = 0  # ticks that handed out per_tick and had more waiting

    @property
    def pending(self) -> bool:
        """Anything waiting to be sent."""
        return bool(self.streams or self.reads)

    def request_list(self, requester: Hashable) -> None:
        """PARAM_REQUEST_LIST from ``requester``: its stream starts at index 0; a running one
        is extended to a whole turn from where it is (module doc), never doubled."""
        self.lists_requested += 1
        st = self.streams.get(requester)
        if st is not None:
            self.lists_coalesced += 1
            st[1] = len(self.names)
            return
        if len(self.streams) >= self.max_streams:
            self.streams.popitem(last=False)
            self.evicted += 1
        self.streams[requester] = [0, len(self.names)]

    def request_read(self, requester: Hashable, name: str) -> bool:
        """PARAM_REQUEST_READ of a known ``name``: queued (False if the queue is full: dropped,
        counted)."""
        self.reads_requested += 1
        key = (requester, name)
        if key in self.reads:
            self.reads_coalesced += 1
            return True
        if len(self.reads) >= self.max_reads:
            self.reads_dropped += 1
            return False
        self.reads[key] = None
        return True

    def take(self) -> list[tuple[Hashable, str]]:
        """The (requester, name) pairs to send in this tick: at most ``per_tick``; the reads
        first, then one name per stream in turn (a finished stream is forgotten)."""
        out: list[tuple[Hashable, str]] = []
        n = self.per_tick
        while self.reads and len(out) < n:
            key, _ = self.reads.popitem(last=False)
            out.append(key)
        names = self.names
        while self.streams and len(out) < n:
            for req in list(self.streams):
                if len(out) >= n:
                    break
                st = self.streams[req]
                out.append((req, names[st[0]]))
                st[0] = (st[0] + 1) % len(names)
                st[1] -= 1
                if st[1] <= 0:
                    del self.streams[req]
        if len(out) >= n and self.pending:
            self.ticks_at_limit += 1
        self.sent += len(out)
        return out

    def forget(self, requester: Hashable) -> None:
        """Drop everything pending for ``requester`` (a peer gone)."""
        self.streams.pop(requester, None)
        for key in [k for k in self.reads if k[0] == requester]:
            del self.reads[key]

    def stats(self) -> dict:
        """The counters (summary.json ``link.gcs.param_stream``)."""
        return {"per_tick": self.per_tick, "lists_requested": self.lists_requested,
                "lists_coalesced": self.lists_coalesced, "reads_requested": self.reads_requested,
                "reads_coalesced": self.reads_coalesced, "reads_dropped": self.reads_dropped,
                "streams_evicted": self.evicted, "param_values_sent": self.sent,
                "ticks_at_limit": self.ticks_at_limit, "streams_pending": len(self.streams)}
