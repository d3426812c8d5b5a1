"""``auv-plant``: the simulated vehicle (:class:`sim_plant.models.plant.Plant`) as a MAVLink/UDP process.

    auv-plant --autopilot 127.0.0.1:PORT [scenario options] [--clock lockstep|realtime] --out DIR

Each control period k (t_k = k h, ``time_usec`` = round(t_k 1e6)) it sends one datagram with
ACTUATOR_OUTPUT_STATUS (actuator[0] = the actual fin angle delta [rad]) and ODOMETRY (frame
MAV_FRAME_LOCAL_NED, child MAV_FRAME_BODY_FRD: x, z; quaternion of theta; body velocities u, w;
pitch rate q) to the autopilot, and takes the fin command from HIL_ACTUATOR_CONTROLS
(controls[0] = delta_c [rad]) whose ``time_usec`` echoes the sample it answers. See
:mod:`autopilot.runtime.mavlink_codec` for why these messages.

Clocks:

* ``lockstep`` (default, as PX4's lockstep SITL): the plant waits for the answer to sample k
  before integrating over [t_k, t_k + h]; the sample is re-sent every ``--resend`` s while no
  answer comes, and after ``--timeout`` s without an answer the plant exits with status 3 and a
  one-line reason. ``--speed F`` paces the simulated time at F x real time (0: as fast as
  possible).
* ``realtime``: the plant integrates on the monotonic clock at the control rate with the latest
  command received (zero-order hold), never waiting; no command for ``--timeout`` s: exit 3.

With a seabed (``--seabed``, :mod:`sim_plant.models.seabed`) the plant also carries the down-looking
range sensors (:mod:`sim_plant.models.rangers`, the scenario's ``[ranges]``): every reading delivered
at period k goes out as one DISTANCE_SENSOR (:func:`autopilot.ranges.encode`'s fields, the DVL
beams' direction in ``quaternion``: :mod:`autopilot.runtime.mavlink_codec`) in the sample's
datagram, before ACTUATOR_OUTPUT_STATUS and ODOMETRY, in both clocks; the range sensors see the
true state. With ``[ranges] forward`` (``--range-forward``) the forward-looking sonar's readings
go out the same way (id 6, orientation 0 MAV_SENSOR_ROTATION_NONE, ``vertical_fov`` and
``horizontal_fov`` the cone's full width: :func:`autopilot.ranges.set_forward_fov`). Contact of the hull with the seabed (:func:`sim_plant.models.seabed.contact`, after the
integration over [t_k, t_k + h]) ends the run as a collision: ``collisions`` = 1 and
``collision`` {t_s, x_m, z_m, seabed_m} in plant_summary.json, the end-of-run heartbeat, exit
status 0 (the run ended; auv-sil reports the collision); plant.csv then ends with the row of
step k. plant.csv has a last column ``seabed`` (the true seabed depth under the vehicle [m]).

Signing (``--signing-key FILE``, the key of ``auv-autopilot --plant-signing-key``): MAVLink 2
signing of the plant link (:class:`autopilot.runtime.mavlink_codec.LinkSigning`): every frame
sent is signed, every unsigned, badly signed or replayed frame received is refused and counted
(``link.bad.bad_signature``, by reason in ``link.signing``). A lockstep re-send is re-signed (a
new timestamp: the same bytes again would be a replay). With signing the tlogs carry wall-clock
signing timestamps, so they are no longer identical from run to run (log.csv and plant.csv are).

Outputs in ``--out DIR``: ``plant.csv`` (the true state of every step, float64 repr),
``plant_summary.json`` (link counters, timing), ``plant.tlog`` (every message sent and received;
in lockstep the tlog timestamp is ``--tlog-epoch`` (default ``SOURCE_DATE_EPOCH``, else the
start time, whole seconds; ``tlog_epoch_s`` in plant_summary.json) + the simulation time, so two
runs with the same epoch give identical logs; in real time the wall clock).

Bad input on the plant's port (garbage, bad CRC, truncated frames, unknown ids, non-finite
commands, answers for another sample) is counted by kind in plant_summary.json and dropped.
Bad usage (an unknown option, a port that is not an integer in [0, 65535] or is in use, an
output path that is not a writable directory, a state file that is a directory, an unreadable
key, a ``--tlog-epoch`` or ``SOURCE_DATE_EPOCH`` that is not whole seconds >= 0) gives one line ``auv-plant: error: ...`` on stderr. Exit status: 0 done, 2 bad usage,
3 peer stalled, 1 other error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import struct
import sys
import time
import zlib
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot.core import Measurement
from autopilot.params import ParamError, Params
from autopilot.ranges import FORWARD_ID, set_forward_fov
from autopilot.ranges import encode as encode_range
from autopilot.runtime.gcs_port import load_signing_key
from autopilot.runtime.main import OneLineParser
from autopilot.runtime.mavlink_codec import (
    beam_quaternion,
    command_from_value,
    distance_sensor_message,
)
from autopilot.runtime.recorder import check_output_dir
from autopilot.runtime.safe_io import (  # a full disk: counted
    SafeText,
    safe_write_text,
    set_prog,
)
from autopilot.runtime.tlog import resolve_epoch
from autopilot.vehicle import VehicleError, load_vehicle

from .. import scenario
from ..link import (
    PLANT_COMPID,
    PLANT_SYSID,
    BadInput,
    Tlog,
    UdpEndpoint,
    mavlink,
    parse_hostport,
    time_usec_of,
)
from ..models.plant import Plant, PlantError, PlantState
from ..run_spec import UsageError, run_spec_of, spec3_from_scenario
from ..scenario import add_scenario_args
from .harness.fault_table import apply_scenario_file
from .plant_node6 import PLANT6_COLUMNS, Plant6Parts

__all__ = ["main", "build_parser", "PLANT_COLUMNS", "PLANT6_COLUMNS", "PlantNode6"]

PLANT_COLUMNS = ("t", "x", "z", "theta", "u", "w", "q", "delta", "delta_c_applied",
                 "cmd_time_usec")
EXIT_STALL = 3
#: the quaternion of a down-looking reading (the altimeter, the DVL's altitude): unused
_Q0 = (0.0, 0.0, 0.0, 0.0)


class Stalled(RuntimeError):
    """The peer stopped answering."""


class Stop(Exception):
    """A termination signal arrived."""


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-plant", description=__doc__.split("\n\n")[0])
    add_scenario_args(p)
    p.add_argument("--autopilot", required=True, metavar="HOST:PORT",
                   help="the autopilot's plant port")
    p.add_argument("--port", type=int, default=0, help="own UDP port (0: any free port)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speed", type=float, default=0.0,
                   help="lockstep: simulated seconds per wall second (0: as fast as possible)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="seconds without an answer before giving up (exit 3)")
    p.add_argument("--resend", type=float, default=0.25,
                   help="lockstep: re-send an unanswered sample after this many seconds")
    p.add_argument("--out", default=None, help="output folder (plant.csv, plant.tlog, summary)")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing of the plant link (auv-autopilot --plant-signing-key "
                   "with the same key)")
    p.add_argument("--can-interface", default=None,
                   help="with --servo: python-can interface (default: python-can's config, "
                   "else socketcan)")
    p.add_argument("--can-channel", default=None,
                   help="with --servo: python-can channel (default: python-can's config, else vcan0)")
    p.add_argument("--servo-wait", type=float, default=0.5,
                   help="with --servo, lockstep: wall s to wait for the servo's status of a step")
    p.add_argument("--tlog-epoch", default=None, metavar="SECONDS|now",
                   help="lockstep: the tlog's stamps are this epoch (whole s since 1970) + "
                   "simulated time (default: $SOURCE_DATE_EPOCH if set, else the start time)")
    add_plant_fault_args(p)
    return p


def add_plant_fault_args(p: argparse.ArgumentParser) -> None:
    """Fault injection of the plant (docs/faults.md): link faults at its sender, sensor faults,
    and the state file that lets a killed plant be restarted."""
    from .harness.faults import add_link_fault_args

    add_link_fault_args(p, can_faults=False)
    g = p.add_argument_group("plant faults")
    g.add_argument("--sensor-freeze", default=None, metavar="T0[,T1]",
                   help="navigation fields frozen from T0 [s] (to T1: then live again)")
    g.add_argument("--nan-window", default=None, metavar="T0,T1",
                   help="navigation fields sent as NaN for T0 <= t < T1 [s]")
    g.add_argument("--state-file", default=None, metavar="FILE",
                   help="lockstep: write (step, state) here before each sample (for --resume)")
    g.add_argument("--resume", default=None, metavar="FILE",
                   help="lockstep: start from the state in this --state-file ...")
    g.add_argument("--start-at", type=float, default=None, metavar="S",
                   help="... at simulated time S (> the saved step; the gap is integrated with "
                   "the fin command at neutral)")
    g.add_argument("--kill-at", type=float, default=None, metavar="S",
                   help="lockstep: SIGKILL this process when the simulated time reaches S")


_STATE = struct.Struct("<q7dI")


def write_state(fd: int, k: int, ps) -> None:
    body = _STATE.pack(k, *ps, 0)[:-4]
    os.pwrite(fd, body + struct.pack("<I", zlib.crc32(body)), 0)


def read_state(path: str):
    """(step, PlantState) from a --state-file. Raises UsageError if missing or torn."""
    try:
        raw = FsPath(path).read_bytes()[:_STATE.size]
    except OSError as exc:
        raise UsageError(f"cannot read state file {path}: {exc}") from exc
    if len(raw) != _STATE.size or zlib.crc32(raw[:-4]) != struct.unpack("<I", raw[-4:])[0]:
        raise UsageError(f"state file {path} is empty or torn")
    k, *vals, _crc = _STATE.unpack(raw)
    return k, PlantState(*vals)


class ServoFollower:
    """The plant's lockstep with the CAN servo (either profile's link: ``wait_step``,
    ``status``, ``fin_angle_rad``): before integrating [t_k, t_{k+1}] the plant waits for the
    servo's Status of step k + 1 and moves the fin to its angle.

    A Status that does not come within ``wait_s`` [s, wall] (lost on the bus, or late) is a
    *missed* step: counted, and the fin held where it is for that step only. The next step
    waits again and takes its own Status by its step (STEP_LSB / transfer id), skipping a
    late one of an older step: that is the resync (``resyncs``: times a Status was applied
    after misses). Only when ``lost_after`` steps in a row brought no valid Status at all
    (of any step: the servo is silent or gone) does it stop waiting ``wait_s`` a step: it then
    polls for ``poll_s`` [s] a step, and the first valid Status restores the full wait. So a
    dead servo costs little wall time and a live one is never given up on.

    Raises ValueError for a non-positive ``wait_s`` or ``poll_s`` or ``lost_after`` < 1.
    """

    def __init__(self, link, wait_s: float, lost_after: int = 5, poll_s: float = 0.002) -> None:
        if not (math.isfinite(wait_s) and wait_s > 0 and math.isfinite(poll_s) and poll_s > 0):
            raise ValueError("--servo-wait must be a positive number of seconds")
        if int(lost_after) < 1:
            raise ValueError("lost_after must be >= 1")
        self.link = link
        self.wait_s = float(wait_s)
        self.poll_s = min(float(poll_s), self.wait_s)
        self.lost_after = int(lost_after)
        self.missed = 0  # steps integrated without their Status (the fin held)
        self.resyncs = 0
        self.run = 0  # consecutive missed steps
        self.silent_run = 0  # consecutive steps that brought no valid Status at all
        self.longest = 0

    def fin_end(self, k: int, t_next: float, held: float) -> float:
        """The fin angle [rad] at t_{k+1}: the servo's Status of step k + 1, or ``held`` (the
        angle now) if it did not come (counted)."""
        lk = self.link
        before = lk.status
        wait = self.wait_s if self.silent_run < self.lost_after else self.poll_s
        st = lk.wait_step(k + 1, t_next, wait)
        if st is not None:
            if self.run:
                self.resyncs += 1
            self.run = self.silent_run = 0
            return lk.fin_angle_rad
        self.missed += 1
        self.run += 1
        self.longest = max(self.longest, self.run)
        # a Status of another step came (late): the servo is alive, keep waiting for it
        self.silent_run = 0 if lk.status is not before else self.silent_run + 1
        return held

    def counts(self) -> dict:
        """For plant_summary.json's ``servo``: ``missed_status`` (steps without their Status),
        ``resyncs``, ``longest_miss_steps``."""
        return {"missed_status": self.missed, "resyncs": self.resyncs,
                "longest_miss_steps": self.longest}


class PlantNode:
    """The 3-DOF plant behind the link (:class:`sim_plant.models.plant.Plant`; the 6-DOF
    one: :class:`sim_plant.processes.plant_node6.PlantNode6`, built on this)."""

    #: the lockstep loop's rows without a seabed come from its inline tuple (2-D), else _row
    FAST_ROW = True

    def __init__(self, a: argparse.Namespace, sc) -> None:
        self._init_plant(a, sc)
        self._init_link(a, sc)

    def _init_plant(self, a: argparse.Namespace, sc) -> None:
        """The plant, the seabed and range sensors, the sensor model, the CAN servo."""
        over = dict(sc.params)
        self.params = Params(over)
        self.h = self.params.derived.h
        self.n = int(round(sc.duration_s / self.h))
        vehicle = sc.vehicle or load_vehicle()
        self.plant = Plant(vehicle, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                           fin_rate_limit=sc.fin_rate_limit)
        self.ps = self.plant.initial(*sc.initial)
        # the seabed: collisions, and the range sensors over it (DISTANCE_SENSOR)
        self.seabed = sc.seabed
        self.rstream = None
        self.beam_q: dict[int, tuple] = {}
        self.fwd_half_width = 0.0  # rad, the forward sonar's (with [ranges] forward)
        self.ranges_sent = 0
        self.collision: dict | None = None
        if sc.seabed is not None and sc.rangers is not None:
            self.rstream = sc.rangers.stream(sc.seabed, self.h)
            self.beam_q = {b.ident: (beam_quaternion(b.tilt_rad, b.azimuth_rad) if b.ident else
                                     (0.0, 0.0, 0.0, 0.0)) for b in sc.rangers.beams}
            self.fwd_half_width = sc.rangers.forward_sonar.half_width_rad
        # the sensor model of the scenario (its noise model included), sampled every period h
        self.sense = sc.sensors.stream(self.h) if sc.sensors is not None else None
        # --servo: the fin angle comes from the CAN servo's FIN_STATUS frames (a real servo can
        # stand in): in lockstep the plant waits for the status of step k + 1 and moves the fin
        # linearly to it over [t_k, t_k+1]; in real time it moves it to the newest status.
        self.servo = None
        self.follow: ServoFollower | None = None
        if sc.servo is not None and sc.servo_protocol == "dronecan":  # docs/dronecan.md
            from autopilot.runtime.dronecan_link import DronecanLink
            from autopilot.runtime.servo_link import open_bus

            p = self.params
            self.servo = DronecanLink(open_bus(a.can_interface, a.can_channel),
                                      lockstep=a.clock == "lockstep", reader=True,
                                      node_id=int(p.dc_node_id),
                                      servo_node_id=int(p.dc_srv_node_id),
                                      actuator_id=int(p.dc_act_id))
        elif sc.servo is not None:  # the scenario says the fin is the CAN servo
            from autopilot.runtime.servo_link import ServoLink, open_bus

            self.servo = ServoLink(open_bus(a.can_interface, a.can_channel),
                                   lockstep=a.clock == "lockstep")
        if self.servo is not None:
            self.follow = ServoFollower(self.servo, a.servo_wait)

    def _init_link(self, a: argparse.Namespace, sc) -> None:
        """The UDP endpoint, its tlog and signing, the counters, the fault injection."""
        self.sc = sc
        self.a = a
        self.target = parse_hostport(a.autopilot)
        self.out = check_output_dir(a.out, "--out") if a.out else None
        self.t_usec = 0
        self.wall_start = time.monotonic()
        self.lockstep = a.clock == "lockstep"
        # lockstep: stamps = epoch + simulated time; real time: the wall clock
        self.tlog_epoch_s = resolve_epoch(a.tlog_epoch) if self.lockstep else None  # (checked)
        tlog = Tlog(self.out / "plant.tlog" if self.out else None,
                    (self.tlog_epoch_s or 0) * 1_000_000)
        clock = (lambda: self.t_usec) if self.lockstep else (lambda: int(time.time() * 1e6))
        self.ep = UdpEndpoint("127.0.0.1", a.port, PLANT_SYSID, PLANT_COMPID, tlog, clock)
        self.signing = None
        if a.signing_key:
            try:
                key = load_signing_key(a.signing_key)
            except OSError as exc:
                raise UsageError(f"--signing-key {a.signing_key}: {exc.strerror or exc}") from None
            self.signing = self.ep.enable_signing(key)
        self.rows: list[tuple] = []
        self.k = 0
        self.resends = 0
        self.dup_answers = 0
        self.late_answers = 0
        self.timing = {"pack_send": 0.0, "decode": 0.0, "integrate": 0.0, "cpu_other": 0.0,
                       "step_wall": 0.0}
        self.max_wait = 0.0
        self.cmd = 0.0
        self.cmd_usec = -1
        self.reason = ""
        self._init_faults(a)

    # --- fault injection (docs/faults.md) ---------------------------------------------------
    def _init_faults(self, a) -> None:
        from .harness.faults import FaultyEndpoint, parse_window, udp_config_from_args

        # UDP faults by composition: the endpoint wrapped (it also sends the delayed datagrams)
        self.udp_faults = None
        udp = udp_config_from_args(a)
        if udp.active:
            self.ep = self.udp_faults = FaultyEndpoint(self.ep, udp, lambda: self.k * self.h)
        self.freeze = self.nan = None
        self.frozen = None
        if a.sensor_freeze:
            parts = [float(v) for v in str(a.sensor_freeze).split(",")]
            self.freeze = parse_window(parts if len(parts) == 2 else [parts[0], math.inf])
        if a.nan_window:
            self.nan = parse_window(a.nan_window)
        self.k0 = 0
        self.state_fd = None
        if a.resume:
            kc, ps = read_state(a.resume)
            k0 = kc + 1
            if a.start_at is not None:
                k0 = max(k0, int(round(a.start_at / self.h)))
            for j in range(kc, k0):  # the world goes on while the plant is down: fin neutral
                ps = self.plant.advance(j * self.h, ps, 0.0, self.h, None)
            self.ps, self.k0, self.k = ps, k0, k0
            self.resumed_from = kc
        if a.state_file:
            try:
                self.state_fd = os.open(a.state_file, os.O_WRONLY | os.O_CREAT, 0o644)
            except OSError as exc:
                raise UsageError(f"--state-file {a.state_file}: {exc.strerror or exc}") from None

    def _sensor_faults(self, t: float, ps):
        """The frozen-window and NaN-window faults on the navigation fields."""
        fr = self.freeze
        if fr is not None and fr[0] <= t < fr[1]:
            if self.frozen is None:
                self.frozen = ps
            f = self.frozen
            ps = ps._replace(x=f.x, z=f.z, theta=f.theta, u=f.u, w=f.w, q=f.q)
        nw = self.nan
        if nw is not None and nw[0] <= t < nw[1]:
            nan = math.nan
            ps = ps._replace(x=nan, z=nan, theta=nan, u=nan, w=nan, q=nan)
        return ps

    # --- messages ----------------------------------------------------------------------
    def heartbeat(self, state: int):
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, state, 3
        )

    def _fin_end(self, k: int, t_next: float) -> float | None:
        """The servo's angle for the end of step k [rad] (None: no servo). Lockstep: the angle
        of its Status of step k + 1 (:class:`ServoFollower`: a Status that did not come is
        counted and the fin held for that step only; the next Status resyncs)."""
        sv = self.servo
        if sv is None:
            return None
        if self.lockstep:
            return self.follow.fin_end(k, t_next, self.ps.delta)
        sv.poll(t_next)
        ang = sv.fin_angle_rad
        return self.ps.delta if ang is None else ang

    def range_frames(self) -> bytes:
        """The DISTANCE_SENSOR frames of the range readings delivered at this step (the true
        state; b"" without a seabed). Called once per step, in order."""
        if self.rstream is None:
            return b""
        ps = self.ps
        out = []
        ep = self.ep
        for rd in self.rstream(self.k * self.h, ps.x, ps.z, ps.theta):
            lr = encode_range(rd.ident, rd.t_meas, rd.range_m, rd.r_min_m, rd.r_max_m,
                              rd.noise_sd_m)
            msg = distance_sensor_message(lr, self.beam_q.get(rd.ident, _Q0))
            if rd.ident == FORWARD_ID:  # the forward sonar: its cone's width in the FOV fields
                set_forward_fov(msg, self.fwd_half_width)
            out.append(ep.pack(msg))
        self.ranges_sent += len(out)
        return b"".join(out)

    def _collided(self, k: int) -> bool:
        """True when the hull touches the seabed after step k (the run ends as a collision)."""
        sb = self.seabed
        if sb is None:
            return False
        from ..models.seabed import contact

        ps = self.ps
        if not contact(sb, ps.x, ps.z):
            return False
        t = (k + 1) * self.h
        self.collision = {"t_s": t, "x_m": ps.x, "z_m": ps.z, "seabed_m": sb.depth(ps.x)}
        return True

    def _row(self, t: float, ps) -> tuple:
        row = (t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q, ps.delta,
               self.plant.clamp_command(self.cmd), float(self.cmd_usec))
        return row if self.seabed is None else row + (self.seabed.depth(ps.x),)

    def sample_datagram(self, tu: int) -> bytes:
        """DISTANCE_SENSOR readings (with a seabed), then ACTUATOR_OUTPUT_STATUS + ODOMETRY
        (the fast codec: the bytes of ``fin_status_message`` / ``odometry_message`` packed by
        pymavlink); the navigation fields through the scenario's sensor model."""
        ranges = self.range_frames()
        ps = self.ps
        if self.sense is not None:
            m = self.sense(Measurement(self.k * self.h, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q))
            ps = ps._replace(x=m.x, z=m.z, theta=m.theta, u=m.u, w=m.w, q=m.q)
        if self.freeze is not None or self.nan is not None:
            ps = self._sensor_faults(self.k * self.h, ps)
        ep = self.ep
        return (ranges + ep.pack_fin_status(tu, ps.delta)
                + ep.pack_odometry(tu, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q))

    def _take(self, msgs, want_usec: int | None) -> bool:
        """Handle received messages; True when the answer to ``want_usec`` (lockstep) came."""
        got = False
        dec = self.ep.decoder
        for m in msgs:
            mid = m.get_msgId()
            if mid == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                got = self._command(self._controls_of(m), m.time_usec, want_usec, got)
            elif mid in (mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_STATUSTEXT):
                pass
            else:
                dec.bad(BadInput.UNEXPECTED, m.get_type())
        return got

    def _controls_of(self, m):
        """The command of a HIL_ACTUATOR_CONTROLS message: controls[0] [rad]."""
        return m.controls[0]

    def _hot_controls(self, frame: bytes, v: float):
        """The command of a fast-decoded HIL_ACTUATOR_CONTROLS frame (controls[0] = v)."""
        return v

    def _checked(self, v):
        """(the command, "") or (None, why) (:func:`command_from_value`)."""
        return command_from_value(v)

    def _command(self, v: float, tu: int, want_usec: int | None, got: bool) -> bool:
        """One HIL_ACTUATOR_CONTROLS (controls[0] = v, time_usec = tu); ``got`` as
        :meth:`_take` keeps it."""
        v, why = self._checked(v)
        if v is None:
            self.ep.decoder.bad(BadInput.INVALID, why)
            return got
        tu = int(tu)
        if want_usec is not None:  # lockstep: only the answer to this sample
            if tu == want_usec:
                if not got:
                    self.cmd, self.cmd_usec, got = v, tu, True
                else:
                    self.dup_answers += 1
            elif tu < want_usec and tu == self.cmd_usec:
                self.dup_answers += 1  # answer to a re-sent sample, already used
            else:
                self.ep.decoder.bad(BadInput.TIME, f"answer for {tu} us while at {want_usec} us")
        else:  # real time: newest command that answers a sample already sent
            if tu <= self.cmd_usec or tu > self.t_usec:
                self.ep.decoder.bad(BadInput.TIME, f"command for {tu} us (last {self.cmd_usec})")
            else:
                if tu < self.t_usec:
                    self.late_answers += 1
                self.cmd, self.cmd_usec = v, tu
                got = True
        return got

    def _take_datagram(self, data: bytes, want_usec: int | None) -> bool:
        """:meth:`_take` of one received datagram (decoded, logged): the command datagram by
        the decoder's fast path (no message object)."""
        ep = self.ep
        dec = ep.decoder
        hot = dec.decode_command(data) if dec.signing is None else dec.decode_command_signed(data)
        if hot is None:
            return self._take(ep.decode_logged(data), want_usec)
        frame, tu, v = hot
        ep.tlog.write(ep.now_usec(), frame)
        return self._command(self._hot_controls(frame, v), tu, want_usec, False)

    # --- lockstep ----------------------------------------------------------------------
    def run_lockstep(self) -> None:
        a = self.a
        ep = self.ep
        h = self.h
        pc = time.thread_time  # CPU time of this process: excludes time preempted by the peer
        wc = time.perf_counter
        mono = time.monotonic
        tm = self.timing
        target = self.target
        take = self._take_datagram
        sendto = ep.sendto
        # Blocking recvfrom with SO_RCVTIMEO (no select); the resend and stall deadlines are
        # checked whenever it returns without the answer.
        ep.set_recv_timeout(min(0.02, a.resend, a.timeout))
        recv_wait = ep.recv_wait_raw
        advance = self.plant.advance
        clamp = self.plant.clamp_command
        rows_append = self.rows.append
        # (the hot path without a seabed: the inline tuple below)
        row_of = self._row if self.seabed is not None or not self.FAST_ROW else None
        ep.send(self.heartbeat(mavlink.MAV_STATE_ACTIVE), target)
        t0 = mono()
        k0 = self.k0
        state_fd = self.state_fd
        kill_k = (int(math.ceil(a.kill_at / h - 1e-9)) if a.kill_at is not None else None)
        for k in range(k0, self.n):
            self.k = k
            t = k * h
            tu = time_usec_of(k, h)
            self.t_usec = tu
            if state_fd is not None:
                write_state(state_fd, k, self.ps)
            if k == kill_k:
                os.kill(os.getpid(), signal.SIGKILL)  # fault injection: a crash, no clean-up
            if a.speed > 0:
                delay = t0 + (t - k0 * h) / a.speed - mono()
                if delay > 0:
                    time.sleep(delay)
            w0 = wc()
            c0 = pc()
            dgram = self.sample_datagram(tu)
            sendto(dgram, target)
            c1 = pc()
            tm["pack_send"] += c1 - c0
            waited_from = mono()
            next_resend = waited_from + a.resend
            stall_at = waited_from + a.timeout
            dec_t = 0.0
            while True:
                d0 = pc()
                got = recv_wait()
                if got is not None and take(got[0], tu):
                    dec_t += pc() - d0
                    break
                dec_t += pc() - d0
                now = mono()
                if now >= stall_at:
                    raise Stalled(
                        f"no answer from the autopilot at {target[0]}:{target[1]} "
                        f"for {a.timeout:g} s (t = {t:.3f} s, step {k}/{self.n}); "
                        "is auv-autopilot running?"
                    )
                if now >= next_resend:
                    self.resends += 1
                    if self.signing is not None:  # the same bytes again would be a replay
                        dgram = self.signing.resign(dgram)
                    ep.tlog.write(tu, dgram)
                    sendto(dgram, target)
                    next_resend = now + a.resend
            c2 = pc()
            tm["decode"] += dec_t
            w = wc() - w0
            if w > self.max_wait:
                self.max_wait = w
            ps = self.ps
            cmd = self.cmd
            if row_of is None:
                rows_append((t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q, ps.delta, clamp(cmd),
                             float(self.cmd_usec)))
            else:
                rows_append(row_of(t, ps))
            self.ps = advance(t, ps, cmd, h, self._fin_end(k, t + h))
            c3 = pc()
            tm["integrate"] += c3 - c2
            tm["step_wall"] += wc() - w0
            tm["cpu_other"] += (c3 - c0) - (c1 - c0) - dec_t - (c3 - c2)
            if row_of is not None and self._collided(k):
                break
        self.k = self.n if self.collision is None else len(self.rows) + self.k0
        self.t_usec = time_usec_of(self.k, h)
        ep.send(self.heartbeat(mavlink.MAV_STATE_POWEROFF), target)

    # --- real time ---------------------------------------------------------------------
    def run_realtime(self) -> None:
        a = self.a
        ep = self.ep
        sock = ep.sock
        h = self.h
        ep.send(self.heartbeat(mavlink.MAV_STATE_ACTIVE), self.target)
        start = time.monotonic()
        last_cmd_wall = start
        self.late = []
        k0 = self.k0
        for k in range(k0, self.n):
            self.k = k
            deadline = start + (k - k0) * h
            while True:
                now = time.monotonic()
                r, _, _ = select.select([sock], [], [], max(0.0, deadline - now))
                if r:
                    for msgs, _addr in ep.recv():
                        if self._take(msgs, None):
                            last_cmd_wall = time.monotonic()
                if time.monotonic() >= deadline:
                    break
            now = time.monotonic()
            self.late.append(now - deadline)
            if now - last_cmd_wall > a.timeout:
                raise Stalled(
                    f"no command from the autopilot at {self.target[0]}:{self.target[1]} for "
                    f"{a.timeout:g} s (t = {k * h:.3f} s); is auv-autopilot running?"
                )
            t = k * h
            tu = time_usec_of(k, h)
            self.t_usec = tu
            ps = self.ps
            self.rows.append(self._row(t, ps))
            ep.sendto(self.sample_datagram(tu), self.target)
            self.ps = self.plant.advance(t, ps, self.cmd, h, self._fin_end(k, t + h))
            if self._collided(k):
                self.k = k + 1
                break
        self.t_usec = time_usec_of(self.k if self.collision is not None else self.n, h)
        ep.send(self.heartbeat(mavlink.MAV_STATE_POWEROFF), self.target)

    # --- outputs -----------------------------------------------------------------------
    def summary(self, wall: float) -> dict:
        steps = len(self.rows)
        dec = self.ep.decoder
        out = {
            "clock": self.a.clock,
            "steps": steps,
            "steps_planned": self.n,
            "rate_hz": 1.0 / self.h,
            "wall_s": wall,
            "sim_s": steps * self.h,
            "rtf": (steps * self.h / wall) if wall > 0 else None,
            "port": self.ep.port,
            "link": {
                "datagrams": dec.datagrams,
                "packets": dec.packets,
                "bad": dict(dec.counts),
                "bad_total": dec.bad_total,
                "last_error": dec.last_error,
                "sent": self.ep.sent,
                "send_errors": self.ep.send_errors,
                "resends": self.resends,
                "duplicate_answers": self.dup_answers,
                "late_commands": self.late_answers,
            },
            "exit_reason": self.reason,
            "tlog_epoch_s": self.tlog_epoch_s,  # lockstep; None: wall-clock stamps (real time)
        }
        if self.seabed is not None:
            out["seabed"] = self.seabed.name
            out["collisions"] = 0 if self.collision is None else 1
            out["collision"] = self.collision
            out["link"]["distance_sensor_sent"] = self.ranges_sent
        if self.udp_faults is not None:
            out["faults"] = {"udp_sent": dict(self.udp_faults.counts)}
        if self.signing is not None:
            out["link"]["signing"] = dict(self.signing.counts)
        if self.k0:
            out["resumed"] = {"from_step": self.resumed_from, "at_step": self.k0}
        if self.servo is not None:
            out["servo"] = dict(self.servo.stats(), **self.follow.counts())
        if self.lockstep and steps:
            out["timing_us_per_step"] = {k: v / steps * 1e6 for k, v in self.timing.items()}
            out["timing_us_per_step"]["max_step_wall"] = self.max_wait * 1e6
        if not self.lockstep and getattr(self, "late", None):
            import numpy as np

            lat = np.abs(np.array(self.late)) * 1e6
            out["tick_lateness_us"] = {
                "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
                "max": float(lat.max()),
            }
        return out

    def _columns(self) -> tuple[str, ...]:
        """plant.csv's header."""
        return PLANT_COLUMNS if self.seabed is None else (*PLANT_COLUMNS, "seabed")

    def write(self, wall: float) -> None:
        self.ep.tlog.close()
        if not self.out:
            return
        with SafeText(self.out / "plant.csv") as f:  # a full disk: said once, counted
            f.write(",".join(self._columns()) + "\n")
            for r in self.rows:
                f.write(",".join(map(repr, r)) + "\n")
        safe_write_text(self.out / "plant_summary.json",
            json.dumps(self.summary(wall), indent=2, sort_keys=True) + "\n"
        )


class PlantNode6(Plant6Parts, PlantNode):
    """``auv-plant --model 6dof``: the 6-DOF plant behind the same link
    (:mod:`sim_plant.processes.plant_node6`)."""


def _with_sensor_freeze(a, sc):
    """``--sensor-freeze T0`` (no end) is SensorModel.freeze_after_s (sim_plant.models.sensors); a
    window T0,T1 is applied by the node itself (:meth:`PlantNode._sensor_faults`)."""
    if a.sensor_freeze and "," not in str(a.sensor_freeze):
        import dataclasses

        from ..models.sensors import SensorModel

        t0 = float(a.sensor_freeze)
        if not (math.isfinite(t0) and t0 >= 0):
            raise UsageError(f"--sensor-freeze must be >= 0, got {t0}")
        sc.sensors = dataclasses.replace(sc.sensors or SensorModel(), freeze_after_s=t0)
        a.sensor_freeze = None
    return sc


def main(argv: Sequence[str] | None = None) -> int:
    set_prog("auv-plant")
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    try:
        apply_scenario_file(a, argv)
        scen = scenario.scenario_from_args(a)
        six = scen.model == "6dof"  # the 6-DOF plant (plant_node6)
        sc = spec3_from_scenario(scen) if six else run_spec_of(scen)
        if not (a.timeout > 0 and math.isfinite(a.timeout)):
            raise UsageError("--timeout must be positive")
        if not (a.resend > 0 and math.isfinite(a.resend)):
            raise UsageError("--resend must be positive")
        if not (a.speed >= 0 and math.isfinite(a.speed)):
            raise UsageError("--speed must be >= 0")
        a.tlog_epoch = resolve_epoch(a.tlog_epoch)  # ValueError: --tlog-epoch, SOURCE_DATE_EPOCH
        if six:
            node = PlantNode6(a, sc)
        else:
            sc = _with_sensor_freeze(a, sc)
            node = PlantNode(a, sc)
    except (UsageError, ParamError, VehicleError, PlantError, ValueError, OSError) as exc:
        print(f"auv-plant: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    w0 = time.monotonic()
    status = 0
    try:
        if node.lockstep:
            node.run_lockstep()
        else:
            node.run_realtime()
        c = node.collision
        node.reason = "done" if c is None else (
            f"collision with the seabed at t = {c['t_s']:.3f} s: x = {c['x_m']:.2f} m, "
            f"z = {c['z_m']:.2f} m, seabed {c['seabed_m']:.2f} m")
        if c is not None:
            print(f"auv-plant: {node.reason}", file=sys.stderr)
    except (Stalled, PlantError) as exc:  # PlantError: the state diverged (one line)
        node.reason = str(exc)
        print(f"auv-plant: error: {exc}", file=sys.stderr)
        status = EXIT_STALL
    except Stop as exc:
        node.reason = f"stopped by {exc}"
        print(f"auv-plant: stopped by {exc} at step {node.k}/{node.n}", file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        node.write(time.monotonic() - w0)
        node.ep.close()
        if node.servo is not None:
            node.servo.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
