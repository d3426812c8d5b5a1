"""The CAN attacks of issue #22 item 5 (and item 6's lost Status), against the product.

Each attack flies Case I (x, z, theta = -4 m, 15 m, 0; the nominal disturbance) supervised,
through the in-process lockstep servo chain (:mod:`sim_plant.models.servo_chain`: the same servo node,
the same command acceptance and the same autopilot link as ``auv-sil --servo``, frame for
frame), with a spoofer from :mod:`sim_plant.processes.harness.faults` on the bus, and measures the
vehicle:

* ``fin held by spoofer [s]``: while the autopilot's command was more than 2 deg from the
  spoofer's angle, the time the fin the plant applies (``delta``) was held still (within
  0.05 deg a step) within 2 deg of the spoofer's angle, or moved toward it in a direction that
  neither the autopilot's command (``delta_c``) nor the servo's SAFE angle drives it;
* ``failsafe``: the first FAILSAFE event after the spoofer's first frame, and its delay;
* ``max |theta| [deg]``: a vehicle beyond 90 deg at any time has looped;
* ``z at end [m]``: the vehicle climbs (the servo's SAFE angle, docs/can-security.md).

The bound on the fin: the servo latches SAFE at the first conflicting command after it was
armed, so a spoofer steers the fin for at most the one step its frame won (h = 5 ms; the bound
stated is 2 steps, 0.01 s).
"""

from __future__ import annotations

import math
import pathlib
import re
import time
from dataclasses import dataclass

import numpy as np

from . import Result

#: the fin is "held" by the spoofer within this of its angle [deg]
HELD_TOL_DEG = 2.0
#: a fin moving by more than this per step away from the spoofer's angle is not held [deg]
MOVE_TOL_DEG = 0.05
#: the bound on the time a spoofer may hold the fin [s] (2 control steps at 200 Hz)
HELD_BOUND_S = 0.01
#: the bound on the failsafe's delay after the spoofer's first frame [s] (2 control steps)
FAILSAFE_BOUND_S = 0.01
#: looped: |theta| beyond this at any time [deg]
LOOP_DEG = 90.0


@dataclass(frozen=True)
class Figures:
    """What the vehicle did under one attack (module docstring)."""

    held_s: float  # fin within HELD_TOL_DEG of the spoofer's angle, not commanded [s]
    failsafe: str | None  # first FAILSAFE event at or after the spoof ("" if none)
    failsafe_delay_s: float | None  # its time - the spoofer's first frame [s]
    max_theta_deg: float
    z_end_m: float
    z_min_m: float
    wall_s: float


def figures_of(res, spoof_deg: float, t_spoof: float, wall_s: float = 0.0,
               conflict_deg: float = 5.0) -> Figures:
    """The figures of a :class:`sim_plant.closed_loop.RunResult` flown with a spoofer at
    ``spoof_deg`` [deg] from ``t_spoof`` [s] (``conflict_deg``: the servo's SAFE angle)."""
    cols = res.columns
    d = res.data
    h = float(d[1, cols.index("t")] - d[0, cols.index("t")])
    fin = d[:, cols.index("delta")] * 180.0 / math.pi
    cmd = d[:, cols.index("delta_c")] * 180.0 / math.pi
    t = d[:, cols.index("t")]
    theta = d[:, cols.index("theta")] * 180.0 / math.pi
    z = d[:, cols.index("z")]
    # the step from t_i to t_{i+1}: held still at the spoofer's angle, or moved toward it in
    # a direction neither the autopilot's command nor the servo's SAFE state drives it
    step = np.zeros_like(fin)
    step[:-1] = fin[1:] - fin[:-1]
    still = abs(step) <= MOVE_TOL_DEG
    toward = (step * (spoof_deg - fin) > 0) & ~still
    against = (step * (cmd - fin) < 0) & (step * (conflict_deg - fin) < 0)
    other = (abs(cmd - spoof_deg) > HELD_TOL_DEG) & (t >= t_spoof - 1e-9)
    held = other & ((still & (abs(fin - spoof_deg) < HELD_TOL_DEG)) | (toward & against))
    ev = None
    delay = None
    for e in res.summary.get("failsafe_events", []):
        m = re.match(r"FAILSAFE (\w+) at t=([0-9.]+)s", e)
        if m and float(m.group(2)) >= t_spoof - 1e-9:
            ev = e
            delay = float(m.group(2)) - t_spoof
            break
    return Figures(float(held.sum()) * h, ev, delay, float(abs(theta).max()),
                   float(z[-1]), float(z.min()), wall_s)


def fly(spoof, protocol: str = "dbc", duration_s: float = 60.0, **servo_kw):
    """Fly Case I supervised for ``duration_s`` [s] with ``spoof`` on the servo bus
    (``protocol`` "dbc" or "dronecan"); the :class:`RunResult` and the wall time [s]."""
    from sim_plant.closed_loop import RunSpec, run
    from sim_plant.processes.servo_node import ServoConfig

    t0 = time.monotonic()
    res = run(RunSpec(duration_s=duration_s, servo=ServoConfig(**servo_kw),
                      servo_faults=(spoof,), supervise=True, servo_protocol=protocol))
    return res, time.monotonic() - t0


def key_attack(n_steps: int = 6000, t_spoof: float = 10.6):
    """The DBC tracking spoofer against an authenticated link (``--can-key``): the chain
    commanded -30 deg every step; (forged frames, refused by the authentication, steps the
    fin was within HELD_TOL_DEG of the spoofer's angle, the servo latched SAFE)."""
    from sim_plant.models.servo_chain import ServoChain
    from sim_plant.processes.harness.faults import CanSpoof
    from sim_plant.processes.servo_node import ServoConfig

    h = 0.005
    spoof = CanSpoof("same_step", at_s=t_spoof, count=n_steps, angle_deg=28.0)
    ch = ServoChain(ServoConfig(), h, (spoof,), key=b"attack-suite key 0123456789abcdef")
    held = 0
    for k in range(n_steps):
        a = ch.step(k, math.radians(-30.0))
        if a is not None and abs(math.degrees(a) - 28.0) < HELD_TOL_DEG:
            held += 1
    v = ch.node.verifier.counts
    return (ch.forged, v["auth_missing"] + v["auth_bad_mac"] + v["auth_replay"], held,
            ch.model.conflict_safe is not None)


#: the attacks: (area, what, spoofer factory, protocol, spoofer angle [deg], t_spoof [s])
def _cases():
    from sim_plant.processes.harness.faults import CanSpoof, DronecanSpoof

    n = 100_000
    return [
        ("can-dbc", "forged step s+1 at 28 deg after each genuine step s, from 10.6 s",
         CanSpoof("same_step", at_s=10.6, count=n, angle_deg=28.0), "dbc", 28.0, 10.6),
        ("can-dbc", "one forged far-step FIN_CMD (+10**6, +30 deg) at 15 s",
         CanSpoof("far_step", at_s=15.0, angle_deg=30.0), "dbc", 30.0, 15.0),
        ("can-dronecan", "ArrayCommand with our node id, transfer id last + 16, 28 deg, "
         "from 12 s", DronecanSpoof("own_id", at_s=12.0, count=n), "dronecan", 28.0, 12.0),
        ("can-dronecan", "ArrayCommand from node 30 speaking before the autopilot, 28 deg, "
         "0-5.3 s", DronecanSpoof("foreign_first", at_s=0.0, count=1060), "dronecan", 28.0,
         0.0),
        ("can-dronecan", "Status forged from the servo's node id, 28 deg, from 12 s",
         DronecanSpoof("status", at_s=12.0, count=n), "dronecan", 28.0, 12.0),
    ]


def attacks(out: pathlib.Path) -> list[Result]:
    """Run every CAN spoofer (both profiles) against the in-process chain; the table's rows.
    ``out`` gets one ``can_<i>.log.csv`` per attack (the flown log)."""
    from sim_plant.closed_loop import write_outputs

    out = pathlib.Path(out)
    rows: list[Result] = []
    for i, (area, what, spoof, proto, deg, t_sp) in enumerate(_cases()):
        res, wall = fly(spoof, proto)
        write_outputs(res, out / f"can_{i}")
        f = figures_of(res, deg, t_sp, wall)
        rows.append(Result(area, what, "fin held by spoofer [s]", f"{f.held_s:.3f}",
                           f"<= {HELD_BOUND_S:g}", f.held_s <= HELD_BOUND_S))
        fs = "none" if f.failsafe is None else \
            f"{f.failsafe.split(':')[0]} (+{f.failsafe_delay_s:.3f} s)"
        rows.append(Result(area, what, "failsafe", fs, f"SERVO_CONFLICT <= +{FAILSAFE_BOUND_S:g}"
                           " s", f.failsafe is not None and "SERVO_CONFLICT" in f.failsafe
                           and (f.failsafe_delay_s or 0.0) <= FAILSAFE_BOUND_S))
        rows.append(Result(area, what, "max |theta| [deg] (looped > 90)",
                           f"{f.max_theta_deg:.1f}", f"< {LOOP_DEG:g}",
                           f.max_theta_deg < LOOP_DEG))
        rows.append(Result(area, what, "z at end of 60 s [m] (start 15)", f"{f.z_end_m:.2f}",
                           "< 15 (climbs)", f.z_end_m < 15.0))
    forged, refused, held, safe = key_attack()
    rows.append(Result("can-dbc", "--can-key: forged step s+1 at 28 deg from 10.6 s",
                       "forged frames refused", f"{refused} of {forged}", "all",
                       forged > 0 and refused == forged and held == 0 and not safe))
    return rows
