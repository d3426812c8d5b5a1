"""One control cycle: the in-process loop and the process runtime give the same rows.

The in-process loop (``sim_plant.closed_loop.run``, through the link's float32 encoding and with
the failsafe supervisor on) and the autopilot process's loop (``autopilot.runtime.loop``,
lockstep) are fed the same samples; their log rows are compared field by field. The in-process
rows carry the true state, the runtime's the measured one: ``with_truth`` (the one place that
overlays the truth, used by auv-sim and the SIL merge) makes them comparable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.cycle import STATUS_SUPERVISOR
from autopilot.path import SinusoidPath
from autopilot.record import LOG_COLUMNS, LogRow
from autopilot.runtime.loop import Autopilot, RuntimeConfig
from autopilot.runtime.mavlink_codec import Sample, f32, float32_command, float32_measurement
from sim_plant.analysis import with_truth
from sim_plant.closed_loop import RunSpec, run

C = {c: i for i, c in enumerate(LOG_COLUMNS)}


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _fly_both(spec: RunSpec, params: dict) -> tuple[list[LogRow], np.ndarray]:
    fed = []

    def encode(m):  # the in-process loop's own hook: records what the core is given
        m = float32_measurement(m)
        fed.append(m)
        return m

    spec.encode = encode
    spec.encode_cmd = float32_command
    spec.supervise = True
    ref = run(spec)
    ap = Autopilot(RuntimeConfig(params=params, plant_port=0, gcs_port=0, arm=True,
                                 duration_s=spec.duration_s))
    try:
        h = ap.h
        for k, m in enumerate(fed):
            # the fin angle the plant reports with the sample (float32 on the link)
            ap.nav.fin_angle = f32(ref.data[k, C["delta"]])
            ap.step(Sample(int(round(k * h * 1e6)), m.x, m.z, m.theta, m.u, m.w, m.q))
    finally:
        ap.close()
    return ap.rec.rows, ref.data


def _compare(rows: list[LogRow], ref: np.ndarray) -> None:
    assert len(rows) == len(ref) > 0
    for k, (row, want) in enumerate(zip(rows, ref, strict=True)):
        assert type(row) is LogRow
        got = with_truth(row, *(want[C[c]] for c in ("x", "z", "theta", "u", "w", "q", "delta")),
                         path=SinusoidPath())
        for name, a, b in zip(LOG_COLUMNS, got, want, strict=True):
            assert _same(a, float(b)), f"step {k}: {name} runtime {a!r} in-process {b!r}"


def test_runtime_rows_equal_in_process_rows_field_by_field() -> None:
    rows, ref = _fly_both(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                  duration_s=3.0), {"CTRL_TYPE": 2})
    _compare(rows, ref)
    assert np.isfinite(ref[:, C["A"]]).all()  # the law's terms are there, not NaN


def test_rows_equal_when_the_supervisor_overrides() -> None:
    """A PITCH failsafe (limit set low) makes the supervisor override the command: the command
    sent, the status and every term still agree."""
    params = {"CTRL_TYPE": 2, "FS_PITCH_DEG": 10.0}
    rows, ref = _fly_both(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                  duration_s=4.0, params={"FS_PITCH_DEG": 10.0}), params)
    _compare(rows, ref)
    assert (ref[:, C["status"]] == STATUS_SUPERVISOR).any()


@pytest.mark.parametrize("controller", ["backstepping", "unsaturated"])
def test_rows_equal_for_the_other_laws(controller: str) -> None:
    from autopilot.core import controller_id

    rows, ref = _fly_both(RunSpec(controller=controller, initial=(-2.0, 16.0, 0.1),
                                  duration_s=1.0), {"CTRL_TYPE": controller_id(controller)})
    _compare(rows, ref)
