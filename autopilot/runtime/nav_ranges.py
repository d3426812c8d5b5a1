"""The navigation port's range readings: the DVL's and the altimeter's DISTANCE_SENSOR.

Bottom following: DISTANCE_SENSOR from the navigation source (the same ids, address and signing
rules as the samples: a foreign one is refused and counted as ``foreign``) are checked
(:meth:`RangeInput._range`: the beam ``id`` 0-6 (5 the DVL's altitude, 6 the forward-looking
sonar, :data:`autopilot.ranges.FORWARD_ID`, orientation 0 MAV_SENSOR_ROTATION_NONE), the beam's ``orientation``
(:func:`autopilot.ranges.beam_orientation`), for a DVL beam a ``quaternion`` either zero
(unknown: the configured geometry is assumed) or within :data:`RANGE_DIR_TOL_DEG` of the
configured beam direction (:meth:`RangeInput.set_beam_tilt`, SB_DVL_TILT_DEG), min_distance <=
max_distance, at most :data:`MAX_RANGES` waiting) and kept until a sample takes them
(:meth:`RangeInput.take_ranges`, decoded at that sample's time). In lockstep only the sample of
their own datagram takes them (they come before its ODOMETRY): readings of a datagram whose
sample is not flown (a re-sent, stale or invalid sample) are dropped uncounted as bad input
(``ranges.with_sample_not_flown``), readings after the ODOMETRY or without one are
``orphan``. In real time they wait for the next step. Each refusal is counted by kind in
``ranges`` (stats) and as bad input (``invalid``, ``unexpected``) with a rate-limited
STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from autopilot.ranges import FORWARD_ID, RangeCollector, beam_orientation, decode
from autopilot.seabed import N_BEAMS

from .mavlink_codec import BadInput, quaternion_forward

if TYPE_CHECKING:
    from .udp import UdpEndpoint

__all__ = ["RangeInput", "MAX_RANGES", "RANGE_DIR_TOL_DEG", "RANGE_KINDS"]

#: range readings waiting for a sample, at most (a lockstep datagram carries at most one per
#: beam, the DVL's altitude and the forward sonar; more is a flood: counted and dropped)
MAX_RANGES = 4 * N_BEAMS
#: deg: a DVL beam's quaternion further than this from the configured beam direction is refused
RANGE_DIR_TOL_DEG = 5.0
#: the counters of the range readings (stats()["ranges"])
RANGE_KINDS = ("received", "used", "superseded", "with_sample_not_flown", "orphan", "bad_beam",
               "bad_orientation", "invalid", "foreign", "flood", "dvl_altitude_used",
               "dvl_altitude_unused", "forward_used")
_COS_TOL = math.cos(math.radians(RANGE_DIR_TOL_DEG))


class RangeInput:
    """The range-reading half of :class:`autopilot.runtime.nav_port.NavPort` (a mixin: the port
    provides the endpoint, the binding and the refusal counters declared below)."""

    ep: UdpEndpoint
    sysid: int
    compid: int
    plant_addr: tuple | None  # the bound navigation source's address (None: not bound)
    dropped: int
    warn: Callable[[str, str], None]
    _foreign: Callable[..., None]

    def _init_ranges(self, tilt_rad: float) -> None:
        """The range state: no reading waiting, the counters at 0, the DVL beams at
        ``tilt_rad`` [rad] from the down axis."""
        # range readings (DISTANCE_SENSOR) waiting for a sample: (message, addr)
        self.range_msgs: list[tuple] = []
        self.range_counts = dict.fromkeys(RANGE_KINDS, 0)
        self._beam_dirs: tuple = ()
        self.set_beam_tilt(tilt_rad)

    def set_beam_tilt(self, tilt_rad: float) -> None:
        """The configured tilt [rad] of the DVL beams 1-4 from the body's down axis (SB_DVL_TILT_DEG;
        azimuths 0, 90, 180, 270 deg): what a DVL beam's quaternion is checked against."""
        sb, cb = math.sin(tilt_rad), math.cos(tilt_rad)
        self._beam_dirs = ((0.0, 0.0, 1.0),) + tuple(
            (sb * math.cos(a), sb * math.sin(a), cb)
            for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi))

    def _range_bad(self, kind: str, what: str, why: str, count: bool = True) -> None:
        if count:
            self.range_counts[what] += 1
        self.ep.decoder.bad(kind, why)
        self.dropped += 1
        self.warn(f"range {what}", f"plant link: range reading refused: {why}"[:100])

    def _range(self, m, addr) -> None:
        """One DISTANCE_SENSOR from the plant's ids: checked, then kept for the next sample."""
        rc = self.range_counts
        rc["received"] += 1
        if self.plant_addr is not None and addr != self.plant_addr:
            self._foreign(addr, self.sysid, self.compid, "DISTANCE_SENSOR (another address)")
            rc["foreign"] += 1
            return
        ident, orient = m.id, m.orientation
        if not 0 <= ident <= FORWARD_ID:
            self._range_bad(BadInput.INVALID, "bad_beam",
                            f"beam id {ident} (0-{FORWARD_ID})")
            return
        if orient != beam_orientation(ident):
            self._range_bad(BadInput.INVALID, "bad_orientation",
                            f"beam {ident} orientation {orient} (not {beam_orientation(ident)})")
            return
        if 0 < ident < N_BEAMS:  # a DVL beam: its direction, if the sender gives one
            q = m.quaternion
            if any(v != 0.0 for v in q):  # zero: unknown, the configured geometry holds
                d = quaternion_forward(q)
                c = sum(a * b for a, b in zip(d, self._beam_dirs[ident], strict=True))
                if not c >= _COS_TOL:  # (NaN too)
                    self._range_bad(BadInput.INVALID, "bad_orientation",
                                    f"beam {ident} quaternion {[round(v, 3) for v in q]} is not "
                                    f"the configured beam direction")
                    return
        if m.min_distance > m.max_distance:
            self._range_bad(BadInput.INVALID, "invalid",
                            f"beam {ident} min_distance {m.min_distance} > max_distance "
                            f"{m.max_distance} cm")
            return
        if len(self.range_msgs) >= MAX_RANGES:
            self._range_bad(BadInput.INVALID, "flood",
                            f"more than {MAX_RANGES} DISTANCE_SENSOR before a sample")
            return
        self.range_msgs.append((m, addr))

    def take_ranges(self, t_ref: float, collector: RangeCollector, ms_slack: bool = False):
        """The waiting range readings decoded at ``t_ref`` [s] (the taking sample's time, on
        the plant's clock: the readings' time_boot_ms is on it) into ``collector``; returns its
        (r, age) tuples (None: no reading). Readings from an address other than the bound
        plant's (real time: they waited across datagrams) are refused as foreign. The tuples
        are :meth:`RangeCollector.take`'s (r, age, fwd_r, fwd_age); the forward sonar's
        readings taken are counted in ``forward_used``. With
        ``ms_slack`` (real time) an age in (-1 ms, 0) is taken as 0: time_boot_ms has 1 ms
        steps, so a reading measured with its sample can look up to 0.5 ms (and a rounding
        bit) younger than it."""
        msgs = self.range_msgs
        if not msgs:
            return None
        rc = self.range_counts
        bound = self.plant_addr
        sup0 = collector.superseded
        du0, dn0 = collector.dvl_altitude_used, collector.dvl_altitude_unused
        fw0 = collector.forward
        for m, addr in msgs:
            if addr != bound:
                self._foreign(addr, self.sysid, self.compid, "DISTANCE_SENSOR (another address)")
                rc["foreign"] += 1
                continue
            d = decode(m, t_ref)
            if d is None:  # (checked on receipt)
                self._range_bad(BadInput.INVALID, "invalid", f"beam {m.id}: not decodable")
                continue
            if ms_slack and -1e-3 < d[2] < 0.0:
                d = (d[0], d[1], 0.0)
            collector.add(*d)
            rc["used"] += 1
        msgs.clear()
        rc["superseded"] += collector.superseded - sup0
        out = collector.take()
        rc["dvl_altitude_used"] += collector.dvl_altitude_used - du0
        rc["dvl_altitude_unused"] += collector.dvl_altitude_unused - dn0
        rc["forward_used"] += collector.forward - fw0
        return out
