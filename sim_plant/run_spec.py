"""The in-process run of a scenario: what only the simulator needs (a sensor-model object, a
servo model, the seabed and the range sensors) made from the plain-data scenario
(:mod:`sim_plant.scenario`), and the command-line error of the three commands that read one
(``auv-sim``, ``auv-sil``, ``auv-plant``).

A module of its own so that the three commands share it without importing each other (no
import circle: tests/house/test_import_graph.py); :mod:`sim_plant.cli` re-exports every name.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path as FsPath

from autopilot.vehicle import load_vehicle

from . import scenario
from .closed_loop import RunSpec
from .models.sensors import SensorModel
from .scenario import Scenario

__all__ = ["UsageError", "seabed_of", "rangers_of", "spec_from_scenario", "scenario_warnings",
           "spec3_from_scenario",
           "run_spec_of",
           "scenario_from_args"]


class UsageError(ValueError):
    """A command-line value is invalid."""


def seabed_of(sc: Scenario):
    """The scenario's seabed (:func:`sim_plant.models.seabed.make_seabed`), or None. Raises
    ScenarioError with one line: an unknown name that is no file, a CSV file that does not
    parse (its first problem, and how many more)."""
    if sc.seabed is None:
        return None
    from .models.seabed import EXTRA_NAMES, SEABED_NAMES, SeabedError, make_seabed

    names = SEABED_NAMES + EXTRA_NAMES
    name = sc.seabed.strip()
    is_name = name in names or name.startswith("slope")
    if not is_name and not FsPath(name).exists():
        raise scenario.ScenarioError(
            f"seabed {sc.seabed!r} is neither a seabed name ("
            f"{', '.join(n for n in names if not n.startswith('slope'))}, slopeN with N "
            "in (0, 45] deg) nor a file")
    try:
        return make_seabed(name, seed=sc.seabed_seed)
    except SeabedError as exc:
        lines = str(exc).splitlines() or ["invalid"]
        n = len(lines) - 1
        more = f" (and {n} more problem{'s' if n > 1 else ''})" if n else ""
        raise scenario.ScenarioError(f"seabed: {lines[0]}{more}") from None


#: [ranges] keys -> RangeSensorModel fields
_RANGE_FIELDS = {"noise": "noise_sd_m", "outliers": "outlier_rate_hz",
                 "outlier_mean": "outlier_mean_m", "outlier_sd": "outlier_sd_m",
                 "dropout": "dropout_p", "latency": "latency_s", "rate_alt": "rate_hz_alt",
                 "rate_dvl": "rate_hz_dvl", "seed": "seed", "lost": "lost",
                 "altimeter": "altimeter", "dvl_altitude": "dvl_altitude", "forward": "forward"}
#: [ranges] keys of the forward sonar -> (ForwardSonar field, the factor to its unit)
_FORWARD_FIELDS = {"forward_rate": ("rate_hz", 1.0),
                   "forward_half_width_deg": ("half_width_rad", math.pi / 180.0),
                   "forward_max": ("r_max_m", 1.0)}


def rangers_of(sc: Scenario):
    """The range sensor model of the scenario's ``[ranges]`` (the model's preset, the keys on
    top: :class:`sim_plant.models.rangers.RangeSensorModel`). Raises ScenarioError."""
    import dataclasses

    from .models import rangers

    base = {"ideal": rangers.RangeSensorModel(), "ardusub": rangers.ARDUSUB_OUTLIERS,
            "altimeter": rangers.ALTIMETER_NOISE}[sc.ranges.get("model", "ideal")]
    kw: dict = {}
    fwd: dict = {}
    for k, v in sc.ranges.items():
        if k == "lost":
            kw["lost"] = tuple(tuple(w) for w in v)
        elif k in _FORWARD_FIELDS:
            name, unit = _FORWARD_FIELDS[k]
            fwd[name] = v * unit
        elif k != "model":
            kw[_RANGE_FIELDS[k]] = v
    try:
        if fwd:
            kw["forward_sonar"] = dataclasses.replace(base.forward_sonar, **fwd)
        return dataclasses.replace(base, **kw)
    except ValueError as exc:
        raise scenario.ScenarioError(f"ranges: {exc}") from None


def spec_from_scenario(sc: Scenario) -> RunSpec:
    """The in-process run of a scenario (sensor model, servo model, the seabed and the range
    sensors, the vehicle loaded), with the initial state checked against the plant's bounds.
    Bottom following (``altitude``, SB_ENABLE) and a ``[ranges]`` table need a seabed: the
    simulated sensors see one. Raises ScenarioError, ParamError, VehicleError, PlantError."""
    seabed = seabed_of(sc)
    if seabed is None and sc.bottom_following():
        raise scenario.ScenarioError(
            ("--altitude" if sc.altitude_m is not None else "SB_ENABLE = 1")
            + " needs --seabed (scenario key seabed): the simulated range sensors need a seabed")
    if seabed is None and sc.ranges:
        raise scenario.ScenarioError("the range sensor options ([ranges]) need --seabed "
                                     "(scenario key seabed)")
    vehicle = sc.load_vehicle() if sc.vehicle else None
    sensors = None
    if sc.sensor_noise != 0.0 or sc.sensor_seed != 0:
        sensors = SensorModel(noise_scale=sc.sensor_noise, seed=sc.sensor_seed,
                              kind=sc.sensor_noise_model)
    spec = RunSpec(
        controller=sc.controller,
        initial=sc.initial,
        duration_s=sc.duration_s,
        params=sc.core_params(),
        vehicle=vehicle,
        disturbance=sc.disturbance,
        fin_limit=sc.fin_limit,
        sensors=sensors,
        fin_rate_limit=math.radians(sc.fin_rate_limit_deg_s),
        seabed=seabed,
        rangers=rangers_of(sc) if seabed is not None else None,
    )
    if sc.servo:
        from .models.servo_model import ServoConfig

        veh = vehicle or load_vehicle()
        spec.servo = ServoConfig(lambda_s=veh.lambda_s, limit_deg=math.degrees(veh.fin_max_rad),
                                 rate_limit_dps=sc.fin_rate_limit_deg_s)
        spec.servo_protocol = sc.servo_protocol
    from .models.plant import Plant

    Plant(vehicle or load_vehicle(), disturbance_scale=sc.disturbance).initial(*sc.initial)
    if seabed is not None:
        from .models.seabed import contact

        x0, z0 = sc.initial[0], sc.initial[1]
        if contact(seabed, x0, z0):
            raise scenario.ScenarioError(
                f"the initial state (x = {x0:g} m, z = {z0:g} m) is on or below the seabed "
                f"{seabed.name} ({seabed.depth(x0):.2f} m there)")
    return spec


def scenario_warnings(sc: Scenario) -> list[str]:
    """The scenario's doubtful settings that still fly (issue #22 item 9), one line each: a
    range latency (``--range-latency``) at or beyond SB_MAX_AGE_S (every reading arrives STALE
    and is rejected: bottom following flies without a reading), an altitude set-point (SB_ALT_M)
    deeper than the water at the start (the path would be above the surface). Raises
    ScenarioError as :func:`spec_from_scenario` (a bad seabed or range table)."""
    out: list[str] = []
    if not sc.bottom_following():
        return out
    from autopilot.params import Params

    p = Params(dict(sc.core_params()))
    seabed = seabed_of(sc)
    if seabed is None:
        return out
    lat = rangers_of(sc).latency_s
    if lat >= p.sb_max_age_s:
        out.append(f"--range-latency {lat:g} s >= SB_MAX_AGE_S {p.sb_max_age_s:g} s: every "
                   "range reading arrives STALE and is rejected (bottom following flies on no "
                   "reading)")
    x0 = sc.initial[0]
    b0 = seabed.depth(x0)
    if p.sb_alt_m > b0:
        out.append(f"the altitude set-point {p.sb_alt_m:g} m (SB_ALT_M) is deeper than the "
                   f"water: the seabed {seabed.name} is {b0:.2f} m deep at the start (x = "
                   f"{x0:g} m), so the path is above the surface there")
    return out


def scenario_from_args(a: argparse.Namespace) -> RunSpec:
    """The in-process run of the command line's scenario (see :func:`spec_from_scenario`)."""
    return run_spec_of(scenario.scenario_from_args(a))


def run_spec_of(sc: scenario.Scenario) -> RunSpec:
    """The in-process run of a scenario read from the command line (its duration checked, then
    :func:`spec_from_scenario`). Raises UsageError and what spec_from_scenario raises."""
    if sc.duration_s <= 0:
        raise UsageError(f"--duration must be in (0, 86400] s, got {sc.duration_s}")
    return spec_from_scenario(sc)


#: the default Case I start (scenario.Scenario.initial): a 6-DOF scenario that keeps it starts
#: at its path's first point instead (issue 24: 3 m above the set-point, on the first leg)
_CASE_I = (-4.0, 15.0, 0.0)


def spec3_from_scenario(sc: Scenario):
    """The in-process 3-D run of a ``model = "6dof"`` scenario (sim_plant.closed_loop3): the
    path (``path``, default scenario.DEFAULT_PATH3D), the seabed b(x, y)
    (sim_plant.models.seabed2d.make_seabed2d: a 1-D family extruded across, flat2d, rough2d,
    a grid CSV ``x,y,depth``), the 3-D range beams, the current. Without ``--initial`` the
    run starts at the path's first point (closed_loop3.start_state); ``--initial=x,z,theta``
    starts on the first leg's line at (x, 0, z), pitch theta, on its course. With ``servo``
    both fin pairs are CAN servos (``RunSpec3.servo``: the vehicle's fin lag and limit, the
    scenario's slew limit, for the elevator and the rudder alike; ``servo_protocol``). Raises
    ScenarioError, ParamError, VehicleError, PlantError."""
    from autopilot.vehicle6 import load_vehicle6

    from .closed_loop3 import RunSpec3, start_state
    from .models.current import Current
    from .models.seabed import SeabedError

    if sc.sensor_noise != 0.0:
        raise scenario.ScenarioError("--model 6dof flies exact navigation: --sensor-noise is "
                                     "2-D only today")
    seabed = None
    if sc.seabed is not None:
        from .models.seabed2d import make_seabed2d

        try:
            seabed = make_seabed2d(sc.seabed.strip(), seed=sc.seabed_seed)
        except SeabedError as exc:
            lines = str(exc).splitlines() or ["invalid"]
            raise scenario.ScenarioError(f"seabed: {lines[0]}") from None
    if seabed is None and sc.bottom_following():
        raise scenario.ScenarioError("--altitude needs --seabed (scenario key seabed)")
    if seabed is None and sc.ranges:
        raise scenario.ScenarioError("the range sensor options ([ranges]) need --seabed")
    v6 = load_vehicle6(vertical=sc.vehicle) if sc.vehicle else load_vehicle6()
    initial = None
    if tuple(sc.initial) != _CASE_I:
        x, z, th = sc.initial
        initial = (x, 0.0, z, th, 0.0)
    cur = None if sc.current is None else Current(sc.current[0], sc.current[1])
    spec = RunSpec3(
        path=sc.path3d(), controller=sc.controller, initial=initial,
        duration_s=sc.duration_s if sc.duration_s != 60.0 else None,
        params=sc.core_params(), vehicle6=v6, disturbance=sc.disturbance,
        fin_limit=sc.fin_limit, fin_rate_limit=math.radians(sc.fin_rate_limit_deg_s),
        current=cur, seabed=seabed, rangers=rangers_of(sc) if seabed is not None else None,
        end_s=sc.mission_end_s(), mission=sc.mission_flight())
    if sc.servo:  # both fin pairs behind CAN servos: the rudder's model the elevator's
        from .models.servo_model import ServoConfig

        spec.servo = ServoConfig(lambda_s=v6.vertical.lambda_s,
                                 limit_deg=math.degrees(v6.vertical.fin_max_rad),
                                 rate_limit_dps=sc.fin_rate_limit_deg_s)
        spec.servo_protocol = sc.servo_protocol
    from autopilot.params import Params

    x0, y0, z0, th0, psi0 = start_state(spec, Params(dict(spec.params)))
    from .models.plant6 import Plant6

    Plant6(v6).initial(x0, y0, z0, th0, psi0)
    if seabed is not None:
        from .models.seabed2d import contact2d

        if contact2d(seabed, x0, y0, z0):
            raise scenario.ScenarioError(
                f"the initial state (x = {x0:g}, y = {y0:g}, z = {z0:g} m) is on or below the "
                f"seabed {seabed.name} ({seabed.depth(x0, y0):.2f} m there)")
    return spec
