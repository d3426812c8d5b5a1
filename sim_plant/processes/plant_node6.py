"""``auv-plant --model 6dof``: the 6-DOF vehicle (:class:`sim_plant.models.plant6.Plant6`, both
fin pairs with the plant's own fin models, the ocean current, the seabed b(x, y) and the 3-D
range beams) behind the same MAVLink/UDP link as the 3-DOF plant (:mod:`.plant_node`: the
clocks, the lockstep protocol, signing, link faults, the outputs are its).

Each period k it sends ACTUATOR_OUTPUT_STATUS (actuator[0] the elevator pair's angle,
actuator[1] the rudder pair's) and ODOMETRY with the full 6-DOF state
(:mod:`autopilot.runtime.mavlink3d`: x, y, z; the quaternion of (phi, theta, psi); the body
velocity over ground ``Plant6.ground_velocity``; p, q, r), after the DISTANCE_SENSOR readings of
the 3-D beams (:func:`sim_plant.models.rangers3.stream3`, seen from the true state); it takes
HIL_ACTUATOR_CONTROLS controls[0] (elevator) and controls[1] (rudder), both finite or the
message is refused (counted as invalid). The start is :func:`sim_plant.closed_loop3.start_state`
of the scenario (the path's first point, 3 m above the set-point), the duration the scenario's
(``closed_loop3.run3``'s: the path's length at u0 plus 10 % when the scenario keeps the default).

``plant.csv`` (:data:`PLANT6_COLUMNS`): t, the 14 values of PlantState6, the body velocity over
ground (u_g, v_g, w_g: what ODOMETRY carried), the commands the fins received, the answered
sample's time; with a seabed a last column ``seabed`` (b(x, y) under the vehicle [m]). The SIL
merge rebuilds the in-process rows from it (``closed_loop3.with_truth3``).

With ``--servo`` (the scenario's ``servo``) both fin pairs are CAN servos (one auv-servo
``--pairs 2`` node, either profile: the DBC FIN_STATUS / RUD_STATUS, DroneCAN's Status of
DC_ACT_ID / DC_ACT_ID_R): in lockstep the plant waits for both pairs' statuses of step k + 1
(:class:`PairFollower`) and moves each pair's fin linearly to its reported angle over
[t_k, t_{k+1}], as ``closed_loop3.run3`` with ``RunSpec3.servo`` does (a status that did not
come: that pair is held for the step); in real time each pair goes to its newest status.

Not in 6-DOF yet (one line, exit 2): ``--sensor-noise``, ``--sensor-freeze``, ``--resume`` /
``--state-file`` / ``--kill-at`` (the state file holds the 3-DOF state). ``--nan-window`` sends
every navigation field as NaN.
"""

from __future__ import annotations

import argparse
import math

from autopilot.core import controller_id
from autopilot.params import Params
from autopilot.ranges import FORWARD_ID, set_forward_fov
from autopilot.ranges import encode as encode_range
from autopilot.runtime.mavlink_codec import (
    beam_quaternion,
    distance_sensor_message,
    second_control,
)

from ..run_spec import UsageError

__all__ = ["Plant6Parts", "PLANT6_COLUMNS", "PairFollower"]

#: plant.csv of a 6-DOF plant (before an optional last column ``seabed``)
PLANT6_COLUMNS = ("t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r", "de",
                  "dr", "u_g", "v_g", "w_g", "de_c_applied", "dr_c_applied", "cmd_time_usec")
_Q0 = (0.0, 0.0, 0.0, 0.0)
#: options of the 3-DOF plant that the 6-DOF one does not have yet
_NOT_IN_6DOF = (("resume", "--resume"), ("state_file", "--state-file"),
                ("kill_at", "--kill-at"), ("start_at", "--start-at"),
                ("sensor_freeze", "--sensor-freeze"))


class PairFollower:
    """The 6-DOF plant's lockstep with the CAN servo of both fin pairs (either profile's
    two-pair link: ``wait_pair``, ``fin_angle_rad``, ``rudder_report``): before integrating
    [t_k, t_{k+1}] the plant waits for each pair's status of step k + 1 and moves that pair's
    fin to its angle. Per pair what :class:`sim_plant.processes.plant_node.ServoFollower` does
    for the one fin: a status that does not come within ``wait_s`` [s, wall] is a missed step
    (counted; that pair held for the step); a pair whose statuses stopped altogether for
    ``lost_after`` steps in a row (a silent servo channel) is no longer waited for ``wait_s``
    but only ``poll_s`` [s] a step, and its first status back restores the full wait. Raises
    ValueError for a non-positive ``wait_s`` or ``poll_s`` or ``lost_after`` < 1."""

    def __init__(self, link, wait_s: float, lost_after: int = 5, poll_s: float = 0.002) -> None:
        if not (math.isfinite(wait_s) and wait_s > 0 and math.isfinite(poll_s) and poll_s > 0):
            raise ValueError("--servo-wait must be a positive number of seconds")
        if int(lost_after) < 1:
            raise ValueError("lost_after must be >= 1")
        self.link = link
        self.wait_s = float(wait_s)
        self.poll_s = min(float(poll_s), self.wait_s)
        self.lost_after = int(lost_after)
        #: per pair (elevator, rudder): missed steps, resyncs, the run of misses, the longest
        #: run, the run of steps without any status of that pair
        self.missed, self.resyncs = [0, 0], [0, 0]
        self.run, self.longest, self.silent_run = [0, 0], [0, 0], [0, 0]

    def _statuses(self) -> tuple:
        lk = self.link
        return lk.status, lk.rudder_status

    def fin_end(self, k: int, t_next: float, held: tuple[float, float]) -> tuple[float, float]:
        """(de, dr) [rad] at t_{k+1}: each pair's status of step k + 1, or its ``held`` angle
        if it did not come (counted)."""
        lk = self.link
        before = self._statuses()
        live = [s < self.lost_after for s in self.silent_run]
        if all(live):
            got = lk.wait_pair(k + 1, t_next, self.wait_s)
        elif not any(live):
            got = lk.wait_pair(k + 1, t_next, self.poll_s)
        else:  # one pair's channel is silent: the live one's status with the full wait
            got = self._wait_one(k + 1, t_next, 0 if live[0] else 1)
        after = self._statuses()
        rep = lk.rudder_report()
        angles = (lk.fin_angle_rad, None if rep is None else rep.fin_angle_rad)
        out = []
        for i in (0, 1):
            if got[i] is not None:
                if self.run[i]:
                    self.resyncs[i] += 1
                self.run[i] = self.silent_run[i] = 0
                out.append(angles[i])
                continue
            self.missed[i] += 1
            self.run[i] += 1
            self.longest[i] = max(self.longest[i], self.run[i])
            # a status of another step came (late): that servo is alive, keep waiting for it
            self.silent_run[i] = 0 if after[i] is not before[i] else self.silent_run[i] + 1
            out.append(held[i])
        return out[0], out[1]

    def _wait_one(self, step: int, t_next: float, i: int) -> tuple:
        """Pair ``i``'s status of ``step`` with the full wait, then the other (silent) pair's
        with ``poll_s``: (elevator's, rudder's), None for one that did not come."""
        import time

        lk = self.link
        t0 = time.monotonic()
        got = list(lk.wait_pair(step, t_next, self.poll_s))
        while got[i] is None and time.monotonic() - t0 < self.wait_s:
            more = lk.wait_pair(step, t_next, min(self.poll_s, self.wait_s))
            got = [g if g is not None else m for g, m in zip(got, more, strict=True)]
        return tuple(got)

    def counts(self) -> dict:
        """For plant_summary.json's ``servo``: the elevator's ``missed_status``, ``resyncs``,
        ``longest_miss_steps`` (as a one-pair plant's) and the rudder's ``rudder_*``."""
        return {"missed_status": self.missed[0], "resyncs": self.resyncs[0],
                "longest_miss_steps": self.longest[0], "rudder_missed_status": self.missed[1],
                "rudder_resyncs": self.resyncs[1], "rudder_longest_miss_steps": self.longest[1]}


class Plant6Parts:
    """What the 6-DOF plant node changes of the 3-DOF one (module doc): the node is
    ``sim_plant.processes.plant_node.PlantNode6(Plant6Parts, PlantNode)`` (this module imports
    nothing of plant_node: no import circle). ``sc`` a
    :class:`sim_plant.closed_loop3.RunSpec3`. Raises UsageError (an option not in 6-DOF),
    PlantError, ValueError, OSError."""

    FAST_ROW = False

    def __init__(self, a: argparse.Namespace, sc) -> None:
        super().__init__(a, sc)
        self.cmd = (0.0, 0.0)  # rad, (elevator, rudder) held

    def _init_plant(self, a: argparse.Namespace, sc) -> None:
        from autopilot.vehicle6 import load_vehicle6

        from ..closed_loop3 import run_duration_s, start_state
        from ..models.plant6 import Plant6

        given = [flag for opt, flag in _NOT_IN_6DOF if getattr(a, opt, None) is not None]
        if given:
            raise UsageError(f"{', '.join(given)}: not in the 6-DOF plant yet (--model 6dof)")
        over = dict(sc.params)
        over["CTRL_TYPE"] = controller_id(sc.controller)
        self.params = Params(over)
        self.h = self.params.derived.h
        v6 = sc.vehicle6 or load_vehicle6()
        dur = run_duration_s(sc, v6.vertical.u0)
        self.n = int(round(dur / self.h))
        self.plant = Plant6(v6, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                            fin_rate_limit=sc.fin_rate_limit, current=sc.current,
                            couple=sc.couple, k_prop=sc.k_prop)
        x0, y0, z0, th0, psi0 = start_state(sc, self.params)
        self.ps = self.plant.initial(x0, y0, z0, th0, psi0)
        self.seabed = sc.seabed
        self.rstream = None
        self.beam_q: dict[int, tuple] = {}
        self.fwd_half_width = 0.0  # rad, the forward sonar's (with [ranges] forward)
        self.ranges_sent = 0
        self.collision: dict | None = None
        if sc.seabed is not None and sc.rangers is not None:
            from ..models.rangers3 import stream3

            self.rstream = stream3(sc.rangers, sc.seabed, self.h)
            self.beam_q = {b.ident: (beam_quaternion(b.tilt_rad, b.azimuth_rad) if b.ident else
                                     _Q0) for b in sc.rangers.beams}
            self.fwd_half_width = sc.rangers.forward_sonar.half_width_rad
        self.sense = None
        self.servo = None
        self.follow = None
        if sc.servo is not None:  # both fin pairs on the CAN servo (module doc)
            from autopilot.runtime.servo_link import open_bus

            bus = open_bus(a.can_interface, a.can_channel)
            lockstep = a.clock == "lockstep"
            if sc.servo_protocol == "dronecan":
                from autopilot.runtime.dronecan_link import DronecanLink

                p = self.params
                self.servo = DronecanLink(bus, lockstep=lockstep, reader=True,
                                          node_id=int(p.dc_node_id),
                                          servo_node_id=int(p.dc_srv_node_id),
                                          actuator_id=int(p.dc_act_id),
                                          rudder_actuator_id=int(p.dc_act_id_r))
            else:
                from autopilot.runtime.servo_link import ServoLink

                self.servo = ServoLink(bus, lockstep=lockstep, rudder=True)
            self.follow = PairFollower(self.servo, a.servo_wait)

    def _fin_end(self, k: int, t_next: float) -> tuple[float, float] | None:
        """Both pairs' servo angles for the end of step k [rad] (None: no servo). Lockstep:
        their statuses of step k + 1 (:class:`PairFollower`: a pair's status that did not come
        is counted and that pair held for the step); real time: each pair's newest."""
        sv = self.servo
        if sv is None:
            return None
        ps = self.ps
        if self.lockstep:
            return self.follow.fin_end(k, t_next, (ps.de, ps.dr))
        sv.poll(t_next)
        e = sv.fin_angle_rad
        rep = sv.rudder_report()
        r = None if rep is None else rep.fin_angle_rad
        return (ps.de if e is None else e, ps.dr if r is None else r)

    # --- messages ---------------------------------------------------------------------------
    def _nav(self, t: float, ps) -> tuple[float, ...]:
        """The 12 navigation fields of ODOMETRY at t [s] (NaN inside --nan-window)."""
        nw = self.nan
        if nw is not None and nw[0] <= t < nw[1]:
            return (math.nan,) * 12
        ug, vg, wg = self.plant.ground_velocity(t, ps)
        return (ps.x, ps.y, ps.z, ps.phi, ps.theta, ps.psi, ug, vg, wg, ps.p, ps.q, ps.r)

    def sample_datagram(self, tu: int) -> bytes:
        """DISTANCE_SENSOR readings (with a seabed), then ACTUATOR_OUTPUT_STATUS (both pairs)
        and the 6-DOF ODOMETRY."""
        ranges = self.range_frames()
        ps = self.ps
        ep = self.ep
        return (ranges + ep.pack_fin_status2(tu, ps.de, ps.dr)
                + ep.pack_odometry6(tu, *self._nav(self.k * self.h, ps)))

    def range_frames(self) -> bytes:
        """The DISTANCE_SENSOR frames of the 3-D beams' readings delivered at this step."""
        if self.rstream is None:
            return b""
        ps = self.ps
        ep = self.ep
        out = []
        for rd in self.rstream(self.k * self.h, ps.x, ps.y, ps.z, ps.phi, ps.theta, ps.psi):
            lr = encode_range(rd.ident, rd.t_meas, rd.range_m, rd.r_min_m, rd.r_max_m,
                              rd.noise_sd_m)
            msg = distance_sensor_message(lr, self.beam_q.get(rd.ident, _Q0))
            if rd.ident == FORWARD_ID:  # the forward sonar: its cone's width in the FOV fields
                set_forward_fov(msg, self.fwd_half_width)
            out.append(ep.pack(msg))
        self.ranges_sent += len(out)
        return b"".join(out)

    def _controls_of(self, m) -> tuple[float, float]:
        return (m.controls[0], m.controls[1])

    def _hot_controls(self, frame: bytes, v: float) -> tuple[float, float]:
        return (v, second_control(frame))

    def _checked(self, v: tuple[float, float]):
        """(the (elevator, rudder) commands, "") or (None, why): both must be finite."""
        if not (math.isfinite(v[0]) and math.isfinite(v[1])):
            return None, "non-finite fin command"
        return v, ""

    # --- the log, the seabed ----------------------------------------------------------------
    def _row(self, t: float, ps) -> tuple:
        de_c, dr_c = self.plant.clamp_command(self.cmd)
        row = (t, *ps, *self.plant.ground_velocity(t, ps), de_c, dr_c, float(self.cmd_usec))
        return row if self.seabed is None else row + (self.seabed.depth(ps.x, ps.y),)

    def _columns(self) -> tuple[str, ...]:
        return PLANT6_COLUMNS if self.seabed is None else (*PLANT6_COLUMNS, "seabed")

    def _collided(self, k: int) -> bool:
        """True when the hull touches the seabed b(x, y) after step k."""
        sb = self.seabed
        if sb is None:
            return False
        from ..models.seabed2d import contact2d

        ps = self.ps
        if not contact2d(sb, ps.x, ps.y, ps.z):
            return False
        self.collision = {"t_s": (k + 1) * self.h, "x_m": ps.x, "y_m": ps.y, "z_m": ps.z,
                          "seabed_m": sb.depth(ps.x, ps.y)}
        return True
