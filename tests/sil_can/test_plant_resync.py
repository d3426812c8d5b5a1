"""Issue #22 item 6: the SIL plant keeps lockstep with the CAN servo when Status frames are lost.

``auv-plant --servo`` (lockstep) waits for the servo's Status of step k + 1 before it integrates
[t_k, t_{k+1}] with the fin going to that angle. Before the fix, one missed Status switched the
waiting off for good: from then on the plant read the bus without waiting, missed most
Statuses and held a stale fin (in one run 3770 of 6000 missed, the vehicle looped to 240 deg
pitch while the servo reported the right angle). Now it resyncs on the next Status, counts
what it missed (``missed_status``, ``resyncs`` in plant_summary.json's ``servo``), and holds
the fin only for the steps whose Status did not come.

The servo node runs in a thread on python-can's ``virtual`` bus; its bus is wrapped (by
composition, :class:`sim_plant.processes.harness._bus.FaultyBus`) so that 30 % of what it sends is lost;
the real :class:`sim_plant.processes.plant_node.PlantNode` reads the bus and integrates the vehicle.
"""

from __future__ import annotations

import math
import threading

import can

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink
from sim_plant.cli import scenario_from_args
from sim_plant.processes.harness._bus import FaultyBus
from sim_plant.processes.harness.faults import CanFaultConfig
from sim_plant.processes.plant_node import PlantNode, build_parser
from sim_plant.processes.servo_node import ServoConfig, ServoModel, ServoNode


class Delivered(can.BusABC):
    """A bus that records the FIN_STATUS frames that really went out on ``inner`` (the ones
    the fault wrapper in front of it did not drop): step_lsb -> measured angle [deg]."""

    def __init__(self, inner: can.BusABC) -> None:
        self.inner = inner
        self.status: dict[int, float] = {}
        super().__init__(channel="delivered")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == sc.STATUS_ID and not msg.is_extended_id:
            st = sc.Decoder(accept=(sc.STATUS_ID,), check_counter=False).decode(msg)
            if st is not None:
                self.status[st.step_lsb] = st.meas_deg
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None):
        return self.inner.recv(timeout=timeout), False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


def test_plant_resyncs_after_lost_statuses_and_applies_every_reported_angle(tmp_path) -> None:
    """Before: after the first dropped Status the plant applied the servo's angle on only a
    few of the remaining steps (it stopped waiting). Now: on every step whose Status came the
    fin the plant integrates ends exactly at the servo's reported angle, every other step is
    counted as missed, and the fin never lags more than one lost Status behind."""
    name = f"resync-{id(tmp_path)}"
    h = 0.005
    n = 250  # (STEP_LSB is 8 bits: no wrap in the check)
    a = build_parser().parse_args(["--autopilot", "127.0.0.1:9", "--servo", "--servo-wait",
                                   "0.05", "--can-interface", "virtual", "--can-channel", name,
                                   "--duration", str(n * h)])
    plant = PlantNode(a, scenario_from_args(a))
    delivered = Delivered(can.Bus(interface="virtual", channel=name))
    lossy = FaultyBus(delivered, CanFaultConfig(drop=0.3, seed=4))
    servo = ServoNode(lossy, ServoModel(ServoConfig()), period_s=h, lockstep=True)
    th = threading.Thread(target=servo.run_lockstep, args=(n * h, 5.0), daemon=True)
    th.start()
    ap_bus = can.Bus(interface="virtual", channel=name)
    ap = ServoLink(ap_bus, lockstep=True)
    applied: list[tuple[int, float]] = []
    try:
        for k in range(n):
            t = k * h
            cmd = math.radians(20.0 * math.sin(2.0 * t) - 5.0)
            ap.send_command(cmd, t, step=k)
            plant.ps = plant.plant.advance(t, plant.ps, cmd, h, plant._fin_end(k, t + h))
            applied.append((k, math.degrees(plant.ps.delta)))
        th.join(5.0)
        assert not th.is_alive()
        got = delivered.status
        on_time = [(k, d) for k, d in applied if (k + 1) & 0xFF in got]
        assert len(on_time) > 0.6 * n
        wrong = [(k, d, got[(k + 1) & 0xFF]) for k, d in on_time
                 if abs(d - got[(k + 1) & 0xFF]) > 1e-9]
        assert not wrong, (len(wrong), len(on_time), wrong[:5])
        summ = plant.summary(1.0)["servo"]
        lost = n - len(on_time)
        assert summ["missed_status"] == lost, (summ, lost)
        assert summ["resyncs"] >= 1 and summ["longest_miss_steps"] <= 10, summ
    finally:
        ap_bus.shutdown()
        plant.servo.close()
        plant.ep.sock.close()
        lossy.shutdown()


class _SilentThenBack:
    """A link whose servo is silent for ``silent`` steps (each wait_step costs its timeout of
    wall time, as a real bus read does), then answers every step."""

    def __init__(self, silent: int) -> None:
        self.silent = silent
        self.status = None
        self.fin_angle_rad: float | None = None
        self.waits: list[float] = []

    def wait_step(self, step: int, now: float, wall_timeout_s: float):
        self.waits.append(wall_timeout_s)
        if step <= self.silent:
            return None
        self.status = object()
        self.fin_angle_rad = 0.001 * step
        return self.status


def test_a_silent_servo_costs_little_wall_time_and_is_taken_back_at_once() -> None:
    """5 steps without any Status: the plant then polls 2 ms a step instead of waiting the
    full --servo-wait (a dead servo must not stall the run), holds the fin and counts every
    step; the first Status restores the full wait and is applied."""
    from sim_plant.processes.plant_node import ServoFollower

    lk = _SilentThenBack(silent=40)
    f = ServoFollower(lk, 0.5)
    out = [f.fin_end(k, (k + 1) * 0.005, -0.1) for k in range(60)]
    assert out[:40] == [-0.1] * 40  # held (no Status of those steps)
    assert out[40:] == [0.001 * (k + 1) for k in range(40, 60)]  # each step its own angle
    assert lk.waits[:5] == [0.5] * 5 and lk.waits[5:41] == [0.002] * 36
    assert lk.waits[41:] == [0.5] * 19
    assert f.counts() == {"missed_status": 40, "resyncs": 1, "longest_miss_steps": 40}
